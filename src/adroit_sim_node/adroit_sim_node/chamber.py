"""The chamber law of the cylinders: a volume of gas per cylinder, an air spring (docs/sim.md, "Pneumatics").

A cylinder pulls its tendon, so its pressurized chamber grows as the tendon shortens. With L
the tendon length and L_max its longest over the joint ranges, the piston's stroke is
s = L_max - L and the chamber holds V = V_dead + A s. The gauge pressure p follows

    dp/dt = (n / V) Q - (n p_abs / V) dV/dt,     Q = k |u| (P_target - p),

with p_abs = p + P_atm (gas compresses on its absolute pressure; every pressure reported is
gauge), P_target = P_s for u > 0 and P_0 for u < 0 (Q = 0 for u = 0) and n the polytropic
index. The flow coefficient k makes n k / V_mid = 1 / tau: at mid-stroke, piston still, the
valve fills the chamber with the first-order law's time constant tau.

Each physics step h is split in two exact parts (exact as a whole for closed valves):

    (a) compression to the step's volume:  p_abs <- p_abs (V_old / V_new)^n
    (b) flow at V_new over h:              p <- P_t + (p - P_t) exp(-h / tau_flow),
                                           tau_flow = tau (V_new / V_mid) / |u|

and the tendon force during the step is (p_abs - P_atm) A after (a): zero-order hold, as in
the first-order law. Both parts stay between their bounds for any h, however small V (a stiff
ODE near the dead volume). Pressures may exceed P_s by compression: clipping them would cut
the air spring. They need no bound of their own: p_abs V^n grows only while p < P_s, so
p_abs <= (P_s + P_atm) (V_max / V)^n, reached only when outside forces drive a full chamber
to the end of its stroke; `max_force_n` is the force there. Below atmosphere (an expanding
closed chamber) the force is negative and the drivers make it zero: a tendon only pulls.

Two ways to run a step: `stepper` does (a), the force and (b) in numpy (the mock driver);
`compressor` does (a) and sets tau_flow, and MuJoCo does the force and (b) itself, in C
(the MuJoCo driver: each actuator's activation is p_abs, filtered exactly towards its ctrl,
the target pressure; `model.add_tendon_actuators`). Both share this object's state.

Volumes are held as lengths of bore, V / A (the "volume length"), so that A cancels.
MuJoCo's actuator length of a pulling (gear -1) tendon actuator is -L, so the drivers pass
`actuator_length` = -L and `actuator_velocity` = -dL/dt; the mock driver computes the same.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from adroit_msgs_py.layout import N_CYLINDERS
from adroit_sim_node.pneumatics import (
    ATMOSPHERE_KPA,
    KPA,
    PNEUMATICS_CHAMBER,
    CylinderLaw,
    Pneumatics,
    PneumaticsConfig,
)

CLOSED_TIME_CONSTANT_S = 1e30
"""tau_flow of a closed valve: exp(-h / tau_flow) is exactly 1. Finite, because MuJoCo's exact
filter multiplies by tau (an infinite one would give 0 * inf)."""


class ChamberPneumatics(CylinderLaw):
    """The 40 chambers: their gas (absolute pressures), their volumes and the per-step update.

    `pressure_kpa` follows the valves (`command`) and the tendon lengths: once per physics
    step through the function `stepper` or `compressor` returns, or at once with `compress_to`.
    """

    follows_stroke = True
    """The pressures depend on the tendon lengths: they are updated step by step."""

    def __init__(self, config: PneumaticsConfig, dt_s: float, tendon_length_range_m: np.ndarray,
                 pressure_abs_kpa: np.ndarray | None = None, target_abs_kpa: np.ndarray | None = None):
        """`dt_s`: the physics step, s. `tendon_length_range_m`: (40, 2) shortest and longest
        length of each cylinder's tendon, m. `pressure_abs_kpa`, `target_abs_kpa`: (40,) arrays
        to hold the absolute pressures and the valves' target pressures in place (MuJoCo's
        act and ctrl), or None for arrays of its own. The chambers start at mid-stroke, at P_0."""
        self.config = config
        self.dt_s = dt_s
        length_range = np.asarray(tendon_length_range_m, dtype=np.float64)
        if length_range.shape != (N_CYLINDERS, 2) or not np.all(length_range[:, 1] > length_range[:, 0]):
            raise ValueError(f"tendon_length_range_m: expected (40, 2) rows [shortest, longest], "
                             f"got {length_range!r}")
        self.tendon_length_range_m = length_range
        self._force_per_kpa = config.piston_area_m2() * KPA
        dead = config.dead_volume_m3() / config.piston_area_m2()
        stroke = length_range[:, 1] - length_range[:, 0]
        # volume length = dead + s = dead + L_max - L = offset + actuator_length (= -L)
        self._offset = dead + length_range[:, 1]
        self._mid = dead + 0.5 * stroke
        self._dead = dead
        self._full = dead + stroke
        self._p_abs = np.empty(N_CYLINDERS) if pressure_abs_kpa is None else pressure_abs_kpa
        self._target_abs = np.empty(N_CYLINDERS) if target_abs_kpa is None else target_abs_kpa
        # The current volume length and a scratch row, swapped by each step (no copy).
        self._volumes = [self._mid.copy(), self._mid.copy()]
        self._ratio = np.empty(N_CYLINDERS)
        self._flow_tau_per_length = np.empty(N_CYLINDERS)  # tau_flow / volume length, s/m
        self._p_abs[:] = config.exhaust_pressure_kpa + ATMOSPHERE_KPA
        self._u = np.zeros(N_CYLINDERS)
        self.command(self._u)

    # -- state -------------------------------------------------------------------
    @property
    def pressure_kpa(self) -> np.ndarray:
        """(40,) current pressures, kPa gauge (may exceed P_s by compression, or fall below 0)."""
        return self._p_abs - ATMOSPHERE_KPA

    @property
    def volume_m3(self) -> np.ndarray:
        """(40,) current chamber volumes, m^3."""
        return self._volumes[0] * self.config.piston_area_m2()

    def set_pressure(self, pressure_kpa: np.ndarray) -> None:
        """Set all pressures (kPa), clipped to [P_0, P_s] (a reset's pressures)."""
        c = self.config
        self.restore(np.clip(pressure_kpa, c.exhaust_pressure_kpa, c.supply_pressure_kpa))

    def restore(self, pressure_kpa: np.ndarray) -> None:
        """Set all pressures (kPa) as they are: those of a chamber that is reconfigured."""
        self._p_abs[:] = np.maximum(np.asarray(pressure_kpa, dtype=np.float64) + ATMOSPHERE_KPA, 0.0)

    def set_length(self, actuator_length: np.ndarray) -> None:
        """Place the pistons at `actuator_length` (-L, m) without compressing the gas (a reset's pose)."""
        volume_length = self._volumes[0]
        np.add(actuator_length, self._offset, volume_length)
        # Only a wrong length range puts a tendon this far past its joint limits.
        if not np.all(volume_length > 0.0):
            raise ValueError(f"chamber: tendon longer than its range allows (volume lengths {volume_length})")

    def compress_to(self, actuator_length: np.ndarray) -> None:
        """Move the pistons to `actuator_length` (-L, m), compressing the gas with closed valves (step (a))."""
        old, new = self._volumes
        np.add(actuator_length, self._offset, new)
        np.divide(old, new, self._ratio)
        np.power(self._ratio, self.config.polytropic_index, self._ratio)
        np.multiply(self._p_abs, self._ratio, self._p_abs)
        self._volumes.reverse()

    def command(self, u: np.ndarray) -> None:
        """Hold valve commands `u` (40,), already in [-1, 1], until the next call."""
        c = self.config
        self._u = np.array(u, dtype=np.float64)
        self._target_abs.fill(c.exhaust_pressure_kpa + ATMOSPHERE_KPA)
        self._target_abs[self._u > 0.0] = c.supply_pressure_kpa + ATMOSPHERE_KPA
        # tau_flow = tau (V / V_mid) / |u| = this * volume length. A closed valve's rate of 0
        # is floored, so that this is CLOSED_TIME_CONSTANT_S (and nothing is divided by 0).
        rate = np.abs(self._u)
        rate *= self._mid
        np.maximum(rate, c.time_constant_s / CLOSED_TIME_CONSTANT_S, out=rate)
        np.divide(c.time_constant_s, rate, self._flow_tau_per_length)

    # -- the per-step update -------------------------------------------------------
    def compressor(self, actuator_length: np.ndarray, flow_tau_out: np.ndarray) -> Callable[[], None]:
        """A function of no argument that makes step (a) and prepares (b), for MuJoCo to do.

        Each call reads `actuator_length` (-L, m, of the state at the start of the step),
        compresses the gas to it and writes tau_flow (s) at the new volume into `flow_tau_out`
        (MuJoCo's actuator_dynprm[:, 0]). MuJoCo's step then applies the force of the
        pressure (act) and the flow (its exact filter of act towards ctrl, the target). The
        arrays are the caller's, read and written in place. The function stays valid across
        `command`, `set_pressure` and `set_length`, not across a new `ChamberPneumatics`.
        """
        # Five numpy calls on preallocated arrays and no allocation: the MuJoCo driver calls
        # this once per 2 ms physics step, beside a ~20 us mj_step. out= is given by position:
        # the keyword costs as much again as a 40-value add.
        add, divide, multiply, power = np.add, np.divide, np.multiply, np.power
        n = self.config.polytropic_index
        offset, volumes, ratio = self._offset, self._volumes, self._ratio
        p_abs, tau_per_length = self._p_abs, self._flow_tau_per_length

        def compress() -> None:
            old, new = volumes
            add(actuator_length, offset, new)
            divide(old, new, ratio)
            power(ratio, n, ratio)
            multiply(p_abs, ratio, p_abs)  # (a) polytropic compression
            multiply(tau_per_length, new, flow_tau_out)  # (b)'s tau_flow at the new volume
            volumes.reverse()

        return compress

    def stepper(self, actuator_length: np.ndarray, force_out: np.ndarray) -> Callable[[], None]:
        """A function of no argument that makes one whole physics step of the chambers in numpy.

        Each call reads `actuator_length` (-L, m, of the state at the start of the step),
        compresses to it (a), writes the tendon forces of the step, (p_abs - P_atm) A, into
        `force_out` (N; < 0 below atmosphere) and applies the valves' flow over the step (b).
        """
        flow_tau, decay = np.empty(N_CYLINDERS), np.empty(N_CYLINDERS)
        compress = self.compressor(actuator_length, flow_tau)
        p_abs, target, force_per_kpa, h = self._p_abs, self._target_abs, self._force_per_kpa, self.dt_s

        def step() -> None:
            compress()
            np.subtract(p_abs, ATMOSPHERE_KPA, force_out)
            np.multiply(force_out, force_per_kpa, force_out)
            np.divide(-h, flow_tau, decay)
            np.exp(decay, decay)
            np.subtract(p_abs, target, p_abs)
            np.multiply(p_abs, decay, p_abs)
            np.add(p_abs, target, p_abs)  # (b) exact flow at the new volume

        return step

    # -- readings --------------------------------------------------------------------
    def rate_kpa_s(self, actuator_velocity: np.ndarray | None = None) -> np.ndarray:
        """(40,) dp/dt at the current pressure, command and volume, kPa/s.

        `actuator_velocity` (-dL/dt, m/s) adds the compression term; without it the pistons
        are taken as still.
        """
        volume_length = self._volumes[0]
        c = self.config
        rate = np.abs(self._u) * self._mid / (c.time_constant_s * volume_length) * (self._target_abs - self._p_abs)
        if actuator_velocity is not None:
            rate -= c.polytropic_index * self._p_abs * np.asarray(actuator_velocity) / volume_length
        return rate

    def max_force_n(self) -> np.ndarray:
        """(40,) the largest tendon force the law reaches, N: a chamber filled to P_s at full
        volume, driven by outside forces to the dead volume."""
        c = self.config
        p_abs = (c.supply_pressure_kpa + ATMOSPHERE_KPA) * (self._full / self._dead) ** c.polytropic_index
        return (p_abs - ATMOSPHERE_KPA) * self._force_per_kpa



def make_pneumatics(config: PneumaticsConfig, dt_s: float, tendon_length_range_m: np.ndarray,
                    **storage: np.ndarray) -> CylinderLaw:
    """The law `config.model` chooses, at P_0 with closed valves (a chamber at mid-stroke).

    `storage`: a chamber's ``pressure_abs_kpa`` and ``target_abs_kpa`` arrays (`ChamberPneumatics`).
    """
    if config.model == PNEUMATICS_CHAMBER:
        return ChamberPneumatics(config, dt_s, tendon_length_range_m, **storage)
    return Pneumatics(config, dt_s)


def reconfigured(old: CylinderLaw, config: PneumaticsConfig, tendon_length_range_m: np.ndarray,
                 actuator_length: np.ndarray, **storage: np.ndarray) -> CylinderLaw:
    """The law of `config` in place of `old`, with its pressures and command; a chamber gets the
    pistons at `actuator_length` (-L, m). Pressures a first-order law cannot hold are clipped
    to [P_0, P_s]; a chamber keeps them as they are."""
    pressure, u = old.pressure_kpa.copy(), old.u
    new = make_pneumatics(config, old.dt_s, tendon_length_range_m, **storage)
    if isinstance(new, ChamberPneumatics):
        new.set_length(actuator_length)
        new.restore(pressure)
    else:
        new.set_pressure(pressure)
    new.command(u)
    return new
