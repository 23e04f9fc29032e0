"""KL step size and its adaptation from predicted vs actual improvement (GPS AlgorithmTrajOpt).

Budget: epsilon = kl_step * step_mult * T (kl_step is per time step).

After the samples of controller p_k arrive and dynamics D_k are fitted, the
previous update (p_{k-1} -> p_k, planned under D_{k-1}) is judged with the
expected costs of the quadratic cost models under linear-Gaussian dynamics
(`lqg.expected_cost`, exact for quadratic costs, GPS's "Laplace" estimate):

    predicted = J(p_{k-1}; D_{k-1}, c_{k-1}) - J(p_k; D_{k-1}, c_{k-1})
    actual    = J(p_{k-1}; D_{k-1}, c_{k-1}) - J(p_k; D_k, c_k).

Modeling the improvement as I(KL) = a KL + b KL^2 with a = predicted / KL and
b = (actual - predicted) / KL^2 and maximising over KL gives the new budget
KL* = KL predicted / (2 (predicted - actual)), so

    step_mult *= clip(predicted / (2 max(1e-4, predicted - actual)), 0.1, 5),

then clipped to [min_mult, max_mult].
"""

from __future__ import annotations

import numpy as np

from adroit_learner_node.algorithm.config import StepSizeConfig
from adroit_learner_node.algorithm.costs import QuadraticCost
from adroit_learner_node.algorithm.dynamics import LinearDynamics
from adroit_learner_node.algorithm.lqg import LinearGaussianController, Marginals, controller_marginals, expected_cost


def kl_budget(kl_step: float, step_mult: float, horizon: int) -> float:
    """Total KL budget epsilon over `horizon` steps."""
    return kl_step * step_mult * horizon


def laplace_cost(cost: QuadraticCost, dyn: LinearDynamics, ctrl: LinearGaussianController) -> float:
    """Expected total cost of `ctrl` under `dyn` with the quadratic model `cost`."""
    return float(np.sum(expected_cost(cost, controller_marginals(dyn, ctrl))))


def improvements(prev_cost: QuadraticCost, prev_dyn: LinearDynamics, prev_ctrl: LinearGaussianController,
                 cur_cost: QuadraticCost, cur_ctrl: LinearGaussianController, cur_marginals: Marginals
                 ) -> tuple[float, float]:
    """(predicted, actual) improvement of the last update, as in the module docstring.

    `cur_marginals` are those of `cur_ctrl` under the current fit D_k (`controller_marginals`).
    """
    before = laplace_cost(prev_cost, prev_dyn, prev_ctrl)
    predicted = before - laplace_cost(prev_cost, prev_dyn, cur_ctrl)
    actual = before - float(np.sum(expected_cost(cur_cost, cur_marginals)))
    return predicted, actual


def adapt_step_mult(step_mult: float, predicted: float, actual: float, config: StepSizeConfig) -> float:
    """The next step multiplier (unchanged if adaptation is off)."""
    if not config.adapt:
        return step_mult
    ratio = predicted / (2.0 * max(1e-4, predicted - actual))
    return float(np.clip(step_mult * np.clip(ratio, 0.1, 5.0), config.min_mult, config.max_mult))
