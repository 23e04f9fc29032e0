"""Names, sizes and state/action layouts of the ADROIT hand (docs/architecture.md, State and action layouts).

Everything that indexes a state or action vector goes through this module: the
joint, cylinder and touch-site names in the order the contract publishes them,
and `StateLayout` objects whose named slices cut the state vector

    x = (q 24, obj_pos 3, obj_rot 3, qdot 24, obj_linvel 3, obj_angvel 3, pressure 40)

(`HAND_OBJECT`, 100-D, for object tasks) or x = (q, qdot, pressure) (`HAND`,
88-D, for positioning). Units in x: rad, m, rad (rotation vector), rad/s, m/s,
rad/s, and pressure in bar (kPa / `PRESSURE_STATE_UNIT_KPA`), so that all
slices have comparable magnitudes for regression and LQG.

The action u is 40 valve commands in [-1, 1], in `CYLINDER_NAMES` order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

JOINT_NAMES: tuple[str, ...] = (
    "WRJ1", "WRJ0",
    "FFJ3", "FFJ2", "FFJ1", "FFJ0",
    "MFJ3", "MFJ2", "MFJ1", "MFJ0",
    "RFJ3", "RFJ2", "RFJ1", "RFJ0",
    "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)
"""The 24 hand joints, wrist first, as the ADROIT model names them."""

JOINT_LIMITS: dict[str, tuple[float, float]] = {
    "WRJ1": (-0.524, 0.175), "WRJ0": (-0.785, 0.611),
    "FFJ3": (-0.436, 0.436), "FFJ2": (0.0, 1.571), "FFJ1": (0.0, 1.571), "FFJ0": (0.0, 1.571),
    "MFJ3": (-0.436, 0.436), "MFJ2": (0.0, 1.571), "MFJ1": (0.0, 1.571), "MFJ0": (0.0, 1.571),
    "RFJ3": (-0.436, 0.436), "RFJ2": (0.0, 1.571), "RFJ1": (0.0, 1.571), "RFJ0": (0.0, 1.571),
    "LFJ4": (0.0, 0.698), "LFJ3": (-0.436, 0.436), "LFJ2": (0.0, 1.571), "LFJ1": (0.0, 1.571),
    "LFJ0": (0.0, 1.571),
    "THJ4": (-1.047, 1.047), "THJ3": (0.0, 1.309), "THJ2": (-0.262, 0.262), "THJ1": (-0.524, 0.524),
    "THJ0": (-1.571, 0.0),
}
"""Joint ranges in rad, as in the ADROIT model (the sim's tests check they agree)."""

COUPLED_JOINTS: dict[str, str] = {"FFJ0": "FFJ1", "MFJ0": "MFJ1", "RFJ0": "RFJ1", "LFJ0": "LFJ1"}
"""DIP joint -> the PIP joint it follows through a coupling tendon."""

ACTUATED_JOINTS: tuple[str, ...] = tuple(j for j in JOINT_NAMES if j not in COUPLED_JOINTS)
"""The 20 independently actuated joints."""

CYLINDER_PAIRS: tuple[tuple[str, str], ...] = (
    ("WRJ1r", "WRJ1l"), ("WRJ0u", "WRJ0d"),
    ("FFJ3r", "FFJ3l"), ("FFJ2u", "FFJ2d"), ("FFJ1u", "FFJ1d"),
    ("MFJ3r", "MFJ3l"), ("MFJ2u", "MFJ2d"), ("MFJ1u", "MFJ1d"),
    ("RFJ3r", "RFJ3l"), ("RFJ2u", "RFJ2d"), ("RFJ1u", "RFJ1d"),
    ("LFJ4u", "LFJ4d"), ("LFJ3r", "LFJ3l"), ("LFJ2u", "LFJ2d"), ("LFJ1u", "LFJ1d"),
    ("THJ4a", "THJ4c"), ("THJ3u", "THJ3d"), ("THJ2u", "THJ2d"), ("THJ1r", "THJ1l"),
    ("THJ0r", "THJ0l"),
)
"""The 20 antagonistic cylinder pairs, one per actuated joint, in joint order."""

CYLINDER_NAMES: tuple[str, ...] = tuple(c for pair in CYLINDER_PAIRS for c in pair)
"""The 40 cylinders; a cylinder's name is its tendon's name without ``T_``."""

PAIR_FIRST_INDEX: tuple[int, ...] = tuple(CYLINDER_NAMES.index(a) for a, _ in CYLINDER_PAIRS)
PAIR_SECOND_INDEX: tuple[int, ...] = tuple(CYLINDER_NAMES.index(b) for _, b in CYLINDER_PAIRS)
"""Index in `CYLINDER_NAMES` of each pair's first and second cylinder, in pair (joint) order."""

TENDON_PREFIX = "T_"
COUPLING_TENDONS: tuple[str, ...] = ("T_FFJ1c", "T_MFJ1c", "T_RFJ1c", "T_LFJ1c")
"""The 4 DIP-PIP coupling tendons (not actuated)."""

WRIST_JOINTS: tuple[str, ...] = ("WRJ1", "WRJ0")
"""The wrist's joints: deviation (WRJ1) and flexion (WRJ0)."""
WRIST_CYLINDERS: tuple[str, ...] = ("WRJ1r", "WRJ1l", "WRJ0u", "WRJ0d")
"""The cylinders of the two wrist joints (deviation WRJ1, flexion WRJ0)."""
WRIST_FLEXION_CYLINDERS: tuple[str, ...] = ("WRJ0u", "WRJ0d")
"""The wrist flexion's (WRJ0) cylinders."""

TOUCH_SITE_NAMES: tuple[str, ...] = (
    "Tch_fftip", "Tch_mftip", "Tch_rftip", "Tch_lftip", "Tch_thtip",
    "Tch_ffmiddle", "Tch_mfmiddle", "Tch_rfmiddle", "Tch_lfmiddle", "Tch_thmiddle",
    "Tch_ffproximal", "Tch_mfproximal", "Tch_rfproximal", "Tch_lfproximal", "Tch_thproximal",
    "Tch_ffmetacarpal", "Tch_mfmetacarpal", "Tch_rfmetacarpal", "Tch_lfmetacarpal",
    "Tch_thmetacarpal", "Tch_palm",
)
"""The 21 touch sites of the ADROIT model, fingertips first."""

MARKER_NAMES: tuple[str, ...] = ("tube_end_pos", "tube_end_neg")
"""The two mocap markers, in `mocap/markers` order: the tube end on its +x axis, then -x."""

N_JOINTS = len(JOINT_NAMES)
N_CYLINDERS = len(CYLINDER_NAMES)
N_TOUCH = len(TOUCH_SITE_NAMES)
N_MARKERS = len(MARKER_NAMES)
ACTION_DIM = N_CYLINDERS
COMMAND_LIMIT = 1.0
"""Valve commands lie in [-COMMAND_LIMIT, COMMAND_LIMIT]: -1 vents a cylinder fully, +1 fills it."""

PRESSURE_STATE_UNIT_KPA = 100.0
"""The state vector carries pressures in bar: x_pressure = p_kPa / 100."""


@dataclass(frozen=True)
class StateLayout:
    """A named, ordered partition of the state vector.

    Attributes:
        name: ``"hand"`` or ``"hand_object"``.
        segments: (segment name, size) in vector order.
    """

    name: str
    segments: tuple[tuple[str, int], ...]
    _slices: dict[str, slice] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        slices, start = {}, 0
        for seg, size in self.segments:
            if seg in slices:
                raise ValueError(f"layout {self.name}: duplicate segment {seg!r}")
            slices[seg] = slice(start, start + size)
            start += size
        object.__setattr__(self, "_slices", slices)

    @property
    def dim(self) -> int:
        """Length of the state vector."""
        return sum(size for _, size in self.segments)

    @property
    def has_object(self) -> bool:
        return "obj_pos" in self._slices

    def slice(self, segment: str) -> slice:
        """The slice of `segment` in the state vector.

        Raises:
            KeyError: naming the segment and the layout's segments.
        """
        try:
            return self._slices[segment]
        except KeyError:
            raise KeyError(
                f"layout {self.name!r} has no segment {segment!r}; it has {list(self._slices)}"
            ) from None

    def names(self) -> tuple[str, ...]:
        """One name per state element, e.g. ``q/FFJ3``, ``pressure/FFJ3r``, ``obj_pos/x``."""
        element_names = {
            "q": JOINT_NAMES,
            "qdot": JOINT_NAMES,
            "pressure": CYLINDER_NAMES,
            "obj_pos": ("x", "y", "z"),
            "obj_rot": ("rx", "ry", "rz"),
            "obj_linvel": ("vx", "vy", "vz"),
            "obj_angvel": ("wx", "wy", "wz"),
        }
        return tuple(f"{seg}/{n}" for seg, _ in self.segments for n in element_names[seg])

    def joint_index(self, joint: str, segment: str = "q") -> int:
        """Index in x of one joint's position (or velocity with ``segment="qdot"``)."""
        return self.slice(segment).start + JOINT_NAMES.index(joint)


HAND = StateLayout("hand", (("q", N_JOINTS), ("qdot", N_JOINTS), ("pressure", N_CYLINDERS)))
"""88-D state for the positioning task."""

HAND_OBJECT = StateLayout(
    "hand_object",
    (
        ("q", N_JOINTS),
        ("obj_pos", 3),
        ("obj_rot", 3),
        ("qdot", N_JOINTS),
        ("obj_linvel", 3),
        ("obj_angvel", 3),
        ("pressure", N_CYLINDERS),
    ),
)
"""100-D state for object tasks."""

LAYOUTS: dict[str, StateLayout] = {HAND.name: HAND, HAND_OBJECT.name: HAND_OBJECT}


def layout_by_name(name: str) -> StateLayout:
    """The layout called `name`; a ValueError lists the known ones otherwise."""
    try:
        return LAYOUTS[name]
    except KeyError:
        raise ValueError(f"unknown state layout {name!r}; expected one of {sorted(LAYOUTS)}") from None
