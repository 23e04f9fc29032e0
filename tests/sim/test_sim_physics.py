"""MuJoCo-only behavior: gravity orientation, instability detection, pre-tension."""

import warnings

import mujoco
import numpy as np
import pytest

from adroit_msgs_py.layout import JOINT_NAMES
from adroit_sim_node import scenes
from adroit_sim_node.driver import DriverConfig, SimulationUnstable
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mujoco_driver import MujocoDriver

FINGER_FLEXION = [f"{f}J2" for f in ("FF", "MF", "RF", "LF")]  # knuckle flexion


def make(scene=scenes.POSITIONING, gravity=scenes.GRAVITY_AGAINST):
    return make_with(scenes.scene_config(scene, gravity))


def make_with(scene: scenes.SceneConfig):
    driver = MujocoDriver()
    driver.configure(DriverConfig(scene=scene, noise=NoiseConfig.zero()))
    driver.activate()
    return driver


def flexion_change_when_vented(gravity: str) -> float:
    """Mean finger flexion change (rad) in 0.5 s after venting every valve at the mid pose.

    Vented tendons carry no force, so only gravity moves the fingers.
    """
    driver = make(gravity=gravity)
    driver.reset(scenes.InitialState(hand_pose="mid"))
    q0 = driver.read().q
    driver.write(-np.ones(40))
    driver.step(250)
    idx = [JOINT_NAMES.index(j) for j in FINGER_FLEXION]
    return float(np.mean(driver.read().q[idx] - q0[idx]))


def test_gravity_flexes_the_fingers_palm_down_and_extends_them_palm_up():
    assert flexion_change_when_vented(scenes.GRAVITY_ASSISTED) > 0.02
    assert flexion_change_when_vented(scenes.GRAVITY_AGAINST) < -0.02


@pytest.mark.parametrize("gravity", scenes.GRAVITIES)
def test_pretension_holds_the_pose_with_closed_valves(gravity):
    """The reset pressures balance gravity: closed valves hold a pose free of self-contact."""
    driver = make(gravity=gravity)
    driver.reset(scenes.InitialState(hand_pose="cradle"))
    q0 = driver.read().q
    assert np.all(driver.read().tendon_force_n > 1.0)  # no tendon is slack
    driver.write(np.zeros(40))
    driver.step(250)
    assert np.abs(driver.read().q - q0).max() < 0.03


def test_instability_is_detected():
    driver = make()
    driver.data.qvel[0] = np.nan
    with pytest.raises(SimulationUnstable, match="diverged"):
        driver.step(5)
    driver.reset(scenes.InitialState())
    driver.step(5)
    assert np.isfinite(driver.read().q).all()


def test_a_finite_state_whose_sum_overflows_is_not_taken_for_divergence():
    driver = make()
    driver.data.qvel[:2] = 1.7e308  # finite; their sum is not
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no overflow warning either
        driver._check_stable()
    driver.data.qvel[1] = np.inf
    with pytest.raises(SimulationUnstable, match="diverged"):
        driver._check_stable()


