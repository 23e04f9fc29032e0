"""The node executables' shared start-up and shutdown helpers (adroit_msgs_py.node_main)."""

from __future__ import annotations

import time

import pytest


def test_background_spinner_runs_callbacks_and_joins_its_thread_before_the_executor_shuts_down():
    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    from adroit_msgs_py.node_main import BackgroundSpinner

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=91)
    node = rclpy.create_node("spinner_check", context=context)
    ticks: list[float] = []
    node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
    executor = MultiThreadedExecutor(num_threads=2, context=context)
    executor.add_node(node)
    spinner = BackgroundSpinner(executor).start()
    deadline = time.monotonic() + 10.0
    while len(ticks) < 5 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(ticks) >= 5  # it spins
    spinner.stop()
    assert not spinner._thread.is_alive()  # joined, so nothing waits on what shutdown destroys
    time.sleep(0.1)  # a callback already handed to the pool may still finish
    count = len(ticks)
    time.sleep(0.2)
    assert len(ticks) == count  # and no timer fires after the stop
    spinner.stop()  # idempotent
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def test_a_stop_signal_escaping_main_is_exit_status_0_and_other_failures_are_not_hidden():
    from adroit_msgs_py.node_main import stopped_by_signal_is_success

    @stopped_by_signal_is_success
    def interrupted() -> int:
        try:
            raise RuntimeError("context is invalid")
        except RuntimeError:
            raise KeyboardInterrupt from None  # the signal's handler, inside the error's handling

    @stopped_by_signal_is_success
    def failing() -> int:
        raise RuntimeError("a real failure")

    assert interrupted() == 0
    assert stopped_by_signal_is_success(lambda: 3)() == 3
    with pytest.raises(RuntimeError, match="a real failure"):
        failing()
