"""The chamber law: the gas law with closed valves, tau at mid-stroke, the 2 ms scheme against a
fine reference, the air spring on the MuJoCo and mock hands, the parameter."""

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from adroit_msgs_py.layout import CYLINDER_NAMES, JOINT_NAMES
from adroit_msgs_py.timing import PHYSICS_STEP_S
from adroit_sim_node import model, scenes
from adroit_sim_node.chamber import ChamberPneumatics
from adroit_sim_node.driver import ConfigurationError, DriverConfig
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.mock_driver import NOMINAL_MOMENT_ARM_M, MockDriver
from adroit_sim_node.mujoco_driver import MujocoDriver
from adroit_sim_node.pneumatics import ATMOSPHERE_KPA, PNEUMATICS_CHAMBER, PneumaticsConfig
from adroit_sim_node.settings import SimSettings, open_driver

CHAMBER = PneumaticsConfig(model=PNEUMATICS_CHAMBER)
N = CHAMBER.polytropic_index
STROKES_M = np.linspace(0.005, 0.035, 40)
"""Strokes of 5 to 35 mm: the hand's span (THJ2 6 mm, FFJ1 24 mm, THJ4 34 mm)."""


def chambers(config: PneumaticsConfig = CHAMBER, dt_s: float = PHYSICS_STEP_S) -> ChamberPneumatics:
    """Chambers on tendons of length 0 ... `STROKES_M`: actuator length -L = s - stroke."""
    return ChamberPneumatics(config, dt_s, np.stack([np.zeros(40), STROKES_M], axis=1))


def volume_lengths(config: PneumaticsConfig, stroke_m: np.ndarray) -> np.ndarray:
    """V / A (m) of strokes s, from the configuration alone: dead volume / A + s."""
    return config.dead_volume_m3() / config.piston_area_m2() + stroke_m


def driver(cls, model_name: str = PNEUMATICS_CHAMBER, scene: str = scenes.POSITIONING):
    d = cls()
    d.configure(DriverConfig(scene=scenes.scene_config(scene), pneumatics=PneumaticsConfig(model=model_name),
                             noise=NoiseConfig.zero()))
    d.activate()
    return d


# -- the law -----------------------------------------------------------------------
def test_closed_valves_keep_p_abs_v_n_through_any_stroke_and_compression_raises_p():
    ch = chambers()
    length = -STROKES_M / 2  # mid-stroke: s = S / 2
    ch.set_length(length)
    ch.set_pressure(np.full(40, 200.0))
    invariant = (200.0 + ATMOSPHERE_KPA) * volume_lengths(CHAMBER, STROKES_M / 2) ** N
    force = np.empty(40)
    step = ch.stepper(length, force)
    for s in np.linspace(0.5, 0.0, 50).tolist() + np.linspace(0.0, 1.0, 100).tolist():  # to the end, back
        length[:] = s * STROKES_M - STROKES_M
        step()
        p_abs = ch.pressure_kpa + ATMOSPHERE_KPA
        np.testing.assert_allclose(p_abs * volume_lengths(CHAMBER, s * STROKES_M) ** N, invariant, rtol=1e-12)
    assert np.all(ch.pressure_kpa < 200.0)  # full stroke: the largest volume, expanded
    length[:] = -STROKES_M  # s = 0: the dead volume
    step()
    assert np.all(ch.pressure_kpa > 200.0)  # compressed
    assert ch.pressure_kpa[-1] > CHAMBER.supply_pressure_kpa  # the long stroke's air spring passes P_s
    np.testing.assert_allclose(force, ch.force_n(), rtol=1e-12)


def test_step_response_at_mid_stroke_has_time_constant_tau_and_scales_with_the_volume():
    tau = CHAMBER.time_constant_s
    for s_fraction, expected_tau in ((0.5, tau), (0.0, None)):
        ch = chambers()
        length = s_fraction * STROKES_M - STROKES_M
        ch.set_length(length)
        ch.set_pressure(np.zeros(40))
        ch.command(np.ones(40))
        step = ch.stepper(length, np.empty(40))
        for _ in range(round(tau / PHYSICS_STEP_S)):  # piston held for tau
            step()
        reached = ch.pressure_kpa / CHAMBER.supply_pressure_kpa
        if expected_tau is None:  # at the dead volume the same valve fills V_dead / V_mid faster
            mid = volume_lengths(CHAMBER, STROKES_M / 2)
            expected_tau = tau * volume_lengths(CHAMBER, 0.0 * STROKES_M) / mid
        np.testing.assert_allclose(reached, 1.0 - np.exp(-tau / expected_tau), rtol=1e-9)


