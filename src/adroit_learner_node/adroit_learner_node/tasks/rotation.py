"""In-hand rotation of the tube (paper section 6.2): turn it in place, keep the hand near its start.

The tube rests in the up-facing hand. Variants: ``cw`` (default), ``ccw``,
``cw-ccw`` (clockwise to the target by mid-episode, then back), ``cw-no-wrist``
(the wrist physically locked, as in the paper: both wrist joints fixed in the
model at their start, `ROTATION_LOCKED_JOINTS`, and their valves closed), and ``horizontal-cw``
/ ``horizontal-ccw`` (tilting the tube about the horizontal axis perpendicular
to it). The vertical rotations (``cw``, ``ccw``, ``cw-ccw``) hold the wrist's
flexion closed and start with the wrist deviated against the turn
(`ROTATION_CLOSED_VALVES`, `ROTATION_START_POSES`).

Success: the tube ends within `SUCCESS_ANGLE_DEG` of its target (and, for
``cw-ccw``, is within it at mid-episode too) without being dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from adroit_msgs_py import geometry, layout
from adroit_msgs_py.layout import StateLayout
from adroit_learner_node.algorithm.costs import rotation_cost
from adroit_learner_node.tasks.spec import TaskSpec, check_variant
from adroit_sim_node.scenes import HAND_POSES, hand_pose, scene_config
from adroit_sim_node.settings import SimSettings

VARIANTS = ("cw", "ccw", "cw-ccw", "cw-no-wrist", "horizontal-cw", "horizontal-ccw")
HORIZON = 100
"""T of rotation: 5 s at 20 Hz."""
ROTATION_ANGLE_RAD = math.radians(45.0)
"""How far the rotation tasks turn the tube (docs/learner.md: what the hand can reach)."""
SUCCESS_ANGLE_DEG = 20.0
"""A rotation succeeds when the tube ends within this angle of its target."""
DROP_HEIGHT_M = 0.04
"""The tube counts as dropped when its center ends this far below where it started."""
ROTATION_START_POSE = "cup"
"""The sim's hand pose at the start of rotation, and the cost's joint target q*, unless
`ROTATION_START_POSES` names another for the variant."""
ROTATION_START_POSES = {"cw": "cup-ulnar", "cw-ccw": "cup-ulnar", "ccw": "cup-radial"}
"""Rotations about the vertical start with the wrist deviated against the (first) turn, so
its range lies ahead of it (about 36 degrees instead of 20)."""
ROTATION_CLOSED_VALVES = {
    "cw": layout.WRIST_FLEXION_CYLINDERS, "ccw": layout.WRIST_FLEXION_CYLINDERS,
    "cw-ccw": layout.WRIST_FLEXION_CYLINDERS, "cw-no-wrist": layout.WRIST_CYLINDERS,
}
"""Valves each rotation variant holds closed. About the vertical, the wrist's flexion (WRJ0)
only tilts the palm, and the tube then slides towards the fingers and falls: left free, the
learner drove WRJ0 to its limit and dropped the tube in up to 4 of 5 samples per iteration.
The wrist-locked variant closes both wrist joints' valves too."""
ROTATION_LOCKED_JOINTS = {"cw-no-wrist": layout.WRIST_JOINTS}
"""Joints each rotation variant fixes in the model (the sim's `locked_joints`)."""


