"""One iteration of Algorithm 1 without ROS: samples in, new controller and report out.

`TrajectoryLearner.update(samples)`:

1. excludes samples with non-finite states or actions (reported by id, never used);
2. adds the rest to the prior's pool and refits it (GMM / Gaussian / none);
3. fits the time-varying linear-Gaussian dynamics with the prior, at the strongest
   weight of the prior that reproduces the samples' spread (fit_selection.py);
4. expands the cost around the samples (averaged);
5. judges the sampled controller against the best iterate so far: if its samples
   cost more by more than their noise, the update starts from the best one again
   (step_size.worse_than_best);
6. adapts step_mult from the last update's predicted vs actual improvement;
7. solves the KL-constrained update from that base with epsilon = kl_step * step_mult * T,
   warm-starting eta from the previous iteration.

The learner computes in absolute coordinates (u = K x + k) and publishes the
controller in deviation form around the latest samples' mean trajectory
(x_nominal_t, u_nominal_t):

    u_t = u_nominal_t + k'_t + K_t (x_t - x_nominal_t),   k'_t = K_t x_nominal_t + k_t - u_nominal_t,

the same law, with k' the controller's change of the mean action along the
nominal, readable at a glance. The first controller has zero nominals.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from adroit_msgs_py.payloads import LinearGaussianPolicy

from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.algorithm.costs import CostFunction, QuadraticCost
from adroit_learner_node.algorithm.dynamics import LinearDynamics, dynamics_arrays, dynamics_from_arrays
from adroit_learner_node.algorithm.fit_selection import SelectedFit, select_fit
from adroit_learner_node.algorithm.gmm_prior import make_prior, transition_tuples
from adroit_learner_node.algorithm.init_policy import initial_controller, initial_state_noise
from adroit_learner_node.algorithm.lqg import LinearGaussianController, Marginals
from adroit_learner_node.algorithm.step_size import adapt_step_mult, improvements, kl_budget, worse_than_best
from adroit_learner_node.algorithm.threads import single_threaded_blas
from adroit_learner_node.algorithm.traj_opt import update_trajectory


@dataclass(frozen=True)
class Timings:
    """Wall time in s of the iteration's parts."""

    prior_s: float
    fit_s: float
    cost_s: float
    update_s: float
    total_s: float


