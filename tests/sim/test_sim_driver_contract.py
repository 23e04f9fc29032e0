"""The HandDriver contract, written once and run against every driver (mujoco and mock)."""

import math
import warnings

import numpy as np
import pytest

from adroit_msgs_py.layout import (
    ACTUATED_JOINTS, COUPLED_JOINTS, CYLINDER_NAMES, CYLINDER_PAIRS, HAND, HAND_OBJECT, JOINT_NAMES,
)
from adroit_sim_node import scenes
from adroit_sim_node.driver import (
    DriverConfig, HandDriver, LifecycleError, UnsupportedOperation, create_driver, resolve_driver,
)
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mock_driver import MockDriver
from adroit_sim_node.mujoco_driver import MujocoDriver

DRIVERS = ["mujoco", "mock"]
STEPS = 25


def make(name, scene=scenes.POSITIONING, noise=None, gravity=scenes.GRAVITY_AGAINST):
    driver = create_driver(name)
    driver.configure(DriverConfig(scene=scenes.scene_config(scene, gravity),
                                  noise=noise or NoiseConfig.zero()))
    driver.activate()
    return driver


@pytest.fixture(params=DRIVERS)
def driver_name(request):
    return request.param


def test_registry_resolves_builtin_and_import_path():
    assert resolve_driver("mujoco") is MujocoDriver
    assert resolve_driver("mock") is MockDriver
    assert resolve_driver("adroit_sim_node.mock_driver:MockDriver") is MockDriver
    with pytest.raises(ValueError, match="unknown driver"):
        resolve_driver("nonexistent")
    with pytest.raises(ValueError, match="not a HandDriver"):
        resolve_driver("adroit_sim_node.scenes:SceneConfig")


def test_life_cycle_is_enforced(driver_name):
    driver = create_driver(driver_name)
    with pytest.raises(LifecycleError):
        driver.read()
    driver.configure(DriverConfig(noise=NoiseConfig.zero()))
    with pytest.raises(LifecycleError):
        driver.write(np.zeros(40))
    driver.activate()
    driver.read()
    driver.deactivate()
    with pytest.raises(LifecycleError):
        driver.step(1)


@pytest.mark.parametrize("scene", scenes.SCENES)
def test_reading_has_the_contract_shapes(driver_name, scene):
    reading = make(driver_name, scene, noise=NoiseConfig()).read()
    reading.check_shapes()
    assert reading.has_object == (scene != scenes.POSITIONING)
    layout = HAND_OBJECT if reading.has_object else HAND
    assert reading.state(layout).shape == (layout.dim,)
    if reading.has_object:
        assert np.linalg.norm(reading.obj_quat_wxyz) == pytest.approx(1.0)


def test_bad_commands_raise_and_out_of_range_is_clipped(driver_name):
    driver = make(driver_name)
    with pytest.raises(ValueError, match="expected 40"):
        driver.write(np.zeros(39))
    with pytest.raises(ValueError, match="non-finite"):
        driver.write(np.full(40, np.nan))
    for bad in (np.nan, np.inf, -np.inf):
        one = np.zeros(40)
        one[17] = bad
        with pytest.raises(ValueError, match="non-finite"):
            driver.write(one)
    u = np.zeros(40)
    u[:3] = [1.5, -7.0, 0.5]
    assert driver.write(u) == 2
    # finite values whose sum overflows to infinity are clipped, not refused as non-finite
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert driver.write(np.full(40, 1.7e308)) == 40


def test_step_advances_time_exactly(driver_name):
    driver = make(driver_name)
    t0 = driver.read().stamp_ns
    driver.step(STEPS)
    assert driver.read().stamp_ns - t0 == STEPS * 2_000_000
    with pytest.raises(ValueError):
        driver.step(0)


def test_pressure_step_response_reaches_63_percent_at_tau(driver_name):
    driver = make(driver_name)
    driver.write(-np.ones(40))
    driver.step(500)  # vent fully
    p0 = driver.read().pressure_kpa
    driver.write(np.ones(40))
    driver.step(10)  # tau = 20 ms
    fraction = (driver.read().pressure_kpa - p0) / (500.0 - p0)
    np.testing.assert_allclose(fraction, 0.632, atol=0.05)


