"""`adroit demo record --operator scripted --heading DEG --out FILE.mcap`: one demonstration, own graph.

Brings up the pickup graph as processes (the sim with the tube at DEG, the
teleop node, the scripted operator node), records it with the demonstration
recorder (`demo.bag`) in this process, starts the operator, sets the sim's
initial-state seed (`INIT_SEED`, so the reset is draw 0 of it), resets the sim,
and stops after the operator's script (6 s of sim time) plus one frame (in
lockstep, once the bag holds them); then closes the bag and shuts every node down.
The bag's ``custom_data`` holds the tube heading (`topics.HEADING_KEY`), the
script's length in steps and the timing, so `replay.load_demo` replays it on
exactly the recorded initial state and horizon, and the loader places the inputs
of a lockstep recording by frame (`topics.TIMING_KEY`).

In lockstep the recording is the in-process `operator.demonstrate(DEG, init_seed=INIT_SEED)`
exactly: the same initial state and sensor-noise stream, each frame answered with
the glove angles of its own step (operator node and teleop node match them by
stamp), and the loader puts the j-th command on the j-th frame. That needs the
recording to start at the reset's frame 0, which is checked after the recording.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, sensors
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_learner_node.demo import bag
from adroit_learner_node.demo.operator import ScriptedOperator, pickup_settings
from adroit_learner_node.demo.operator_node import OPERATOR_NODE, PARAM_HEADING, START_SERVICE
from adroit_learner_node.demo.recording import load_recording
from adroit_learner_node.demo.replay import load_demo
from adroit_learner_node.demo.topics import (
    DEMO_TOPICS,
    HEADING_KEY,
    NAMESPACE_KEY,
    OPERATOR_KEY,
    STEPS_KEY,
    TIMING_KEY,
    resolve,
)
from adroit_learner_node.launcher import Graph, GraphError
from adroit_learner_node.sample_source import parameter_msgs
from adroit_learner_node.tasks import pickup

READY_TIMEOUT_S = 60.0
"""How long the graph may take to come up (every recorded topic has a publisher)."""
STALL_S = 20.0
"""Wall time without a new frame after which the recording is given up (a lost message stalls lockstep)."""
INIT_SEED = 0
"""The sim's ``initial_state.seed`` for the recorded episode (the in-process default too)."""
OPERATORS = ("scripted",)
"""Who can demonstrate in a graph of its own (`adroit demo record --operator`)."""


def check_heading_deg(heading_deg: float) -> None:
    """ValueError unless `heading_deg` is a tube heading in [-180, 180] deg."""
    if not (math.isfinite(heading_deg) and -180.0 <= heading_deg <= 180.0):
        raise ValueError(f"--heading: expected a tube heading in [-180, 180] deg, got {heading_deg}")


def start_graph(graph: Graph, namespace: str, heading_rad: float, timing: str) -> None:
    """Sim (pickup, tube at `heading_rad`), teleop and scripted operator in `namespace`."""
    sim = replace(pickup_settings(heading_rad), timing=timing)
    graph.start("adroit_sim_node", "sim", namespace, sim.ros_parameters(changed_only=True))
    graph.start("adroit_policy_node", "teleop", namespace, {names.PARAM_TIMING: timing})
    graph.start("adroit_learner_node", "operator", namespace, {PARAM_HEADING: heading_rad, names.PARAM_TIMING: timing})


