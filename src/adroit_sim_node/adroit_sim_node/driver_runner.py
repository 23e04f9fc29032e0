"""Driver calls with deadlines, and the health that their failures add up to (ROS-free).

The sim node never calls its driver on its own thread: a driver that blocks (a hung
link, a slow reset) would freeze the node, its watchdog and its /diagnostics with it.
`DriverRunner` runs every call on one worker thread, in order, and waits at most a
deadline for it. A call that misses its deadline keeps the worker until it returns
(Python cannot abort it); meanwhile new calls are refused at once (`DriverBusy`), and
only a vent is still tried, on a thread of its own (`vent_aside`).

`DriverHealth` counts failed reads and writes. A run of `fault_limit` failures in a row
is a fault: the node vents, reports it and publishes nothing until a good reading
returns. It is the manager's part of ros2_control's read/write contract: the driver
reports, the node decides.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from typing import Any

from adroit_sim_node.driver import DriverError


class DriverTimeout(DriverError):
    """A driver call did not return within its deadline."""


class DriverBusy(DriverError):
    """A previous driver call has not returned yet (it missed its deadline)."""


class DriverRunner:
    """One daemon worker thread that runs a driver's calls in order (see the module docstring).

    Daemon threads: a call that never returns must not keep the process from exiting.
    """

    def __init__(self, name: str):
        self.name = name
        self._queue: queue.Queue = queue.Queue()
        self._pending: Future | None = None
        self._pending_what = ""
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._work, name=f"driver-{name}", daemon=True)
        self._thread.start()

    @property
    def busy(self) -> bool:
        """A call is still running."""
        pending = self._pending
        return pending is not None and not pending.done()

    def submit(self, fn: Callable[..., Any], *args: Any, what: str = "call") -> Future:
        """Queue `fn(*args)` on the worker; raises `DriverBusy` if a call is still running."""
        with self._lock:
            if self._closed:
                raise DriverError("the driver runner is closed")
            if self.busy:
                raise DriverBusy(f"{what} not tried: the {self._pending_what} before it has not returned")
            future: Future = Future()
            self._pending, self._pending_what = future, what
            self._queue.put((future, fn, args))
            return future

    def call(self, fn: Callable[..., Any], *args: Any, timeout: float, what: str = "call") -> Any:
        """Run `fn(*args)` and return its result within `timeout` s (or raise what it raised).

        Raises:
            DriverBusy: a previous call has not returned.
            DriverTimeout: `what` did not return within `timeout`.
        """
        future = self.submit(fn, *args, what=what)
        try:
            return future.result(timeout)
        except FutureTimeout:
            raise DriverTimeout(f"{what} did not return within {timeout:g} s") from None

    def vent_aside(self, fn: Callable[[], Any], timeout: float) -> bool:
        """Run `fn` (a vent) on a thread of its own, for when the worker is stuck; True if it
        returned within `timeout` without raising."""
        done = threading.Event()
        ok = []

        def run() -> None:
            try:
                fn()
                ok.append(True)
            except Exception:  # reported by the caller as a vent that did not complete
                pass
            done.set()

        threading.Thread(target=run, name=f"driver-{self.name}-vent", daemon=True).start()
        return done.wait(timeout) and bool(ok)

    def close(self) -> None:
        """Stop the worker once its queue is empty (a stuck call is abandoned)."""
        with self._lock:
            self._closed = True
            self._queue.put(None)

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            future, fn, args = item
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn(*args))
            except BaseException as exc:  # handed to the caller through the future
                future.set_exception(exc)


FAILURE_STALE = "stale"
"""A reading whose stamp did not advance."""
FAILURE_KINDS = ("timeout", "busy", "error", "bad_reading", FAILURE_STALE, "write")
"""Kinds of failure counted: a call past its deadline, a call refused while one is stuck, a call
that raised, a reading that breaks the contract, a stale reading, a write that failed."""


@dataclass
class DriverHealth:
    """Consecutive driver failures and the fault they trip (see the module docstring).

    Attributes:
        driver: the driver's name (for messages).
        fault_limit: failures in a row that make a fault.
        failures: failures counted since start, by kind (`FAILURE_KINDS`).
        consecutive: failures since the last good reading.
        faulted: a fault is on.
        reason: the message of the first failure of the current run (the cause; "" if none yet).
        kind: that failure's kind.
        faults: faults tripped since start.
    """

    driver: str
    fault_limit: int = 5
    failures: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FAILURE_KINDS, 0))
    consecutive: int = 0
    faulted: bool = False
    reason: str = ""
    kind: str = ""
    faults: int = 0

    def failure(self, kind: str, message: str) -> bool:
        """Count one failure; True if it trips a fault now."""
        self.failures[kind] += 1
        if self.consecutive == 0:
            self.reason, self.kind = message, kind
        self.consecutive += 1
        if not self.faulted and self.consecutive >= self.fault_limit:
            self.faulted = True
            self.faults += 1
            return True
        return False

    def good(self) -> bool:
        """A good reading; True if it ends a fault."""
        self.consecutive = 0
        if self.faulted:
            self.faulted = False
            return True
        return False

    def describe(self) -> str:
        """The fault, for /diagnostics and the log."""
        return (f"driver {self.driver!r} fault: {self.reason} ({self.consecutive} failures in a row); "
                "valves vented, no frames published")
