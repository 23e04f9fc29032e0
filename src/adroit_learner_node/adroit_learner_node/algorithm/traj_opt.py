"""The KL-constrained trajectory update (paper section 5.2; GPS TrajOptLQRPython).

Problem: min_p E_p[sum_t l] s.t. KL(p(tau) || p_hat(tau)) <= epsilon, where p_hat is
the previous controller under the same dynamics and initial state. For a dual
variable eta the Lagrangian's minimiser is the maximum-entropy LQG solution for
the cost l/eta - log p_hat(u|x); with
-log p_hat(u|x) = 1/2 z^T M z + z^T v + const,

    M = [[K^T P K, -K^T P], [-P K, P]],   v = [K^T P k; -P k],   P = C_hat^{-1},

the backward pass runs on C_t/eta + M_t, c_t/eta + v_t (terminal: C_T/eta).

It runs in the coordinates of the previous controller's deviation, y = [x; w] with
u = K_hat x + k_hat + w (`DualProblem`): there -log p_hat(u|x) = 1/2 w^T P w has no
x terms, the dynamics become x' = F S y + (F o + f) with S = [[I, 0], [K_hat, I]],
o = [0; k_hat], and the cost 1/2 y^T S^T C S y + y^T S^T (C o + c). The solution is the
same controller (K = K_hat + K_w, k = k_hat + k_w, cov = Q_ww^{-1}), but computed
without the cancellation the absolute coordinates suffer: there, with the teleop's
gains (|K_hat| ~ 1e2) and a small exploration noise (P ~ 1e5), Q_xx and
Q_xu Q_uu^{-1} Q_ux are both ~K_hat^T P K_hat ~ 1e9 while their difference, the
value function, is the cost-to-go over eta; at the large eta a small KL budget needs,
the value is lost in their rounding error, which the fitted dynamics then amplify
backwards until Q_uu is indefinite at every eta (measured on the pickup: every update
kept the previous controller).

KL: since both trajectory distributions share dynamics and p(x_0),
KL(p || p_hat) = sum_t E_{x_t ~ p}[KL(p(u|x_t) || p_hat(u|x_t))], and for Gaussians
with dK = K - K_hat, dk = k - k_hat, x_t ~ N(mu_t, S_t):

    2 KL_t = tr(P C) - du + log det C_hat - log det C
             + (dK mu_t + dk)^T P (dK mu_t + dk) + tr(dK^T P dK S_t)      (exact, >= 0).

Dual search: KL decreases monotonically in eta. eta lives in [min_eta, max_eta];
each evaluation that overshoots the budget raises the lower bound, each that
undershoots lowers the upper one. The next eta is a secant step in (log eta,
log KL) once both sides are measured, kept inside the middle 80 % of the log
bracket; before that the extrapolation eta sqrt(KL/epsilon) (KL ~ 1/eta^2 for large
eta) capped at 10x / 0.1x, as GPS's geometric steps. Converged when
|KL - epsilon| < tol epsilon, or KL < epsilon at the smallest admissible eta.

Guards: a Q_uu that is not PD, or a new covariance whose Cholesky fails, raises
eta by delta, 2 delta, 4 delta, ... (delta = max(eta_raise, eta / 10)) and that eta
becomes the search's lower bound; nothing is factorised unchecked. If no eta up to
max_eta is PD (seen with fitted dynamics whose state transition amplifies by ~20x
per step: at large eta, V = Q_xx - Q_xu Q_uu^-1 Q_ux is a cancellation of large
terms, and its rounding error grows by that factor squared per step backwards),
the update keeps the previous controller (KL 0, ``kept_previous``) rather than
fail the run; the next iteration's samples give a new fit.

A search that ends (iterations spent, or the bracket closed at max_eta) without a
controller within (1 + tol) epsilon keeps the previous controller by default
(``over_budget: keep``, ``kept_previous``); ``over_budget: nearest`` returns the trial
nearest the budget instead, whatever its KL. Such searches happen when the fitted
dynamics are unstable in closed loop under the previous controller: the predicted
state covariance then grows by orders of magnitude over the horizon, every KL is
inflated by it, and even eta = max_eta leaves the KL far over the budget (measured on
the pickup's local policies: up to 1450 against 1.2; docs/learner.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adroit_learner_node.algorithm.config import TrajOptConfig
from adroit_learner_node.algorithm.costs import QuadraticCost
from adroit_learner_node.algorithm.dynamics import LinearDynamics
from adroit_learner_node.algorithm.threads import single_threaded_blas
from adroit_learner_node.algorithm.lqg import (LinearGaussianController, Marginals, NotPositiveDefinite,
                                               backward, controller_marginals)


def kl_per_step(marg: Marginals, new: LinearGaussianController, prev: LinearGaussianController) -> np.ndarray:
    """(T,) expected KL of the action conditionals, new vs prev, under the new marginals."""
    dx = new.dx
    dK, dk = new.K - prev.K, new.k - prev.k
    mean_shift = np.einsum("tij,tj->ti", dK, marg.mu[:, :dx]) + dk
    P = prev.precision
    quad = np.einsum("ti,tij,tj->t", mean_shift, P, mean_shift)
    quad += np.einsum("tij,tij->t", dK @ marg.sigma[:, :dx, :dx], P @ dK)
    trace = np.einsum("tij,tji->t", P, new.cov)
    return 0.5 * (trace - new.du + prev.logdet() - new.logdet() + quad)


@dataclass(frozen=True)
class Trial:
    """One evaluation of the dual: the controller at eta, its marginals and KL."""

    eta: float
    controller: LinearGaussianController
    marginals: Marginals
    kl: float
    raised: bool


@dataclass(frozen=True)
class TrajOptResult:
    """The update's outcome.

    Attributes:
        controller: the new controller.
        eta: its dual variable (warm start of the next update).
        kl: its KL from the previous controller; epsilon: the budget.
        converged: whether |KL - epsilon| < tol epsilon (or KL < epsilon at the smallest eta).
        dual_iterations: backward/forward passes of the search.
        eta_raises: how often a non-PD Q_uu raised eta.
        kept_previous: no eta up to max_eta was PD (`NoFeasibleEta`), or only
            controllers over the budget were: `controller` is the previous one.
    """

    controller: LinearGaussianController
    eta: float
    kl: float
    epsilon: float
    converged: bool
    dual_iterations: int
    eta_raises: int
    kept_previous: bool = False


class NoFeasibleEta(ArithmeticError):
    """No eta up to max_eta makes Q_uu (and the new covariance) positive definite."""


class DualProblem:
    """Evaluates the KL-augmented LQG solution for a given eta."""

    def __init__(self, cost: QuadraticCost, dyn: LinearDynamics, prev: LinearGaussianController,
                 config: TrajOptConfig) -> None:
        self.cost, self.dyn, self.prev, self.config = cost, dyn, prev, config
        self.raises = 0
        # Everything independent of eta, in the deviation coordinates y = [x; w] (module docstring).
        T, du, dx = prev.K.shape
        S = np.broadcast_to(np.eye(dx + du), (T, dx + du, dx + du)).copy()
        S[:, dx:, :dx] = prev.K
        o = np.zeros((T, dx + du))
        o[:, dx:] = prev.k
        St = np.swapaxes(S, 1, 2)
        self.Cyy = St @ cost.Czz @ S
        self.cy = np.einsum("tij,tj->ti", St, np.einsum("tij,tj->ti", cost.Czz, o) + cost.cz)
        self.policy_term = np.zeros_like(self.Cyy)
        self.policy_term[:, dx:, dx:] = prev.precision
        self.dyn_y = LinearDynamics(dyn.F @ S, dyn.f + np.einsum("tij,tj->ti", dyn.F, o), dyn.cov,
                                    dyn.x0_mean, dyn.x0_cov)

    def solve(self, eta: float) -> LinearGaussianController:
        """The controller at exactly `eta`; raises `NotPositiveDefinite`."""
        c = self.cost
        bw = backward(self.Cyy / eta + self.policy_term, self.cy / eta, c.Cxx_final / eta, c.cx_final / eta,
                      self.dyn_y)
        return LinearGaussianController.from_covariance(self.prev.K + bw.K, self.prev.k + bw.k, bw.cov)

    def trial(self, eta: float) -> Trial:
        """The controller at the smallest eta >= `eta` that is PD, with its marginals and KL."""
        base, delta, raised = eta, max(self.config.eta_raise, eta / 10.0), False
        while True:
            try:
                ctrl = self.solve(eta)
                break
            except NotPositiveDefinite:
                eta, delta, raised = base + delta, 2.0 * delta, True
                self.raises += 1
                if eta > self.config.max_eta:
                    raise NoFeasibleEta(f"Q_uu not positive definite up to eta={self.config.max_eta:g}: the fitted "
                                        "dynamics or the cost are ill-conditioned") from None
        marg = controller_marginals(self.dyn, ctrl)
        return Trial(eta, ctrl, marg, float(np.sum(kl_per_step(marg, ctrl, self.prev))), raised)


@dataclass
class Bracket:
    """Known bounds on eta: KL(lo) > epsilon (or lo infeasible), KL(hi) < epsilon."""

    lo: float
    hi: float
    kl_lo: float | None = None
    kl_hi: float | None = None

    def admit(self, trial: Trial) -> None:
        """A raised eta proves every smaller eta non-PD: it becomes the lower bound."""
        if trial.raised:
            self.lo = max(self.lo, trial.eta)

    def record(self, trial: Trial, epsilon: float) -> None:
        """Move the bound on the trial's side of the budget to it."""
        if trial.kl > epsilon:
            self.lo, self.kl_lo = trial.eta, trial.kl
        else:
            self.hi, self.kl_hi = trial.eta, trial.kl

    def next_eta(self, trial: Trial, epsilon: float) -> float:
        """The next eta to evaluate, strictly inside the bracket."""
        llo, lhi = math.log(self.lo), math.log(self.hi)
        if self.kl_lo is not None and self.kl_hi is not None:
            frac = (math.log(self.kl_lo) - math.log(epsilon)) / (math.log(self.kl_lo) - math.log(self.kl_hi))
        else:
            step = 0.5 * math.log(max(trial.kl, 1e-300) / epsilon)       # eta ~ sqrt(KL)
            guess = math.log(trial.eta) + float(np.clip(step, -math.log(10.0), math.log(10.0)))
            frac = (guess - llo) / (lhi - llo)
        return math.exp(llo + float(np.clip(frac, 0.1, 0.9)) * (lhi - llo))