def rotation_targets(variant: str, T: int, yaw0: float = 0.0) -> np.ndarray:
    """(T+1, 3) target rotation vectors of the tube over the episode."""
    sign = -1.0 if variant in ("cw", "cw-ccw", "cw-no-wrist", "horizontal-cw") else 1.0
    angle = sign * ROTATION_ANGLE_RAD
    if variant.startswith("horizontal"):
        # Tilt about the horizontal axis perpendicular to the tube (world y for yaw 0).
        axis = np.array([-math.sin(yaw0), math.cos(yaw0), 0.0])
        end = geometry.quat_to_rotvec(geometry.quat_mul(geometry.rotvec_to_quat(axis * angle),
                                                        geometry.rotvec_to_quat([0.0, 0.0, yaw0])))
        return np.tile(end, (T + 1, 1))
    targets = np.tile([0.0, 0.0, yaw0 + angle], (T + 1, 1))
    if variant == "cw-ccw":
        targets[T // 2 + 1:, 2] = yaw0
    return targets


def rotation_figures(targets: np.ndarray, lay: StateLayout, check_mid: bool) -> Callable:
    """Figures of rotation: final angle error (deg), drops and success rate over the samples."""
    T = targets.shape[0] - 1
    axis = geometry.tube_axis

    def figures(states: np.ndarray) -> dict[str, float]:
        rot, pos = states[:, :, lay.slice("obj_rot")], states[:, :, lay.slice("obj_pos")]
        err = geometry.angle_between_deg(axis(rot[:, -1]), axis(targets[-1]))
        dropped = pos[:, -1, 2] < pos[:, 0, 2] - DROP_HEIGHT_M
        ok = (err <= SUCCESS_ANGLE_DEG) & ~dropped
        if check_mid:
            mid = geometry.angle_between_deg(axis(rot[:, T // 2]), axis(targets[T // 2]))
            ok &= mid <= SUCCESS_ANGLE_DEG
        return {"final_object_angle_error_deg": float(err.mean()), "dropped": int(dropped.sum()),
                "success_rate": float(ok.mean())}
    return figures


FINGERS = ("ff", "mf", "rf", "lf", "th")
"""The fingers, as the touch sites name them."""
CONTACT_FORCE_N = 0.1
"""A touch site is in contact when its normal force exceeds this (ten times the sensor noise)."""


def fingers_in_contact(touch: np.ndarray) -> int:
    """How many fingers touch something at some frame of one trial's (T+1, 21) touch forces (N):
    a finger counts when one of its tip, middle or proximal sites exceeds `CONTACT_FORCE_N`."""
    touch = np.asarray(touch, float)
    if touch.ndim != 2 or touch.shape[1] != layout.N_TOUCH:
        raise ValueError(f"touch: expected (T+1, {layout.N_TOUCH}), got {touch.shape}")
    peak = dict(zip(layout.TOUCH_SITE_NAMES, touch.max(axis=0)))
    return sum(any(peak[f"Tch_{f}{part}"] > CONTACT_FORCE_N for part in ("tip", "middle", "proximal"))
               for f in FINGERS)


def wrist_travel(states: np.ndarray, lay: StateLayout) -> float:
    """The farthest either wrist joint moves from its start over one trial's (T+1, dx) states, rad."""
    q = np.asarray(states, float)[:, lay.slice("q")][:, [layout.JOINT_NAMES.index(j) for j in layout.WRIST_JOINTS]]
    return float(np.max(np.abs(q - q[0])))


def rotation_start_pose(variant: str) -> str:
    """The named hand pose a rotation variant starts from (and holds as its q*)."""
    check_variant("rotation", variant, VARIANTS)
    return ROTATION_START_POSES.get(variant, ROTATION_START_POSE)


def rotation(variant: str = "cw", horizon: int = HORIZON) -> TaskSpec:
    """The rotation task `variant`."""
    check_variant("rotation", variant, VARIANTS)
    lay = layout.HAND_OBJECT
    targets = rotation_targets(variant, horizon)
    start_pose = rotation_start_pose(variant)
    q_start = hand_pose(**HAND_POSES[start_pose])
    p_target = np.array(scene_config("rotation").object_pos, dtype=float)
    cost = rotation_cost(lay, q_start, p_target, targets)
    closed = ROTATION_CLOSED_VALVES.get(variant, ())
    return TaskSpec(
        "rotation", variant, SimSettings(scene="rotation", hand_pose=start_pose,
                                         locked_joints=",".join(ROTATION_LOCKED_JOINTS.get(variant, ()))),
        lay, horizon, cost, rotation_figures(targets, lay, variant == "cw-ccw"),
        "final_object_angle_error_deg", closed,
    )
