"""Pneumatic cylinder dynamics (docs/sim.md, "Pneumatics").

Each of the 40 cylinders has a chamber pressure p (kPa gauge) driven by its valve
command u in [-1, 1] (+1 open to supply, -1 open to exhaust, 0 closed):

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
    """

    supply_pressure_kpa: float = 500.0
    exhaust_pressure_kpa: float = 0.0
    time_constant_s: float = 0.02
    finger_force_n: float = 42.0
    wrist_force_n: float = 120.0
    pretension_fraction: float = 0.25

    def __post_init__(self) -> None:
        for name in ("supply_pressure_kpa", "time_constant_s", "finger_force_n", "wrist_force_n"):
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


class Pneumatics:
    """The 40 chamber pressures and their exact per-step update.

    Attributes:
        pressure_kpa: (40,) current pressures, kPa gauge (read-only use; set with `set_pressure`).
    """

    def __init__(self, config: PneumaticsConfig, dt_s: float):
        """`dt_s`: the physics step, s."""
        self.config = config
        self.dt_s = dt_s
        self.pressure_kpa = np.full(N_CYLINDERS, config.exhaust_pressure_kpa)
        self._force_per_kpa = config.piston_area_m2() * KPA
        self._u = np.zeros(N_CYLINDERS)
        self._series_cache: dict[int, np.ndarray] = {}
        self.command(self._u)

    @property
    def u(self) -> np.ndarray:
        """(40,) the valve commands being held."""
        return self._u.copy()

    @property
    def force_per_kpa(self) -> np.ndarray:
        """(40,) tendon force per kPa of chamber pressure (piston area * 1000), N/kPa."""
        return self._force_per_kpa

    def reconfigured(self, config: PneumaticsConfig) -> "Pneumatics":
        """A copy under `config` that keeps the current pressures (clipped) and command."""
        other = Pneumatics(config, self.dt_s)
        other.set_pressure(self.pressure_kpa)
        other.command(self._u)
        return other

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

    def rate_kpa_s(self) -> np.ndarray:
        """(40,) dp/dt at the current pressure and command, kPa/s."""
        return -self._rate * (self.pressure_kpa - self._target)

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
