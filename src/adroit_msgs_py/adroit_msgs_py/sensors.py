"""Codecs between numpy arrays and the standard messages of the sensor and command streams.

* `JointGroup`: a sensor_msgs/JointState stream with a fixed name list
  (`JOINTS`, `CYLINDERS`, `TACTILE`, `GLOVE`). Each field that the group
  carries must have one finite value per name; the others must be empty. A
  field the group marks optional (a sensor the hand may lack: joint effort,
  pressure rate) may be empty too, as the JointState conventions allow; it
  decodes to None. Values are matched by name, as JointState readers do: a
  message with the group's names in another order is reordered to the group's
  order; a missing, unknown or repeated name is refused, naming it.
* `markers_to_msg` / `markers_from_msg`: geometry_msgs/PoseArray of marker positions.
* `pose_to_msg` / `pose_from_msg`, `twist_to_msg` / `twist_from_msg`: the object's
  estimated pose (position m, quaternion w-x-y-z) and twist (m/s, rad/s).
* `valves_to_msg` / `valves_from_msg`: std_msgs/Float64MultiArray of 40 valve commands.

Every decoder raises ValueError naming the field and what was expected.
"""

from __future__ import annotations

import array
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from adroit_msgs_py import layout, names
from adroit_msgs_py.stamps import from_time_msg, to_time_msg

JOINT_FIELDS = ("position", "velocity", "effort")
MAX_ORDERS_KEPT = 8
"""Name orders other than the group's that a `JointGroup` keeps the permutation of (a publisher
rarely changes its order, so one or two are in use)."""
MAX_NAMES_SHOWN = 6
"""Names listed in a refusal before it says how many more there are."""


def finite_vector(value, field: str, size: int) -> np.ndarray:
    """`value` as a float64 vector of length `size`, or a ValueError naming `field`."""
    vec = np.asarray(value, dtype=np.float64).reshape(-1)
    if vec.size != size:
        raise ValueError(f"{field}: expected {size} values, got {vec.size}")
    if not np.all(np.isfinite(vec)):
        bad = int(np.flatnonzero(~np.isfinite(vec))[0])
        raise ValueError(f"{field}: non-finite value {vec[bad]} at index {bad}")
    return vec