@single_threaded_blas
def update_trajectory(cost: QuadraticCost, dyn: LinearDynamics, prev: LinearGaussianController,
                      epsilon: float, eta0: float, config: TrajOptConfig) -> TrajOptResult:
    """Solve the KL-constrained problem by a bracketed search on eta.

    Args:
        cost: averaged cost model.
        dyn: fitted dynamics.
        prev: the controller that generated the samples (p_hat).
        epsilon: KL budget (total over the horizon).
        eta0: starting eta (the previous iteration's).
        config: bracket, tolerance, iteration bound.
    """
    problem = DualProblem(cost, dyn, prev, config)
    bracket = Bracket(config.min_eta, config.max_eta)
    eta, best = float(np.clip(eta0, config.min_eta, config.max_eta)), None
    for iteration in range(1, config.max_dual_iterations + 1):
        try:
            trial = problem.trial(eta)
        except NoFeasibleEta:
            return _unfinished(best, prev, eta0, epsilon, iteration, problem.raises, config, keep=True)
        best = _better(best, trial, epsilon)
        bracket.admit(trial)
        if _converged(trial, bracket, epsilon, config.kl_tolerance):
            return _result(trial, epsilon, True, iteration, problem.raises)
        bracket.record(trial, epsilon)
        if bracket.hi <= bracket.lo * (1.0 + 1e-9):
            break
        eta = bracket.next_eta(trial, epsilon)
    return _unfinished(best, prev, eta0, epsilon, iteration, problem.raises, config,
                       keep=config.over_budget == "keep")


