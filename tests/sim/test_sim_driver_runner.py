"""Driver calls with deadlines, the health they add up to, and homing (ROS-free)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from adroit_msgs_py.layout import ACTUATED_JOINTS, JOINT_NAMES
from adroit_sim_node.driver import DriverConfig
from adroit_sim_node.driver_runner import (
    DriverBusy,
    DriverHealth,
    DriverRunner,
    DriverTimeout,
)
from adroit_sim_node.homing import Homing
from adroit_sim_node.joint_servo import JointServo
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mock_driver import MockDriver
from adroit_sim_node.model import tendon_jacobian

from adroit_sim_node import scenes


def test_a_call_returns_its_result_or_raises_what_the_driver_raised():
    runner = DriverRunner("t")
    assert runner.call(lambda a, b: a + b, 2, 3, timeout=1.0) == 5
    with pytest.raises(ZeroDivisionError):
        runner.call(lambda: 1 / 0, timeout=1.0)
    runner.close()


def test_a_hung_call_times_out_refuses_the_next_and_a_vent_still_goes_beside_it():
    runner, release, vented = DriverRunner("t"), threading.Event(), []
    with pytest.raises(DriverTimeout, match="read did not return within 0.05 s"):
        runner.call(release.wait, timeout=0.05, what="read")
    assert runner.busy
    with pytest.raises(DriverBusy, match="write not tried: the read before it"):
        runner.call(lambda: None, timeout=0.05, what="write")
    assert runner.vent_aside(lambda: vented.append(True), timeout=1.0) and vented
    assert not runner.vent_aside(lambda: time.sleep(1.0), timeout=0.05)
    release.set()
    deadline = time.monotonic() + 2.0
    while runner.busy and time.monotonic() < deadline:
        time.sleep(0.001)
    assert runner.call(lambda: "again", timeout=1.0) == "again"  # the worker is free once it returns
    runner.close()


def test_a_run_of_failures_trips_a_fault_that_a_good_reading_ends():
    health = DriverHealth("hand", fault_limit=3)
    assert not health.failure("timeout", "read did not return")
    assert not health.good()  # a good reading between failures starts the count again
    assert [health.failure("stale", f"stale {k}") for k in range(4)] == [False, False, True, False]
    assert health.faulted and health.kind == "stale" and health.reason == "stale 0"
    assert "driver 'hand' fault: stale 0 (4 failures in a row)" in health.describe()
    assert health.failures["stale"] == 4 and health.failures["timeout"] == 1 and health.faults == 1
    assert health.good() and not health.faulted and health.consecutive == 0


def _homed(hand_pose: str, timeout_s: float = 10.0):
    driver = MockDriver()
    driver.configure(DriverConfig(noise=NoiseConfig.zero()))
    driver.activate()
    initial = scenes.InitialState(hand_pose=hand_pose)
    target = scenes.initial_joints(initial, driver.config.scene, initial.rng())
    homing, now = Homing(target, JointServo(tendon_jacobian()), timeout_s, 0.0), 0.0
    while (u := homing.update(driver.read().q, driver.read().qdot, now)) is not None:
        driver.write(u)
        driver.step(5)
        now += 0.01
    return homing.result, driver.read().q, target


@pytest.mark.parametrize("pose", ["flexed", "cup", "mid"])
def test_homing_brings_the_joints_to_the_pose_through_the_valves(pose):
    result, q, target = _homed(pose)
    actuated = [JOINT_NAMES.index(j) for j in ACTUATED_JOINTS]
    assert result.settled and result.max_joint_error_rad < 0.05
    assert np.max(np.abs(q[actuated] - target[actuated])) == pytest.approx(result.max_joint_error_rad, abs=0.01)


def test_homing_gives_up_at_its_timeout_and_says_where_it_stands():
    result, _, _ = _homed("flexed", timeout_s=0.1)
    assert not result.settled and result.max_joint_error_rad > 0.1
    assert "did not settle" in result.describe() and result.worst_joint in result.describe()