@dataclass(frozen=True)
class IterationReport:
    """What one `TrajectoryLearner.update` did.

    Attributes:
        iteration: 0-based index of the iteration whose samples were used.
        n_samples: samples used; excluded: ids of samples left out (non-finite values).
        updated: False when too few samples were usable (the controller is unchanged).
        cost_mean / cost_std: total cost over the used samples; term_costs: mean per term.
        kl / epsilon / eta / step_mult: the update's KL, budget, dual variable and multiplier.
        predicted_improvement / actual_improvement: of the previous update (None at first).
        converged / dual_iterations / eta_raises / kept_previous: of the eta search
            (kept_previous: no admissible eta, or only controllers over the budget; the
            controller is unchanged).
        timings: wall times.
        model_spread: `lqg.model_spread` of the fit under the sampling controller (None
            when no update ran): about 1 when the fit reproduces the samples' spread.
        full_prior_spread: the same for the fit with the prior at full weight.
        prior_weight: the prior's weight in the fit (`fit_selection`; None: no prior).
        update_from: the iteration whose controller the update started from: this one,
            or the best earlier one when this one's samples were worse beyond their noise.
    """

    iteration: int
    n_samples: int
    excluded: tuple[str, ...]
    updated: bool
    cost_mean: float
    cost_std: float
    term_costs: Mapping[str, float]
    kl: float
    epsilon: float
    eta: float
    step_mult: float
    predicted_improvement: float | None
    actual_improvement: float | None
    converged: bool
    dual_iterations: int
    eta_raises: int
    kept_previous: bool
    timings: Timings
    model_spread: float | None = None
    full_prior_spread: float | None = None
    prior_weight: float | None = None
    update_from: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly dict (term costs flattened as ``cost_<name>``)."""
        d = asdict(self)
        d["excluded"] = list(self.excluded)
        d.update({f"cost_{k}": v for k, v in d.pop("term_costs").items()})
        return d


@dataclass(frozen=True)
class _Fit:
    """What the step-size rule needs of the last update: its cost model, dynamics and base controller."""

    cost: QuadraticCost
    dyn: LinearDynamics
    controller: LinearGaussianController


@dataclass(frozen=True)
class _Best:
    """The iterate of lowest mean sample cost at the current initial-state noise."""

    iteration: int
    cost_mean: float
    cost_se: float
    noise: float
    controller: LinearGaussianController


def _sample_arrays(sample: Any) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(sample, "states"):
        return np.asarray(sample.states, float), np.asarray(sample.actions, float)
    states, actions = sample
    return np.asarray(states, float), np.asarray(actions, float)


def split_finite(samples: Sequence[Any], shape_x: tuple[int, int], shape_u: tuple[int, int]
                 ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Stack the finite samples; return (N, T+1, dx) states, (N, T, du) actions and the excluded ids.

    A sample is an object with ``states``/``actions`` (and optionally ``sample_id``,
    e.g. `adroit_msgs_py.Sample`) or a (states, actions) pair.

    Raises:
        ValueError: a sample of the wrong shape (a wiring error, not bad data).
    """
    xs, us, excluded = [], [], []
    for i, sample in enumerate(samples):
        x, u = _sample_arrays(sample)
        sid = str(getattr(sample, "sample_id", i))
        if x.shape != shape_x or u.shape != shape_u:
            raise ValueError(f"sample {sid}: expected states {shape_x} and actions {shape_u}, "
                             f"got {x.shape} and {u.shape}")
        if np.all(np.isfinite(x)) and np.all(np.isfinite(u)):
            xs.append(x)
            us.append(u)
        else:
            excluded.append(sid)
    empty_x, empty_u = np.empty((0, *shape_x)), np.empty((0, *shape_u))
    return (np.stack(xs) if xs else empty_x), (np.stack(us) if us else empty_u), tuple(excluded)


def to_policy(ctrl: LinearGaussianController, x_nominal: np.ndarray, u_nominal: np.ndarray, dt: float,
              version: int) -> LinearGaussianPolicy:
    """The controller in deviation form around (T, dx) x_nominal and (T, du) u_nominal."""
    k_dev = np.einsum("tij,tj->ti", ctrl.K, x_nominal) + ctrl.k - u_nominal
    return LinearGaussianPolicy(K=ctrl.K, k=k_dev, chol=ctrl.chol, dt=dt, x_nominal=x_nominal,
                                u_nominal=u_nominal, version=version)


