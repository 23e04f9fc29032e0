"""Helpers for the controller's graph tests: module-scoped processes, parameters, a scripted sim."""

from __future__ import annotations

import threading

import numpy as np
from adroit_msgs_py.geometry import rotvec_to_quat
from adroit_msgs_py.layout import N_CYLINDERS, N_JOINTS, N_TOUCH
from adroit_msgs_py.stamps import NS_PER_S
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.parameter import Parameter, parameter_value_to_python
from rosgraph import allocate_module_domain_id, wait_for
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from adroit_policy_node.episode_action import EpisodeGoal, episode_client

from adroit_msgs_py import names, qos, sensors

PERIOD_NS = round(CONTROL_PERIOD_S * NS_PER_S)


def module_domain_id() -> int:
    """A ROS_DOMAIN_ID for one test module's graph."""
    return allocate_module_domain_id()


_clients: dict[tuple[int, str], tuple[object, object]] = {}


def _client(ros_node, name: str, create):
    """The client `create(rclpy node)` makes for `name`, made once per test node.

    The cache keeps the rclpy node beside its client: a closed test node's id can be
    reused by a new one, whose calls must not go to the old node's client."""
    key = (id(ros_node), name)
    if key not in _clients or _clients[key][0] is not ros_node.node:
        _clients[key] = (ros_node.node, create(ros_node.node))
    return _clients[key][1]


def call(ros_node, srv_type, name: str, request, timeout: float = 30.0):
    """Call a service through one client per (test node, service), created once.

    A client created just before its first request can lose the response while
    discovery is still matching it; polling loops therefore reuse their client.
    """
    def create(node):
        client = node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        return client

    future = _client(ros_node, name, create).call_async(request)
    assert wait_for(future.done, timeout), f"service {name} did not answer in {timeout} s"
    return future.result()


def set_params(ros_node, node_name: str, values: dict) -> list:
    """Set parameters of `/adroit/<node_name>`; returns the SetParametersResult list."""
    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return call(ros_node, SetParameters, f"{node_name}/set_parameters", request).results


def get_param(ros_node, node_name: str, name: str):
    response = call(ros_node, GetParameters, f"{node_name}/get_parameters", GetParameters.Request(names=[name]))
    return parameter_value_to_python(response.values[0])


def _episode_client(ros_node):
    def create(node):
        client = episode_client(node)
        assert client.wait_for_server(timeout_sec=20.0), f"action {names.RUN_EPISODE} not available"
        return client

    return _client(ros_node, "action:" + names.RUN_EPISODE, create)


def run_episode(ros_node, timeout: float = 60.0, policy_version: int = -1) -> tuple[bool, dict]:
    """Send a run_episode goal and wait for its result: (success, summary)."""
    goal = start_episode(ros_node, policy_version)
    assert wait_for(goal.done, timeout), f"run_episode gave no result in {timeout} s"
    return goal.result()


def start_episode(ros_node, policy_version: int = -1) -> EpisodeGoal:
    """Send a run_episode goal without waiting; poll `done()`, then `answer(goal)`."""
    return EpisodeGoal(_episode_client(ros_node), policy_version)


def answer(goal: EpisodeGoal) -> tuple[bool, dict]:
    return goal.result()


def latest_status(diagnostics: list, node_name: str) -> dict[str, str] | None:
    """Key/values of the newest DiagnosticStatus named `node_name` in collected arrays."""
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == node_name:
                return {kv.key: kv.value for kv in status.values} | {"_message": status.message}
    return None


class SensorStream:
    """Publishes `sim` frames at about `rate_hz` from a thread until stopped (then the sensors go stale)."""

    def __init__(self, sim: "ScriptedSim", rate_hz: float = 50.0):
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(sim, 1.0 / rate_hz), daemon=True)
        sent = sim.frames_sent
        self._thread.start()
        assert wait_for(lambda: sim.frames_sent > sent + 20, 10)

    def _run(self, sim: "ScriptedSim", period: float) -> None:
        while not self._stop.wait(period):
            sim.publish_frame()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)


