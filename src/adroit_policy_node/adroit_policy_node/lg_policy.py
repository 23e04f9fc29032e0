"""Execution of a time-varying linear-Gaussian policy (paper section 5) on the controller side.

mean_t(x) = u_nominal_t + k_t + K_t (x - x_nominal_t), which is u_t = K_t x_t + k_t
when the learner sends zero nominal trajectories; the exploration factor of
step t is the Cholesky factor chol_t of C_t.

`LinearGaussianRunner` runs a `LinearGaussianPolicy` payload, one step per control
period. It is not the learner's `adroit_learner_node.algorithm.lqg.LinearGaussianController`,
the (K, k, Sigma) trajectory distribution the algorithm optimizes and exports as that payload.
"""

from __future__ import annotations

import numpy as np
from adroit_msgs_py.layout import StateLayout
from adroit_msgs_py.payloads import LinearGaussianPolicy

from adroit_policy_node.controller import (
    KIND_LINEAR_GAUSSIAN,
    EpisodeController,
    Observations,
    check_state_dim,
)

KIND = KIND_LINEAR_GAUSSIAN


class LinearGaussianRunner:
    """A `LinearGaussianPolicy` validated against a layout; a `Controller` and its own episode controller."""

    kind = KIND

    def __init__(self, policy: LinearGaussianPolicy, layout: StateLayout):
        check_state_dim(KIND, policy.dx, layout)
        self.policy = policy
        self.version = policy.version
        self.du = policy.du
        self.horizon: int | None = policy.horizon
        self.sensors: dict[str, str] = {}

    def start_episode(self, x0: np.ndarray, obs0: Observations) -> tuple[EpisodeController, dict[str, str]]:
        return self, {}

    def mean(self, t: int, x: np.ndarray, obs: Observations) -> np.ndarray:
        """(du,) mean action at step t (0 <= t < horizon) for x (dx,)."""
        return self.policy.mean_action(t, x)

    def chol(self, t: int) -> np.ndarray:
        return self.policy.chol[t]
