"""What every task is: the `TaskSpec` a learning run needs, whatever the task.

A task says which scene the sims load, the state layout the controllers assemble,
the cost, the horizon, and its own figures (the final joint error for positioning;
the final object angle error, drops and success for rotation; lift and success for
the pickup).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from adroit_msgs_py.layout import StateLayout
from adroit_learner_node.algorithm.costs import CostFunction
from adroit_sim_node.settings import SimSettings


@dataclass(frozen=True)
class TaskSpec:
    """One task variant.

    Attributes:
        name, variant: e.g. ("rotation", "cw").
        sim: the simulated hand's settings (scene, gravity, start pose, heading): the sim
            node's parameters, or an in-process driver's configuration.
        layout: the state layout the controllers assemble.
        horizon: T, control steps of an episode.
        cost: the task cost.
        figures: computes the task's figures from (N, T+1, dx) states.
        figure_key: the figure that the learning curve plots beside the cost.
        closed_valves: cylinders whose valves the policy keeps closed (mean 0, no noise).
    """

    name: str
    variant: str
    sim: SimSettings
    layout: StateLayout
    horizon: int
    cost: CostFunction
    figures: Callable[[np.ndarray], dict[str, float]]
    figure_key: str
    closed_valves: tuple[str, ...] = field(default=())

    @property
    def title(self) -> str:
        return f"{self.name} ({self.variant})"


def check_variant(task: str, variant: str, variants: tuple[str, ...]) -> None:
    """Raise ValueError naming the known variants if `variant` is not one of them."""
    if variant not in variants:
        raise ValueError(f"{task}: unknown variant {variant!r}; expected one of {list(variants)}")
