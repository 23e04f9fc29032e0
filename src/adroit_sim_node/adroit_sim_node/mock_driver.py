"""A mock hand: first-order joints that follow the antagonistic pressure difference. No MuJoCo.

For everything above the driver (node, controller, learner) to be testable
without a simulator. Per actuated joint j with cylinder pair (a, b):

    dq_j/dt = V_MAX * (p_b - p_a) / P_s,       q_j clipped to its limits,

so equal pressures hold the pose and the second cylinder of a pair drives the
joint towards positive angles, as on the MuJoCo hand (see `model`). Each DIP is
`DIP_PIP_RATIO` times its PIP, as the coupling tendons make it. Pressures follow
the same law as the MuJoCo driver's (`PneumaticsConfig.model`). For the chamber law
each cylinder has a kinematic tendon, L = +r q_j for the pair's first cylinder and
-r q_j for its second (r = `NOMINAL_MOMENT_ARM_M`): a joint that moves compresses one
chamber and expands the other, so with closed valves the pair settles where its
pressures are equal. A pressure below atmosphere pulls nothing (p counts from 0 up).
The joint effort is the pair's force difference times `NOMINAL_MOMENT_ARM_M`; it has no
touch sensors; the tube (in object scenes) stays where the scene places it.
"""

from __future__ import annotations

import numpy as np
from adroit_msgs_py.layout import (
    ACTUATED_JOINTS,
    COUPLED_JOINTS,
    JOINT_NAMES,
    N_CYLINDERS,
    N_JOINTS,
    PAIR_FIRST_INDEX,
    PAIR_SECOND_INDEX,
)
from adroit_msgs_py.timing import PHYSICS_STEP_S, STEPS_PER_PERIOD

from adroit_sim_node import scenes
from adroit_sim_node.chamber import make_pneumatics, reconfigured
from adroit_sim_node.driver import (
    SENSOR_JOINT_EFFORT,
    SENSOR_OBJECT_POSE,
    SENSOR_PRESSURE_RATE,
    STAMPS_SIMULATION,
    DriverConfig,
    HandDriver,
    HandReading,
    measure,
)
from adroit_sim_node.mocap import NoiseConfig
from adroit_sim_node.pneumatics import CylinderLaw

NS_PER_S = 1_000_000_000
RESET_STEPS = STEPS_PER_PERIOD
"""Sim time a reset takes: one control period (as the MuJoCo driver)."""
V_MAX_RAD_S = 5.0
"""Joint speed at a full supply-pressure difference, rad/s."""
NOMINAL_MOMENT_ARM_M = 0.01

_ACTUATED = np.array([JOINT_NAMES.index(j) for j in ACTUATED_JOINTS])
_FIRST = np.array(PAIR_FIRST_INDEX)
_SECOND = np.array(PAIR_SECOND_INDEX)
_DIP = np.array([JOINT_NAMES.index(d) for d in COUPLED_JOINTS])
_PIP = np.array([JOINT_NAMES.index(p) for p in COUPLED_JOINTS.values()])