class TrajectoryLearner:
    """The learner's state across iterations and the iteration itself."""

    def __init__(self, config: LearnerConfig, cost: CostFunction, horizon: int, dx: int, du: int,
                 initial: LinearGaussianController | None = None) -> None:
        self.config, self.cost = config, cost
        self.horizon, self.dx, self.du = horizon, dx, du
        self.controller = initial if initial is not None else initial_controller(horizon, dx, du, config.init_policy)
        if self.controller.K.shape != (horizon, du, dx):
            raise ValueError(f"initial controller: expected K of shape {(horizon, du, dx)}, "
                             f"got {self.controller.K.shape}")
        self.prior = make_prior(config.prior)
        self.eta = config.traj_opt.initial_eta
        self.step_mult = config.step_size.initial_mult
        self.iteration, self.version = 0, 0
        self.x_nominal, self.u_nominal = np.zeros((horizon, dx)), np.zeros((horizon, du))
        self._prev: _Fit | None = None
        self._best: _Best | None = None

    def policy(self) -> LinearGaussianPolicy:
        """The current controller as the message payload."""
        return to_policy(self.controller, self.x_nominal, self.u_nominal, self.config.dt, self.version)

    def initial_state_noise(self) -> float:
        """Initial-state noise scale for sampling the next iteration (delayed robustification)."""
        return initial_state_noise(self.iteration, self.config.init_policy)

    @single_threaded_blas
    def update(self, samples: Sequence[Any]) -> tuple[LinearGaussianPolicy, IterationReport]:
        """Run one iteration on the N samples of the current controller; see the module docstring."""
        t_start = time.perf_counter()
        states, actions, excluded = split_finite(samples, (self.horizon + 1, self.dx), (self.horizon, self.du))
        if len(states) < self.config.min_valid_samples:
            return self.policy(), self._skipped_report(states, actions, excluded, t_start)
        marks = [time.perf_counter()]
        fit = self._fit(states, actions, marks)
        cost = self.cost.expand(states, actions)
        summary = self._cost_summary(states, actions)
        marks.append(time.perf_counter())
        mean, std = summary[:2]
        base = self._judge(mean, std / np.sqrt(len(states) - 1))  # std over N: the mean's standard error
        predicted, actual = self._adapt_step(cost, fit.marginals)
        result = update_trajectory(cost, fit.dyn, base.controller, self._epsilon(), self.eta, self.config.traj_opt)
        marks.append(time.perf_counter())
        self._advance(_Fit(cost, fit.dyn, base.controller), result.controller, result.eta, states, actions)
        timings = Timings(*np.diff(marks), marks[-1] - t_start)
        report = self._report(len(states), excluded, summary, result, predicted, actual, timings, fit,
                              base.iteration)
        return self.policy(), report

    def _fit(self, states: np.ndarray, actions: np.ndarray, marks: list[float]) -> SelectedFit:
        niw = None
        if self.prior is not None:
            self.prior.update(states, actions)
            niw = self.prior.evaluate(np.swapaxes(transition_tuples(states, actions), 0, 1))
        marks.append(time.perf_counter())
        fit = select_fit(states, actions, niw, self.controller, self.config.dynamics)
        marks.append(time.perf_counter())
        return fit

    def _judge(self, cost_mean: float, cost_se: float) -> _Best:
        """The iterate the next update starts from: the sampled one, unless it is worse than the best."""
        noise = self.initial_state_noise()
        b = self._best
        fresh = b is None or b.noise != noise  # costs at another initial-state noise do not compare
        if not fresh and worse_than_best(cost_mean, cost_se, b.cost_mean, b.cost_se,
                                         self.config.step_size.reject_above_se):
            return b
        current = _Best(self.iteration, cost_mean, cost_se, noise, self.controller)
        if fresh or cost_mean < b.cost_mean:
            self._best = current
        return current

    def _epsilon(self) -> float:
        return kl_budget(self.config.traj_opt.kl_step, self.step_mult, self.horizon)

    def _adapt_step(self, cost: QuadraticCost, marg: Marginals) -> tuple[float | None, float | None]:
        if self._prev is None:
            return None, None
        p = self._prev
        predicted, actual = improvements(p.cost, p.dyn, p.controller, cost, self.controller, marg)
        self.step_mult = adapt_step_mult(self.step_mult, predicted, actual, self.config.step_size)
        return predicted, actual

    def _advance(self, fit: _Fit, controller: LinearGaussianController, eta: float, states: np.ndarray,
                 actions: np.ndarray) -> None:
        self._prev, self.controller, self.eta = fit, controller, eta
        self.x_nominal, self.u_nominal = states[:, :-1].mean(axis=0), actions.mean(axis=0)
        self.iteration += 1
        self.version += 1

    def _cost_summary(self, states: np.ndarray, actions: np.ndarray) -> tuple[float, float, dict[str, float]]:
        if len(states) == 0:
            return float("nan"), float("nan"), {t.name: float("nan") for t in self.cost.terms}
        terms = self.cost.term_totals(states, actions)
        total = sum(terms.values())
        return float(np.mean(total)), float(np.std(total)), {k: float(np.mean(v)) for k, v in terms.items()}

    def _report(self, n_samples, excluded, summary, result, predicted, actual, timings, fit: SelectedFit,
                update_from: int) -> IterationReport:
        mean, std, terms = summary
        return IterationReport(self.iteration - 1, n_samples, excluded, True, mean, std, terms, result.kl,
                               result.epsilon, result.eta, self.step_mult, predicted, actual, result.converged,
                               result.dual_iterations, result.eta_raises, result.kept_previous, timings,
                               fit.model_spread, fit.full_prior_spread, fit.prior_weight, update_from)

    def _skipped_report(self, states, actions, excluded, t_start: float) -> IterationReport:
        mean, std, terms = self._cost_summary(states, actions)
        timings = Timings(0.0, 0.0, 0.0, 0.0, time.perf_counter() - t_start)
        return IterationReport(self.iteration, len(states), excluded, False, mean, std, terms, 0.0,
                               self._epsilon(), self.eta, self.step_mult, None, None, False, 0, 0, False, timings)

    def state_dict(self) -> dict[str, np.ndarray]:
        """The learner's state as numpy arrays only (savez with allow_pickle=False)."""
        c = self.controller
        state = {"iteration": np.array(self.iteration), "version": np.array(self.version),
                 "eta": np.array(self.eta), "step_mult": np.array(self.step_mult),
                 "shape": np.array([self.horizon, self.dx, self.du]),
                 "ctrl_K": c.K, "ctrl_k": c.k, "ctrl_cov": c.cov,
                 "x_nominal": self.x_nominal, "u_nominal": self.u_nominal}
        if self._prev is not None:
            p = self._prev
            state.update({"prev_K": p.controller.K, "prev_k": p.controller.k, "prev_cov": p.controller.cov})
            state.update(dynamics_arrays(p.dyn, "prev_dyn_"))
            state.update(p.cost.arrays("prev_cost_"))
        if self._best is not None:
            b = self._best
            state.update({"best_iteration": np.array(b.iteration), "best_cost_mean": np.array(b.cost_mean),
                          "best_cost_se": np.array(b.cost_se), "best_noise": np.array(b.noise),
                          "best_K": b.controller.K, "best_k": b.controller.k, "best_cov": b.controller.cov})
        if self.prior is not None:
            state.update({f"prior_{k}": v for k, v in self.prior.state_arrays().items()})
        return state

    @classmethod
    def from_state_dict(cls, state: Mapping[str, np.ndarray], config: LearnerConfig,
                        cost: CostFunction) -> TrajectoryLearner:
        """A learner that continues where the one that wrote `state` stopped."""
        T, dx, du = (int(v) for v in state["shape"])
        ctrl = LinearGaussianController.from_covariance(state["ctrl_K"], state["ctrl_k"], state["ctrl_cov"])
        learner = cls(config, cost, T, dx, du, ctrl)
        learner.iteration, learner.version = int(state["iteration"]), int(state["version"])
        learner.eta, learner.step_mult = float(state["eta"]), float(state["step_mult"])
        learner.x_nominal, learner.u_nominal = np.asarray(state["x_nominal"]), np.asarray(state["u_nominal"])
        if "prev_K" in state:
            prev = LinearGaussianController.from_covariance(state["prev_K"], state["prev_k"], state["prev_cov"])
            learner._prev = _Fit(QuadraticCost.from_arrays(state, "prev_cost_"),
                                 dynamics_from_arrays(state, "prev_dyn_"), prev)
        if "best_K" in state:
            best = LinearGaussianController.from_covariance(state["best_K"], state["best_k"], state["best_cov"])
            learner._best = _Best(int(state["best_iteration"]), float(state["best_cost_mean"]),
                                  float(state["best_cost_se"]), float(state["best_noise"]), best)
        if learner.prior is not None:
            learner.prior.load_arrays({k[len("prior_"):]: np.asarray(v) for k, v in state.items()
                                       if k.startswith("prior_")})
        return learner
