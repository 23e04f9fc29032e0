"""The 20 Hz controller node (`ros2 run adroit_policy_node policy`).

Wires the sensor topics, ``policy``, ``run_episode``, ``samples``,
``valve_commands`` and ``/diagnostics`` to the ROS-free core: `FrameAssembler`
(frames), `build_controller` (policies) and `EpisodeRunner` (episodes).

Timing (parameter ``timing``, DESIGN.md section 4):

* ``lockstep``: commands only during an episode. `run_episode` starts from the
  newest complete frame not yet used (normally the sim's frame 0 after the
  learner's ``reset``) and each further complete frame is answered exactly once;
  the final frame x_T is recorded, not answered.
* ``realtime``: ticks at ``rate_hz`` on the newest message of each stream.
  With ``sync_to_frames`` (default) the ticks are phase-locked to the arrival of
  complete frames (`FrameSyncedSchedule`), so each command is computed on a
  frame that has just arrived; a fallback check keeps the rate when no frame
  comes. Without it a free-running timer ticks. Outside an episode, or when a
  stream is older than ``max_sensor_age_s``, a tick sends `SAFE_COMMAND` (stale
  sensors also end a running episode with a fault).

Concurrency: `run_episode` is a coroutine that awaits the episode's end, so
the node never blocks a thread, and a second request during an episode is
answered (refused) at once. `main` spins a single-threaded executor: rclpy's
multi-threaded executor cost three times the CPU per message here (measured
12 % vs 40 % at 150 sensor messages/s), and every callback is short. The
callback groups and the lock keep the node correct when it is composed into a
multi-threaded executor.
"""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from adroit_msgs_py.node_main import run_node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, sensors
from adroit_msgs_py.layout import layout_by_name
from adroit_msgs_py.policy_payloads import decode_policy
from adroit_policy_node.controller import KIND_NEURAL_NETWORK, Controller, PolicyRefused, build_controller, check_horizon
from adroit_policy_node.episode import SAFE_COMMAND, EpisodeConfig, EpisodeRunner, Frame, PolicyFault
from adroit_policy_node.frames import FrameAssembler
from adroit_policy_node.noise import DEFAULT_SIGMA_STEPS
from adroit_policy_node.policy_files import load_policy
from adroit_policy_node.schedule import FrameSyncedSchedule

PARAM_NOISE_SIGMA = names.PARAM_EPISODE_NOISE_SIGMA
PARAM_FRAME_TIMEOUT = "episode.frame_timeout_s"
PARAM_POLICY_FILE = "policy_file"
PARAM_DIAGNOSTICS_PERIOD = "diagnostics_period_s"
PARAM_SYNC_TO_FRAMES = "sync_to_frames"
CHECKS_PER_PERIOD = 4
"""Realtime, synced: how often per control period the fallback check runs."""
FRESH_SEED = -1
"""``episode.noise_seed`` = -1 draws a fresh seed per episode (recorded in the sample's meta)."""
STATS_WINDOW = 2000
"""Ticks kept for the timing statistics reported on /diagnostics."""
WATCHDOG_PERIOD_S = 0.1
"""How often a lockstep episode is checked for a missing frame."""
INT_MAX = 2**62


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


@dataclass
class _Episode:
    """One requested episode; `runner` exists once its first frame is there."""

    config: EpisodeConfig
    controller: Controller
    sample_id: str
    started_s: float
    last_progress_s: float
    runner: EpisodeRunner | None = None
    done: Future = field(default_factory=Future)
    fault: str | None = None
    published_sample: bool = False


@dataclass
class _Counters:
    malformed: dict[str, int] = field(default_factory=dict)
    stale_ticks: int = 0
    policies_accepted: int = 0
    policies_refused: int = 0
    last_refusal: str = ""
    episodes: int = 0
    faults: int = 0
    last_fault: str = ""
    non_finite_blocked: int = 0
    commands: int = 0


def _descriptor(description: str, read_only: bool = False, int_range: tuple[int, int] | None = None,
                float_range: tuple[float, float] | None = None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description, read_only=read_only)
    if int_range:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    if float_range:
        d.floating_point_range = [FloatingPointRange(from_value=float_range[0], to_value=float_range[1], step=0.0)]
    return d


