"""Hand positioning (paper section 6.1): from the zero pose to a target pose.

Variants: ``assisted`` (palm down: finger flexion helped by gravity, the default)
and ``against`` (palm up), each with the target poses of `POSITIONING_TARGETS`
(``curl`` the default, ``point``). Cost: ||q - q*||^2 + 0.001 ||u||^2, final
10 ||q - q*||^2. Figure: the final joint error, mean over samples and joints. Success: a
sample whose final joint error, mean over its joints, is within `SUCCESS_JOINT_ERROR_RAD`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from adroit_msgs_py import layout
from adroit_msgs_py.layout import StateLayout
from adroit_learner_node.algorithm.costs import positioning_cost
from adroit_learner_node.tasks.spec import TaskSpec, check_variant
from adroit_sim_node.scenes import hand_pose
from adroit_sim_node.settings import SimSettings

VARIANTS = ("assisted", "against")
HORIZON = 50
"""T of positioning: 2.5 s at 20 Hz."""
SUCCESS_JOINT_ERROR_RAD = 0.05
"""A positioning succeeds when its final joint error, mean over the joints, is within this (about 3 deg)."""


def _fingers(j2: float, j1: float, fingers=("FF", "MF", "RF", "LF")) -> dict[str, float]:
    return {f"{f}J{n}": v for f in fingers for n, v in ((2, j2), (1, j1))}


POSITIONING_TARGETS: dict[str, np.ndarray] = {
    "curl": hand_pose(**_fingers(0.9, 0.7), THJ3=0.6, THJ4=0.4),
    "point": hand_pose(**_fingers(1.1, 0.9, ("MF", "RF", "LF")), FFJ2=0.1, THJ3=0.9, THJ4=0.6, WRJ0=0.2),
}
"""Target poses (rad) of the positioning task: reachable from the zero pose within the horizon."""


def final_joint_error(q_target: np.ndarray, lay: StateLayout) -> Callable[[np.ndarray], dict[str, float]]:
    """Figures of positioning: mean over samples and joints of |q_T - q*| (rad), and the success rate."""
    def figures(states: np.ndarray) -> dict[str, float]:
        err = np.abs(states[:, -1, lay.slice("q")] - q_target)
        return {"final_joint_error_rad": float(err.mean()),
                "success_rate": float(np.mean(err.mean(axis=1) <= SUCCESS_JOINT_ERROR_RAD))}
    return figures


def positioning(variant: str = "assisted", target: str = "curl", horizon: int = HORIZON) -> TaskSpec:
    """Hand positioning from the zero pose to the target pose `target`."""
    check_variant("positioning", variant, VARIANTS)
    if target not in POSITIONING_TARGETS:
        raise ValueError(f"target: expected one of {sorted(POSITIONING_TARGETS)}, got {target!r}")
    q_target = POSITIONING_TARGETS[target]
    lay = layout.HAND
    return TaskSpec(
        "positioning", variant,
        SimSettings(scene="positioning", gravity=variant, hand_pose="zero"),
        lay, horizon, positioning_cost(lay, q_target), final_joint_error(q_target, lay),
        "final_joint_error_rad",
    )