def _unfinished(best: Trial | None, prev: LinearGaussianController, eta0: float, epsilon: float,
                iterations: int, raises: int, config: TrajOptConfig, keep: bool) -> TrajOptResult:
    """The result of a search that did not converge: its best trial, unless there is none, or
    `keep` is set and that trial is over the budget; then the previous controller (KL 0)."""
    if best is not None and (not keep or best.kl <= (1.0 + config.kl_tolerance) * epsilon):
        return _result(best, epsilon, False, iterations, raises)
    return TrajOptResult(prev, eta0, 0.0, epsilon, False, iterations, raises, kept_previous=True)


def _converged(trial: Trial, bracket: Bracket, epsilon: float, tol: float) -> bool:
    at_lower_bound = trial.kl < epsilon and trial.eta <= bracket.lo * (1.0 + 1e-9)
    return abs(trial.kl - epsilon) < tol * epsilon or at_lower_bound


def _better(best: Trial | None, trial: Trial, epsilon: float) -> Trial:
    """Prefer trials within the budget, then the one whose KL is nearest to it."""
    if best is None:
        return trial
    key = lambda t: (t.kl > epsilon, abs(t.kl - epsilon))     # noqa: E731
    return trial if key(trial) < key(best) else best


def _result(trial: Trial, epsilon: float, converged: bool, iterations: int, raises: int) -> TrajOptResult:
    return TrajOptResult(trial.controller, trial.eta, trial.kl, epsilon, converged, iterations, raises)
