"""Scenes and initial states of the simulated hand (docs/sim.md), as plain data.

No MuJoCo here: the mock driver uses the same scenes. `model.build_model` turns a
`SceneConfig` into MuJoCo geometry.

Frames: the hand's own frame has the fingers along +z and the palm facing -y
(the ADROIT files' convention); finger flexion (positive J2/J1/J0 angles) curls
the fingers towards -y. A scene mounts the hand's wrist at `mount_pos` with
`mount_quat` (w, x, y, z). World z is up; gravity is -z.

The object (paper section 4.1: "a long tube filled with coffee beans") is one of `OBJECTS`;
the default, ``tube``, is a solid cylinder of `TUBE_LENGTH_M` x `TUBE_RADIUS_M`, `TUBE_MASS_KG`:
0.49 l of beans at a bulk density of about 0.4 kg/l plus a 0.05 kg shell. Its weight (2.5 N)
acts 0.05-0.1 m from the finger joints, a large share of what one finger's 0.42 N*m of
flexion torque can hold, so it is heavy for the hand, as in the paper. The other three vary
it as the paper's table 2 does (four objects): a shorter, lighter rod, a thicker cylinder
and a square bar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from adroit_msgs_py.geometry import quat_mul, quat_rotate
from adroit_msgs_py.layout import COUPLED_JOINTS, JOINT_LIMITS, JOINT_NAMES

POSITIONING = "positioning"
ROTATION = "rotation"
PICKUP = "pickup"
SCENES: tuple[str, ...] = (POSITIONING, ROTATION, PICKUP)

GRAVITY_AGAINST = "against"
GRAVITY_ASSISTED = "assisted"
GRAVITIES: tuple[str, ...] = (GRAVITY_AGAINST, GRAVITY_ASSISTED)
"""Whether finger flexion works against gravity (palm up) or is helped by it (palm down)."""

TUBE_LENGTH_M = 0.25
TUBE_RADIUS_M = 0.025
TUBE_MASS_KG = 0.25

CYLINDER = "cylinder"
BOX = "box"


@dataclass(frozen=True)
class ObjectSpec:
    """An elongated object: its shape, size and mass.

    Attributes:
        name: its name in `OBJECTS` (the sim's ``object`` parameter).
        shape: `CYLINDER` or `BOX` (a bar of square section).
        half_width_m: a cylinder's radius, or half the side of a bar's section, m.
        length_m: its length along its axis (the body x), m; a motion-capture marker sits at each end.
        mass_kg: its mass, kg.
    """

    name: str
    shape: str
    half_width_m: float
    length_m: float
    mass_kg: float


OBJECTS: dict[str, ObjectSpec] = {o.name: o for o in (
    ObjectSpec("tube", CYLINDER, TUBE_RADIUS_M, TUBE_LENGTH_M, TUBE_MASS_KG),
    ObjectSpec("rod", CYLINDER, 0.015, 0.18, 0.10),
    ObjectSpec("thick-cylinder", CYLINDER, 0.032, 0.22, 0.30),
    ObjectSpec("bar", BOX, 0.02, 0.22, 0.20),
)}
"""The objects a scene can hold, by name; the first is the default."""
DEFAULT_OBJECT = "tube"


def object_spec(name: str) -> ObjectSpec:
    """The object called `name`.

    Raises:
        ValueError: naming the known objects.
    """
    try:
        return OBJECTS[name]
    except KeyError:
        raise ValueError(f"object: expected one of {list(OBJECTS)}, got {name!r}") from None

TABLE_HEIGHT_M = 0.0
"""Pickup: the table top is the plane z = 0 (the pickup cost lifts the tube to z = 0.12 m)."""

DIP_PIP_RATIO = 0.00805 / 0.00705
"""DIP angle per PIP angle enforced by the coupling tendons (ratio of their joint coefficients)."""


OBJECT_POSITION_RANGE_M = 0.05
"""Range used by `noise_fraction` for the tube's x/y position (m)."""
OBJECT_HEADING_RANGE_RAD = math.pi
"""Range used by `noise_fraction` for the tube's heading (rad)."""


def _product(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, ...]:
    """The Hamilton product of two (w, x, y, z) quaternions, as a tuple of floats (scene data)."""
    return tuple(float(v) for v in quat_mul(a, b))


def _rot_x(angle_rad: float) -> tuple[float, ...]:
    return (math.cos(angle_rad / 2), math.sin(angle_rad / 2), 0.0, 0.0)


_ROT_Z_180 = (0.0, 0.0, 0.0, 1.0)
# Fingers horizontal along +y, palm up: rotate the hand's +z onto world +y.
PALM_UP = _rot_x(-math.pi / 2)
# The same, turned over about the hand's axis: palm down.
PALM_DOWN = _product(PALM_UP, _ROT_Z_180)
# Rotation: palm up, the fingers tilted `ROTATION_TILT_DEG` below the horizontal, so that an
# object on the hand rolls into the curled fingers instead of back to the heel of the palm.
ROTATION_TILT_DEG = 40.0
ROTATION_MOUNT = _product(_rot_x(-math.radians(ROTATION_TILT_DEG)), PALM_UP)
# Pickup: fingers 30 degrees below the horizontal (+y, down), palm facing the table.
PICKUP_MOUNT = _product(_rot_x(-2 * math.pi / 3), _ROT_Z_180)


def _pose(**angles: float) -> dict[str, float]:
    pose = {j: 0.0 for j in JOINT_NAMES}
    pose.update(angles)
    return pose


def _mid_pose() -> dict[str, float]:
    return {j: 0.5 * (lo + hi) for j, (lo, hi) in JOINT_LIMITS.items()}


_CRADLE = dict(
    FFJ2=0.5, FFJ1=0.5, MFJ2=0.5, MFJ1=0.5, RFJ2=0.5, RFJ1=0.5, LFJ2=0.5, LFJ1=0.5,
)
_CUP = dict(
    WRJ1=-0.2,
    FFJ2=0.7, FFJ1=0.9, MFJ2=0.7, MFJ1=0.9, RFJ2=0.7, RFJ1=0.9, LFJ2=0.7, LFJ1=0.9,
    THJ4=0.5, THJ3=0.5,
)
# The fingers' proximal phalanges half raised and their middle phalanges curled: a hook whose
# floor is the proximal phalanges and whose wall is the middle ones; the thumb at rest beside it.
_HOOK = dict(FFJ2=0.6, FFJ1=0.5, MFJ2=0.6, MFJ1=0.5, RFJ2=0.6, RFJ1=0.5, LFJ2=0.6, LFJ1=0.5)

HAND_POSES: dict[str, dict[str, float]] = {
    "zero": _pose(),
    "mid": _mid_pose(),
    # Fingers half curled (DIPs follow through the coupling): a cradle for the tube.
    "cradle": _pose(**_CRADLE),
    # Fingers curled, the thumb raised over the palm and the wrist a little to the ulnar side.
    "cup": _pose(**_CUP),
    # The rotation scene's grasp: the object lies across the fingers' hook, the thumb beside it;
    # the thumb pushing one end while the fingers curl or open under the other turns it.
    "hook": _pose(**_HOOK),
    "flexed": _pose(**{f"{f}{j}": 1.2 for f in ("FF", "MF", "RF", "LF") for j in ("J2", "J1")},
                    **{j: 1.37 for j in COUPLED_JOINTS}, THJ3=1.0),
}
"""Named hand poses (rad), every joint named; each lies within `JOINT_LIMITS`."""

FINGERS_TURN_ANTICLOCKWISE = (0.0, 0.0, -0.26, 0.92, 0.35, 0.8, -0.22, 0.38, 0.1, 0.39, 0.16, 0.91, 1.05,
                              1.17, 0.68, -0.02, 0.76, 1.21, 0.02, -0.13, 0.43, 0.09, -0.52, -1.03)
"""A finger and thumb posture (`JOINT_NAMES` order, rad; the wrist's two entries unused) that,
servoed to from the rotation scene's start with the wrist locked, turns the tube anticlockwise
by tens of degrees: the thumb pushes its radial end towards the fingertips while the fingers
let it pivot. Found by a random search over joint targets, and kept because the turn hardly
depends on the sensor noise's seed."""

FINGERS_TURN_CLOCKWISE = (0.0, 0.0, -0.17, 1.3, 0.0, 0.0, 0.04, 0.25, 0.18, 0.23, 0.31, 0.31, 0.11, 0.0, 0.7,
                          0.44, 0.75, 0.29, 0.0, -0.65, 0.08, 0.03, 0.52, 0.0)
"""The same for a clockwise turn: the first finger's proximal phalanx rises steeply with its
other joints straight, the middle and ring fingers open, the little finger spreads and the
thumb swings away, and the object pivots the other way. Found by a hill-climbing search over
joint targets from the best of a random one, scoring each posture by the smallest turn over
three sensor-noise seeds."""


@dataclass(frozen=True)
class SceneConfig:
    """Where the hand is mounted and what is around it.

    Attributes:
        name: one of `SCENES`.
        gravity: `GRAVITY_AGAINST` or `GRAVITY_ASSISTED` (only `positioning` offers both).
        mount_pos: (3,) wrist joint position in the world, m.
        mount_quat: (4,) hand orientation in the world, w-x-y-z.
        has_object: whether an object is in the scene.
        object_pos: (3,) the object's initial center, m (world).
        object_on_hand: whether the object starts resting on the hand (its weight is then
            included in the gravity-balanced pre-tension).
        has_table: whether a table plane is at `TABLE_HEIGHT_M` (hand-table contact disabled).
        default_pose: name in `HAND_POSES` used when no pose is given.
        object_name: which of `OBJECTS` the scene holds (when it `has_object`).
    """

    name: str
    gravity: str
    mount_pos: tuple[float, float, float]
    mount_quat: tuple[float, float, float, float]
    has_object: bool
    object_pos: tuple[float, float, float]
    object_on_hand: bool
    has_table: bool
    default_pose: str
    object_name: str = DEFAULT_OBJECT

    @property
    def object(self) -> ObjectSpec:
        return OBJECTS[self.object_name]

    def __post_init__(self) -> None:
        if self.name not in SCENES:
            raise ValueError(f"scene: expected one of {SCENES}, got {self.name!r}")
        if self.gravity not in GRAVITIES:
            raise ValueError(f"gravity: expected one of {GRAVITIES}, got {self.gravity!r}")
        if self.default_pose not in HAND_POSES:
            raise ValueError(f"default_pose: unknown pose {self.default_pose!r}")
        object_spec(self.object_name)


_MOUNT_HEIGHT_M = 0.3
ROTATION_OBJECT_ALONG_HAND_M = 0.129
"""Rotation: the object's initial distance from the wrist along the fingers (hand z), m: over
the knuckles, on the proximal phalanges."""
_PROXIMAL_SURFACE_M = 0.0236
"""How far the hook pose's proximal phalanges lie above the hand's x-z plane (hand -y), m."""


def scene_config(name: str, gravity: str = GRAVITY_AGAINST, object_name: str = DEFAULT_OBJECT) -> SceneConfig:
    """The scene called `name`; `gravity` chooses the positioning orientation, `object_name` the object.

    Raises:
        ValueError: for an unknown scene, gravity or object, a gravity other than "against" for
            scenes whose orientation is fixed (rotation: palm up; pickup: 30 degrees, palm down),
            or an object other than the default for the positioning scene (which has none).
    """
    if name not in SCENES:
        raise ValueError(f"scene: expected one of {SCENES}, got {name!r}")
    if name != POSITIONING and gravity != GRAVITY_AGAINST:
        raise ValueError(f"gravity: scene {name!r} has a fixed orientation; only "
                         f"{POSITIONING!r} offers {GRAVITY_ASSISTED!r}")
    half_width = object_spec(object_name).half_width_m
    mount = (0.0, 0.0, _MOUNT_HEIGHT_M)
    if name == POSITIONING:
        if object_name != DEFAULT_OBJECT:
            raise ValueError(f"object: scene {POSITIONING!r} has no object, got {object_name!r}")
        quat = PALM_UP if gravity == GRAVITY_AGAINST else PALM_DOWN
        return SceneConfig(name, gravity, mount, quat, False, (0.0, 0.0, 0.0), False, False, "zero")
    if name == ROTATION:
        # Across the fingers (along the hand's x), 2 mm above the hook's proximal phalanges,
        # where an object dropped onto the tilted hand comes to rest against the middle
        # phalanges; a reset lets it settle. The floor (the table plane, hand contact off)
        # lies below the hand, so a dropped object lands there instead of falling without end.
        in_hand = (-0.005, -(_PROXIMAL_SURFACE_M + half_width + 0.002), ROTATION_OBJECT_ALONG_HAND_M)
        obj = tuple(float(m + o) for m, o in zip(mount, quat_rotate(ROTATION_MOUNT, in_hand)))
        return SceneConfig(name, gravity, mount, ROTATION_MOUNT, True, obj, True, True, "hook", object_name)
    # Pickup: the object lies on the table along x, under the fingers of the hand
    # in its zero pose.
    obj = (0.01, 0.14, TABLE_HEIGHT_M + half_width)
    return SceneConfig(name, gravity, (0.0, 0.0, 0.15), PICKUP_MOUNT, True, obj, False, True, "zero", object_name)


def hand_pose(**angles: float) -> np.ndarray:
    """(24,) joint angles in `JOINT_NAMES` order, rad: the named ones set, the rest 0, each
    DIP following its PIP through the coupling (`DIP_PIP_RATIO`), clipped to the limits."""
    q = np.zeros(len(JOINT_NAMES))
    for name, value in angles.items():
        q[JOINT_NAMES.index(name)] = value
    for dip, pip in COUPLED_JOINTS.items():
        q[JOINT_NAMES.index(dip)] = DIP_PIP_RATIO * q[JOINT_NAMES.index(pip)]
    lo, hi = np.array([JOINT_LIMITS[j] for j in JOINT_NAMES]).T
    return np.clip(q, lo, hi)


def pose_vector(pose_name: str) -> np.ndarray:
    """(24,) joint angles of a named pose in `JOINT_NAMES` order, rad.

    Raises:
        ValueError: naming the known poses.
    """
    try:
        pose = HAND_POSES[pose_name]
    except KeyError:
        raise ValueError(f"hand_pose: unknown pose {pose_name!r}; expected one of "
                         f"{sorted(HAND_POSES)}") from None
    return np.array([pose[j] for j in JOINT_NAMES])


@dataclass(frozen=True)
class InitialState:
    """The state a reset restores (the sim's ``initial_state.*`` parameters).

    Attributes:
        hand_pose: a name in `HAND_POSES`, or "" for the scene's default.
        heading_rad: the tube's heading, its yaw about world z (rad); 0 = along world x.
        noise_fraction: uniform noise of +-fraction of each state variable's range
            (joints: their limits; pressures: [0, supply]; tube: `OBJECT_POSITION_RANGE_M`
            in x/y and `OBJECT_HEADING_RANGE_RAD`); velocities start at zero.
        seed: seed of the initial-state noise and the sensor noise.
        draw: index of this reset among those with the same parameters; the noise
            comes from SeedSequence((seed, draw)), so repeated resets differ but a
            sequence of resets is reproducible.
    """

    hand_pose: str = ""
    heading_rad: float = 0.0
    noise_fraction: float = 0.0
    seed: int = 0
    draw: int = 0

    def __post_init__(self) -> None:
        if self.hand_pose and self.hand_pose not in HAND_POSES:
            raise ValueError(f"hand_pose: unknown pose {self.hand_pose!r}; expected one of "
                             f"{sorted(HAND_POSES)}")
        if not (math.isfinite(self.heading_rad) and abs(self.heading_rad) <= math.pi):
            raise ValueError(f"heading_rad: expected a value in [-pi, pi], got {self.heading_rad}")
        if not 0.0 <= self.noise_fraction <= 0.5:
            raise ValueError(f"noise_fraction: expected [0, 0.5], got {self.noise_fraction}")
        if self.seed < 0 or self.draw < 0:
            raise ValueError(f"seed/draw: expected non-negative integers, got {self.seed}/{self.draw}")

    def rng(self) -> np.random.Generator:
        """The generator of this reset's noise."""
        return np.random.default_rng(np.random.SeedSequence((self.seed, self.draw)))

    def pose_name(self, scene: SceneConfig) -> str:
        return self.hand_pose or scene.default_pose


def joint_limits_array() -> np.ndarray:
    """(24, 2) joint limits in `JOINT_NAMES` order, rad."""
    return np.array([JOINT_LIMITS[j] for j in JOINT_NAMES])


def initial_joints(initial: InitialState, scene: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """(24,) initial joint angles: the named pose plus noise, within limits, DIPs coupled."""
    limits = joint_limits_array()
    q = pose_vector(initial.pose_name(scene))
    span = limits[:, 1] - limits[:, 0]
    q = q + initial.noise_fraction * span * rng.uniform(-1.0, 1.0, q.shape)
    q = np.clip(q, limits[:, 0], limits[:, 1])
    for dip, pip in COUPLED_JOINTS.items():
        # Start inside the coupling tendon's slack so the constraint does not kick.
        i, k = JOINT_NAMES.index(dip), JOINT_NAMES.index(pip)
        q[i] = min(DIP_PIP_RATIO * q[k], limits[i, 1])
    return q


def initial_object_pose(initial: InitialState, scene: SceneConfig,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The tube's initial (position (3,) m, quaternion (4,) w-x-y-z): its heading (yaw about world z)
    plus noise."""
    f = initial.noise_fraction
    pos = np.array(scene.object_pos, dtype=np.float64)
    pos[:2] += f * OBJECT_POSITION_RANGE_M * rng.uniform(-1.0, 1.0, 2)
    yaw = initial.heading_rad + f * OBJECT_HEADING_RANGE_RAD * rng.uniform(-1.0, 1.0)
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    return pos, quat