@pytest.mark.parametrize("joint", ACTUATED_JOINTS)
def test_each_actuated_joint_moves_the_documented_way(driver_name, joint):
    """Second cylinder of a pair up, first down: the joint moves to positive angles, and back."""
    a, b = CYLINDER_PAIRS[ACTUATED_JOINTS.index(joint)]
    j = JOINT_NAMES.index(joint)
    for sign in (1.0, -1.0):
        driver = make(driver_name, scenes.POSITIONING)
        driver.reset(scenes.InitialState(hand_pose="mid"))
        q0 = driver.read().q[j]
        u = np.zeros(40)
        u[CYLINDER_NAMES.index(b)], u[CYLINDER_NAMES.index(a)] = sign, -sign
        driver.write(u)
        driver.step(2 * STEPS)
        moved = driver.read().q[j] - q0
        assert sign * moved > 0.05, f"{joint}: moved {moved:+.3f} rad for sign {sign}"


@pytest.mark.parametrize("dip,pip", list(COUPLED_JOINTS.items()))
def test_coupled_dip_follows_pip(driver_name, dip, pip):
    driver = make(driver_name)
    driver.reset(scenes.InitialState(hand_pose="zero"))
    finger = pip[:2]
    u = np.zeros(40)
    u[CYLINDER_NAMES.index(f"{finger}J1d")], u[CYLINDER_NAMES.index(f"{finger}J1u")] = 1.0, -1.0
    driver.write(u)
    driver.step(4 * STEPS)
    q = driver.read().q
    q_pip, q_dip = q[JOINT_NAMES.index(pip)], q[JOINT_NAMES.index(dip)]
    assert q_pip > 0.3
    # The coupling tendon allows +-1 mm of slack: 0.001 / 0.00705 = 0.14 rad.
    assert abs(q_dip - scenes.DIP_PIP_RATIO * q_pip) < 0.17


def test_reset_is_deterministic_and_draws_differ(driver_name):
    def episode(draw):
        driver = make(driver_name, scenes.ROTATION, noise=NoiseConfig())
        driver.reset(scenes.InitialState(noise_fraction=0.05, seed=7, draw=draw))
        out = [driver.read().state(HAND_OBJECT)]
        rng = np.random.default_rng(3)
        for _ in range(4):
            driver.write(rng.uniform(-1, 1, 40))
            driver.step(STEPS)
            out.append(driver.read().state(HAND_OBJECT))
        return np.array(out)

    first = episode(0)
    assert np.array_equal(first, episode(0))
    assert not np.array_equal(first, episode(1))


def test_initial_noise_stays_within_limits(driver_name):
    driver = make(driver_name)
    limits = scenes.joint_limits_array()
    for draw in range(5):
        driver.reset(scenes.InitialState(hand_pose="mid", noise_fraction=0.2, seed=1, draw=draw))
        q = driver.read().q
        assert np.all(q >= limits[:, 0] - 1e-9) and np.all(q <= limits[:, 1] + 1e-9)


def test_object_yaw_is_seen_through_the_markers(driver_name):
    driver = make(driver_name, scenes.PICKUP)
    driver.reset(scenes.InitialState(heading_rad=0.5))
    r = driver.read()
    axis = r.markers[0] - r.markers[1]
    assert math.atan2(axis[1], axis[0]) == pytest.approx(0.5, abs=1e-3)


class _Hardware(HandDriver):
    """A minimal hardware-like driver: read/write only."""

    name = "fake_hardware"

    def on_configure(self, config): self.u = np.zeros(40)
    def on_activate(self): pass
    def on_deactivate(self): pass
    def on_read(self): return MockDriver.__new__(MockDriver)  # never called here
    def on_write(self, u): self.u = u


def test_hardware_without_reset_or_step_says_so():
    hw = _Hardware()
    hw.configure(DriverConfig())
    hw.activate()
    with pytest.raises(UnsupportedOperation, match="cannot reset"):
        hw.reset(scenes.InitialState())
    with pytest.raises(UnsupportedOperation, match="cannot step"):
        hw.step(1)
    assert issubclass(UnsupportedOperation, NotImplementedError)
