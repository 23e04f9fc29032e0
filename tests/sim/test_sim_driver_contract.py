"""The HandDriver contract on every builtin driver (mujoco and mock): the contract kit's checks
(`driver_check`), in every scene, and the physics that simulated drivers share."""

import math

import numpy as np
import pytest
from adroit_msgs_py.layout import (
    ACTUATED_JOINTS,
    COUPLED_JOINTS,
    CYLINDER_NAMES,
    CYLINDER_PAIRS,
    HAND_OBJECT,
    JOINT_NAMES,
)
from adroit_sim_node.driver import (
    BUILTIN_DRIVERS,
    DriverConfig,
    create_driver,
    resolve_driver,
)
from adroit_sim_node.driver_check import CHECKS, PASS, SKIP, run_checks
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mock_driver import MockDriver
from adroit_sim_node.mujoco_driver import MujocoDriver
from adroit_sim_node.pneumatics import PNEUMATICS_MODELS, PneumaticsConfig

from adroit_sim_node import scenes

DRIVERS = ["mujoco", "mock"]
STEPS = 25
KIT_READS = 50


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


@pytest.fixture(scope="module")
def kit():
    """The kit's results of a builtin driver in a scene, by check name (each run once per module)."""
    done: dict[tuple[str, str], dict] = {}

    def results(driver: str, scene: str) -> dict:
        if (driver, scene) not in done:
            done[driver, scene] = {r.name: r for r in run_checks(driver, scene=scene, reads=KIT_READS)}
        return done[driver, scene]

    return results


def test_every_builtin_driver_is_checked():
    assert sorted(DRIVERS) == sorted(BUILTIN_DRIVERS)


@pytest.mark.parametrize("scene", scenes.SCENES)
@pytest.mark.parametrize("check", CHECKS, ids=[c.name for c in CHECKS])
def test_builtin_driver_passes_the_contract_kit(kit, driver_name, scene, check):
    """Every applicable check passes; the others are skipped."""
    result = kit(driver_name, scene)[check.name]
    applies = check.applies(resolve_driver(driver_name).capabilities())
    assert result.outcome == (PASS if applies else SKIP), result.line()


@pytest.mark.parametrize("law", PNEUMATICS_MODELS)
def test_pressure_step_response_reaches_63_percent_at_tau(driver_name, law):
    """The first-order law: every cylinder at tau. The chamber law: tau holds at mid-stroke, so the
    median cylinder; a shorter chamber fills faster, a longer one slower (tests/sim/test_sim_chamber)."""
    driver = create_driver(driver_name)
    driver.configure(DriverConfig(scene=scenes.scene_config(scenes.POSITIONING), noise=NoiseConfig.zero(),
                                  pneumatics=PneumaticsConfig(model=law)))
    driver.activate()
    driver.write(-np.ones(40))
    driver.step(500)  # vent fully
    p0 = driver.read().pressure_kpa
    driver.write(np.ones(40))
    driver.step(10)  # tau = 20 ms
    fraction = (driver.read().pressure_kpa - p0) / (500.0 - p0)
    if driver.pneumatics.follows_stroke:
        assert np.median(fraction) == pytest.approx(0.632, abs=0.05)
        assert np.all((fraction > 0.4) & (fraction < 0.95)), fraction
    else:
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