class ScriptedSim:
    """A lockstep stand-in for the sim in the test process: one frame per valve command.

    Frame k carries state values drawn from a seeded generator, so a test can
    compare what the controller recorded with what was sent. `corrupt` makes
    the next frame's joint_states malformed (the controller must drop it).
    `bare`: a hand without touch and joint effort (no tactile_states, empty effort).
    """

    def __init__(self, ros_node, seed: int = 0, object_layout: bool = True, bare: bool = False):
        node = ros_node.node
        self.rng = np.random.default_rng(seed)
        self.object_layout = object_layout
        self.bare = bare
        self.stamp_ns = 0
        self.lock = threading.RLock()
        self.commands: list[np.ndarray] = []
        self.frames_sent = 0
        self.auto_answer = True
        self.pubs = {
            names.JOINT_STATES: node.create_publisher(JointState, names.JOINT_STATES, qos.LOCKSTEP),
            names.CYLINDER_STATES: node.create_publisher(JointState, names.CYLINDER_STATES, qos.LOCKSTEP),
            names.TACTILE_STATES: node.create_publisher(JointState, names.TACTILE_STATES, qos.LOCKSTEP),
            names.MOCAP_MARKERS: node.create_publisher(PoseArray, names.MOCAP_MARKERS, qos.LOCKSTEP),
            names.MOCAP_OBJECT_POSE: node.create_publisher(PoseStamped, names.MOCAP_OBJECT_POSE, qos.LOCKSTEP),
            names.MOCAP_OBJECT_TWIST: node.create_publisher(TwistStamped, names.MOCAP_OBJECT_TWIST, qos.LOCKSTEP),
        }
        node.create_subscription(Float64MultiArray, names.VALVE_COMMANDS, self._on_command, qos.LOCKSTEP)

    def wait_matched(self, timeout: float = 20.0) -> bool:
        sent = [names.JOINT_STATES, names.CYLINDER_STATES] + ([] if self.bare else [names.TACTILE_STATES])
        sent += [names.MOCAP_MARKERS, names.MOCAP_OBJECT_POSE, names.MOCAP_OBJECT_TWIST] if self.object_layout else []
        pubs = [self.pubs[s] for s in sent]
        return wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs), timeout)

    def _on_command(self, msg: Float64MultiArray) -> None:
        with self.lock:
            self.commands.append(np.array(msg.data))
        if self.auto_answer:
            self.publish_frame()

    def publish_frame(self, yaw: float = 0.0, malformed: str | None = None, stamp_ns: int | None = None,
                      only: str | None = None) -> None:
        """Publish one complete frame (or only its `only` stream); `malformed` names a stream to
        send a broken message on instead."""
        with self.lock:  # one frame at a time: the executor's command thread and the test both publish
            self._publish_frame(yaw, malformed, stamp_ns, only)

    def _publish_frame(self, yaw: float, malformed: str | None, stamp_ns: int | None, only: str | None) -> None:
        self.stamp_ns = self.stamp_ns + PERIOD_NS if stamp_ns is None else stamp_ns
        stamp, rng = self.stamp_ns, self.rng
        self.frames_sent += 1
        msgs = {
            names.JOINT_STATES: sensors.JOINTS.to_msg(stamp, position=rng.uniform(-0.2, 0.5, N_JOINTS),
                                                      velocity=rng.normal(0, 0.1, N_JOINTS),
                                                      effort=None if self.bare else rng.normal(0, 0.01, N_JOINTS)),
            names.CYLINDER_STATES: sensors.CYLINDERS.to_msg(stamp, position=rng.uniform(50, 300, N_CYLINDERS),
                                                            velocity=rng.normal(0, 10, N_CYLINDERS),
                                                            effort=rng.uniform(0, 40, N_CYLINDERS)),
            names.TACTILE_STATES: sensors.TACTILE.to_msg(stamp, effort=rng.uniform(0, 2, N_TOUCH)),
        }
        if self.bare:
            del msgs[names.TACTILE_STATES]
        if self.object_layout:
            msgs[names.MOCAP_MARKERS] = sensors.markers_to_msg(stamp, rng.normal(0, 0.1, (2, 3)))
            msgs[names.MOCAP_OBJECT_POSE] = sensors.pose_to_msg(stamp, rng.normal(0, 0.1, 3),
                                                                 rotvec_to_quat(np.array([0.0, 0.0, yaw])))
            msgs[names.MOCAP_OBJECT_TWIST] = sensors.twist_to_msg(stamp, rng.normal(0, 0.1, 3), rng.normal(0, 0.1, 3))
        if malformed is not None:
            broken = msgs[malformed]
            if isinstance(broken, JointState):
                broken.name = broken.name[:-1]
            else:
                broken.header.frame_id = "camera"
        for stream, msg in msgs.items():
            if only is None or stream == only:
                self.pubs[stream].publish(msg)