def record_scripted(out: Path, namespace: str, heading_deg: float, timing: str) -> int:
    """Record one scripted demonstration of the tube at `heading_deg` into `out` (which must
    not exist); 0 on success. This owns the rclpy default context: call it with none active."""
    check_heading_deg(heading_deg)
    if out.exists():
        raise ValueError(f"{out} exists; choose another --out")
    heading = math.radians(heading_deg)
    steps = ScriptedOperator(heading).steps
    custom = {NAMESPACE_KEY: namespace, HEADING_KEY: repr(heading), STEPS_KEY: str(steps),
              OPERATOR_KEY: "scripted", TIMING_KEY: timing}
    writer = bag.BagWriter(out, custom_data=custom)
    code, frame0_ns = 1, None
    try:
        with Graph(out.parent / f"{out.stem}_logs") as graph:
            start_graph(graph, namespace, heading, timing)
            rclpy.init()
            try:
                code, frame0_ns = _record(graph, writer, namespace, steps)
            finally:
                rclpy.try_shutdown()
    except GraphError as exc:
        print(exc, file=sys.stderr)
    except KeyboardInterrupt:
        code = 130
    finally:
        bag.close_shielded(writer)
    if code == 0:
        code = bag.report_counts(out, namespace, writer.counts())
    if code == 0 and timing == names.TIMING_LOCKSTEP:
        code = _check_first_frame(out, namespace, frame0_ns)
    if code == 0:
        _check_pickup(out)
    return code


def _check_first_frame(path: Path, namespace: str, frame0_ns: int | None) -> int:
    """Lockstep: 0 if the first recorded frame is the reset's frame 0, else 1 with the reason.

    The loader pairs the j-th command with the j-th recorded frame, which holds only if
    the recorder's subscription matched before the reset.
    """
    frames = load_recording(path).topic(resolve(namespace, names.JOINT_STATES)).messages
    first = sensors.JOINTS.from_msg(frames[0]).stamp_ns if frames else None
    if first == frame0_ns:
        return 0
    print(f"{path}: the first recorded frame is stamped {first} ns, the reset's frame 0 {frame0_ns} ns: "
          "the recorder missed the start (record again)", file=sys.stderr)
    return 1


def _check_pickup(path: Path) -> None:
    """Say whether the recorded demonstration picked the tube up (the success rule)."""
    demo = load_demo(path)
    outcome = pickup.evaluate(demo.x, demo.layout)
    verdict = "picked the tube up" if outcome.success else "did NOT pick the tube up (record again)"
    print(f"the demonstration {verdict}: tube ends at {outcome.end_heights_m[0]:.3f} / "
          f"{outcome.end_heights_m[1]:.3f} m, {outcome.align_deg:.0f} deg from x, T = {demo.T}")


