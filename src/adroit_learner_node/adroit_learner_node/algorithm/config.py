"""Configuration of the learner's algorithm: frozen dataclasses, validated, loaded from YAML.

Every section is a frozen dataclass whose ``__post_init__`` refuses out-of-range
values with a message naming the field. `load_config` reads a YAML mapping whose
top-level keys are the sections of `LearnerConfig`; an unknown key anywhere is an
error naming the key and its section, so a misspelt hyperparameter never passes
silently. Omitted keys take the defaults below (the reasons are in
docs/learner.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from adroit_msgs_py.timing import CONTROL_PERIOD_S

PRIOR_KINDS = ("gmm", "gaussian", "none")


class ConfigError(ValueError):
    """A configuration value or key that the learner refuses."""


def _require(ok: bool, section: str, name: str, message: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{section}.{name}: {message}, got {value!r}")


def _positive(section: str, name: str, value: float) -> None:
    _require(isinstance(value, (int, float)) and math.isfinite(value) and value > 0,
             section, name, "expected a finite number > 0", value)


def _non_negative(section: str, name: str, value: float) -> None:
    _require(isinstance(value, (int, float)) and math.isfinite(value) and value >= 0,
             section, name, "expected a finite number >= 0", value)


def _count(section: str, name: str, value: int, minimum: int = 1) -> None:
    _require(isinstance(value, int) and not isinstance(value, bool) and value >= minimum,
             section, name, f"expected an integer >= {minimum}", value)


@dataclass(frozen=True)
class PriorConfig:
    """Dynamics prior (gmm_prior.py).

    Attributes:
        kind: "gmm" (mixture over pooled tuples), "gaussian" (one Gaussian over
            them) or "none" (plain ridge regression per step).
        max_clusters: upper bound on mixture components.
        min_points_per_cluster: tuples per component; the number of components is
            clip(n_points // this, 1, max_clusters), so each full 2dx+du covariance
            is estimated from enough points.
        max_trajectories: most recent trajectories kept in the pool.
        em_iterations: EM iterations per refit (warm-started from the last fit).
        strength_m: NIW mean pseudo-count m.
        strength_n0: NIW covariance pseudo-count n0 (Phi = n0 * prior covariance).
        seed: seed of the mixture's first initialization.
    """

    kind: str = "gmm"
    max_clusters: int = 8
    min_points_per_cluster: int = 500
    max_trajectories: int = 20
    em_iterations: int = 20
    strength_m: float = 1.0
    strength_n0: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        _require(self.kind in PRIOR_KINDS, "prior", "kind", f"expected one of {PRIOR_KINDS}", self.kind)
        for name in ("max_clusters", "min_points_per_cluster", "max_trajectories", "em_iterations"):
            _count("prior", name, getattr(self, name))
        _positive("prior", "strength_m", self.strength_m)
        _positive("prior", "strength_n0", self.strength_n0)
        _count("prior", "seed", self.seed, minimum=0)


@dataclass(frozen=True)
class DynamicsConfig:
    """Linear-Gaussian dynamics fit (dynamics.py).

    Attributes:
        regularization: ridge added to the [x, u] block of the joint covariance.
        initial_state_var_floor: variance floor of the fitted initial-state
            distribution (the N samples may start identically).
        max_model_spread: the fit must predict the sampling controller's state spread
            within this factor of the samples' (`lqg.model_spread`); the prior's weight is
            lowered until it does (fit_selection.py). 0 keeps the prior's full weight.
        min_prior_weight: the lowest weight tried, as a fraction of the prior's strength.
    """

    regularization: float = 1e-6
    initial_state_var_floor: float = 1e-6
    max_model_spread: float = 2.0
    min_prior_weight: float = 1e-6

    def __post_init__(self) -> None:
        _positive("dynamics", "regularization", self.regularization)
        _positive("dynamics", "initial_state_var_floor", self.initial_state_var_floor)
        _require(self.max_model_spread == 0 or self.max_model_spread >= 1, "dynamics", "max_model_spread",
                 "expected 0 (off) or >= 1", self.max_model_spread)
        _require(0 < self.min_prior_weight <= 1, "dynamics", "min_prior_weight", "expected in (0, 1]",
                 self.min_prior_weight)


OVER_BUDGET = ("nearest", "keep")
"""`TrajOptConfig.over_budget` choices."""


@dataclass(frozen=True)
class TrajOptConfig:
    """KL-constrained LQG update (traj_opt.py).

    Attributes:
        kl_step: KL budget per time step; epsilon = kl_step * step_mult * T.
        min_eta / max_eta: bracket of the dual variable.
        initial_eta: eta of the first iteration (later ones warm-start).
        kl_tolerance: converged when |KL - epsilon| < kl_tolerance * epsilon.
        max_dual_iterations: bound on backward/forward passes of the eta search.
        eta_raise: first increment of eta when Q_uu is not positive definite
            (relative to eta, at least this absolute value); it doubles per failure.
        over_budget: what the update does when the search ends with no controller within
            (1 + kl_tolerance) epsilon: "keep" (the default) keeps the previous controller
            (``kept_previous``), so no update leaves its trust region; "nearest" returns the
            one nearest the budget whatever its KL (the default before; measured against
            each other in docs/learner.md).
    """

    kl_step: float = 0.5
    min_eta: float = 1e-8
    max_eta: float = 1e16
    initial_eta: float = 1.0
    kl_tolerance: float = 0.1
    max_dual_iterations: int = 50
    eta_raise: float = 1e-4
    over_budget: str = "keep"

    def __post_init__(self) -> None:
        _require(self.over_budget in OVER_BUDGET, "traj_opt", "over_budget", f"expected one of {list(OVER_BUDGET)}",
                 self.over_budget)
        for name in ("kl_step", "min_eta", "max_eta", "initial_eta", "eta_raise"):
            _positive("traj_opt", name, getattr(self, name))
        _require(self.min_eta < self.max_eta, "traj_opt", "max_eta", "expected > min_eta", self.max_eta)
        _require(self.min_eta <= self.initial_eta <= self.max_eta, "traj_opt", "initial_eta",
                 "expected within [min_eta, max_eta]", self.initial_eta)
        _require(0 < self.kl_tolerance < 1, "traj_opt", "kl_tolerance", "expected in (0, 1)",
                 self.kl_tolerance)
        _count("traj_opt", "max_dual_iterations", self.max_dual_iterations)


@dataclass(frozen=True)
class StepSizeConfig:
    """Adaptation of epsilon (step_size.py).

    Attributes:
        adapt: adapt step_mult from predicted vs actual improvement; else fixed.
        initial_mult / min_mult / max_mult: the multiplier's start and bounds.
        reject_above_se: an iterate whose samples' mean cost is above the best iterate's
            by more than this many standard errors of the difference is not updated from:
            the next update starts from the best iterate again (0: every iterate is).
    """

    adapt: bool = True
    initial_mult: float = 1.0
    min_mult: float = 0.1
    max_mult: float = 10.0
    reject_above_se: float = 1.0

    def __post_init__(self) -> None:
        _require(isinstance(self.adapt, bool), "step_size", "adapt", "expected true or false", self.adapt)
        for name in ("initial_mult", "min_mult", "max_mult"):
            _positive("step_size", name, getattr(self, name))
        _non_negative("step_size", "reject_above_se", self.reject_above_se)
        _require(self.min_mult <= self.initial_mult <= self.max_mult, "step_size", "initial_mult",
                 "expected within [min_mult, max_mult]", self.initial_mult)


@dataclass(frozen=True)
class InitPolicyConfig:
    """Initial controller and delayed robustification (init_policy.py).

    Attributes:
        variance: action variance of the initial zero-mean controller (valve units^2).
        demo_variance: action variance around a demonstration's control trajectory.
        robustify_from_iteration: first iteration (0-based) sampled with
            initial-state noise.
        initial_state_noise: noise scale from then on (fraction of each state
            variable's range; applied by the sample source).
    """

    variance: float = 0.1
    demo_variance: float = 0.01
    robustify_from_iteration: int = 10
    initial_state_noise: float = 0.0

    def __post_init__(self) -> None:
        _positive("init_policy", "variance", self.variance)
        _positive("init_policy", "demo_variance", self.demo_variance)
        _count("init_policy", "robustify_from_iteration", self.robustify_from_iteration, minimum=0)
        _non_negative("init_policy", "initial_state_noise", self.initial_state_noise)


@dataclass(frozen=True)
class LearnerConfig:
    """All sections of the algorithm's configuration.

    Attributes:
        dt: control period in s (20 Hz in the paper).
        min_valid_samples: fewest finite samples an iteration needs to update.
    """

    prior: PriorConfig = field(default_factory=PriorConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    traj_opt: TrajOptConfig = field(default_factory=TrajOptConfig)
    step_size: StepSizeConfig = field(default_factory=StepSizeConfig)
    init_policy: InitPolicyConfig = field(default_factory=InitPolicyConfig)
    dt: float = CONTROL_PERIOD_S
    min_valid_samples: int = 2

    def __post_init__(self) -> None:
        _positive("learner", "dt", self.dt)
        _count("learner", "min_valid_samples", self.min_valid_samples)


def _build(cls: type, values: Any, section: str) -> Any:
    """Construct dataclass `cls` from a mapping, refusing unknown keys and recursing into sections."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{section}: expected a mapping, got {type(values).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(f"{section}: unknown key {unknown[0]!r}; expected one of {sorted(fields)}")
    kwargs = {}
    for name, value in values.items():
        sub = fields[name].default_factory if fields[name].default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            kwargs[name] = _build(sub, value, name)
        else:
            kwargs[name] = _float_if_numeric(value) if fields[name].type == "float" else value
    return cls(**kwargs)


def _float_if_numeric(value: Any) -> Any:
    """YAML 1.1 reads ``1e-6`` (no dot) as a string; accept it as the number it means."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def config_from_dict(values: Mapping[str, Any]) -> LearnerConfig:
    """A `LearnerConfig` from a (possibly partial) nested mapping."""
    return _build(LearnerConfig, values, "learner")


def load_config(source: str | Path) -> LearnerConfig:
    """A `LearnerConfig` from a YAML file path or a YAML text (an empty document gives the defaults)."""
    text = Path(source).read_text() if isinstance(source, Path) else source
    if isinstance(source, str) and "\n" not in source and source.endswith((".yaml", ".yml")):
        text = Path(source).read_text()
    return config_from_dict(yaml.safe_load(text) or {})
