"""The topics of a demonstration recording, how each is decoded and validated, and the
``custom_data`` keys the recording carries.

A demonstration is the operator's input (the glove), what the hand did (joint,
cylinder, tactile and motion-capture streams of the hand driver) and the valve
commands that drove it. Names are the contract's relative names
(`adroit_msgs_py.names`), resolved in a namespace (default ``/adroit``).

The rosbag2 ``custom_data`` of a recording (free strings, part of the file format):
`NAMESPACE_KEY` (every recording), and from `adroit demo record --operator`
`TIMING_KEY`, `HEADING_KEY`, `STEPS_KEY` and `OPERATOR_KEY`. Files written before the
heading had its one name store it under `LEGACY_HEADING_KEY`; readers accept both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from adroit_msgs_py import names, sensors

NAMESPACE_KEY = "adroit/namespace"
"""rosbag2 ``custom_data`` key under which the recorder stores the graph's namespace."""
TIMING_KEY = "adroit/timing"
"""rosbag2 ``custom_data`` key: the recorded graph's timing, ``lockstep`` or ``realtime``
(how the loader places the inputs, `demo.resample`)."""
HEADING_KEY = "adroit/heading_rad"
"""rosbag2 ``custom_data`` key: the tube's initial heading (rad) the scene was reset to."""
LEGACY_HEADING_KEY = "adroit/object_yaw_rad"
"""`HEADING_KEY` as recordings made before its rename spell it (read, never written)."""
STEPS_KEY = "adroit/demo_steps"
"""rosbag2 ``custom_data`` key: the demonstration's length T in control periods (the recording may run on)."""
OPERATOR_KEY = "adroit/operator"
"""rosbag2 ``custom_data`` key: who demonstrated (e.g. ``scripted``)."""


@dataclass(frozen=True)
class DemoTopic:
    """One recorded stream.

    Attributes:
        name: contract name, relative (e.g. ``joint_states``).
        msg_type: the rclpy message class.
        type_name: ROS type name, e.g. ``sensor_msgs/msg/JointState``.
        decode: the contract decoder; raises ValueError on a message that breaks the contract.
        sensor_time: whether the stream is stamped with the hand driver's frame time
            (the sensor time base); otherwise it is an input (glove, commands).
    """

    name: str
    msg_type: type
    type_name: str
    decode: Callable
    sensor_time: bool


GLOVE = DemoTopic(names.GLOVE_JOINT_STATES, JointState, "sensor_msgs/msg/JointState",
                  sensors.GLOVE.from_msg, False)
JOINTS = DemoTopic(names.JOINT_STATES, JointState, "sensor_msgs/msg/JointState",
                   sensors.JOINTS.from_msg, True)
CYLINDERS = DemoTopic(names.CYLINDER_STATES, JointState, "sensor_msgs/msg/JointState",
                      sensors.CYLINDERS.from_msg, True)
TACTILE = DemoTopic(names.TACTILE_STATES, JointState, "sensor_msgs/msg/JointState",
                    sensors.TACTILE.from_msg, True)
MARKERS = DemoTopic(names.MOCAP_MARKERS, PoseArray, "geometry_msgs/msg/PoseArray",
                    sensors.markers_from_msg, True)
OBJECT_POSE = DemoTopic(names.MOCAP_OBJECT_POSE, PoseStamped, "geometry_msgs/msg/PoseStamped",
                        sensors.pose_from_msg, True)
OBJECT_TWIST = DemoTopic(names.MOCAP_OBJECT_TWIST, TwistStamped, "geometry_msgs/msg/TwistStamped",
                         sensors.twist_from_msg, True)
VALVES = DemoTopic(names.VALVE_COMMANDS, Float64MultiArray, "std_msgs/msg/Float64MultiArray",
                   sensors.valves_from_msg, False)

DEMO_TOPICS: tuple[DemoTopic, ...] = (
    GLOVE, JOINTS, CYLINDERS, TACTILE, MARKERS, OBJECT_POSE, OBJECT_TWIST, VALVES,
)
"""Everything `adroit demo record` records, in this order."""


def resolve(namespace: str, name: str) -> str:
    """Fully qualified topic name of relative `name` in `namespace` (``/adroit`` + ``joint_states``)."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/")
    return f"{ns.rstrip('/')}/{name}"


def has_header(msg_type: type) -> bool:
    """Whether the message's first field is a ``std_msgs/Header`` (its stamp leads the CDR payload)."""
    fields = list(msg_type.get_fields_and_field_types().items())
    return bool(fields) and fields[0] == ("header", "std_msgs/Header")
