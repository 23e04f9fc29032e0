"""The MuJoCo driver: the pneumatic ADROIT hand of `model` with the cylinders of `pneumatics`.

Per physics step the 40 tendon forces come from the exact pressure solution
(zero-order hold over the 2 ms step). With the first-order law the pressures do not
depend on the joints: the forces of a whole control period are computed ahead, and the
loop body is one row copy and one `mj_step`. With the chamber law (`chamber`) they do, and
MuJoCo carries them: each actuator's activation is its chamber's absolute pressure, which
MuJoCo turns into the force and filters towards the valve's target itself. Each step is then
`mj_step1` (positions: MjData's actuator_length is this step's -L), the chamber's compression
to it (five numpy calls) and `mj_step2`; the two halves do exactly what `mj_step` does.
bench/bench_sim.py measures both laws against a bare `mj_step`.
"""

from __future__ import annotations

import mujoco
import numpy as np
from adroit_msgs_py.layout import (
    MARKER_NAMES,
    N_CYLINDERS,
    PAIR_FIRST_INDEX,
    PAIR_SECOND_INDEX,
)
from adroit_msgs_py.timing import PHYSICS_STEP_S, STEPS_PER_PERIOD

from adroit_sim_node import scenes
from adroit_sim_node.chamber import make_pneumatics, reconfigured
from adroit_sim_node.driver import (
    SENSOR_GROUPS,
    STAMPS_SIMULATION,
    ConfigurationError,
    DriverConfig,
    HandDriver,
    HandReading,
    SimulationUnstable,
    all_finite,
    measure,
)
from adroit_sim_node.model import TUBE_BODY, HandModel, compile_hand, tendon_jacobian, tendon_length_range
from adroit_sim_node.pneumatics import ATMOSPHERE_KPA, CylinderLaw

NS_PER_S = 1_000_000_000
RESET_STEPS = STEPS_PER_PERIOD
"""Sim time a reset takes: one control period."""
_FIRST = np.array(PAIR_FIRST_INDEX)
_SECOND = np.array(PAIR_SECOND_INDEX)