def test_rate_is_the_ode_with_the_compression_term():
    ch = chambers()
    length = -0.3 * STROKES_M
    ch.set_length(length)
    ch.set_pressure(np.full(40, 150.0))
    u = np.linspace(-1.0, 1.0, 40)
    ch.command(u)
    velocity = np.full(40, -0.05)  # -dL/dt < 0: tendons lengthen, chambers shrink
    p = np.full(40, 150.0)
    ell = volume_lengths(CHAMBER, 0.7 * STROKES_M)
    target = np.where(u > 0, CHAMBER.supply_pressure_kpa, 0.0)
    mid = volume_lengths(CHAMBER, STROKES_M / 2)
    ode = (np.abs(u) * mid / (CHAMBER.time_constant_s * ell) * (target - p)
           - N * (p + ATMOSPHERE_KPA) * velocity / ell)
    np.testing.assert_allclose(ch.rate_kpa_s(velocity), ode, rtol=1e-12)
    assert np.all(ch.rate_kpa_s(velocity) > ch.rate_kpa_s())  # compression raises p


def _scheme_error(frequency_hz: float, dt_s: float) -> float:
    """Largest error of the scheme's p_abs relative to a fine solution, over 8 valve commands.

    The piston follows s(t) = S (0.5 + 0.48 cos 2 pi f t): down to 2 % of the stroke from the
    dead volume, peak speed 3.0 S f (0.1 m/s for S = 35 mm at 1 Hz).
    """
    period, commands = 0.05, [1.0, 0.0, -1.0, 0.6, 0.0, -0.4, 1.0, -1.0]

    def stroke(t):
        return STROKES_M * (0.5 + 0.48 * np.cos(2 * math.pi * frequency_hz * t))

    def stroke_rate(t):
        return -STROKES_M * 0.48 * 2 * math.pi * frequency_hz * np.sin(2 * math.pi * frequency_hz * t)

    ch = chambers(dt_s=dt_s)
    length = stroke(0.0) - STROKES_M
    ch.set_length(length)
    ch.set_pressure(np.full(40, 100.0))
    force = np.empty(40)
    step = ch.stepper(length, force)
    steps = round(period / dt_s)
    mid, dead = volume_lengths(CHAMBER, STROKES_M / 2), volume_lengths(CHAMBER, 0.0 * STROKES_M)
    p_ref, worst = np.full(40, 100.0), 0.0
    for k, u in enumerate(commands):
        ch.command(np.full(40, u))
        t = k * period + dt_s * np.arange(steps)
        scheme = []
        for t_i in t:
            length[:] = stroke(t_i) - STROKES_M
            step()
            scheme.append(force / ch.force_per_kpa)  # p at t_i: after compression, before flow
        target = CHAMBER.supply_pressure_kpa if u > 0 else CHAMBER.exhaust_pressure_kpa

        def ode(t_, p, u=u, target=target):
            ell = dead + stroke(t_)
            return (abs(u) * mid / (CHAMBER.time_constant_s * ell) * (target - p)
                    - N * (p + ATMOSPHERE_KPA) * stroke_rate(t_) / ell)

        sol = solve_ivp(ode, (t[0], t[0] + period), p_ref, t_eval=np.append(t, t[0] + period),
                        method="DOP853", rtol=1e-9, atol=1e-9)
        reference = sol.y.T[:-1]
        worst = max(worst, float(np.max(np.abs(np.array(scheme) - reference) / (reference + ATMOSPHERE_KPA))))
        p_ref = sol.y[:, -1]
    return worst


def test_the_2ms_scheme_stays_within_its_stated_error_of_a_fine_reference():
    """Operator splitting is first order: 2 ms keeps p_abs within 1.2 % at 0.1 m/s (a finger at
    10 rad/s) and 3 % at 0.5 m/s, near the dead volume too; halving the step halves the error."""
    assert _scheme_error(1.0, PHYSICS_STEP_S) < 0.012
    fast = _scheme_error(5.0, PHYSICS_STEP_S)
    assert fast < 0.03
    assert 1.8 < fast / _scheme_error(5.0, PHYSICS_STEP_S / 2) < 2.2


def test_the_largest_force_is_a_full_chamber_driven_to_the_dead_volume():
    ch = chambers()
    ch.set_length(0.0 * STROKES_M)  # s = S: the full volume
    ch.set_pressure(np.full(40, CHAMBER.supply_pressure_kpa))
    ch.compress_to(-STROKES_M)  # s = 0
    np.testing.assert_allclose(ch.force_n(), ch.max_force_n(), rtol=1e-12)


@pytest.mark.parametrize("field,value", [("model", "adiabatic"), ("polytropic_index", 1.6),
                                         ("finger_dead_volume_cm3", 0.0)])
def test_invalid_chamber_config_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        PneumaticsConfig(**{field: value})


