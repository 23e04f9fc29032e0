"""ROS conventions of the controller and teleop processes, through real node processes.

* JointState readers match by name: a glove message carrying the hand's joint
  names in reversed order drives teleop exactly as the same angles in order do.
* After an episode the realtime controller holds the valves for
  ``post_episode.vent_after_s``, then vents (-1) until the next episode; a client
  preparing an episode (setting ``episode.*``) holds them again.
* The controller re-publishes its active policy on ``active_policy`` (latched):
  a late subscriber gets the policy of ``policy_file``, then the one from the
  ``policy`` topic; once the policy is dropped a late subscriber gets nothing and
  /diagnostics says why.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rosgraph
from adroit_msgs_py.layout import HAND, N_JOINTS
from adroit_msgs_py.policy_payloads import decode_policy
from adroit_policy_node.episode import SAFE_COMMAND, VENT_COMMAND
from adroit_policy_node.nn_policy import feature_dim
from adroit_policy_node.policy_files import save_policy
from adroit_sim_node.driver import SENSOR_PRESSURE_RATE, Capabilities
from diagnostic_msgs.msg import DiagnosticArray
from graph_helpers import (
    ScriptedSim,
    SensorStream,
    get_param,
    latest_status,
    module_domain_id,
    run_episode,
    set_params,
)
from policy_factories import random_lg, random_nn
from rosgraph import NodeProcess, wait_for
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from adroit_msgs_py import names, qos, sensors

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
NODE = "/adroit/policy"
T = 5
VENT_AFTER_S = 0.6
BARE = Capabilities("bare_hand", can_reset=False, can_step=False, measures=frozenset({SENSOR_PRESSURE_RATE}),
                    stamps="system")


class Commands:
    """valve_commands as (monotonic receive time, command) pairs."""

    def __init__(self, ros: rosgraph.TestNode):
        self.lock = threading.Lock()
        self.items: list[tuple[float, np.ndarray]] = []
        ros.node.create_subscription(Float64MultiArray, names.VALVE_COMMANDS, self._on, qos.COMMAND)

    def _on(self, msg: Float64MultiArray) -> None:
        with self.lock:
            self.items.append((time.monotonic(), np.array(msg.data)))

    def since(self, n: int) -> list[tuple[float, np.ndarray]]:
        with self.lock:
            return self.items[n:]

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)


# --- teleop: glove names in another order ----------------------------------------------------


def test_glove_in_reversed_name_order_drives_teleop():
    from adroit_sim_node.joint_servo import JointServo
    from adroit_sim_node.model import tendon_jacobian

    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "teleop", domain, params={names.PARAM_TIMING: names.TIMING_REALTIME})
    ros = rosgraph.TestNode(domain)
    try:
        commands = Commands(ros)
        joints = ros.node.create_publisher(JointState, names.JOINT_STATES, qos.SENSOR_PUB)
        gloves = ros.node.create_publisher(JointState, names.GLOVE_JOINT_STATES, qos.SENSOR_PUB)
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        assert wait_for(lambda: joints.get_subscription_count() > 0 and gloves.get_subscription_count() > 0, 60), \
            proc.log()
        rng = np.random.default_rng(3)
        q, qdot, q_glove = (rng.uniform(-0.2, 0.2, N_JOINTS) for _ in range(3))
        reversed_glove = sensors.GLOVE.to_msg(0, position=q_glove)
        reversed_glove.name = list(reversed(reversed_glove.name))
        reversed_glove.position = q_glove[::-1].tolist()
        frame = sensors.JOINTS.to_msg(0, position=q, velocity=qdot, effort=None)
        expected = JointServo(tendon_jacobian()).command(q, q_glove, qdot)
        assert not np.array_equal(expected, SAFE_COMMAND)

        def answered() -> bool:
            gloves.publish(reversed_glove)
            joints.publish(frame)
            return any(np.array_equal(u, expected) for _, u in commands.since(0))
        assert wait_for(answered, 20, period=0.05), proc.log()
        assert wait_for(lambda: (s := latest_status(diagnostics, "/adroit/teleop")) is not None
                        and int(s["glove_messages"]) > 0, 10)
        status = latest_status(diagnostics, "/adroit/teleop")
        assert status["rejected_messages"] == "0", status  # matched by name, not refused
    finally:
        ros.close()
        proc.stop()


# --- the realtime controller: a policy file, venting, active_policy ---------------------------


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    path = save_policy(tmp_path_factory.mktemp("policy") / "policy.npz",
                       random_lg(np.random.default_rng(30), T, HAND.dim, version=7))
    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "policy", domain, params={
        names.PARAM_TIMING: names.TIMING_REALTIME, names.PARAM_STATE_LAYOUT: "hand", names.PARAM_EPISODE_TICKS: T,
        names.PARAM_MAX_SENSOR_AGE: 1.0, names.PARAM_EPISODE_NOISE_SCALE: 0.0, "diagnostics_period_s": 0.2,
        "post_episode.vent_after_s": VENT_AFTER_S, "policy_file": str(path)})
    ros = rosgraph.TestNode(domain)
    try:
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        assert wait_for(lambda: latest_status(diagnostics, NODE) is not None, 60), proc.log()
        yield ros, proc, diagnostics
    finally:
        ros.close()
        proc.stop()
        print(proc.log()[-3000:])


def test_after_an_episode_the_realtime_controller_holds_then_vents(controller):
    ros, proc, diagnostics = controller
    sim = ScriptedSim(ros, seed=4, object_layout=False)
    sim.auto_answer = False
    commands = Commands(ros)
    stream = SensorStream(sim)
    try:
        assert wait_for(lambda: (s := latest_status(diagnostics, NODE)) is not None and s["stale_streams"] == "", 10)
        n = len(commands)
        ok, summary = run_episode(ros)
        assert ok and summary["ticks"] == T, summary
        assert wait_for(lambda: any(np.array_equal(u, VENT_COMMAND) for _, u in commands.since(n)), 10), proc.log()
        got = commands.since(n)
        active = [i for i, (_, u) in enumerate(got) if not (np.array_equal(u, SAFE_COMMAND)
                                                            or np.array_equal(u, VENT_COMMAND))]
        assert len(active) == T and active == list(range(active[0], active[0] + T))
        assert all(np.array_equal(u, SAFE_COMMAND) for _, u in got[:active[0]])  # before: the start-up hold
        ended_s = got[active[-1] + 1][0]  # the tick that recorded x_T holds
        vent = next(i for i, (_, u) in enumerate(got) if np.array_equal(u, VENT_COMMAND))
        assert all(np.array_equal(u, SAFE_COMMAND) for _, u in got[active[-1] + 1:vent])
        assert VENT_AFTER_S - 0.1 <= got[vent][0] - ended_s <= VENT_AFTER_S + 0.5, got[vent][0] - ended_s
        m = len(commands)
        assert wait_for(lambda: len(commands) > m + 5, 5)
        assert all(np.array_equal(u, VENT_COMMAND) for _, u in commands.since(vent + n))  # keeps venting
        assert wait_for(lambda: latest_status(diagnostics, NODE)["valves_between_episodes"] == "vent", 5)
        # A client preparing the next episode (the learner sets episode.* first): hold again, then vent.
        assert all(r.successful for r in set_params(ros, "policy", {names.PARAM_EPISODE_TICKS: T}))
        m = len(commands)
        assert wait_for(lambda: any(np.array_equal(u, SAFE_COMMAND) for _, u in commands.since(m)), 5)
        m = len(commands)
        assert wait_for(lambda: any(np.array_equal(u, VENT_COMMAND) for _, u in commands.since(m)), 5)
    finally:
        stream.stop()


def test_a_late_subscriber_to_active_policy_receives_the_active_policy(controller):
    ros, proc, diagnostics = controller

    def late_subscriber(timeout: float = 10.0) -> list:
        received = ros.collect(Float64MultiArray, names.ACTIVE_POLICY, qos.POLICY)
        wait_for(lambda: len(received) > 0, timeout)
        return received

    (from_file,) = late_subscriber()
    assert decode_policy(from_file).version == 7  # policy_file
    publisher = ros.node.create_publisher(Float64MultiArray, names.POLICY, qos.POLICY)
    touch = random_nn(np.random.default_rng(31), feature_dim("proprio_touch", HAND), selector="proprio_touch",
                      version=8)
    publisher.publish(touch.to_msg())
    assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 8, 20), proc.log()
    (from_topic,) = late_subscriber()
    assert decode_policy(from_topic).version == 8
    np.testing.assert_array_equal(np.array(from_topic.data), np.array(touch.to_msg().data))
    # A hand without touch drops it: nothing on active_policy, /diagnostics says why.
    hand_info = ros.node.create_publisher(String, names.HAND_INFO, qos.LATCHED)
    hand_info.publish(String(data=BARE.to_json()))
    assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == -1, 20), proc.log()
    assert late_subscriber(timeout=1.5) == []
    assert wait_for(lambda: latest_status(diagnostics, NODE)["active_policy"].startswith("none: dropped"), 5)
    assert "'touch'" in latest_status(diagnostics, NODE)["active_policy"]