class MujocoDriver(HandDriver):
    """The simulated hand. Attributes `hand` and `data` are the compiled model and its MjData."""

    name = "mujoco"
    supports_reset = True
    supports_step = True
    supports_locked_joints = True
    measures = frozenset(SENSOR_GROUPS)
    stamps = STAMPS_SIMULATION
    physics_dt_s = PHYSICS_STEP_S

    def on_configure(self, config: DriverConfig) -> None:
        try:
            self.hand: HandModel = compile_hand(config.scene, config.pneumatics, config.locked_joints)
        except ValueError as exc:  # mujoco reports compile errors as ValueError
            raise ConfigurationError(f"mujoco: cannot build scene {config.scene.name!r}: {exc}") from exc
        self.data = mujoco.MjData(self.hand.model)
        self.noise = config.noise
        self._jacobian = tendon_jacobian(self.hand.model)
        self._length_range = tendon_length_range(self.hand.model, self._jacobian)
        self._dt_ns = round(PHYSICS_STEP_S * NS_PER_S)
        self._steps = 0
        self._rng = np.random.default_rng(0)
        self._fresh = False
        self._marker_sites = [mujoco.mj_name2id(self.hand.model, mujoco.mjtObj.mjOBJ_SITE, n)
                              for n in MARKER_NAMES] if self.hand.has_tube else []
        self._ctrl_cols = self.hand.actuator_ids
        # The chamber law works on MjData's and MjModel's own arrays, as views: it needs the
        # cylinders' actuators (and activations) in one run, in `CYLINDER_NAMES` order, as
        # `model` adds them.
        self._run = self._one_run(self._ctrl_cols, "actuators")
        self._actuator_length = self.data.actuator_length[self._run]
        self._actuator_velocity = self.data.actuator_velocity[self._run]
        self._storage = {}
        if self.hand.model.na:
            acts = self._one_run(self.hand.model.actuator_actadr[self._ctrl_cols], "activations")
            self._storage = dict(pressure_abs_kpa=self.data.act[acts], target_abs_kpa=self.data.ctrl[self._run])
        self._install(make_pneumatics(config.pneumatics, PHYSICS_STEP_S, self._length_range, **self._storage))

    @staticmethod
    def _one_run(ids: np.ndarray, what: str) -> slice:
        first = int(ids[0])
        if not np.array_equal(ids, np.arange(first, first + N_CYLINDERS)):
            raise ConfigurationError(f"mujoco: the cylinders' {what} are not in one run: {ids}")
        return slice(first, first + N_CYLINDERS)

    def _install(self, pneumatics: CylinderLaw) -> None:
        """Drive the hand with `pneumatics` from now on: its piston areas and force bounds."""
        m, cols = self.hand.model, self._ctrl_cols
        self.pneumatics = pneumatics
        if pneumatics.follows_stroke:
            per_kpa = pneumatics.force_per_kpa
            m.actuator_gainprm[cols, 0] = per_kpa
            m.actuator_biasprm[cols, 0] = -per_kpa * ATMOSPHERE_KPA
            m.actuator_forcerange[cols, 1] = pneumatics.max_force_n()  # never clipped from above
            self._compress = pneumatics.compressor(self._actuator_length, m.actuator_dynprm[self._run, 0])
        else:
            m.actuator_ctrlrange[cols, 1] = pneumatics.max_force_n()

    def _pose_actuator_length(self) -> np.ndarray:
        """(40,) -L of the current pose, m (fixed tendons: L = J q)."""
        return -(self._jacobian @ self.data.qpos[self.hand.qpos_adr])

    def on_activate(self) -> None:
        self.on_reset(scenes.InitialState())

    def on_deactivate(self) -> None:
        self.on_write(-np.ones(N_CYLINDERS))

    def on_update(self, config: DriverConfig) -> None:
        if config.pneumatics.model != self.config.pneumatics.model:
            raise ConfigurationError("mujoco: the pneumatics model cannot change at run time "
                                     "(each law compiles its own actuators)")
        self._install(reconfigured(self.pneumatics, config.pneumatics, self._length_range,
                                   self._pose_actuator_length(), **self._storage))
        self.noise = config.noise

    # -- reset -----------------------------------------------------------------
    def on_reset(self, initial: scenes.InitialState) -> None:
        m, d, hand = self.hand.model, self.data, self.hand
        mujoco.mj_resetData(m, d)
        rng = initial.rng()
        scene = self.config.scene
        d.qpos[hand.qpos_adr] = scenes.initial_joints(initial, scene, rng)
        # Locked joints hold their initial angle (polycoef a0 of the joint equality; qpos0 is 0).
        m.eq_data[hand.lock_ids, 0] = d.qpos[hand.qpos_adr[hand.locked_joints]]
        if hand.has_tube:
            pos, quat = scenes.initial_object_pose(initial, scene, rng)
            d.qpos[hand.tube_qpos_adr:hand.tube_qpos_adr + 3] = pos
            d.qpos[hand.tube_qpos_adr + 3:hand.tube_qpos_adr + 7] = quat
        mujoco.mj_forward(m, d)
        if scene.object_on_hand:
            self._settle_object()
        pressure = self.pneumatics.pressure_for_force(self._balanced_pretension())
        span = self.pneumatics.config.supply_pressure_kpa
        pressure += initial.noise_fraction * span * rng.uniform(-1.0, 1.0, N_CYLINDERS)
        self.pneumatics.set_pressure(pressure)
        self.pneumatics.command(np.zeros(N_CYLINDERS))
        if self.pneumatics.follows_stroke:
            self.pneumatics.set_length(self._pose_actuator_length())
        self._rng = rng
        self._fresh = True
        # A reset takes one control period of sim time, so frame 0 of an episode never
        # shares its stamp with the last frame of the previous one.
        self._steps += RESET_STEPS

    def _balanced_pretension(self) -> np.ndarray:
        """(40,) tendon forces (N) that hold the current pose against gravity at pre-tension.

        Static balance of the hand's 24 joints: the 20 pair differences d
        (f_second - f_first) and the 4 coupling-tendon forces solve
        [J_first^T  J_coupling^T] [d; lambda] = gravity torque, a square system.
        """
        gravity = self.data.qfrc_bias[self.hand.dof_adr]
        if self.hand.has_tube:
            gravity = gravity - self._object_load()
        system = np.hstack([self._jacobian[_FIRST].T, self.hand.coupling_jacobian.T])
        solution = np.linalg.lstsq(system, gravity, rcond=None)[0]
        diff = solution[: len(_FIRST)]
        pre = self.pneumatics.force_n(self.pneumatics.pretension_kpa())
        force = pre.copy()
        force[_FIRST] -= 0.5 * diff
        force[_SECOND] += 0.5 * diff
        return np.clip(force, 0.0, self.pneumatics.config.rated_force_n())

    def _settle_object(self, seconds: float = 0.3) -> None:
        """Let the tube come to rest on the hand while the hand is held in its pose.

        The hand's joints are restored after every step (a kinematic hold), so
        only the tube moves; afterwards its contacts with the hand are at rest
        and `_object_load` can be balanced.
        """
        m, d, hand = self.hand.model, self.data, self.hand
        q_hand = d.qpos[hand.qpos_adr].copy()
        for _ in range(round(seconds / PHYSICS_STEP_S)):
            mujoco.mj_step(m, d)
            d.qpos[hand.qpos_adr] = q_hand
            d.qvel[hand.dof_adr] = 0.0
        d.qvel[hand.tube_dof_adr:hand.tube_dof_adr + 6] = 0.0
        mujoco.mj_forward(m, d)

    def _object_load(self) -> np.ndarray:
        """(24,) joint torques (N*m) that the tube's contacts exert on the hand.

        Each contact force on the tube (from mj_contactForce, in the contact
        frame whose normal points from geom1 to geom2) is applied, reversed, to
        the hand body at the contact point.
        """
        m, d = self.hand.model, self.data
        tube = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, TUBE_BODY)
        qfrc, wrench = np.zeros(m.nv), np.zeros(6)
        for i in range(d.ncon):
            con = d.contact[i]
            bodies = (m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2])
            if tube not in bodies or 0 in bodies:
                continue
            mujoco.mj_contactForce(m, d, i, wrench)
            on_geom2 = con.frame.reshape(3, 3).T @ wrench[:3]
            on_tube = on_geom2 if bodies[1] == tube else -on_geom2
            other = bodies[0] if bodies[1] == tube else bodies[1]
            mujoco.mj_applyFT(m, d, -on_tube, np.zeros(3), con.pos, other, qfrc)
        return qfrc[self.hand.dof_adr]

    # -- cyclic ----------------------------------------------------------------
    def on_write(self, u: np.ndarray) -> None:
        self.pneumatics.command(u)

    def on_step(self, n: int) -> None:
        if self.pneumatics.follows_stroke:
            self._step_chambers(n)
        else:
            self._step_first_order(n)
        self._steps += n
        self._fresh = False
        self._check_stable()

    def _step_first_order(self, n: int) -> None:
        m, d = self.hand.model, self.data
        forces = self.pneumatics.advance(n)
        ctrl = d.ctrl
        cols = self._ctrl_cols
        step = mujoco.mj_step
        for row in forces:
            ctrl[cols] = row
            step(m, d)

    def _step_chambers(self, n: int) -> None:
        m, d = self.hand.model, self.data
        step1, step2, compress = mujoco.mj_step1, mujoco.mj_step2, self._compress
        for _ in range(n):
            step1(m, d)  # the step's positions: actuator_length = -L of this state
            compress()  # the gas to that volume; the flow's time constant there
            step2(m, d)  # force A (act - P_atm), the flow (act towards ctrl), integration
        # The last step moved the pistons once more: the pressures of the pose reported.
        self.pneumatics.compress_to(self._pose_actuator_length())

    def _check_stable(self) -> None:
        d = self.data
        # warning.number is one array over all warning kinds: a cheap check per period
        if not d.warning.number.any() and all_finite(d.qvel) and all_finite(d.qpos):
            return
        warned = [mujoco.mjtWarning(i).name for i, n in enumerate(d.warning.number) if n]
        raise SimulationUnstable(
            f"mujoco: physics diverged at t={self._steps * PHYSICS_STEP_S:.3f} s "
            f"(warnings {warned or 'none'}, finite state {np.isfinite(d.qpos).all()})")

    def on_read(self) -> HandReading:
        m, d, hand = self.hand.model, self.data, self.hand
        if not self._fresh:
            # Recompute the derived quantities (sensors, site positions) at the
            # published state, so that q and the touch/marker readings agree.
            mujoco.mj_forward(m, d)
            self._fresh = True
        truth = dict(
            q=d.qpos[hand.qpos_adr], qdot=d.qvel[hand.dof_adr],
            joint_effort=d.qfrc_actuator[hand.dof_adr],
            pressure_kpa=self.pneumatics.pressure_kpa,
            pressure_rate_kpa_s=self.pneumatics.rate_kpa_s(self._actuator_velocity),
            touch_n=d.sensordata[hand.touch_adr],
        )
        if hand.has_tube:
            truth["markers"] = d.site_xpos[self._marker_sites]
            truth["marker_vel"] = self._marker_velocities()
        return measure(self._steps * self._dt_ns, truth, self.pneumatics.force_per_kpa,
                       self.noise, self._rng)

    def _marker_velocities(self) -> np.ndarray:
        """(2, 3) world-frame linear velocities of the marker sites, m/s."""
        out = np.empty((len(self._marker_sites), 3))
        res = np.empty(6)
        for i, site in enumerate(self._marker_sites):
            mujoco.mj_objectVelocity(self.hand.model, self.data, mujoco.mjtObj.mjOBJ_SITE, site, res, 0)
            out[i] = res[3:]
        return out
