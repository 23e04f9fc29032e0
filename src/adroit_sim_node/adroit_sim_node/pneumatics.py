"""Pneumatic cylinder dynamics (docs/sim.md, "Pneumatics"): the configuration and the first-order law.

`PneumaticsConfig.model` chooses the law: `PNEUMATICS_FIRST_ORDER` (here, `Pneumatics`) or
`PNEUMATICS_CHAMBER` (`chamber.ChamberPneumatics`: a gas volume per cylinder, an air spring).
`chamber.make_pneumatics` builds the configured one.

In the first-order law each of the 40 cylinders has a chamber pressure p (kPa gauge) driven
by its valve command u in [-1, 1] (+1 open to supply, -1 open to exhaust, 0 closed):

    dp/dt = (max(u, 0) (P_s - p) - max(-u, 0) (p - P_0)) / tau

For a fixed u this is linear in p: dp/dt = -r (p - p_inf) with rate r = |u| / tau
and asymptote p_inf = P_s if u > 0 else P_0. Its exact solution over a time h is

    p(t + h) = p_inf + (p(t) - p_inf) exp(-r h),

which `Pneumatics` applies per physics step (no integration error, any h).
The tendon force is p * A, with the piston area A chosen so that p = P_s gives
the rated force: 42 N on finger tendons and 120 N on wrist tendons (paper 4.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adroit_msgs_py.layout import CYLINDER_NAMES, N_CYLINDERS, WRIST_CYLINDERS

KPA = 1000.0
"""Pa per kPa."""
ATMOSPHERE_KPA = 101.325
"""Standard atmospheric pressure, kPa absolute: gauge 0. Gas compresses on absolute pressure."""
CM3 = 1e-6
"""m^3 per cm^3."""

PNEUMATICS_FIRST_ORDER = "first_order"
"""The first-order law: pressures follow the valves only (no air spring)."""
PNEUMATICS_CHAMBER = "chamber"
"""The chamber law: pressures follow the valves and the piston's stroke (an air spring)."""
PNEUMATICS_MODELS = (PNEUMATICS_FIRST_ORDER, PNEUMATICS_CHAMBER)
DEFAULT_PNEUMATICS_MODEL = PNEUMATICS_CHAMBER
"""The law of a sim that does not choose: the chamber, as a real pneumatic hand behaves (closed
valves hold a posture). first_order stays for comparison."""
DEFAULT_POLYTROPIC_INDEX = 1.2
"""n of p V^n = const. Charging a 1-3 cm^3 chamber in tens of ms is nearly adiabatic (1.4);
over the seconds of a held posture the gas exchanges heat with the metal walls (towards 1.0,
isothermal). One constant cannot follow that relaxation; 1.2 lies between the two."""

IS_WRIST = np.array([c in WRIST_CYLINDERS for c in CYLINDER_NAMES])
"""(40,) True for the 4 wrist cylinders, in `CYLINDER_NAMES` order."""


