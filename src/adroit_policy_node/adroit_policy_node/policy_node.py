"""The 20 Hz controller node (`ros2 run adroit_policy_node policy`).

Wires the sensor topics, ``policy``, the ``run_episode`` action, ``samples``,
``valve_commands`` and ``/diagnostics`` to `PolicySession`, the ROS-free state
machine that decides everything below (frames, policies, episodes, counters);
this module declares the parameters, decodes and encodes messages, runs the
timers and publishes.

Timing (parameter ``timing``, docs/architecture.md, Time modes):

* ``lockstep``: commands only during an episode. A `run_episode` goal starts from the
  newest complete frame not yet used (normally the sim's frame 0 after the
  learner's ``reset``) and each further complete frame is answered exactly once;
  the final frame x_T is recorded, not answered.
* ``realtime``: ticks at ``rate_hz`` on the newest message of each stream.
  With ``sync_to_frames`` (default) the ticks are phase-locked to the arrival of
  complete frames (`FrameSyncedSchedule`), so each command is computed on a
  frame that has just arrived; a fallback check keeps the rate when no frame
  comes. Without it a free-running timer ticks. When a stream is older than
  ``max_sensor_age_s`` a tick sends `SAFE_COMMAND` (stale sensors also end a
  running episode with a fault). Outside an episode the valves hold
  (`SAFE_COMMAND`) before the first episode and for ``post_episode.vent_after_s``
  after each one, then vent (-1) until the next (`PostEpisodeValves`).

The active policy, wherever it came from (``policy`` or ``policy_file``), is
re-published on ``active_policy`` (latched), so ``ros2 topic echo`` shows what
runs; when it is dropped nothing is there and /diagnostics says why.

The hand: the sim publishes its driver's description on ``hand_info`` (latched).
Until it arrives the node assumes every sensor is measured; then frames need
only the streams the hand has, observations of missing sensors are left out of
frames and samples, and a policy that reads a missing sensor is refused (an
active one deactivated: ``policy_version`` -1), with a message naming the sensor
and the driver (`PolicySession.set_hand`).

Diagnostics: the status's level follows the current problems (stale sensors now;
a fault, refusal or dropped message in the last few seconds) and its message
says what they are; the counters since the start are values.

Concurrency: `run_episode` is an action (`episode_action`): its execute coroutine
awaits the episode's end, so the node never blocks a thread, and a goal sent during
an episode is aborted at once with the reason. `main` spins a single-threaded
executor: rclpy's multi-threaded executor cost three times the CPU per message here
(measured 12 % vs 40 % at 150 sensor messages/s), and every callback is short. The
callback groups and the lock keep the node correct when it is composed into a
multi-threaded executor.
"""

from __future__ import annotations

import threading
import time
import weakref
from collections.abc import Callable

from adroit_msgs_py.layout import layout_by_name
from adroit_msgs_py.node_base import AdroitNode
from adroit_msgs_py.node_main import ParameterRefused, run_node
from adroit_msgs_py.payloads import Sample
from adroit_msgs_py.policy_payloads import decode_policy
from adroit_msgs_py.timing import CONTROL_RATE_HZ
from adroit_sim_node.driver import Capabilities
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from adroit_msgs_py import names, qos, realtime, sensors
from adroit_policy_node.controller import KIND_NEURAL_NETWORK, Controller
from adroit_policy_node.episode import FRESH_SEED, INT_MAX, episode_config
from adroit_policy_node.episode_action import EpisodeActionServer
from adroit_policy_node.health import LEVEL_ERROR, LEVEL_OK, LEVEL_WARN
from adroit_policy_node.noise import DEFAULT_SIGMA_STEPS
from adroit_policy_node.policy_files import load_policy
from adroit_policy_node.schedule import FrameSyncedSchedule
from adroit_policy_node.session import DEFAULT_VENT_AFTER_S, PARAM_POLICY_FILE, PolicySession, SessionOutputs