def test_marker_estimate_matches_the_true_pose_and_twist():
    driver = make(scenes.PICKUP)
    driver.reset(scenes.InitialState(heading_rad=0.3))
    driver.data.qvel[driver.hand.tube_dof_adr:driver.hand.tube_dof_adr + 6] = [0.1, 0, 0, 0, 0, 0.5]
    mujoco.mj_forward(driver.hand.model, driver.data)
    r = driver.read()
    adr = driver.hand.tube_qpos_adr
    np.testing.assert_allclose(r.obj_pos, driver.data.qpos[adr:adr + 3], atol=1e-9)
    np.testing.assert_allclose(r.obj_quat_wxyz, driver.data.qpos[adr + 3:adr + 7], atol=1e-9)
    np.testing.assert_allclose(r.obj_linvel, [0.1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(r.obj_angvel, [0, 0, 0.5], atol=1e-9)


def tube_pose(driver):
    adr = driver.hand.tube_qpos_adr
    return driver.data.qpos[adr:adr + 3].copy(), driver.data.qpos[adr + 3:adr + 7].copy()


def mujoco_axis(quat):
    """The tube's axis (its body x) in the world for a w-x-y-z quaternion."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)[:, 0]


@pytest.mark.parametrize("obj", list(scenes.OBJECTS))
def test_every_object_rests_across_the_fingers_with_closed_valves(obj):
    """Rotation's reset leaves the object at rest in the fingers' hook: closed valves keep it
    there for 2 s (within 2 cm and 10 degrees: the hand settles under its load), with no warning."""
    driver = make_with(scenes.scene_config(scenes.ROTATION, object_name=obj))
    driver.reset(scenes.InitialState())
    pos0, quat0 = tube_pose(driver)
    assert pos0[2] > scenes.TABLE_HEIGHT_M + 0.2  # on the hand, well above the floor
    driver.write(np.zeros(40))
    driver.step(1000)
    pos, quat = tube_pose(driver)
    assert np.linalg.norm(pos - pos0) < 0.02
    # its axis keeps its direction (a slow roll about the axis is invisible to mocap)
    axis0, axis = (mujoco_axis(q) for q in (quat0, quat))
    assert np.degrees(np.arccos(min(1.0, float(axis @ axis0)))) < 10.0
    assert not driver.data.warning.number.any()


def tube_yaw_deg(driver) -> float:
    axis = mujoco_axis(tube_pose(driver)[1])
    return float(np.degrees(np.arctan2(axis[1], axis[0])))


@pytest.mark.parametrize("posture, at_least_deg", [(scenes.FINGERS_TURN_ANTICLOCKWISE, 45.0),
                                                   (scenes.FINGERS_TURN_CLOCKWISE, -30.0)],
                         ids=["anticlockwise", "clockwise"])
def test_the_fingers_alone_turn_the_tube_by_tens_of_degrees(posture, at_least_deg):
    """With the wrist locked in the model, the joint servo (equation 2) taking the fingers and thumb
    to a posture over 1.5 s turns the tube about the vertical by tens of degrees, either way (67
    and -41 measured), keeps it in the hand, and touches it with several fingers."""
    from adroit_msgs_py.layout import TOUCH_SITE_NAMES, WRIST_JOINTS
    from adroit_sim_node.joint_servo import JointServo
    from adroit_sim_node.model import tendon_jacobian
    from adroit_sim_node.settings import SimSettings, open_driver

    settings = SimSettings(scene="rotation", locked_joints=",".join(WRIST_JOINTS), noise=NoiseConfig.zero())
    driver = open_driver(settings)
    driver.reset(settings.initial_state(draw=0))
    servo = JointServo(tendon_jacobian(driver.hand.model))
    reading = driver.read()
    q0, yaw0, touched = reading.q.copy(), tube_yaw_deg(driver), set()
    goal = np.array(posture)
    goal[:2] = q0[:2]
    for tick in range(50):  # 2.5 s at 20 Hz
        target = q0 + min(tick / 30, 1.0) * (goal - q0)
        driver.write(servo.command(reading.q, target, reading.qdot))
        driver.step(25)
        reading = driver.read()
        touched |= {TOUCH_SITE_NAMES[i][4:6] for i in np.flatnonzero(reading.touch_n > 0.1)} - {"pa"}
    turned = (tube_yaw_deg(driver) - yaw0 + 90.0) % 180.0 - 90.0  # a tube's axis has no front
    assert turned * np.sign(at_least_deg) > abs(at_least_deg), turned
    assert np.max(np.abs(reading.q[:2] - q0[:2])) < 0.02  # the wrist did not help
    assert tube_pose(driver)[0][2] > scenes.TABLE_HEIGHT_M + 0.2  # still in the hand
    assert len(touched) >= 2, touched


def test_a_dropped_tube_lands_on_the_floor_below_the_rotation_hand():
    """Venting every valve lets the hand go limp; the tube falls onto the floor and stays on it."""
    driver = make(scenes.ROTATION)
    driver.reset(scenes.InitialState())
    adr = driver.hand.tube_qpos_adr
    driver.data.qpos[adr:adr + 3] += [0.3, 0.0, 0.0]  # off the hand, over the floor
    driver.write(-np.ones(40))
    driver.step(1000)
    z = tube_pose(driver)[0][2]
    assert abs(z - (scenes.TABLE_HEIGHT_M + scenes.TUBE_RADIUS_M)) < 0.005



@pytest.mark.parametrize("driver", ["mujoco", "mock"])
def test_a_locked_wrist_holds_its_start_whatever_its_cylinders_do(driver):
    """`locked_joints` fixes joints in the model itself (the paper's physically locked wrist):
    the wrist's cylinders driven full one way, then the other, move it by under 0.02 rad,
    while the same commands swing a free wrist by tenths of a radian."""
    from adroit_msgs_py.layout import CYLINDER_NAMES, WRIST_JOINTS
    from adroit_sim_node.settings import SimSettings, open_driver

    wrist = [JOINT_NAMES.index(j) for j in WRIST_JOINTS]
    push = np.zeros(len(CYLINDER_NAMES))
    push[[CYLINDER_NAMES.index(c) for c in ("WRJ1r", "WRJ0u")]] = 1.0
    push[[CYLINDER_NAMES.index(c) for c in ("WRJ1l", "WRJ0d")]] = -1.0
    travel = {}
    for locked in ("", ",".join(WRIST_JOINTS)):
        settings = SimSettings(driver=driver, scene="rotation", locked_joints=locked)
        hand = open_driver(settings)
        hand.reset(settings.initial_state(draw=0))
        start, most = hand.read().q[wrist], 0.0
        for u in (push, -push):
            for _ in range(30):
                hand.write(u)
                hand.step(25)
                most = max(most, float(np.max(np.abs(hand.read().q[wrist] - start))))
        travel[bool(locked)] = most
        hand.deactivate()
    assert travel[True] < 0.02 and travel[False] > 0.3, travel


def test_a_driver_that_cannot_lock_joints_refuses_a_configuration_that_locks_them():
    from adroit_sim_node.driver import ConfigurationError
    from adroit_sim_node.mock_driver import MockDriver

    class CannotLock(MockDriver):
        name = "cannot_lock"
        supports_locked_joints = False

    with pytest.raises(ConfigurationError, match="cannot_lock: cannot lock joints WRJ1, WRJ0"):
        CannotLock().configure(DriverConfig(locked_joints=("WRJ1", "WRJ0")))
    CannotLock().configure(DriverConfig())  # nothing locked: configured as before