def to_double_array(values: np.ndarray) -> array.array:
    """A float64 numpy array as array.array('d'), the fast path for rclpy sequence fields."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


@dataclass(frozen=True)
class JointReading:
    """One decoded JointState frame; absent fields are None."""

    stamp_ns: int
    position: np.ndarray | None
    velocity: np.ndarray | None
    effort: np.ndarray | None


@dataclass(frozen=True)
class JointGroup:
    """A JointState stream with a fixed, ordered name list.

    Attributes:
        topic: the stream's topic name.
        names: the names every message must carry, in order.
        fields: which of position/velocity/effort the stream carries.
        units: unit of each field, for documentation.
        optional: the fields of `fields` that may be empty (not measured).

    A message may carry the names in any order (`from_msg` reorders its values);
    `to_msg` always writes them in `names` order.
    """

    topic: str
    names: tuple[str, ...]
    fields: tuple[str, ...]
    units: tuple[str, ...]
    optional: tuple[str, ...] = ()
    _orders: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def to_msg(self, stamp_ns: int, frame_id: str = "", **values: np.ndarray) -> JointState:
        """Encode `values` (one array per field in `fields`, each (len(names),); None leaves an
        optional field empty)."""
        unknown = set(values) - set(self.fields)
        missing = set(self.fields) - set(values)
        if unknown or missing:
            raise ValueError(
                f"{self.topic}: expected fields {list(self.fields)}, got {sorted(values)}"
            )
        msg = JointState()
        msg.header.stamp = to_time_msg(stamp_ns)
        msg.header.frame_id = frame_id
        msg.name = list(self.names)
        for name in self.fields:
            if values[name] is None and name in self.optional:
                continue
            vec = finite_vector(values[name], f"{self.topic}.{name}", len(self.names))
            setattr(msg, name, to_double_array(vec))
        return msg

    def from_msg(self, msg: JointState) -> JointReading:
        """Decode and validate a JointState of this group, its values in `names` order."""
        got = tuple(msg.name)
        # The usual case, a publisher writing the group's order, costs one tuple comparison.
        order = None if got == self.names else self._order(got)
        decoded = {}
        for name in JOINT_FIELDS:
            raw = getattr(msg, name)
            if name in self.optional and not len(raw):
                decoded[name] = None
            elif name in self.fields:
                vec = finite_vector(raw, f"{self.topic}.{name}", len(self.names))
                decoded[name] = vec if order is None else vec[order]
            elif len(raw):
                raise ValueError(f"{self.topic}.{name}: expected empty, got {len(raw)} values")
            else:
                decoded[name] = None
        return JointReading(stamp_ns=from_time_msg(msg.header.stamp), **decoded)

    def _order(self, got: tuple[str, ...]) -> np.ndarray:
        """Indices into a message's arrays that give the values in `names` order; ValueError naming
        the missing, unknown or repeated names."""
        order = self._orders.get(got)
        if order is not None:
            return order
        index = {n: i for i, n in enumerate(got)}
        if len(index) != len(got) or len(got) != len(self.names) or not all(n in index for n in self.names):
            raise ValueError(self._name_mismatch(got))
        order = np.array([index[n] for n in self.names], dtype=np.intp)
        order.setflags(write=False)
        if len(self._orders) >= MAX_ORDERS_KEPT:
            self._orders.clear()  # a publisher cycling through orders: forget, recompute on demand
        self._orders[got] = order
        return order

    def _name_mismatch(self, got: tuple[str, ...]) -> str:
        expected = set(self.names)
        seen: set[str] = set()
        repeated = [n for n in got if n in seen or seen.add(n)]
        problems = [f"{what} {_listed(found)}" for what, found in (
            ("missing", [n for n in self.names if n not in seen]),
            ("unknown", [n for n in dict.fromkeys(got) if n not in expected]),
            ("repeated", list(dict.fromkeys(repeated))),
        ) if found]
        return (f"{self.topic}.name: expected {len(self.names)} names, got {len(got)} "
                f"(any order, each once): {'; '.join(problems)}")


def _listed(found: list[str]) -> str:
    shown = ", ".join(repr(n[:64]) for n in found[:MAX_NAMES_SHOWN])
    more = len(found) - MAX_NAMES_SHOWN
    return f"[{shown}{f', and {more} more' if more > 0 else ''}]"


JOINTS = JointGroup(
    names.JOINT_STATES, layout.JOINT_NAMES, JOINT_FIELDS, ("rad", "rad/s", "N*m"), optional=("effort",)
)
CYLINDERS = JointGroup(
    names.CYLINDER_STATES, layout.CYLINDER_NAMES, JOINT_FIELDS, ("kPa (gauge)", "kPa/s", "N"),
    optional=("velocity",)
)
TACTILE = JointGroup(names.TACTILE_STATES, layout.TOUCH_SITE_NAMES, ("effort",), ("N",))
GLOVE = JointGroup(names.GLOVE_JOINT_STATES, layout.JOINT_NAMES, ("position",), ("rad",))


def _check_frame(frame_id: str, field: str) -> None:
    if frame_id != names.WORLD_FRAME:
        raise ValueError(f"{field}.header.frame_id: expected {names.WORLD_FRAME!r}, got {frame_id!r}")


def markers_to_msg(stamp_ns: int, positions: np.ndarray) -> PoseArray:
    """Marker positions (N_MARKERS, 3) in m, world frame, as a PoseArray."""
    pts = finite_vector(positions, names.MOCAP_MARKERS, 3 * layout.N_MARKERS).reshape(-1, 3)
    msg = PoseArray()
    msg.header.stamp = to_time_msg(stamp_ns)
    msg.header.frame_id = names.WORLD_FRAME
    for p in pts:
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p)
        msg.poses.append(pose)
    return msg


def markers_from_msg(msg: PoseArray) -> tuple[int, np.ndarray]:
    """(stamp_ns, positions (N_MARKERS, 3)) from a PoseArray."""
    _check_frame(msg.header.frame_id, names.MOCAP_MARKERS)
    if len(msg.poses) != layout.N_MARKERS:
        raise ValueError(
            f"{names.MOCAP_MARKERS}.poses: expected {layout.N_MARKERS} markers, got {len(msg.poses)}"
        )
    flat = [c for p in msg.poses for c in (p.position.x, p.position.y, p.position.z)]
    pts = finite_vector(flat, f"{names.MOCAP_MARKERS}.poses", 3 * layout.N_MARKERS)
    return from_time_msg(msg.header.stamp), pts.reshape(-1, 3)


def pose_to_msg(stamp_ns: int, position: np.ndarray, quat_wxyz: np.ndarray) -> PoseStamped:
    """Object pose: position (3,) m and unit quaternion (4,) w-x-y-z, world frame."""
    pos = finite_vector(position, f"{names.MOCAP_OBJECT_POSE}.position", 3)
    quat = finite_vector(quat_wxyz, f"{names.MOCAP_OBJECT_POSE}.orientation", 4)
    msg = PoseStamped()
    msg.header.stamp = to_time_msg(stamp_ns)
    msg.header.frame_id = names.WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in pos)
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quat)
    return msg


def pose_from_msg(msg: PoseStamped) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp_ns, position (3,), quaternion w-x-y-z (4,)) from a PoseStamped.

    The quaternion is returned as sent, once its norm is checked: whoever uses it normalizes
    it once (`geometry.quat_to_rotvec`), as a state built in process from the driver's reading
    does. Normalizing here too would round it twice, and a state that differs from the
    in-process one in its last bit drives contact apart over an episode."""
    _check_frame(msg.header.frame_id, names.MOCAP_OBJECT_POSE)
    p, o = msg.pose.position, msg.pose.orientation
    pos = finite_vector((p.x, p.y, p.z), f"{names.MOCAP_OBJECT_POSE}.position", 3)
    quat = finite_vector((o.w, o.x, o.y, o.z), f"{names.MOCAP_OBJECT_POSE}.orientation", 4)
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"{names.MOCAP_OBJECT_POSE}.orientation: expected a unit quaternion, norm {norm}")
    return from_time_msg(msg.header.stamp), pos, quat