# -- the MuJoCo hand -----------------------------------------------------------------
def test_the_split_step_is_mj_step():
    """The chamber loop steps with mj_step1 / mj_step2 to read each step's tendon lengths."""
    hand = model.compile_hand(scenes.scene_config(scenes.ROTATION), CHAMBER)
    a, b = mujoco.MjData(hand.model), mujoco.MjData(hand.model)
    rng = np.random.default_rng(0)
    for _ in range(200):
        ctrl = rng.uniform(0.0, 40.0, hand.model.nu)
        a.ctrl[:] = b.ctrl[:] = ctrl
        mujoco.mj_step(hand.model, a)
        mujoco.mj_step1(hand.model, b)
        mujoco.mj_step2(hand.model, b)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)


def test_tendon_length_range_is_that_of_the_joint_limits():
    hand = model.compile_hand(scenes.scene_config(scenes.POSITIONING), CHAMBER)
    m, d = hand.model, mujoco.MjData(hand.model)
    span = model.tendon_length_range(m)
    for limit in (0, 1):  # every joint at a limit: each tendon at one end of its range
        d.qpos[hand.qpos_adr] = m.jnt_range[m.dof_jntid[hand.dof_adr], limit]
        mujoco.mj_forward(m, d)
        length = -d.actuator_length[hand.actuator_ids]  # gear -1
        assert np.all(np.isclose(length, span[:, 0]) | np.isclose(length, span[:, 1]))


def _pair(joint: str) -> tuple[int, int, int]:
    return JOINT_NAMES.index(joint), CYLINDER_NAMES.index(joint + "u"), CYLINDER_NAMES.index(joint + "d")


def test_an_external_force_moves_a_joint_with_closed_valves_and_p_abs_v_n_stays():
    d = driver(MujocoDriver)
    d.reset(scenes.InitialState(hand_pose="mid"))
    d.write(np.zeros(40))
    j, up, down = _pair("FFJ2")
    J = model.tendon_jacobian(d.hand.model)
    longest = model.tendon_length_range(d.hand.model)[:, 1]
    area = CHAMBER.piston_area_m2()

    def gas(reading):  # p_abs V^n of the pose read, V from the geometry
        volume = CHAMBER.dead_volume_m3() + area * (longest - J @ reading.q)
        return (reading.pressure_kpa + ATMOSPHERE_KPA) * volume ** N

    first = d.read()
    start, angles, p_up = gas(first), [], []
    for k in range(60):  # 3 s of a torque swinging the knuckle through most of its range
        d.data.qfrc_applied[d.hand.dof_adr[j]] = 0.3 * math.sin(2 * math.pi * k / 30)
        d.step(25)
        reading = d.read()
        np.testing.assert_allclose(gas(reading), start, rtol=1e-9)
        angles.append(reading.q[j])
        p_up.append(reading.pressure_kpa[up])
    assert max(angles) - min(angles) > 0.6 * math.pi / 2
    # FFJ2u's tendon lengthens with flexion (L = +0.01 q): its chamber shrinks, its pressure rises
    by_angle = np.array(p_up)[np.argsort(angles)]
    assert np.all(np.diff(by_angle) > 0.0)


def _hold_against_a_torque(model_name: str, torque: float) -> tuple[np.ndarray, object]:
    d = driver(MujocoDriver, model_name)
    d.reset(scenes.InitialState(hand_pose="mid"))
    d.write(np.zeros(40))
    j, _, _ = _pair("FFJ2")
    d.data.qfrc_applied[d.hand.dof_adr[j]] = torque
    angles = []
    for _ in range(30):  # 1.5 s
        d.step(25)
        angles.append(d.read().q[j])
    return np.array(angles), d


def test_closed_valves_hold_a_loaded_joint_as_an_air_spring_and_first_order_lets_it_drift():
    torque = 0.02  # N m on the knuckle, at the mid pose
    j, up, down = _pair("FFJ2")
    reset = driver(MujocoDriver)
    reset.reset(scenes.InitialState(hand_pose="mid"))
    before = reset.read()
    # The pair's stiffness: d(force)/d(L) = n p_abs A / (V / A) per chamber, both in parallel.
    area = CHAMBER.piston_area_m2()[[up, down]]
    volume = reset.pneumatics.volume_m3[[up, down]]
    p_abs = (before.pressure_kpa[[up, down]] + ATMOSPHERE_KPA) * 1000.0
    stiffness = np.sum(N * p_abs * area ** 2 / volume) * NOMINAL_MOMENT_ARM_M ** 2  # N m / rad

    held, _ = _hold_against_a_torque(PNEUMATICS_CHAMBER, torque)
    deflection = held[19] - before.q[j]  # at 1 s
    assert deflection == pytest.approx(torque / stiffness, rel=0.05)
    assert abs(held[29] - held[19]) < 0.05 * deflection  # then it stays

    drifted, _ = _hold_against_a_torque("first_order", torque)
    assert drifted[29] - drifted[19] > 2 * deflection  # constant forces: nothing holds it


