"""In-hand rotation (paper section 6.2): turn the object in the hand, keep the hand near its start.

The object (`scenes.OBJECTS`, the tube by default) lies across the curled fingers of the
up-facing hand (the scene's ``hook`` pose). Variants: ``cw`` (default), ``ccw``, ``cw-ccw``
(clockwise to the target by mid-episode, then back), ``cw-no-wrist`` (the wrist physically
locked, as in the paper: both wrist joints fixed in the model at their start,
`ROTATION_LOCKED_JOINTS`, and their valves closed), about the hand's vertical (the palm's
normal), and ``horizontal-cw`` / ``horizontal-ccw`` about its horizontal (in the palm's plane,
perpendicular to the object); `hand_axes`. The vertical rotations hold the wrist's flexion
closed (`ROTATION_CLOSED_VALVES`).

Success: the object's axis ends within `SUCCESS_ANGLE_DEG` of its target (and, for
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
from adroit_sim_node.scenes import DEFAULT_OBJECT, HAND_POSES, ROTATION_MOUNT, hand_pose, scene_config
from adroit_sim_node.settings import SimSettings

VARIANTS = ("cw", "ccw", "cw-ccw", "cw-no-wrist", "horizontal-cw", "horizontal-ccw")
HORIZON = 100
"""T of rotation: 5 s at 20 Hz."""
ROTATION_ANGLE_RAD = math.radians(45.0)
"""How far the rotation tasks turn the object (docs/learner.md, "Rotation")."""
SUCCESS_ANGLE_DEG = 20.0
"""A rotation succeeds when the object's axis ends within this angle of its target's."""
DROP_HEIGHT_M = 0.04
"""The tube counts as dropped when its center ends this far below where it started."""
ROTATION_START_POSE = "hook"
"""The sim's hand pose at the start of rotation, and the cost's joint target q*."""
ROTATION_CLOSED_VALVES = {
    "cw": layout.WRIST_FLEXION_CYLINDERS, "ccw": layout.WRIST_FLEXION_CYLINDERS,
    "cw-ccw": layout.WRIST_FLEXION_CYLINDERS, "cw-no-wrist": layout.WRIST_CYLINDERS,
}
"""Valves each rotation variant holds closed. About the vertical, the wrist's flexion (WRJ0)
only tilts the palm, and the object then slides off the fingers. The wrist-locked variant
closes both wrist joints' valves too."""
ROTATION_LOCKED_JOINTS = {"cw-no-wrist": layout.WRIST_JOINTS}
"""Joints each rotation variant fixes in the model (the sim's `locked_joints`)."""


def hand_axes(yaw0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The rotation scene's "vertical" and "horizontal" axes in the world, unit (3,) each.

    The hand's, as in the paper's palm-up hand: the vertical is the palm's normal, out of the
    palm (`ROTATION_TILT_DEG` from the world's), and the horizontal lies in the palm's plane
    perpendicular to an object of heading `yaw0` (along the fingers for yaw 0).
    """
    normal = geometry.quat_rotate(ROTATION_MOUNT, (0.0, -1.0, 0.0))  # the palm faces the hand's -y
    along = np.array([math.cos(yaw0), math.sin(yaw0), 0.0])
    across = np.cross(normal, along)
    return normal, across / np.linalg.norm(across)


def rotation_targets(variant: str, T: int, yaw0: float = 0.0) -> np.ndarray:
    """(T+1, 3) target rotation vectors of the object over the episode: its start (heading `yaw0`)
    turned by `ROTATION_ANGLE_RAD` about the hand's vertical or horizontal axis (`hand_axes`);
    clockwise is negative, as seen from the palm."""
    sign = -1.0 if variant in ("cw", "cw-ccw", "cw-no-wrist", "horizontal-cw") else 1.0
    vertical, horizontal = hand_axes(yaw0)
    axis = horizontal if variant.startswith("horizontal") else vertical
    start = geometry.rotvec_to_quat(np.array([0.0, 0.0, yaw0]))
    end = geometry.quat_to_rotvec(geometry.quat_mul(geometry.rotvec_to_quat(axis * sign * ROTATION_ANGLE_RAD), start))
    targets = np.tile(end, (T + 1, 1))
    if variant == "cw-ccw":
        targets[T // 2 + 1:] = geometry.quat_to_rotvec(start)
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


def rotation(variant: str = "cw", horizon: int = HORIZON, object: str = DEFAULT_OBJECT) -> TaskSpec:
    """The rotation task `variant` on `object` (one of `scenes.OBJECTS`)."""
    check_variant("rotation", variant, VARIANTS)
    scene = scene_config("rotation", object_name=object)
    lay = layout.HAND_OBJECT
    targets = rotation_targets(variant, horizon)
    start_pose = ROTATION_START_POSE
    q_start = hand_pose(**HAND_POSES[start_pose])
    p_target = np.array(scene.object_pos, dtype=float)
    cost = rotation_cost(lay, q_start, p_target, targets)
    closed = ROTATION_CLOSED_VALVES.get(variant, ())
    return TaskSpec(
        "rotation", variant, SimSettings(scene="rotation", object=object, hand_pose=start_pose,
                                         locked_joints=",".join(ROTATION_LOCKED_JOINTS.get(variant, ()))),
        lay, horizon, cost, rotation_figures(targets, lay, variant == "cw-ccw"),
        "final_object_angle_error_deg", closed,
    )
