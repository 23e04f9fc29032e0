"""What Linux offers a user-space controller, as three read-only parameters of the sim and policy nodes.

    realtime.priority  0      0: the normal scheduler. 1..99: SCHED_FIFO at that priority for every
                              thread of the process (DDS's own included), so that other work on the
                              machine waits while a tick runs. Needs CAP_SYS_NICE (root, or a
                              ``rtprio`` limit); without it the node runs on the normal scheduler.
    realtime.cpus      []     the cores every thread of the process may run on ([]: all of them).
    realtime.gc        python "python": Python's collector as it is. "between_ticks": everything
                              alive at start-up is frozen out of the collector (`gc.freeze`),
                              automatic collection is off, and the node collects the youngest
                              generation right after each tick's output is published, where a pause
                              delays nothing.

`apply` sets them on the threads that exist; a thread started later inherits them from the thread
that starts it. What was applied, or why not, is one line (`RealtimeSettings.describe`) that
the node logs and reports on /diagnostics as ``realtime``. ``bench/bench_policy.py --contention N``
measures what each of them gives.
"""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass, field
from pathlib import Path

PARAM_PRIORITY = "realtime.priority"
PARAM_CPUS = "realtime.cpus"
PARAM_GC = "realtime.gc"
GC_PYTHON = "python"
GC_BETWEEN_TICKS = "between_ticks"
GC_MODES = (GC_PYTHON, GC_BETWEEN_TICKS)
MAX_PRIORITY = 99
"""The highest SCHED_FIFO priority Linux gives."""


@dataclass
class RealtimeSettings:
    """The three settings of the module docstring, checked; `apply` puts them into effect."""

    priority: int = 0
    cpus: tuple[int, ...] = ()
    gc_mode: str = GC_PYTHON
    applied: list[str] = field(default_factory=list, compare=False)

    def __post_init__(self) -> None:
        self.cpus = tuple(int(c) for c in self.cpus)
        if not 0 <= self.priority <= MAX_PRIORITY:
            raise ValueError(f"{PARAM_PRIORITY}: expected 0 (normal) .. {MAX_PRIORITY}, got {self.priority}")
        if self.gc_mode not in GC_MODES:
            raise ValueError(f"{PARAM_GC}: expected one of {', '.join(GC_MODES)}, got {self.gc_mode!r}")
        available = sorted(os.sched_getaffinity(0))
        unknown = [c for c in self.cpus if c not in available]
        if unknown:
            raise ValueError(f"{PARAM_CPUS}: no core {unknown} here; this process may use cores {available}")

    def apply(self) -> str:
        """Put the settings into effect for every thread of this process; returns `describe()`."""
        self.applied = []
        threads = _threads()
        if self.cpus:
            for tid in threads:
                _quietly(os.sched_setaffinity, tid, set(self.cpus))
            self.applied.append(f"cores {','.join(map(str, self.cpus))}")
        if self.priority:
            try:
                for tid in threads:
                    os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(self.priority))
                self.applied.append(f"SCHED_FIFO {self.priority}")
            except PermissionError:
                normal_scheduler()  # none left half-raised
                self.applied.append(f"normal scheduler (SCHED_FIFO {self.priority} not permitted: "
                                    "needs CAP_SYS_NICE or an rtprio limit)")
        if self.gc_mode == GC_BETWEEN_TICKS:
            gc.collect()
            gc.freeze()
            gc.disable()
            self.applied.append("gc between ticks")
        return self.describe()

    def after_tick(self) -> None:
        """Called once a tick's output is published: the youngest generation's collection, in
        "between_ticks" mode (nothing otherwise)."""
        if self.gc_mode == GC_BETWEEN_TICKS:
            gc.collect(0)

    def describe(self) -> str:
        return "; ".join(self.applied) or "as started (normal scheduler, every core, Python's collector)"


def _threads() -> list[int]:
    """The ids of this process's threads (Linux: /proc/self/task)."""
    return [int(p.name) for p in Path("/proc/self/task").iterdir()]


def normal_scheduler() -> None:
    """Every thread of this process back on the normal scheduler (SCHED_OTHER)."""
    for tid in _threads():
        _quietly(os.sched_setscheduler, tid, os.SCHED_OTHER, os.sched_param(0))


def _quietly(call, *args) -> None:
    try:
        call(*args)
    except ProcessLookupError:  # a thread that ended since it was listed
        pass


def declare(node) -> RealtimeSettings:
    """Declare the three read-only parameters on an `AdroitNode`, check them and apply them.

    A value out of range is refused at start-up as `ParameterRefused`, naming the parameter."""
    from adroit_msgs_py.node_main import ParameterRefused
    from rcl_interfaces.msg import ParameterDescriptor, ParameterType
    from rclpy.exceptions import ParameterUninitializedException
    from rclpy.parameter import Parameter

    node.declare_parameter(PARAM_PRIORITY, 0, ParameterDescriptor(
        description="0: the normal scheduler; 1..99: SCHED_FIFO at that priority for every thread "
                    "(needs CAP_SYS_NICE)", read_only=True))
    node.declare_parameter(PARAM_CPUS, Parameter.Type.INTEGER_ARRAY, ParameterDescriptor(
        description="cores every thread may run on, e.g. [1] (not set: all)", read_only=True,
        type=ParameterType.PARAMETER_INTEGER_ARRAY))
    node.declare_parameter(PARAM_GC, GC_PYTHON, ParameterDescriptor(
        description="python: Python's collector; between_ticks: frozen at start, automatic collection off, "
                    "the youngest generation collected after each tick", read_only=True))
    try:
        cpus = node.get_parameter(PARAM_CPUS).value or ()
    except ParameterUninitializedException:  # not given: every core
        cpus = ()
    try:
        settings = RealtimeSettings(node.get_parameter(PARAM_PRIORITY).value, tuple(cpus),
                                    node.get_parameter(PARAM_GC).value)
    except ValueError as exc:
        name, _, reason = str(exc).partition(": ")
        raise ParameterRefused(name, reason) from None
    node.get_logger().info(f"realtime: {settings.apply()}")
    return settings
