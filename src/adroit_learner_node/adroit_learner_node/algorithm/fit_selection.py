"""The prior's weight in a dynamics fit, chosen from the samples (paper section 5.2's prior).

A fit is trusted when it reproduces what its samples show of the closed loop: under the
controller that produced them, the fit's predicted state spread must be within
`max_model_spread` of the samples' (`lqg.model_spread`). A fit that is unstable in closed
loop predicts spreads orders of magnitude wider, its KL is inflated as much, and the update
built on it is not what it claims.

Why a fixed prior strength fails in contact: the NIW posterior adds the prior's covariance,
n0 Sigma_prior, to the samples' N S. The prior covers the pool's whole motion while the
samples of a controller with small noise span a tiny neighbourhood, so n0 Sigma_prior
dominates N S in every direction and the slopes are the prior's, also in the directions the
samples measure. Lowering the weight w (Phi, m and n0 all times w) hands those directions
to the data and leaves the prior the directions the samples do not excite.

The weights tried are 1, 10^-1/2, 10^-1, ... down to `min_prior_weight`; the first (the
strongest prior) within the bound is kept, or, if none is, the one of lowest spread.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from adroit_learner_node.algorithm.config import DynamicsConfig
from adroit_learner_node.algorithm.dynamics import LinearDynamics, fit_dynamics
from adroit_learner_node.algorithm.gmm_prior import NIWPrior
from adroit_learner_node.algorithm.lqg import LinearGaussianController, Marginals, controller_marginals, model_spread


@dataclass(frozen=True)
class SelectedFit:
    """A fit and why it was chosen.

    Attributes:
        dyn: the dynamics.
        prior_weight: the prior's weight in it (1: the configured strength; None: no prior).
        model_spread: its spread under the sampling controller.
        full_prior_spread: the spread with the prior at full weight (the fixed-strength fit).
        marginals: the sampling controller's state-action marginals under `dyn`.
    """

    dyn: LinearDynamics
    prior_weight: float | None
    model_spread: float
    full_prior_spread: float
    marginals: Marginals


def prior_weights(min_weight: float) -> list[float]:
    """1, 10^-1/2, 10^-1, ... while >= `min_weight`."""
    n = int(np.floor(-2 * np.log10(min_weight) + 1e-9)) + 1
    return [10.0 ** (-i / 2) for i in range(n)]


def weighted(prior: NIWPrior, weight: float) -> NIWPrior:
    """`prior` counting `weight` times as many pseudo-samples (same mean and covariance)."""
    return NIWPrior(prior.mu0, weight * prior.Phi, weight * prior.m, weight * prior.n0)


def select_fit(states: np.ndarray, actions: np.ndarray, prior: NIWPrior | None,
               controller: LinearGaussianController, config: DynamicsConfig) -> SelectedFit:
    """The fit of (N, T+1, dx) states and (N, T, du) actions that `controller` produced, with
    the strongest prior weight that reproduces their spread (see the module docstring)."""
    def fit(weight: float | None) -> SelectedFit:
        niw = None if weight is None else weighted(prior, weight)
        dyn = fit_dynamics(states, actions, niw, config.regularization, config.initial_state_var_floor)
        marg = controller_marginals(dyn, controller)
        spread = model_spread(marg, states, config.initial_state_var_floor)
        return SelectedFit(dyn, weight, spread, spread, marg)

    if prior is None:
        return fit(None)
    full = best = fit(1.0)
    if config.max_model_spread > 0:
        for weight in prior_weights(config.min_prior_weight)[1:]:
            if best.model_spread <= config.max_model_spread:
                break
            candidate = fit(weight)
            if candidate.model_spread < best.model_spread:
                best = candidate
    return replace(best, full_prior_spread=full.model_spread)
