"""KL step size, its adaptation, and which iterate an update starts from (GPS AlgorithmTrajOpt).

Budget: epsilon = kl_step * step_mult * T (kl_step is per time step).

After the samples of controller p_k arrive and dynamics D_k are fitted, the previous
update (base b -> p_k, planned under the fit D_b and cost model c_b of b's iteration) is
judged with the expected costs of the quadratic cost models under linear-Gaussian dynamics
(`lqg.expected_cost`, exact for quadratic costs, GPS's "Laplace" estimate):

    predicted = J(b; D_b, c_b) - J(p_k; D_b, c_b)
    actual    = J(b; D_b, c_b) - J(p_k; D_k, c_k).

The actual improvement is only as good as D_k: `fit_selection` keeps the fits that
reproduce their samples' spread, and the acceptance below judges by the samples alone.
Modeling the improvement as
I(KL) = a KL + b KL^2 with a = predicted / KL and b = (actual - predicted) / KL^2 and
maximising over KL gives the new budget KL* = KL predicted / (2 (predicted - actual)), so

    step_mult *= clip(predicted / (2 max(1e-4, predicted - actual)), 0.1, 5),

then clipped to [min_mult, max_mult].

An update does not have to be kept: `worse_than_best` says when p_k's samples cost more
than the best iterate's by more than the noise of both means (`reject_above_se` standard
errors of their difference); then the next update starts from the best iterate again,
with the step shrunk as above, and no loss compounds.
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

    `prev_ctrl` is the update's base; `cur_marginals` are those of `cur_ctrl`, the
    controller it made, under the current fit D_k (`controller_marginals`).
    """
    before = laplace_cost(prev_cost, prev_dyn, prev_ctrl)
    predicted = before - laplace_cost(prev_cost, prev_dyn, cur_ctrl)
    actual = before - float(np.sum(expected_cost(cur_cost, cur_marginals)))
    return predicted, actual


def worse_than_best(cost_mean: float, cost_se: float, best_mean: float, best_se: float, reject_above_se: float
                    ) -> bool:
    """Whether an iterate's mean sample cost exceeds the best's by more than the noise (module docstring)."""
    if reject_above_se <= 0:
        return False
    return cost_mean - best_mean > reject_above_se * float(np.hypot(cost_se, best_se))


def adapt_step_mult(step_mult: float, predicted: float, actual: float, config: StepSizeConfig) -> float:
    """The next step multiplier (unchanged if adaptation is off)."""
    if not config.adapt:
        return step_mult
    ratio = predicted / (2.0 * max(1e-4, predicted - actual))
    return float(np.clip(step_mult * np.clip(ratio, 0.1, 5.0), config.min_mult, config.max_mult))
