"""The one `main()` of every ADROIT node executable: the Jazzy start-up and shutdown pattern.

    def main(args=None) -> int:
        return run_node(SimNode, args, refusals=(ConfigurationError, ValueError))

The node runs on a SingleThreadedExecutor: no callback of our nodes blocks, and
on these 2-core machines rclpy's MultiThreadedExecutor costs several times the
CPU per message (measured: a lockstep round trip of ~2 ms single-threaded
against ~5-100 ms multi-threaded). Ctrl-C and an external shutdown end it
cleanly (exit 0), SIGTERM as SIGINT (rclpy's signal handlers shut the context
down); a callback caught mid-publish by that shutdown ("context is invalid") is
part of the shutdown, not a failure. Only the first SIGINT or SIGTERM counts: one that arrives
while the node cleans up (an impatient second Ctrl-C, a launcher's follow-up) is ignored, so it
cannot cut short the driver's deactivate that vents the valves (`StopSignals`).

A node that cannot start with its configuration says why in one line on stderr and exits with
code 2 (`EXIT_REFUSED`), without a traceback: `ParameterRefused` (what `node_base.AdroitNode`
raises for a value of the wrong type or one a check refuses, naming the parameter), rclpy's
own parameter exceptions, and any exception in `refusals` (an unusable driver) raised while the
node is being created.
"""

from __future__ import annotations

import faulthandler
import functools
import os
import signal
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

EXIT_REFUSED = 2
"""Exit status of a node that refused its start-up configuration."""


class BackgroundSpinner:
    """Spins an executor on a thread of its own until `stop`, then shuts the executor down.

    rclpy's (Jazzy) `Executor.shutdown` destroys the guard condition that a thread blocked in
    `spin()` is waiting on, without waiting for that thread: a use after free that crashed a
    stopping process now and then (SIGSEGV in `wait_for_ready_callbacks`). This thread spins in
    short `spin_once` calls and is joined before the executor is shut down.
    """

    PERIOD_S = 0.1
    """Longest `spin_once` wait, s: how long `stop` may wait for the thread."""

    def __init__(self, executor) -> None:
        self.executor = executor
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="spinner", daemon=True)

    def start(self) -> BackgroundSpinner:
        self._thread.start()
        return self

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.executor.context.ok():
                self.executor.spin_once(timeout_sec=self.PERIOD_S)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass

    def stop(self) -> None:
        """Stop spinning, join the thread, then shut the executor down (idempotent)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self.executor.shutdown()


class ParameterRefused(ValueError):
    """The node cannot start (or take a change) with this value of `parameter`, for `reason`."""

    def __init__(self, parameter: str, reason: str):
        self.parameter = parameter
        reason = " ".join(str(reason).split())  # one line, whatever the cause wrote
        self.reason = reason.removeprefix(f"{parameter}: ")  # named once
        super().__init__(f"parameter {parameter!r}: {self.reason}")


def dump_stacks_on_sigusr1() -> None:
    """``kill -USR1 PID`` prints every thread's Python stack to stderr (the node's log): what a
    node that does not stop, or does not answer, is doing. The launcher sends it before a SIGKILL."""
    faulthandler.register(signal.SIGUSR1, all_threads=True)


class StopSignals:
    """SIGINT and SIGTERM stop the process once: the first raises KeyboardInterrupt in the main
    thread (Python's own SIGINT behaviour, also ending a sleep or a wait); any later one, or one
    after `cleaning_up`, is ignored. Installed before ``rclpy.init``, whose signal handlers shut
    the context down and then call these. A cleanup that hangs is ended by SIGKILL."""

    def __init__(self):
        self.stopping = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame) -> None:
        if not self.stopping:
            self.stopping = True
            raise KeyboardInterrupt

    def cleaning_up(self) -> None:
        """The process is stopping for another reason (a shutdown, an error): ignore the signals."""
        self.stopping = True

    def finished(self) -> None:
        """After ``rclpy.try_shutdown``: ignore them at the OS level too. The interpreter's exit puts
        back the default action of a signal with a Python handler, and a late SIGINT would then
        kill the process mid-teardown (exit -2, or a crash inside the DDS library)."""
        self.stopping = True
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)


def refusal_line(program: str, exc: BaseException) -> str:
    """The one line a node prints when it refuses to start."""
    return " ".join(f"{program}: refused to start: {exc}".split())


def stopped_by_signal_is_success(main: Callable[..., int]) -> Callable[..., int]:
    """`main`, returning 0 when a stop signal's KeyboardInterrupt escapes it.

    rclpy's C handler shuts the context down before Python runs `StopSignals`' handler, so the
    signal can first surface as some call's error ("context is invalid") and then raise
    KeyboardInterrupt inside the code handling that error, past its `except`; `main`'s `finally`
    has cleaned up by the time it gets here."""

    @functools.wraps(main)
    def wrapped(*args, **kwargs) -> int:
        try:
            return main(*args, **kwargs)
        except KeyboardInterrupt:
            return 0

    return wrapped


@stopped_by_signal_is_success
def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             refusals: tuple[type[BaseException], ...] = ()) -> int:
    """Create the node with `factory`, spin it until shutdown, and clean up; returns the exit code."""
    dump_stacks_on_sigusr1()
    stops = StopSignals()
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterRefused, InvalidParameterValueException, InvalidParameterTypeException, *refusals) as exc:
        if node is not None:
            if not rclpy.ok():
                return 0  # raised by a callback that the shutdown interrupted
            raise
        program = os.path.basename(sys.argv[0]) or getattr(factory, "__name__", "node")
        print(refusal_line(program, exc), file=sys.stderr, flush=True)
        return EXIT_REFUSED
    except Exception:
        if stops.stopping or not rclpy.ok():
            # The start-up or a callback interrupted by SIGTERM or SIGINT: a signal during an
            # import, say, surfaces as that import's error rather than as KeyboardInterrupt.
            return 0
        raise
    finally:
        stops.cleaning_up()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        stops.finished()
    return 0