def test_a_run_time_change_keeps_the_pressures_and_the_law_itself_is_fixed():
    d = driver(MujocoDriver)
    d.reset(scenes.InitialState(hand_pose="cradle"))
    before = d.read()
    lower = PneumaticsConfig(model=PNEUMATICS_CHAMBER, supply_pressure_kpa=400.0)
    d.update(DriverConfig(pneumatics=lower, noise=NoiseConfig.zero()))
    np.testing.assert_allclose(d.read().pressure_kpa, before.pressure_kpa, rtol=1e-12)
    cols = d.hand.actuator_ids
    np.testing.assert_allclose(d.hand.model.actuator_gainprm[cols, 0], lower.piston_area_m2() * 1000.0)
    np.testing.assert_allclose(d.hand.model.actuator_forcerange[cols, 1], d.pneumatics.max_force_n())
    mujoco.mj_forward(d.hand.model, d.data)  # the forces now: the same pressures on larger pistons
    np.testing.assert_allclose(d.data.actuator_force[cols], before.pressure_kpa * lower.piston_area_m2() * 1000.0)
    with pytest.raises(ConfigurationError, match="cannot change at run time"):
        d.update(DriverConfig(pneumatics=PneumaticsConfig(model="first_order"), noise=NoiseConfig.zero()))


def test_mujoco_applies_the_chamber_step_the_numpy_stepper_does():
    """MuJoCo's force and exact filter do the same (b) as `ChamberPneumatics.stepper`."""
    d = driver(MujocoDriver)
    d.reset(scenes.InitialState(hand_pose="mid"))
    twin = ChamberPneumatics(CHAMBER, PHYSICS_STEP_S, model.tendon_length_range(d.hand.model))
    twin.restore(d.pneumatics.pressure_kpa)
    length, force = d._actuator_length.copy(), np.empty(40)
    twin.set_length(length)
    step = twin.stepper(length, force)
    rng = np.random.default_rng(1)
    m, data = d.hand.model, d.data
    for _ in range(8):
        u = rng.uniform(-1.0, 1.0, 40)
        d.write(u)
        twin.command(u)
        for _ in range(25):  # the driver's loop, with the twin beside it on the same lengths
            mujoco.mj_step1(m, data)
            d._compress()
            length[:] = data.actuator_length[d.hand.actuator_ids]
            step()
            mujoco.mj_step2(m, data)
            np.testing.assert_allclose(data.actuator_force[d.hand.actuator_ids], np.maximum(force, 0.0),
                                       rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.pneumatics.pressure_kpa, twin.pressure_kpa, rtol=1e-9, atol=1e-9)


# -- the mock hand ---------------------------------------------------------------------
def test_the_mock_follows_the_chamber_law_and_its_pairs_settle_at_equal_pressures():
    d = driver(MockDriver)
    d.reset(scenes.InitialState(hand_pose="mid"))
    j, up, down = _pair("FFJ2")
    pressure = d.pneumatics.pressure_kpa
    pressure[up] += 60.0  # unbalanced: the pair drives the joint towards negative angles
    d.pneumatics.set_pressure(pressure)
    d.write(np.zeros(40))
    lo, hi = scenes.joint_limits_array()[j]
    r = NOMINAL_MOMENT_ARM_M
    area = CHAMBER.piston_area_m2()[[up, down]]

    def gas(reading):  # L_up = +r q, L_down = -r q; strokes L_max - L
        stroke = np.array([r * hi - r * reading.q[j], -r * lo + r * reading.q[j]])
        volume = CHAMBER.dead_volume_m3()[[up, down]] + area * stroke
        return (reading.pressure_kpa[[up, down]] + ATMOSPHERE_KPA) * volume ** N

    first = d.read()
    start = gas(first)
    for _ in range(40):  # 2 s: the pair's time constant is about 0.3 s
        d.step(25)
        np.testing.assert_allclose(gas(d.read()), start, rtol=1e-9)
    last = d.read()
    assert last.q[j] < first.q[j] - 0.05 and last.q[j] > lo  # moved, and stopped inside its range
    assert last.pressure_kpa[up] == pytest.approx(last.pressure_kpa[down], abs=0.5)


# -- the parameter -------------------------------------------------------------------------
def test_the_parameter_chooses_the_law_of_both_drivers_and_refuses_other_values():
    for name in ("mujoco", "mock"):
        d = open_driver(SimSettings(driver=name, pneumatics_model=PNEUMATICS_CHAMBER))
        assert d.pneumatics.follows_stroke
        assert d.config.pneumatics.model == PNEUMATICS_CHAMBER
        d.deactivate()
    with pytest.raises(ValueError, match="^pneumatics_model: .*'isothermal'"):
        SimSettings(pneumatics_model="isothermal")
    assert SimSettings().pneumatics_model == "chamber"  # the default: closed valves hold a posture