PARAM_NOISE_SIGMA = names.PARAM_EPISODE_NOISE_SIGMA
PARAM_FRAME_TIMEOUT = "episode.frame_timeout_s"
PARAM_DIAGNOSTICS_PERIOD = "diagnostics_period_s"
PARAM_SYNC_TO_FRAMES = "sync_to_frames"
PARAM_VENT_AFTER = "post_episode.vent_after_s"
CHECKS_PER_PERIOD = 4
"""Realtime, synced: how often per control period the fallback check runs."""
WATCHDOG_PERIOD_S = 0.1
"""How often a lockstep episode is checked for a missing frame."""
DIAGNOSTIC_LEVELS = {LEVEL_OK: DiagnosticStatus.OK, LEVEL_WARN: DiagnosticStatus.WARN,
                     LEVEL_ERROR: DiagnosticStatus.ERROR}


def _decode_joints(msg: JointState) -> tuple[int, dict]:
    r = sensors.JOINTS.from_msg(msg)
    return r.stamp_ns, {"q": r.position, "qdot": r.velocity, "joint_effort": r.effort}


def _decode_cylinders(msg: JointState) -> tuple[int, dict]:
    r = sensors.CYLINDERS.from_msg(msg)
    return r.stamp_ns, {"pressure": r.position, "tendon_force": r.effort}


def _decode_tactile(msg: JointState) -> tuple[int, dict]:
    r = sensors.TACTILE.from_msg(msg)
    return r.stamp_ns, {"tactile": r.effort}


def _decode_markers(msg: PoseArray) -> tuple[int, dict]:
    stamp, pts = sensors.markers_from_msg(msg)
    return stamp, {"markers": pts.reshape(-1)}


def _decode_pose(msg: PoseStamped) -> tuple[int, dict]:
    stamp, pos, quat = sensors.pose_from_msg(msg)
    return stamp, {"obj_pos": pos, "obj_quat": quat}


def _decode_twist(msg: TwistStamped) -> tuple[int, dict]:
    stamp, lin, ang = sensors.twist_from_msg(msg)
    return stamp, {"obj_linvel": lin, "obj_angvel": ang}


STREAM_DECODERS: dict[str, tuple[type, Callable]] = {
    names.JOINT_STATES: (JointState, _decode_joints),
    names.CYLINDER_STATES: (JointState, _decode_cylinders),
    names.TACTILE_STATES: (JointState, _decode_tactile),
    names.MOCAP_MARKERS: (PoseArray, _decode_markers),
    names.MOCAP_OBJECT_POSE: (PoseStamped, _decode_pose),
    names.MOCAP_OBJECT_TWIST: (TwistStamped, _decode_twist),
}


