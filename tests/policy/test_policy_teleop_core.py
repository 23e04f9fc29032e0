"""The teleoperation mapping (paper eq. 2) on the simulated hand, without ROS."""

from __future__ import annotations

import numpy as np
import pytest
from adroit_msgs_py.layout import CYLINDER_NAMES, JOINT_NAMES
from adroit_sim_node.joint_servo import JointServo

sim_driver = pytest.importorskip("adroit_sim_node.driver", reason="the sim package provides the hand model")


@pytest.fixture(scope="module")
def hand():
    from adroit_sim_node.model import tendon_jacobian
    from adroit_sim_node.scenes import InitialState

    driver = sim_driver.create_driver("mujoco")
    driver.configure(sim_driver.DriverConfig())
    driver.activate()
    yield driver, tendon_jacobian(), InitialState()
    driver.deactivate()


def test_sign_fills_the_tendon_that_shortens_toward_the_glove_angle():
    J = np.zeros((40, 24))
    agonist, antagonist = CYLINDER_NAMES.index("FFJ2u"), CYLINDER_NAMES.index("FFJ2d")
    j = JOINT_NAMES.index("FFJ2")
    J[agonist, j], J[antagonist, j] = 0.01, -0.01  # agonist shortens as q decreases
    u = JointServo(J, gain=20.0, damping_s=0.0).command(np.full(24, 0.3), np.zeros(24))
    assert u[agonist] > 0 > u[antagonist]  # toward q^c = 0: pull the agonist, vent the antagonist
    assert np.all(np.delete(u, [agonist, antagonist]) == 0)
    np.testing.assert_array_equal(JointServo(J, 1e4, 0.0).command(np.ones(24), np.zeros(24))[[agonist, antagonist]],
                                  [1.0, -1.0])


def test_rejects_bad_configuration():
    with pytest.raises(ValueError, match="jacobian"):
        JointServo(np.zeros((24, 40)), 1.0)
    with pytest.raises(ValueError, match="gain"):
        JointServo(np.zeros((40, 24)), 0.0)
    with pytest.raises(ValueError, match="qdot: required"):
        JointServo(np.zeros((40, 24)), 1.0, 0.2).command(np.zeros(24), np.zeros(24))


def _track(hand, mapping: JointServo, joint: str, delta: float, ticks: int) -> tuple[np.ndarray, float]:
    driver, _, initial = hand
    driver.reset(initial)
    q0 = driver.read().q
    target = q0.copy()
    target[JOINT_NAMES.index(joint)] += delta
    trajectory = []
    for _ in range(ticks):
        r = driver.read()
        driver.write(mapping.command(r.q, target, r.qdot))
        driver.step(25)
        trajectory.append(driver.read().q[JOINT_NAMES.index(joint)])
    return np.array(trajectory), target[JOINT_NAMES.index(joint)]


@pytest.mark.parametrize("joint, delta", [("FFJ2", 0.5), ("MFJ2", 0.4), ("THJ4", -0.4), ("WRJ0", 0.3)])
def test_default_mapping_drives_the_joint_to_the_glove_angle(hand, joint, delta):
    trajectory, target = _track(hand, JointServo(hand[1]), joint, delta, 40)
    assert abs(trajectory[-1] - target) < 0.1 * abs(delta)


def test_pure_equation_2_moves_the_joint_toward_the_glove_angle(hand):
    trajectory, target = _track(hand, JointServo(hand[1], gain=20.0, damping_s=0.0), "FFJ2", 0.5, 10)
    start = target - 0.5
    assert np.min(np.abs(trajectory - target)) < 0.25 and trajectory[1] > start