def _record(graph: Graph, writer: bag.BagWriter, namespace: str, steps: int) -> tuple[int, int | None]:
    """Wire the recorder, wait for the graph, start the operator, reset, record `steps` periods.

    Returns (exit code, frame 0's stamp in ns or None if the reset did not happen).
    """
    node = rclpy_node(namespace)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = bag.DemoRecorder(node, writer, namespace)
    latest = {"stamp": -1}
    node.create_subscription(JointState, names.JOINT_STATES,
                             lambda m: latest.update(stamp=m.header.stamp.sec * 10**9 + m.header.stamp.nanosec),
                             qos.LOCKSTEP)
    reset, start = node.create_client(Trigger, names.RESET), node.create_client(Trigger, START_SERVICE)
    sim_params = node.create_client(SetParameters, f"{names.SIM_NODE}/set_parameters")

    def spin_until(done, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not done():
            executor.spin_once(timeout_sec=0.02)
            graph.check()
        return done()

    def call(client, request=None):
        if not spin_until(client.service_is_ready, READY_TIMEOUT_S):
            raise GraphError(f"service {client.srv_name} did not come up")
        future = client.call_async(request if request is not None else Trigger.Request())
        spin_until(future.done, READY_TIMEOUT_S)
        return future.result()

    try:
        if not spin_until(lambda: not recorder.waiting_for(), READY_TIMEOUT_S):
            print(f"no publisher for {recorder.waiting_for()}", file=sys.stderr)
            return 1, None
        if not _wait_for_listeners(node, spin_until):
            return 1, None
        if not _start_operator(lambda: call(start), spin_until):
            return 1, None
        # Setting an initial_state parameter makes the sim's next reset draw 0 of the seed.
        seeded = call(sim_params, SetParameters.Request(parameters=parameter_msgs(
            {names.PARAM_INITIAL_SEED: INIT_SEED})))
        if seeded is None or not all(r.successful for r in seeded.results):
            print(f"the sim refused {names.PARAM_INITIAL_SEED} = {INIT_SEED}", file=sys.stderr)
            return 1, None
        answer = call(reset)
        if not answer.success:
            print(f"reset refused: {answer.message}", file=sys.stderr)
            return 1, None
        frame0 = json.loads(answer.message)
        t0, lockstep = int(frame0["stamp_ns"]), frame0.get("timing") == names.TIMING_LOCKSTEP
        end = t0 + int(round((steps + 1) * CONTROL_PERIOD_S * 1e9))
        limit = steps * CONTROL_PERIOD_S * 20 + READY_TIMEOUT_S

        def finished() -> bool:
            return latest["stamp"] >= end and (not lockstep or _bag_holds(writer, steps + 2))

        stall = StallDetector(lambda: latest["stamp"])
        if not spin_until(lambda: finished() or stall.stalled(), limit) or not finished():
            where = f"stalled at frame {latest['stamp']} ns" if stall.stalled() else "did not finish in time"
            print(f"the demonstration {where} (see the node logs); record again", file=sys.stderr)
            return 1, t0
        return 0, t0
    finally:
        recorder.add_silent_topics()
        executor.shutdown()
        node.destroy_node()


def _start_operator(call_start, spin_until) -> bool:
    """Call ``glove/start`` until it succeeds (in lockstep it refuses until the operator is matched)."""
    started = call_start()
    deadline = time.monotonic() + READY_TIMEOUT_S
    while not started.success and time.monotonic() < deadline:
        spin_until(lambda: False, 0.2)
        started = call_start()
    if not started.success:
        print(f"the operator did not start: {started.message}", file=sys.stderr)
    return started.success


class StallDetector:
    """Whether the newest frame stamp (`newest()`) has stood still for `STALL_S` of wall time."""

    def __init__(self, newest: Callable[[], int]):
        self._newest = newest
        self._seen = newest()
        self._since = time.monotonic()

    def stalled(self) -> bool:
        now, value = time.monotonic(), self._newest()
        if value != self._seen:
            self._seen, self._since = value, now
        return now - self._since > STALL_S


def _bag_holds(writer: bag.BagWriter, frames: int) -> bool:
    """Lockstep: whether the bag holds `frames` messages on every demonstration topic.

    The recorder's subscriptions are not ordered against the one that saw the last
    frame, so the stop waits for the bag itself (the loop runs on until the graph stops).
    """
    counts = writer.counts()
    return len(counts) == len(DEMO_TOPICS) and min(counts.values()) >= frames


def _wait_for_listeners(node: Node, spin_until) -> bool:
    """Wait until the teleop and the operator listen to the hand and the teleop to the glove.

    Frame 0 must reach both, and the operator's glove message for it the teleop (under
    load discovery lags); then the subscriptions get a second to match.
    """
    wanted = {names.JOINT_STATES: {names.TELEOP_NODE, OPERATOR_NODE}, names.GLOVE_JOINT_STATES: {names.TELEOP_NODE}}

    def missing() -> dict[str, list[str]]:
        return {topic: sorted(nodes - _subscriber_names(node, topic)) for topic, nodes in wanted.items()
                if not nodes <= _subscriber_names(node, topic)}

    if not spin_until(lambda: not missing(), READY_TIMEOUT_S):
        print(f"never subscribed: {missing()}", file=sys.stderr)
        return False
    spin_until(lambda: False, 1.0)
    return True


def _subscriber_names(node: Node, topic: str) -> set[str]:
    """Names of the nodes subscribed to `topic` (resolved in `node`'s namespace)."""
    resolved = node.resolve_topic_name(topic)
    return {info.node_name for info in node.get_subscriptions_info_by_topic(resolved)}


def rclpy_node(namespace: str) -> Node:
    """The recorder's node (the rclpy default context must be initialized)."""
    return rclpy.create_node(bag.RECORDER_NODE, namespace=namespace)