def _descriptor(description: str, read_only: bool = False, int_range: tuple[int, int] | None = None,
                float_range: tuple[float, float] | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if int_range:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    if float_range:
        d.floating_point_range = [FloatingPointRange(from_value=float_range[0], to_value=float_range[1], step=0.0)]
    return d



class PolicyNode(AdroitNode):
    """The controller node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(names.POLICY_NODE, **kwargs)
        self._declare_parameters()
        self.timing = self.get_parameter(names.PARAM_TIMING).value
        if self.timing not in names.TIMINGS:
            raise ParameterRefused(names.PARAM_TIMING, f"expected one of {names.TIMINGS}, got {self.timing!r}")
        try:
            self.layout = layout_by_name(self.get_parameter(names.PARAM_STATE_LAYOUT).value)
        except ValueError as err:
            raise ParameterRefused(names.PARAM_STATE_LAYOUT, str(err)) from None
        # Reentrant: closing an episode publishes diagnostics, which read the same state.
        self._lock = threading.RLock()
        self._draining = False
        schedule = None
        if self.timing == names.TIMING_REALTIME and self.get_parameter(PARAM_SYNC_TO_FRAMES).value:
            schedule = FrameSyncedSchedule(1.0 / self.get_parameter(names.PARAM_RATE_HZ).value)
        self._session = PolicySession(
            self.layout, self.timing,
            SessionOutputs(command=self._publish_command, sample=self._publish_sample,
                           activated=self._on_activated, deactivated=self._on_deactivated, log=self._log),
            meta={"layout": self.layout.name, "timing": self.timing, "controller": self.get_fully_qualified_name()},
            schedule=schedule,
            max_sensor_age_s=lambda: self.get_parameter(names.PARAM_MAX_SENSOR_AGE).value,
            vent_after_s=lambda: self.get_parameter(PARAM_VENT_AFTER).value)
        self._wire()
        self._load_policy_file()
        # Last: DDS's threads exist now, and the settings reach them too.
        self._realtime = realtime.declare(self)
        self.get_logger().info(
            f"controller ready: timing={self.timing}, layout={self.layout.name} ({self.layout.dim}), "
            f"streams={list(self._session.streams)}")

    # ----------------------------------------------------------------- setup
    def _declare_parameters(self) -> None:
        p = names
        self.declare_parameter(p.PARAM_RATE_HZ, CONTROL_RATE_HZ, _descriptor(
            "control rate in realtime (Hz)", read_only=True, float_range=(1.0, 1000.0)))
        self.declare_parameter(p.PARAM_TIMING, p.TIMING_REALTIME, _descriptor(
            "realtime: timer at rate_hz on the latest messages; lockstep: answer each complete frame",
            read_only=True))
        self.declare_parameter(p.PARAM_STATE_LAYOUT, "hand", _descriptor(
            "state vector: hand (q, qdot, pressure: 88) or hand_object (100)", read_only=True))
        self.declare_parameter(PARAM_SYNC_TO_FRAMES, True, _descriptor(
            "realtime: phase-lock the ticks to complete sensor frames (false: free-running timer); "
            "a driver that does not stamp the streams of one frame alike needs false", read_only=True))
        self.declare_parameter(p.PARAM_MAX_SENSOR_AGE, 0.1, _descriptor(
            "realtime: a stream not received for longer than this (s) is stale", float_range=(0.001, 60.0)))
        self.declare_parameter(p.PARAM_EPISODE_TICKS, 100, _descriptor(
            "commands per episode (T)", int_range=(1, 100_000)))
        self.declare_parameter(p.PARAM_EPISODE_NOISE_SEED, 0, _descriptor(
            "seed of the exploration noise; -1 draws a fresh one per episode", int_range=(FRESH_SEED, INT_MAX)))
        self.declare_parameter(p.PARAM_EPISODE_NOISE_SCALE, 1.0, _descriptor(
            "multiplies chol_t @ eps_t; 0 turns exploration off", float_range=(0.0, 100.0)))
        self.declare_parameter(PARAM_NOISE_SIGMA, DEFAULT_SIGMA_STEPS, _descriptor(
            "standard deviation of the noise smoothing kernel (steps); 0 = white", float_range=(0.0, 1000.0)))
        self.declare_parameter(PARAM_FRAME_TIMEOUT, 5.0, _descriptor(
            "lockstep: wall time (s) to wait for a frame before the episode fails", float_range=(0.01, 3600.0)))
        self.declare_parameter(p.PARAM_POLICY_VERSION, -1, _descriptor(
            "version of the active policy (-1: none); set by the node, not by clients"))
        self.declare_parameter(PARAM_POLICY_FILE, "", _descriptor(
            "policy file (.npz or .pt) loaded at start-up; empty: wait for the policy topic", read_only=True))
        self.declare_parameter(PARAM_VENT_AFTER, DEFAULT_VENT_AFTER_S, _descriptor(
            "realtime: after an episode the valves hold this long (s), then vent (-1) until the next "
            "episode; 0 vents at once", float_range=(0.0, 86400.0)))
        self.declare_parameter(PARAM_DIAGNOSTICS_PERIOD, 1.0, _descriptor(
            "period of the /diagnostics status (s)", read_only=True, float_range=(0.05, 60.0)))
        self._version_to_set: int | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == names.PARAM_POLICY_VERSION and param.value != self._version_to_set:
                return SetParametersResult(
                    successful=False, reason="policy_version is set by the node when a policy becomes active")
        if any(param.name.startswith("episode.") for param in params):
            with self._lock:  # a client preparing the next episode: hold the valves for its reset
                self._session.post_episode.prepare()
        return SetParametersResult(successful=True)

    def _wire(self) -> None:
        misc_group = MutuallyExclusiveCallbackGroup()
        self._sensor_qos = qos.LOCKSTEP if self.timing == names.TIMING_LOCKSTEP else qos.SENSOR_SUB
        self._sensor_subs = []  # drained together in lockstep (`_drain_sensor_streams`)
        for stream in self._session.streams:
            msg_type, decode = STREAM_DECODERS[stream]
            # One group per stream: each topic stays in order, and a busy stream cannot starve
            # the others (rclpy's executor offers a shared group's first ready subscription first).
            sub = self.create_subscription(msg_type, stream, self._sensor_callback(stream, decode), self._sensor_qos,
                                           callback_group=MutuallyExclusiveCallbackGroup(),
                                           event_callbacks=qos.FRAME_PATH_SUB_EVENTS)
            self._sensor_subs.append(sub)
        self._commands = self.create_publisher(Float64MultiArray, names.VALVE_COMMANDS, qos.COMMAND,
                                               event_callbacks=qos.FRAME_PATH_PUB_EVENTS)
        self._samples = self.create_publisher(Float64MultiArray, names.SAMPLES, qos.SAMPLES)
        self._diagnostics = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._active_policy = self.create_publisher(Float64MultiArray, names.ACTIVE_POLICY, qos.POLICY)
        # The message each validated policy came as, until its controller is gone.
        self._policy_messages: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self.create_subscription(Float64MultiArray, names.POLICY, self._on_policy, qos.POLICY,
                                 callback_group=misc_group)
        self.create_subscription(String, names.HAND_INFO, self._on_hand_info, qos.LATCHED,
                                 callback_group=misc_group)
        self._episodes = EpisodeActionServer(self, self._lock, self._session, self._episode_config,
                                             self._publish_diagnostics)
        period = self.get_parameter(PARAM_DIAGNOSTICS_PERIOD).value
        # Steady timers: every period here is wall time, which use_sim_time must not stop.
        self.create_steady_timer(period, self._publish_diagnostics, callback_group=misc_group)
        if self.timing == names.TIMING_LOCKSTEP:
            self.create_steady_timer(WATCHDOG_PERIOD_S, self._lockstep_watchdog, callback_group=misc_group)
        if self.timing == names.TIMING_REALTIME:
            period = 1.0 / self.get_parameter(names.PARAM_RATE_HZ).value
            if self._session.schedule is not None:
                self.create_steady_timer(period / CHECKS_PER_PERIOD, self._on_check,
                                         callback_group=MutuallyExclusiveCallbackGroup())
            else:
                self.create_steady_timer(period, self._on_tick, callback_group=MutuallyExclusiveCallbackGroup())

    def _load_policy_file(self) -> None:
        path = self.get_parameter(PARAM_POLICY_FILE).value
        if not path:
            return
        # Refusing to start is the loud failure a robot operator needs: no silent fallback. Whatever
        # reading the file raises (truncated, a pickle, a directory, the wrong layout) is that refusal.
        try:
            policy = load_policy(path)
            controller = self._session.validate(policy, self.get_parameter(names.PARAM_EPISODE_TICKS).value)
            self._policy_messages[controller] = policy.to_msg()
        except Exception as err:
            reason = str(err) if isinstance(err, ValueError) else f"{type(err).__name__}: {err}"
            raise ParameterRefused(PARAM_POLICY_FILE, reason) from None
        with self._lock:
            self._session.activate(controller)
        self.get_logger().info(f"loaded {controller.kind} policy v{controller.version} from {path}")

    # ----------------------------------------------------- session callbacks
    def _publish_command(self, u) -> None:
        self._commands.publish(sensors.valves_to_msg(u))  # ValueError on non-finite values: not sent
        self._realtime.after_tick()

    def _publish_sample(self, sample: Sample) -> None:
        self._samples.publish(sample.to_msg())

    def _on_activated(self, controller: Controller) -> None:
        if controller.kind == KIND_NEURAL_NETWORK:
            import torch
            # One 150-wide vector per tick gains nothing from threads, which would compete with the sim.
            torch.set_num_threads(1)
        self._version_to_set = int(controller.version)
        self.set_parameters([Parameter(names.PARAM_POLICY_VERSION, value=int(controller.version))])
        message = self._policy_messages.get(controller)
        if message is not None:
            self._active_policy.publish(message)
        self.get_logger().info(f"active policy: {controller.kind} v{controller.version}")

    def _on_deactivated(self, reason: str) -> None:
        self._version_to_set = -1
        self.set_parameters([Parameter(names.PARAM_POLICY_VERSION, value=-1)])
        # A fresh publisher holds no history: a late reader of active_policy gets nothing rather
        # than the dropped policy; /diagnostics ("active_policy") says why.
        self.destroy_publisher(self._active_policy)
        self._active_policy = self.create_publisher(Float64MultiArray, names.ACTIVE_POLICY, qos.POLICY)

    def _log(self, level: str, message: str) -> None:
        # The session throttles repeated warnings. One call site per level: rclpy keeps a context
        # per call site and refuses a second severity from the same one.
        logger = self.get_logger()
        if level == "error":
            logger.error(message)
        elif level == "warning":
            logger.warning(message)
        else:
            logger.info(message)

    # ------------------------------------------------------ timers, topics
    def _sensor_callback(self, stream: str, decode: Callable) -> Callable:
        def callback(msg) -> None:
            received_s = time.monotonic()
            try:
                stamp_ns, values = decode(msg)
            except ValueError as err:
                with self._lock:
                    self._session.malformed(stream, str(err))
                return
            with self._lock:
                self._session.on_message(stream, stamp_ns, values, received_s)
            if self.timing == names.TIMING_LOCKSTEP and not self._draining:
                self._drain_sensor_streams()
        return callback

    def _drain_sensor_streams(self) -> None:
        """Lockstep: take every sensor message already delivered, whatever its stream, now.

        The sim publishes a frame's messages one after another, and rclpy's executor wakes up
        for the first: without this, each of the others costs another wake-up, whose wait set
        rclpy builds again in Python (in interleaved lockstep episodes, everything but physics
        went from 1.9x to 1.6x physics). The take is the executor's own
        (`Subscription.handle.take_message`); a message taken here is not delivered again, and
        each stream's messages are still handled in order."""
        self._draining = True
        try:
            for sub in self._sensor_subs:
                with sub.handle:
                    while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                        sub.callback(taken[0])
        finally:
            self._draining = False

    def _lockstep_watchdog(self) -> None:
        timeout = self.get_parameter(PARAM_FRAME_TIMEOUT).value
        with self._lock:
            self._session.watchdog(timeout)

    def _on_check(self) -> None:
        with self._lock:
            self._session.on_check(time.monotonic())

    def _on_tick(self) -> None:
        with self._lock:
            self._session.tick()

    def _on_policy(self, msg: Float64MultiArray) -> None:
        try:
            controller = self._session.validate(decode_policy(msg), self.get_parameter(names.PARAM_EPISODE_TICKS).value)
            self._policy_messages[controller] = msg
        except ValueError as err:  # PolicyRefused is a ValueError
            with self._lock:
                self._session.refuse_policy(str(err))
            self._publish_diagnostics()
            return
        with self._lock:
            self._session.accept_policy(controller)

    def _on_hand_info(self, msg: String) -> None:
        try:
            hand = Capabilities.from_json(msg.data)
        except ValueError as err:  # ConfigurationError (a declaration out of the contract) is one
            with self._lock:
                self._session.health.event("hand_info", LEVEL_WARN, f"{names.HAND_INFO} ignored: {err}")
            self.get_logger().error(f"{names.HAND_INFO} ignored, keeping the previous description: {err}")
        else:
            with self._lock:
                self._session.set_hand(hand)
        self._publish_diagnostics()

    # -------------------------------------------------------------- episodes
    def _episode_config(self):
        return episode_config(self.get_parameter(names.PARAM_EPISODE_TICKS).value,
                              self.get_parameter(names.PARAM_EPISODE_NOISE_SEED).value,
                              self.get_parameter(names.PARAM_EPISODE_NOISE_SCALE).value,
                              self.get_parameter(PARAM_NOISE_SIGMA).value)

    # ------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        # The sensor subscriptions have no QoS event handlers (qos.FRAME_PATH_SUB_EVENTS): a
        # publisher they cannot match is found here, from the graph, once per report.
        unmatched = [line for stream in self._session.streams
                     for line in qos.incompatible_publishers(self, self.resolve_topic_name(stream), self._sensor_qos)]
        with self._lock:
            self._session.health.condition("qos", LEVEL_ERROR, "incompatible QoS: " + "; ".join(unmatched)
                                           if unmatched else None)
            status = self._session.status()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [DiagnosticStatus(
            level=DIAGNOSTIC_LEVELS[status.level],
            name=self.get_fully_qualified_name(), hardware_id="adroit_controller", message=status.message,
            values=[KeyValue(key=k, value=v)
                    for k, v in {**status.values, "realtime": self._realtime.describe()}.items()])]
        self._diagnostics.publish(array)


def main(args: list[str] | None = None) -> int:
    """`ros2 run` entry point (see adroit_msgs_py.node_main for the executor choice)."""
    return run_node(PolicyNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