def twist_to_msg(stamp_ns: int, linear: np.ndarray, angular: np.ndarray) -> TwistStamped:
    """Object twist: linear (3,) m/s and angular (3,) rad/s, world frame."""
    lin = finite_vector(linear, f"{names.MOCAP_OBJECT_TWIST}.linear", 3)
    ang = finite_vector(angular, f"{names.MOCAP_OBJECT_TWIST}.angular", 3)
    msg = TwistStamped()
    msg.header.stamp = to_time_msg(stamp_ns)
    msg.header.frame_id = names.WORLD_FRAME
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in lin)
    msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (float(v) for v in ang)
    return msg


def twist_from_msg(msg: TwistStamped) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp_ns, linear (3,), angular (3,)) from a TwistStamped."""
    _check_frame(msg.header.frame_id, names.MOCAP_OBJECT_TWIST)
    lin, ang = msg.twist.linear, msg.twist.angular
    return (
        from_time_msg(msg.header.stamp),
        finite_vector((lin.x, lin.y, lin.z), f"{names.MOCAP_OBJECT_TWIST}.linear", 3),
        finite_vector((ang.x, ang.y, ang.z), f"{names.MOCAP_OBJECT_TWIST}.angular", 3),
    )


VALVE_LABEL = "valves"


def valves_to_msg(commands: np.ndarray) -> Float64MultiArray:
    """40 valve commands (in `CYLINDER_NAMES` order) as a Float64MultiArray."""
    vec = finite_vector(commands, names.VALVE_COMMANDS, layout.N_CYLINDERS)
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=VALVE_LABEL, size=layout.N_CYLINDERS, stride=layout.N_CYLINDERS)
    ]
    msg.data = to_double_array(vec)
    return msg


def valves_from_msg(msg: Float64MultiArray) -> np.ndarray:
    """Decode 40 valve commands; wrong length or non-finite values raise ValueError.

    Range is not checked here: the hand driver clips to [-1, 1] and counts.
    """
    dims = msg.layout.dim
    if dims and (dims[0].label != VALVE_LABEL or dims[0].size != layout.N_CYLINDERS):
        raise ValueError(
            f"{names.VALVE_COMMANDS}.layout: expected dim {VALVE_LABEL!r} of size "
            f"{layout.N_CYLINDERS}, got {dims[0].label!r} of size {dims[0].size}"
        )
    return finite_vector(msg.data, f"{names.VALVE_COMMANDS}.data", layout.N_CYLINDERS)