@dataclass(frozen=True)
class PneumaticsConfig:
    """Supply, timing and force rating of the cylinders.

    Attributes:
        supply_pressure_kpa: P_s, kPa gauge. 500 kPa is ordinary shop air (5 bar);
            with it, the rated forces imply bores of about 10 mm (fingers) and
            17 mm (wrist), the sizes of small pneumatic cylinders.
        exhaust_pressure_kpa: P_0, kPa gauge (0 = atmosphere).
        time_constant_s: tau of the chamber with its valve fully open, s.
        finger_force_n: finger tendon force at supply pressure, N.
        wrist_force_n: wrist tendon force at supply pressure, N.
        pretension_fraction: initial pressure of every cylinder as a fraction of
            P_s, so that no tendon is slack at reset.
        model: the law, one of `PNEUMATICS_MODELS`.
        polytropic_index: n of the chamber law, in [1.0 (isothermal), 1.4 (adiabatic)].
        finger_dead_volume_cm3, wrist_dead_volume_cm3: the chamber law's gas volume at the
            end of the stroke (tendon at its longest), cm^3: the tubing from the valve in the
            forearm, the valve's port and the cylinder's end clearance. Defaults: fingers
            (10.3 mm bore) 150 mm of 2.5 mm tubing, 0.74 cm^3, + 0.06 cm^3; wrist (17.5 mm
            bore) 150 mm of 4 mm tubing, 1.9 cm^3, + 0.1 cm^3. Against full strokes of
            0.5-2.9 cm^3 (fingers, 6-34 mm) and 3-6 cm^3 (wrist, 13-25 mm).
    """

    supply_pressure_kpa: float = 500.0
    exhaust_pressure_kpa: float = 0.0
    time_constant_s: float = 0.02
    finger_force_n: float = 42.0
    wrist_force_n: float = 120.0
    pretension_fraction: float = 0.25
    model: str = DEFAULT_PNEUMATICS_MODEL
    polytropic_index: float = DEFAULT_POLYTROPIC_INDEX
    finger_dead_volume_cm3: float = 0.8
    wrist_dead_volume_cm3: float = 2.0

    def __post_init__(self) -> None:
        if self.model not in PNEUMATICS_MODELS:
            raise ValueError(f"model: expected one of {PNEUMATICS_MODELS}, got {self.model!r}")
        if not 1.0 <= self.polytropic_index <= 1.4:
            raise ValueError(f"polytropic_index: expected [1.0, 1.4], got {self.polytropic_index}")
        for name in ("supply_pressure_kpa", "time_constant_s", "finger_force_n", "wrist_force_n",
                     "finger_dead_volume_cm3", "wrist_dead_volume_cm3"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: expected a positive finite value, got {value}")
        if not 0.0 <= self.exhaust_pressure_kpa < self.supply_pressure_kpa:
            raise ValueError(f"exhaust_pressure_kpa: expected [0, supply), got {self.exhaust_pressure_kpa}")
        if not 0.0 < self.pretension_fraction < 1.0:
            raise ValueError(f"pretension_fraction: expected (0, 1), got {self.pretension_fraction}")

    def rated_force_n(self) -> np.ndarray:
        """(40,) tendon force at supply pressure, N."""
        return np.where(IS_WRIST, self.wrist_force_n, self.finger_force_n)

    def piston_area_m2(self) -> np.ndarray:
        """(40,) piston areas, m^2: rated force / supply pressure."""
        return self.rated_force_n() / (self.supply_pressure_kpa * KPA)

    def dead_volume_m3(self) -> np.ndarray:
        """(40,) chamber volumes at the end of the stroke, m^3."""
        return np.where(IS_WRIST, self.wrist_dead_volume_cm3, self.finger_dead_volume_cm3) * CM3


class CylinderLaw:
    """What both pressure laws share: the command held, piston areas and forces.

    A law sets `config`, `_u` (the valve commands) and `_force_per_kpa`, and has `pressure_kpa`.
    `follows_stroke` tells the laws apart: whether the pressures depend on the tendon lengths.
    """

    follows_stroke: bool
    config: PneumaticsConfig
    _u: np.ndarray
    _force_per_kpa: np.ndarray

    @property
    def u(self) -> np.ndarray:
        """(40,) the valve commands being held."""
        return self._u.copy()

    @property
    def force_per_kpa(self) -> np.ndarray:
        """(40,) tendon force per kPa of chamber pressure (piston area * 1000), N/kPa."""
        return self._force_per_kpa

    def force_n(self, pressure_kpa: np.ndarray | None = None) -> np.ndarray:
        """(40,) tendon forces p * A, N (of the current pressure unless given)."""
        p = self.pressure_kpa if pressure_kpa is None else pressure_kpa
        return p * self._force_per_kpa

    def pretension_kpa(self) -> np.ndarray:
        """(40,) the uniform pre-tension pressure, kPa."""
        c = self.config
        return np.full(N_CYLINDERS, c.pretension_fraction * c.supply_pressure_kpa)

    def pressure_for_force(self, force_n: np.ndarray) -> np.ndarray:
        """(40,) pressures (kPa) giving tendon forces `force_n` (N)."""
        return np.asarray(force_n, dtype=np.float64) / self._force_per_kpa


class Pneumatics(CylinderLaw):
    """The first-order law: the 40 chamber pressures and their exact per-step update.

    Attributes:
        pressure_kpa: (40,) current pressures, kPa gauge (read-only use; set with `set_pressure`).
    """

    follows_stroke = False
    """The pressures do not depend on the tendon lengths: forces can be computed ahead (`advance`)."""

    def __init__(self, config: PneumaticsConfig, dt_s: float):
        """`dt_s`: the physics step, s."""
        self.config = config
        self.dt_s = dt_s
        self.pressure_kpa = np.full(N_CYLINDERS, config.exhaust_pressure_kpa)
        self._force_per_kpa = config.piston_area_m2() * KPA
        self._u = np.zeros(N_CYLINDERS)
        self._series_cache: dict[int, np.ndarray] = {}
        self.command(self._u)

    def set_pressure(self, pressure_kpa: np.ndarray) -> None:
        """Set all pressures (kPa), clipped to [P_0, P_s]."""
        c = self.config
        self.pressure_kpa = np.clip(np.asarray(pressure_kpa, dtype=np.float64),
                                    c.exhaust_pressure_kpa, c.supply_pressure_kpa)

    def command(self, u: np.ndarray) -> None:
        """Hold valve commands `u` (40,), already in [-1, 1], until the next call."""
        c = self.config
        self._u = np.array(u, dtype=np.float64)
        self._rate = np.abs(self._u) / c.time_constant_s
        self._target = np.where(self._u > 0.0, c.supply_pressure_kpa, c.exhaust_pressure_kpa)
        self._series_cache.clear()

    def _decay(self, n: int) -> np.ndarray:
        """(n, 40) exp(-r k dt) for k = 1..n, cached per command."""
        decay = self._series_cache.get(n)
        if decay is None:
            k = np.arange(1, n + 1, dtype=np.float64)[:, None]
            decay = np.exp(-self._rate[None, :] * (k * self.dt_s))
            self._series_cache[n] = decay
        return decay

    def advance(self, n: int) -> np.ndarray:
        """Advance `n` physics steps; returns (n, 40) tendon forces (N) to apply during each step.

        Row k is the force at the start of step k (zero-order hold over the step);
        afterwards `pressure_kpa` is the exact pressure at the end of step n.
        """
        p0 = self.pressure_kpa
        gap = p0 - self._target
        decay = self._decay(n)  # rows k = 1..n; the first n - 1 are exactly _decay(n - 1)
        series = np.empty((n, N_CYLINDERS))
        series[0] = p0
        if n > 1:
            np.add(self._target, gap * decay[:-1], out=series[1:])
        self.pressure_kpa = self._target + gap * decay[-1]
        series *= self._force_per_kpa
        return series

    def rate_kpa_s(self, actuator_velocity: np.ndarray | None = None) -> np.ndarray:
        """(40,) dp/dt at the current pressure and command, kPa/s (the piston's motion plays no part)."""
        return -self._rate * (self.pressure_kpa - self._target)

    def max_force_n(self) -> np.ndarray:
        """(40,) the largest tendon force of the law, N: the rated force (p never exceeds P_s)."""
        return self.config.rated_force_n()
