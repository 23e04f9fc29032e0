"""The sensor topics of one hand: a publisher per measured stream, and a frame as messages.

Only what the driver measures gets a publisher (`driver.SENSOR_GROUPS`): no `tactile_states`
without touch sensors, no `mocap/*` without motion capture or without an object;
`joint_states` effort and `cylinder_states` velocity stay empty when not measured. Every
topic of a frame carries one stamp, and in lockstep /clock carries it too.

The stamp is the driver's time of measurement. In lockstep, and for drivers that stamp with
system time, it is published as it is; a simulation's own time in realtime is offset onto
the ROS clock: after each reset (`reanchor`) the offset is the smallest publish time minus
simulation time seen so far, so no frame is stamped later than it is published (a late first
frame would otherwise stamp every later one in the future). Stamps never go backwards.
"""

from __future__ import annotations

from adroit_msgs_py.stamps import to_time_msg
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from adroit_msgs_py import names, qos, sensors
from adroit_sim_node.driver import (
    SENSOR_OBJECT_POSE,
    SENSOR_TOUCH,
    STAMPS_SIMULATION,
    Capabilities,
    HandReading,
)


def frame_messages(r: HandReading, stamp: int, touch: bool = True, mocap: bool = True,
                   clock: bool = True) -> dict[str, object]:
    """The messages of the frame `r` stamped `stamp` ns, by topic, in the order they go out:
    /clock (if `clock`), joints, cylinders, tactile (if `touch`), motion capture (if `mocap`)."""
    msgs: dict[str, object] = {}
    if clock:
        msgs[names.CLOCK] = Clock(clock=to_time_msg(stamp))
    msgs[names.JOINT_STATES] = sensors.JOINTS.to_msg(stamp, position=r.q, velocity=r.qdot, effort=r.joint_effort)
    msgs[names.CYLINDER_STATES] = sensors.CYLINDERS.to_msg(
        stamp, position=r.pressure_kpa, velocity=r.pressure_rate_kpa_s, effort=r.tendon_force_n)
    if touch:
        msgs[names.TACTILE_STATES] = sensors.TACTILE.to_msg(stamp, effort=r.touch_n)
    if mocap:
        msgs[names.MOCAP_MARKERS] = sensors.markers_to_msg(stamp, r.markers)
        msgs[names.MOCAP_OBJECT_POSE] = sensors.pose_to_msg(stamp, r.obj_pos, r.obj_quat_wxyz)
        msgs[names.MOCAP_OBJECT_TWIST] = sensors.twist_to_msg(stamp, r.obj_linvel, r.obj_angvel)
    return msgs


class FramePublisher:
    """The sensor publishers of a sim node (see the module docstring)."""

    def __init__(self, node, caps: Capabilities, has_object: bool, lockstep: bool):
        profile = qos.LOCKSTEP if lockstep else qos.SENSOR_PUB

        def publisher(msg_type, topic, qos_profile=profile):
            return node.create_publisher(msg_type, topic, qos_profile, event_callbacks=qos.FRAME_PATH_PUB_EVENTS)

        self.joints = publisher(JointState, names.JOINT_STATES)
        self._cylinders = publisher(JointState, names.CYLINDER_STATES)
        self._tactile = publisher(JointState, names.TACTILE_STATES) if SENSOR_TOUCH in caps.measures else None
        self._mocap = None
        if has_object and SENSOR_OBJECT_POSE in caps.measures:
            self._mocap = (publisher(PoseArray, names.MOCAP_MARKERS), publisher(PoseStamped, names.MOCAP_OBJECT_POSE),
                           publisher(TwistStamped, names.MOCAP_OBJECT_TWIST))
        self._clock = publisher(Clock, names.CLOCK, qos.CLOCK) if lockstep else None
        self._by_topic = {names.CLOCK: self._clock, names.JOINT_STATES: self.joints,
                          names.CYLINDER_STATES: self._cylinders, names.TACTILE_STATES: self._tactile}
        if self._mocap is not None:
            self._by_topic.update(zip((names.MOCAP_MARKERS, names.MOCAP_OBJECT_POSE, names.MOCAP_OBJECT_TWIST),
                                      self._mocap))
        self._node = node
        self._offset_stamps = not lockstep and caps.stamps == STAMPS_SIMULATION
        self._offset: int | None = None
        self.last_stamp = -1
        """The stamp of the last frame published, ns (-1 before the first)."""

    def reanchor(self) -> None:
        """Offset a simulation's time onto the ROS clock again at the next frame (after a reset)."""
        self._offset = None

    def _stamp(self, raw: int) -> int:
        if not self._offset_stamps:
            return raw
        lag = self._node.get_clock().now().nanoseconds - raw
        if self._offset is None or lag < self._offset:
            self._offset = lag
        return max(raw + self._offset, self.last_stamp + 1)

    def sensor_publishers(self) -> list:
        """Every sensor topic's publisher (for the lockstep reset's wait for readers)."""
        return ([self.joints, self._cylinders] + ([self._tactile] if self._tactile else [])
                + list(self._mocap or ()))

    def publish(self, r: HandReading) -> int:
        """Publish the frame `r` on every topic (and /clock in lockstep); returns its stamp, ns."""
        stamp = self.last_stamp = self._stamp(int(r.stamp_ns))
        msgs = frame_messages(r, stamp, touch=self._tactile is not None, mocap=self._mocap is not None,
                              clock=self._clock is not None)
        for topic, msg in msgs.items():
            self._by_topic[topic].publish(msg)
        return stamp