class MockDriver(HandDriver):
    """The mock hand (simulated time, resettable, deterministic)."""

    name = "mock"
    supports_reset = True
    supports_step = True
    supports_locked_joints = True
    measures = frozenset((SENSOR_JOINT_EFFORT, SENSOR_PRESSURE_RATE, SENSOR_OBJECT_POSE))
    stamps = STAMPS_SIMULATION
    physics_dt_s = PHYSICS_STEP_S

    def on_configure(self, config: DriverConfig) -> None:
        self.noise: NoiseConfig = config.noise
        self._limits = scenes.joint_limits_array()
        self._length_range = self._tendon_length_range()
        self._actuator_length = np.zeros(N_CYLINDERS)
        self._force = np.zeros(N_CYLINDERS)
        self._install(make_pneumatics(config.pneumatics, PHYSICS_STEP_S, self._length_range))
        self._q = np.zeros(N_JOINTS)
        self._qdot = np.zeros(N_JOINTS)
        self._steps = 0
        self._rng = np.random.default_rng(0)
        self._markers: np.ndarray | None = None

    def _install(self, pneumatics: CylinderLaw) -> None:
        """Drive the joints with `pneumatics` (either law) from now on."""
        self.pneumatics = pneumatics
        if pneumatics.follows_stroke:
            self._advance_chambers = pneumatics.stepper(self._actuator_length, self._force)

    def _tendon_length_range(self) -> np.ndarray:
        """(40, 2) shortest and longest tendon length over the joint ranges, m."""
        lo, hi = (NOMINAL_MOMENT_ARM_M * self._limits[_ACTUATED, k] for k in (0, 1))
        out = np.empty((N_CYLINDERS, 2))
        out[_FIRST] = np.stack([lo, hi], axis=1)  # L = +r q
        out[_SECOND] = np.stack([-hi, -lo], axis=1)  # L = -r q
        return out

    def _to_actuator(self, joint_values: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Into `out` (40,): the actuator lengths -L (m) of joint angles `joint_values` (24,),
        or the actuator velocities -dL/dt (m/s) of joint velocities."""
        out[_FIRST] = -NOMINAL_MOMENT_ARM_M * joint_values[_ACTUATED]
        out[_SECOND] = NOMINAL_MOMENT_ARM_M * joint_values[_ACTUATED]
        return out

    def on_activate(self) -> None:
        self.on_reset(scenes.InitialState())

    def on_deactivate(self) -> None:
        self.on_write(-np.ones(N_CYLINDERS))

    def on_update(self, config: DriverConfig) -> None:
        length = self._to_actuator(self._q, np.empty(N_CYLINDERS))
        self._install(reconfigured(self.pneumatics, config.pneumatics, self._length_range, length))
        self.noise = config.noise

    def on_reset(self, initial: scenes.InitialState) -> None:
        scene = self.config.scene
        rng = initial.rng()
        self._q = scenes.initial_joints(initial, scene, rng)
        self._locked = [JOINT_NAMES.index(j) for j in self.config.locked_joints]
        self._locked_q = self._q[self._locked].copy()
        self._qdot = np.zeros(N_JOINTS)
        self._markers = None
        if scene.has_object:
            pos, quat = scenes.initial_object_pose(initial, scene, rng)
            yaw_axis = np.array([1 - 2 * quat[3] ** 2, 2 * quat[0] * quat[3], 0.0])
            half = 0.5 * scene.object.length_m * yaw_axis
            self._markers = np.stack([pos + half, pos - half])
        span = self.pneumatics.config.supply_pressure_kpa
        pressure = self.pneumatics.pretension_kpa()
        pressure += initial.noise_fraction * span * rng.uniform(-1.0, 1.0, N_CYLINDERS)
        self.pneumatics.set_pressure(pressure)
        self.pneumatics.command(np.zeros(N_CYLINDERS))
        if self.pneumatics.follows_stroke:
            self.pneumatics.set_length(self._to_actuator(self._q, self._actuator_length))
        self._rng = rng
        # A reset takes one control period of sim time, so frame 0 of an episode never
        # shares its stamp with the last frame of the previous one.
        self._steps += RESET_STEPS

    def on_write(self, u: np.ndarray) -> None:
        self.pneumatics.command(u)

    def on_step(self, n: int) -> None:
        pn = self.pneumatics
        q0 = self._q.copy()
        for _ in range(n):
            if pn.follows_stroke:
                self._to_actuator(self._q, self._actuator_length)
                self._advance_chambers()  # compression to q, the step's forces, the valves' flow
                self._move_joints(self._force / pn.force_per_kpa)
            else:
                p = pn.pressure_kpa
                pn.advance(1)
                self._move_joints(p)
        if pn.follows_stroke:
            pn.compress_to(self._to_actuator(self._q, self._actuator_length))
        self._qdot = (self._q - q0) / (n * PHYSICS_STEP_S)
        self._steps += n

    def _move_joints(self, pressure_kpa: np.ndarray) -> None:
        """One physics step of the joints under the pressures at its start."""
        p = np.maximum(pressure_kpa, 0.0)
        p_s = self.pneumatics.config.supply_pressure_kpa
        self._q[_ACTUATED] += PHYSICS_STEP_S * V_MAX_RAD_S * (p[_SECOND] - p[_FIRST]) / p_s
        self._q = np.clip(self._q, self._limits[:, 0], self._limits[:, 1])
        self._q[_DIP] = np.minimum(scenes.DIP_PIP_RATIO * self._q[_PIP], self._limits[_DIP, 1])
        self._q[self._locked] = self._locked_q

    def on_read(self) -> HandReading:
        force = self.pneumatics.force_n()
        effort = np.zeros(N_JOINTS)
        effort[_ACTUATED] = NOMINAL_MOMENT_ARM_M * (force[_SECOND] - force[_FIRST])
        truth = dict(q=self._q, qdot=self._qdot, joint_effort=effort,
                     pressure_kpa=self.pneumatics.pressure_kpa,
                     pressure_rate_kpa_s=self.pneumatics.rate_kpa_s(
                         self._to_actuator(self._qdot, np.empty(N_CYLINDERS))))
        if self._markers is not None:
            truth.update(markers=self._markers, marker_vel=np.zeros_like(self._markers))
        return measure(self._steps * round(PHYSICS_STEP_S * NS_PER_S), truth,
                       self.pneumatics.force_per_kpa, self.noise, self._rng)
