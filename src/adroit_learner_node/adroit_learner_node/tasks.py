"""The tasks of the paper's sections 6 and 7: scene, state layout, cost, horizon and figures.

A `TaskSpec` says everything the learner needs to run a task on the graph:
which scene the sims must load (their read-only ``scene`` parameter and the
positioning gravity), the state layout the controllers assemble, the cost, the
horizon, and the task's own figures (the final joint error for positioning; the
final object angle error, drops and success for rotation).

Variants (paper tables 1 and 2):

* positioning: ``assisted`` (palm down: finger flexion helped by gravity, the
  default) and ``against`` (palm up), each with the target poses of
  `POSITIONING_TARGETS` (``curl`` the default, ``point``), from the zero pose.
* rotation of the tube resting in the up-facing hand: ``cw`` (default), ``ccw``,
  ``cw-ccw`` (clockwise to the target by mid-episode, then back), ``cw-no-wrist``
  (the wrist's four valves held closed, so its pressures and posture hold: the
  pneumatic analogue of the paper's physically locked wrist), and
  ``horizontal-cw`` / ``horizontal-ccw`` (tilting the tube about the horizontal
  axis perpendicular to it). The vertical rotations (``cw``, ``ccw``, ``cw-ccw``)
  hold the wrist's flexion closed and start with the wrist deviated against the
  turn (`ROTATION_CLOSED_VALVES`, `ROTATION_START_POSES`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adroit_msgs_py import geometry, layout, names
from adroit_msgs_py.layout import COUPLED_JOINTS, JOINT_LIMITS, JOINT_NAMES, StateLayout
from adroit_learner_node.algorithm.config import LearnerConfig, load_config
from adroit_learner_node.algorithm.costs import CostFunction, positioning_cost, rotation_cost
from adroit_sim_node.scenes import DIP_PIP_RATIO


ROTATION_ANGLE_RAD = math.radians(45.0)
"""How far the rotation tasks turn the tube (docs/rotation.md: what the hand can reach)."""
SUCCESS_ANGLE_DEG = 20.0
"""A rotation succeeds when the tube ends within this angle of its target (issue target)."""
DROP_HEIGHT_M = 0.04
"""The tube counts as dropped when its centre ends this far below where it started."""
ROTATION_START_POSE = "cup"
"""The sim's hand pose at the start of rotation, and the cost's joint target q*, unless
`ROTATION_START_POSES` names another for the variant."""
ROTATION_START_POSES = {"cw": "cup-ulnar", "cw-ccw": "cup-ulnar", "ccw": "cup-radial"}
"""Rotations about the vertical start with the wrist deviated against the (first) turn, so
its range lies ahead of it (docs/rotation.md: about 36 degrees instead of 20)."""
ROTATION_CLOSED_VALVES = {
    "cw": layout.WRIST_FLEXION_CYLINDERS, "ccw": layout.WRIST_FLEXION_CYLINDERS,
    "cw-ccw": layout.WRIST_FLEXION_CYLINDERS, "cw-no-wrist": layout.WRIST_CYLINDERS,
}
"""Valves each rotation variant holds closed. About the vertical, the wrist's flexion (WRJ0)
only tilts the palm, and the tube then slides towards the fingers and falls: left free, the
learner drove WRJ0 to its limit and dropped the tube in up to 4 of 5 samples per iteration
(docs/rotation.md). The wrist-locked variant closes both wrist joints, as in the paper."""


def hand_pose(**angles: float) -> np.ndarray:
    """(24,) joint angles with the named ones set, DIPs following their PIPs, within limits."""
    q = np.zeros(len(JOINT_NAMES))
    for name, value in angles.items():
        q[JOINT_NAMES.index(name)] = value
    for dip, pip in COUPLED_JOINTS.items():
        q[JOINT_NAMES.index(dip)] = DIP_PIP_RATIO * q[JOINT_NAMES.index(pip)]
    lo, hi = np.array([JOINT_LIMITS[j] for j in JOINT_NAMES]).T
    return np.clip(q, lo, hi)


def _fingers(j2: float, j1: float, fingers=("FF", "MF", "RF", "LF")) -> dict[str, float]:
    return {f"{f}J{n}": v for f in fingers for n, v in ((2, j2), (1, j1))}


POSITIONING_TARGETS: dict[str, np.ndarray] = {
    "curl": hand_pose(**_fingers(0.9, 0.7), THJ3=0.6, THJ4=0.4),
    "point": hand_pose(**_fingers(1.1, 0.9, ("MF", "RF", "LF")), FFJ2=0.1, THJ3=0.9, THJ4=0.6, WRJ0=0.2),
}
"""Target poses (rad) of the positioning task: reachable from the zero pose within the horizon."""

POSITIONING_VARIANTS = ("assisted", "against")
ROTATION_VARIANTS = ("cw", "ccw", "cw-ccw", "cw-no-wrist", "horizontal-cw", "horizontal-ccw")
PICKUP_VARIANTS = ("demo", "scratch")
TASKS = {"positioning": POSITIONING_VARIANTS, "rotation": ROTATION_VARIANTS, "pickup": PICKUP_VARIANTS}


@dataclass(frozen=True)
class TaskSpec:
    """One task variant.

    Attributes:
        name, variant: e.g. ("rotation", "cw").
        sim_params: the sims' launch parameters (``scene`` and its read-only companions).
        layout: the state layout the controllers assemble.
        horizon: T, control steps of an episode.
        cost: the task cost.
        figures: computes the task's figures from (N, T+1, dx) states.
        figure_key: the figure that the learning curve plots beside the cost.
        closed_valves: cylinders whose valves the policy keeps closed (mean 0, no noise).
    """

    name: str
    variant: str
    sim_params: dict[str, object]
    layout: StateLayout
    horizon: int
    cost: CostFunction
    figures: Callable[[np.ndarray], dict[str, float]]
    figure_key: str
    closed_valves: tuple[str, ...] = field(default=())

    @property
    def title(self) -> str:
        return f"{self.name} ({self.variant})"


def final_joint_error(q_target: np.ndarray, lay: StateLayout) -> Callable[[np.ndarray], dict[str, float]]:
    """Figures of positioning: mean over samples and joints of |q_T - q*| (rad)."""
    def figures(states: np.ndarray) -> dict[str, float]:
        err = np.abs(states[:, -1, lay.slice("q")] - q_target)
        return {"final_joint_error_rad": float(err.mean())}
    return figures


def positioning(variant: str = "assisted", target: str = "curl", horizon: int = 50) -> TaskSpec:
    """Hand positioning (paper section 6.1) from the zero pose to a target pose."""
    _check("positioning", variant, POSITIONING_VARIANTS)
    if target not in POSITIONING_TARGETS:
        raise ValueError(f"target: expected one of {sorted(POSITIONING_TARGETS)}, got {target!r}")
    q_target = POSITIONING_TARGETS[target]
    lay = layout.HAND
    return TaskSpec(
        "positioning", variant,
        {names.PARAM_SCENE: "positioning", names.PARAM_GRAVITY: variant, names.PARAM_INITIAL_POSE: "zero"},
        lay, horizon, positioning_cost(lay, q_target), final_joint_error(q_target, lay),
        "final_joint_error_rad",
    )


def tube_axis(rotvec: np.ndarray) -> np.ndarray:
    """(..., 3) unit direction of the tube's axis (its body x) for (..., 3) rotation vectors."""
    flat = np.reshape(rotvec, (-1, 3))
    axes = []
    for r in flat:
        w, x, y, z = geometry.rotvec_to_quat(r)
        axes.append([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    return np.reshape(np.array(axes), np.shape(rotvec))


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between (..., 3) unit vectors."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def rotation_targets(variant: str, T: int, yaw0: float = 0.0) -> np.ndarray:
    """(T+1, 3) target rotation vectors of the tube over the episode."""
    sign = -1.0 if variant in ("cw", "cw-ccw", "cw-no-wrist", "horizontal-cw") else 1.0
    angle = sign * ROTATION_ANGLE_RAD
    if variant.startswith("horizontal"):
        # Tilt about the horizontal axis perpendicular to the tube (world y for yaw 0).
        axis = np.array([-math.sin(yaw0), math.cos(yaw0), 0.0])
        end = geometry.quat_to_rotvec(_qmul(geometry.rotvec_to_quat(axis * angle),
                                            geometry.rotvec_to_quat([0.0, 0.0, yaw0])))
        return np.tile(end, (T + 1, 1))
    targets = np.tile([0.0, 0.0, yaw0 + angle], (T + 1, 1))
    if variant == "cw-ccw":
        targets[T // 2 + 1:, 2] = yaw0
    return targets


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def rotation_figures(targets: np.ndarray, lay: StateLayout, check_mid: bool) -> Callable:
    """Figures of rotation: final angle error (deg), drops and success rate over the samples."""
    T = targets.shape[0] - 1

    def figures(states: np.ndarray) -> dict[str, float]:
        rot, pos = states[:, :, lay.slice("obj_rot")], states[:, :, lay.slice("obj_pos")]
        err = angle_between_deg(tube_axis(rot[:, -1]), tube_axis(targets[-1]))
        dropped = pos[:, -1, 2] < pos[:, 0, 2] - DROP_HEIGHT_M
        ok = (err <= SUCCESS_ANGLE_DEG) & ~dropped
        if check_mid:
            mid = angle_between_deg(tube_axis(rot[:, T // 2]), tube_axis(targets[T // 2]))
            ok &= mid <= SUCCESS_ANGLE_DEG
        return {"final_object_angle_error_deg": float(err.mean()), "dropped": int(dropped.sum()),
                "success_rate": float(ok.mean())}
    return figures


def rotation_start_pose(variant: str) -> str:
    """The named hand pose a rotation variant starts from (and holds as its q*)."""
    _check("rotation", variant, ROTATION_VARIANTS)
    return ROTATION_START_POSES.get(variant, ROTATION_START_POSE)


def rotation(variant: str = "cw", horizon: int = 100) -> TaskSpec:
    """In-hand rotation of the tube (paper section 6.2): turn it in place, keep the hand near its start."""
    from adroit_sim_node.scenes import HAND_POSES, scene_config

    _check("rotation", variant, ROTATION_VARIANTS)
    lay = layout.HAND_OBJECT
    targets = rotation_targets(variant, horizon)
    start_pose = rotation_start_pose(variant)
    q_start = hand_pose(**HAND_POSES[start_pose])
    p_target = np.array(scene_config("rotation").object_pos, dtype=float)
    cost = rotation_cost(lay, q_start, p_target, targets)
    closed = ROTATION_CLOSED_VALVES.get(variant, ())
    return TaskSpec(
        "rotation", variant, {names.PARAM_SCENE: "rotation", names.PARAM_INITIAL_POSE: start_pose},
        lay, horizon, cost, rotation_figures(targets, lay, variant == "cw-ccw"),
        "final_object_angle_error_deg", closed,
    )


def pickup(variant: str = "demo", demo=None, horizon: int | None = None) -> TaskSpec:
    """Tube pickup (paper section 7): from a demonstration (shaping cost) or from scratch.

    Args:
        variant: "demo" (||q - q_hat_t||^2 + 0.1||u||^2 + 50 (z - 0.12)^2) or "scratch"
            (the paper's from-scratch cost, `pickup_scratch_cost`).
        demo: a `DemoTrajectory` or a recording path; required for "demo", and for
            "scratch" it sets the tube heading and horizon if given.
        horizon: T (default: the demonstration's, else `PICKUP_HORIZON`).
    """
    from adroit_learner_node import pickup as rule
    from adroit_learner_node.algorithm.costs import pickup_demo_cost, pickup_scratch_cost
    from adroit_learner_node.demo.operator import pickup_sim_params

    _check("pickup", variant, PICKUP_VARIANTS)
    if isinstance(demo, (str, bytes)) or hasattr(demo, "__fspath__"):
        from adroit_learner_node.demo.replay import load_demo

        demo = load_demo(demo)
    if variant == "demo" and demo is None:
        raise ValueError("pickup demo: a demonstration is required (adroit learn pickup --demo FILE)")
    lay = layout.HAND_OBJECT
    T = horizon or (demo.T if demo is not None else rule.PICKUP_HORIZON)
    yaw = demo.object_yaw_rad if demo is not None else 0.0
    if variant == "demo":
        cost = pickup_demo_cost(lay, demo.trimmed(T).q_hat)
    else:
        cost = pickup_scratch_cost(lay, rule.GRASP_POSE, rule.LIFT_TARGET_POS, np.zeros(3))
    return TaskSpec("pickup", variant, pickup_sim_params(yaw), lay, T, cost, rule.pickup_figures(lay),
                    "lift_height_m")


def _check(task: str, variant: str, variants: tuple[str, ...]) -> None:
    if variant not in variants:
        raise ValueError(f"{task}: unknown variant {variant!r}; expected one of {list(variants)}")


TASK_CONFIG_DIR = Path(__file__).parent / "config"
"""Per-task learner configurations shipped with the package (``<task>.yaml``)."""


def task_config(name: str) -> LearnerConfig:
    """The learner configuration tuned for task `name` (``TASK_CONFIG_DIR/<name>.yaml``), else the defaults.

    An explicit ``--config`` replaces it entirely; docs/rotation.md says why rotation needs its own.
    """
    path = TASK_CONFIG_DIR / f"{name}.yaml"
    return load_config(path) if path.is_file() else LearnerConfig()


def make_task(name: str, variant: str | None = None, **options) -> TaskSpec:
    """The task `name` in `variant` (its default when None)."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted(TASKS)}")
    builder = {"positioning": positioning, "rotation": rotation, "pickup": pickup}[name]
    return builder(variant or TASKS[name][0], **options)