class PolicyNode(Node):
    """The controller node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(names.POLICY_NODE, **kwargs)
        self._declare_parameters()
        self.timing = self.get_parameter(names.PARAM_TIMING).value
        if self.timing not in names.TIMINGS:
            raise ValueError(f"{names.PARAM_TIMING}: expected one of {names.TIMINGS}, got {self.timing!r}")
        self.layout = layout_by_name(self.get_parameter(names.PARAM_STATE_LAYOUT).value)
        # Reentrant: closing an episode publishes diagnostics, which read the same state.
        self._lock = threading.RLock()
        self._assembler = FrameAssembler(self.layout)
        self._fresh: Frame | None = None
        self._controller: Controller | None = None
        self._pending: Controller | None = None
        self._episode: _Episode | None = None
        self._counters = _Counters()
        self._stats: dict[str, deque] = {k: deque(maxlen=STATS_WINDOW) for k in ("period", "compute", "age")}
        self._last_tick_s: float | None = None
        self._stale_now: tuple[str, ...] = ()
        self._episode_index = 0
        self._schedule: FrameSyncedSchedule | None = None
        self._wire()
        self._load_policy_file()
        self.get_logger().info(
            f"controller ready: timing={self.timing}, layout={self.layout.name} ({self.layout.dim}), "
            f"streams={list(self._assembler.streams)}")

    # ----------------------------------------------------------------- setup
    def _declare_parameters(self) -> None:
        p = names
        self.declare_parameter(p.PARAM_RATE_HZ, 20.0, _descriptor(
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
        self.declare_parameter(PARAM_DIAGNOSTICS_PERIOD, 1.0, _descriptor(
            "period of the /diagnostics status (s)", read_only=True, float_range=(0.05, 60.0)))
        self._version_to_set: int | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == names.PARAM_POLICY_VERSION and param.value != self._version_to_set:
                return SetParametersResult(
                    successful=False, reason="policy_version is set by the node when a policy becomes active")
        return SetParametersResult(successful=True)

    def _wire(self) -> None:
        misc_group = MutuallyExclusiveCallbackGroup()
        sensor_qos = qos.LOCKSTEP if self.timing == names.TIMING_LOCKSTEP else qos.SENSOR_SUB
        for stream in self._assembler.streams:
            msg_type, decode = STREAM_DECODERS[stream]
            # One group per stream: each topic stays in order, and a busy stream cannot starve
            # the others (rclpy's executor offers a shared group's first ready subscription first).
            self.create_subscription(msg_type, stream, self._sensor_callback(stream, decode), sensor_qos,
                                     callback_group=MutuallyExclusiveCallbackGroup())
            self._counters.malformed[stream] = 0
        self._commands = self.create_publisher(Float64MultiArray, names.VALVE_COMMANDS, qos.COMMAND)
        self._samples = self.create_publisher(Float64MultiArray, names.SAMPLES, qos.SAMPLES)
        self._diagnostics = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.create_subscription(Float64MultiArray, names.POLICY, self._on_policy, qos.POLICY,
                                 callback_group=misc_group)
        self.create_service(Trigger, names.RUN_EPISODE, self._on_run_episode,
                            callback_group=ReentrantCallbackGroup())
        period = self.get_parameter(PARAM_DIAGNOSTICS_PERIOD).value
        self.create_timer(period, self._publish_diagnostics, callback_group=misc_group)
        if self.timing == names.TIMING_LOCKSTEP:
            self.create_timer(WATCHDOG_PERIOD_S, self._lockstep_watchdog, callback_group=misc_group)
        if self.timing == names.TIMING_REALTIME:
            period = 1.0 / self.get_parameter(names.PARAM_RATE_HZ).value
            if self.get_parameter(PARAM_SYNC_TO_FRAMES).value:
                self._schedule = FrameSyncedSchedule(period)
                self.create_timer(period / CHECKS_PER_PERIOD, self._on_check,
                                  callback_group=MutuallyExclusiveCallbackGroup())
            else:
                self.create_timer(period, self._on_tick, callback_group=MutuallyExclusiveCallbackGroup())

    def _load_policy_file(self) -> None:
        path = self.get_parameter(PARAM_POLICY_FILE).value
        if not path:
            return
        # Refusing to start is the loud failure a robot operator needs: no silent fallback.
        controller = build_controller(load_policy(path), self.layout)
        check_horizon(controller, self.get_parameter(names.PARAM_EPISODE_TICKS).value)
        with self._lock:
            self._activate(controller)
        self.get_logger().info(f"loaded {controller.kind} policy v{controller.version} from {path}")

    # --------------------------------------------------------------- sensors
    def _sensor_callback(self, stream: str, decode: Callable) -> Callable:
        def callback(msg) -> None:
            received_s = time.monotonic()
            try:
                stamp_ns, values = decode(msg)
            except ValueError as err:
                self._malformed(stream, str(err))
                return
            with self._lock:
                try:
                    frame = self._assembler.add(stream, stamp_ns, values, received_s)
                except ValueError as err:
                    self._malformed(stream, f"frame assembly: {err}")
                    return
                if frame is None:
                    return
                if self.timing == names.TIMING_LOCKSTEP:
                    self._on_lockstep_frame(frame, received_s)
                elif self._schedule is not None and self._schedule.on_frame(received_s):
                    self._on_tick()
        return callback

    def _malformed(self, stream: str, reason: str) -> None:
        with self._lock:
            self._counters.malformed[stream] += 1
        self.get_logger().warning(f"dropped malformed {stream} message: {reason}", throttle_duration_sec=1.0)

    def _on_lockstep_frame(self, frame: Frame, received_s: float) -> None:
        episode = self._episode
        if episode is None:
            self._fresh = frame  # the newest frame not yet used: where the next episode starts
            return
        if episode.runner is None:
            episode.runner = self._make_runner(episode)
        self._answer(episode, frame)
        self._stats["compute"].append(time.monotonic() - received_s)

    def _lockstep_watchdog(self) -> None:
        timeout = self.get_parameter(PARAM_FRAME_TIMEOUT).value
        with self._lock:
            episode = self._episode
            if episode is None or time.monotonic() - episode.last_progress_s <= timeout:
                return
            if episode.runner is None:
                self._end_episode(episode, fault=f"no fresh frame within {timeout} s (reset the sim first)")
            else:
                self._end_episode(episode, fault=f"stalled: no frame for {timeout} s")

    # --------------------------------------------------------------- realtime
    def _on_check(self) -> None:
        with self._lock:
            if self._schedule.on_check(time.monotonic()):
                self._on_tick()

    def _on_tick(self) -> None:
        start_s = time.monotonic()
        with self._lock:
            if self._last_tick_s is not None:
                self._stats["period"].append(start_s - self._last_tick_s)
            self._last_tick_s = start_s
            stale = self._assembler.stale(start_s, self.get_parameter(names.PARAM_MAX_SENSOR_AGE).value)
            self._stale_now = stale
            if stale:
                self._on_stale(stale)
            else:
                self._realtime_step()
            self._stats["compute"].append(time.monotonic() - start_s)
            if not stale:
                self._stats["age"].append(time.monotonic() - self._assembler.latest_received_s())

    def _on_stale(self, stale: tuple[str, ...]) -> None:
        self._counters.stale_ticks += 1
        self._publish_command(SAFE_COMMAND)
        reason = f"stale sensors: {list(stale)} older than {names.PARAM_MAX_SENSOR_AGE}"
        self.get_logger().warning(f"{reason}; sending the safe command", throttle_duration_sec=1.0)
        if self._episode is not None:
            self._end_episode(self._episode, fault=reason)

    def _realtime_step(self) -> None:
        episode = self._episode
        if episode is None:
            self._publish_command(SAFE_COMMAND)
            return
        try:
            frame = self._assembler.latest_frame()
        except (KeyError, ValueError) as err:
            self._publish_command(SAFE_COMMAND)
            self._end_episode(episode, fault=f"no usable frame: {err}")
            return
        if episode.runner is None:
            episode.runner = self._make_runner(episode)
        self._answer(episode, frame)
        if self._episode is None:
            self._publish_command(SAFE_COMMAND)  # ended (final frame recorded, or a fault): hold

    # --------------------------------------------------------------- episodes
    def _make_runner(self, episode: _Episode) -> EpisodeRunner:
        meta = {"layout": self.layout.name, "timing": self.timing, "controller": self.get_fully_qualified_name()}
        return EpisodeRunner(episode.controller, episode.config, episode.sample_id, meta)

    def _answer(self, episode: _Episode, frame: Frame) -> None:
        """Record `frame` in the episode: act on it, or finish with it (lock held)."""
        runner = episode.runner
        episode.last_progress_s = time.monotonic()
        if runner.needs_final_frame:
            self._end_episode(episode, sample_frame=frame)
            return
        try:
            u = runner.act(frame)
        except PolicyFault as err:
            # Nothing is sent for this frame; in realtime the tick then holds the safe command.
            self._counters.non_finite_blocked += 1
            self._end_episode(episode, fault=f"policy stopped: {err}")
            return
        self._publish_command(u)

    def _publish_command(self, u: np.ndarray) -> None:
        try:
            msg = sensors.valves_to_msg(u)  # refuses non-finite values: the last guard before the wire
        except ValueError as err:
            self._counters.non_finite_blocked += 1
            self.get_logger().error(f"command not sent: {err}", throttle_duration_sec=1.0)
            return
        self._commands.publish(msg)
        self._counters.commands += 1

    def _end_episode(self, episode: _Episode, sample_frame: Frame | None = None, fault: str | None = None) -> None:
        """Close the episode (lock held): publish its sample or record its fault, then adopt a pending policy."""
        if fault is None:
            try:
                self._samples.publish(episode.runner.finish(sample_frame).to_msg())
                episode.published_sample = True
            except ValueError as err:
                fault = f"sample not recorded: {err}"
        if fault is not None:
            episode.fault = fault
            self._counters.faults += 1
            self._counters.last_fault = fault
            self.get_logger().error(f"episode {episode.sample_id}: {fault}")
        self._episode = None
        if self._pending is not None:
            self._activate(self._pending)
        episode.done.set_result(episode.fault)
        if fault is not None:
            self._publish_diagnostics()

    async def _on_run_episode(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            refusal = self._refusal()
            episode = None if refusal else self._begin()
            if episode is not None and self.timing == names.TIMING_LOCKSTEP and self._fresh is not None:
                frame, self._fresh = self._fresh, None
                self._on_lockstep_frame(frame, time.monotonic())
        if episode is None:
            return self._respond(response, None, refusal, 0, 0.0)
        await episode.done  # completed by the frame, tick or watchdog callback that ends the episode
        ticks = episode.runner.t if episode.runner is not None else 0
        sample_id = episode.sample_id if episode.published_sample else None
        return self._respond(response, sample_id, episode.fault, ticks, time.monotonic() - episode.started_s)

    def _refusal(self) -> str | None:
        """Why an episode cannot start now, or None (lock held)."""
        if self._episode is not None:
            return f"refused: episode {self._episode.sample_id} is running; one episode at a time"
        if self._controller is None:
            return f"refused: no policy yet (publish one on {names.POLICY} or set {PARAM_POLICY_FILE})"
        try:
            check_horizon(self._controller, self.get_parameter(names.PARAM_EPISODE_TICKS).value)
        except PolicyRefused as err:
            return f"refused: {err}"
        return None

    def _begin(self) -> _Episode:
        now = time.monotonic()
        self._episode_index += 1
        seed = self.get_parameter(names.PARAM_EPISODE_NOISE_SEED).value
        config = EpisodeConfig(
            ticks=self.get_parameter(names.PARAM_EPISODE_TICKS).value,
            noise_seed=int(np.random.SeedSequence().entropy % INT_MAX) if seed == FRESH_SEED else seed,
            noise_scale=self.get_parameter(names.PARAM_EPISODE_NOISE_SCALE).value,
            noise_sigma=self.get_parameter(PARAM_NOISE_SIGMA).value)
        sample_id = f"{self._episode_index:05d}-{uuid.uuid4().hex[:12]}"
        self._episode = _Episode(config, self._controller, sample_id, now, now)
        self._counters.episodes += 1
        return self._episode

    @staticmethod
    def _respond(response: Trigger.Response, sample_id: str | None, fault: str | None, ticks: int,
                 wall_s: float) -> Trigger.Response:
        response.success = fault is None
        response.message = json.dumps({"sample_id": sample_id, "ticks": ticks, "wall_s": round(wall_s, 6),
                                       "fault": fault})
        return response

    # --------------------------------------------------------------- policies
    def _on_policy(self, msg: Float64MultiArray) -> None:
        try:
            controller = build_controller(decode_policy(msg), self.layout)
            check_horizon(controller, self.get_parameter(names.PARAM_EPISODE_TICKS).value)
        except ValueError as err:  # PolicyRefused is a ValueError
            with self._lock:
                self._counters.policies_refused += 1
                self._counters.last_refusal = str(err)
            self.get_logger().error(f"policy refused, keeping the previous one: {err}")
            self._publish_diagnostics()
            return
        with self._lock:
            self._counters.policies_accepted += 1
            if self._episode is None:
                self._activate(controller)
            else:
                self._pending = controller  # between episodes only: adopted when this one ends
                self.get_logger().info(f"policy v{controller.version} queued until the episode ends")

    def _activate(self, controller: Controller) -> None:
        """Make `controller` the active policy (lock held, no episode running)."""
        self._controller, self._pending = controller, None
        if controller.kind == KIND_NEURAL_NETWORK:
            import torch
            # One 150-wide vector per tick gains nothing from threads, which would compete with the sim.
            torch.set_num_threads(1)
        self._version_to_set = int(controller.version)
        self.set_parameters([Parameter(names.PARAM_POLICY_VERSION, value=int(controller.version))])
        self.get_logger().info(f"active policy: {controller.kind} v{controller.version}")

    # ------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        with self._lock:
            status = self._status()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._diagnostics.publish(array)

    def _status(self) -> DiagnosticStatus:
        c = self._counters
        active = self._controller
        values = {
            "timing": self.timing, "state_layout": self.layout.name,
            "policy_kind": active.kind if active else "none",
            "policy_version": str(active.version if active else -1),
            "pending_policy_version": str(self._pending.version) if self._pending else "none",
            "episode_running": str(self._episode is not None), "episodes": str(c.episodes),
            "commands": str(c.commands), "stale_ticks": str(c.stale_ticks),
            "stale_streams": ",".join(self._stale_now),
            "policies_accepted": str(c.policies_accepted), "policies_refused": str(c.policies_refused),
            "last_refusal": c.last_refusal, "faults": str(c.faults), "last_fault": c.last_fault,
            "non_finite_blocked": str(c.non_finite_blocked),
            "partial_frames": str(self._assembler.partial_frames),
            **({"synced_ticks": str(self._schedule.synced_ticks),
                "fallback_ticks": str(self._schedule.fallback_ticks)} if self._schedule else {}),
            **{f"malformed.{s}": str(n) for s, n in c.malformed.items()},
            **self._timing_values(),
        }
        problems = c.faults or c.policies_refused or sum(c.malformed.values()) or c.stale_ticks
        return DiagnosticStatus(
            level=DiagnosticStatus.WARN if problems else DiagnosticStatus.OK,
            name=self.get_fully_qualified_name(), hardware_id="adroit_controller",
            message=c.last_fault or c.last_refusal or "ok",
            values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _timing_values(self) -> dict[str, str]:
        out = {}
        for key, samples in self._stats.items():
            if samples:
                p50, p99 = np.percentile(np.array(samples), [50, 99])
                out[f"{key}_p50_ms"], out[f"{key}_p99_ms"] = f"{p50 * 1e3:.3f}", f"{p99 * 1e3:.3f}"
        return out


def main(args: list[str] | None = None) -> int:
    """`ros2 run` entry point (see adroit_msgs_py.node_main for the executor choice)."""
    return run_node(PolicyNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
