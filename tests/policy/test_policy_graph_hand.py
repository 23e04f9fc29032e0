"""The controller node reads hand_info: a hand without touch or joint effort, through real topics."""

from __future__ import annotations

import numpy as np
import pytest
import rosgraph
from adroit_msgs_py.layout import HAND
from adroit_msgs_py.payloads import Sample
from adroit_policy_node.nn_policy import feature_dim
from adroit_sim_node.driver import SENSOR_PRESSURE_RATE, Capabilities
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from graph_helpers import ScriptedSim, get_param, module_domain_id, run_episode
from policy_factories import random_lg, random_nn
from rosgraph import NodeProcess, wait_for
from std_msgs.msg import Float64MultiArray, String

from adroit_msgs_py import names, qos

pytestmark = pytest.mark.graph
NODE = "/adroit/policy"
T = 5
BARE = Capabilities("bare_hand", can_reset=False, can_step=False, measures=frozenset({SENSOR_PRESSURE_RATE}),
                    stamps="system")


def newest(diagnostics: list) -> DiagnosticStatus | None:
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == NODE:
                return status
    return None


def test_hand_info_deactivates_a_touch_policy_and_samples_leave_out_missing_sensors():
    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "policy", domain, params={
        names.PARAM_TIMING: "lockstep", names.PARAM_STATE_LAYOUT: "hand", names.PARAM_EPISODE_TICKS: T,
        names.PARAM_EPISODE_NOISE_SCALE: 0.0, "diagnostics_period_s": 0.2})
    ros = rosgraph.TestNode(domain)
    try:
        policy = ros.node.create_publisher(Float64MultiArray, names.POLICY, qos.POLICY)
        samples = ros.collect(Float64MultiArray, names.SAMPLES, qos.SAMPLES)
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        sim = ScriptedSim(ros, seed=3, object_layout=False, bare=True)
        assert sim.wait_matched(), proc.log()
        nn = random_nn(np.random.default_rng(5), feature_dim("proprio_touch", HAND), selector="proprio_touch",
                       version=2)
        policy.publish(nn.to_msg())
        assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 2, 20), proc.log()
        hand_info = ros.node.create_publisher(String, names.HAND_INFO, qos.LATCHED)
        hand_info.publish(String(data=BARE.to_json()))
        assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == -1, 20), proc.log()
        assert wait_for(lambda: (s := newest(diagnostics)) is not None and s.level == DiagnosticStatus.ERROR, 10)
        status = newest(diagnostics)
        assert "policy deactivated" in status.message and "'touch'" in status.message
        assert "driver 'bare_hand'" in status.message
        policy.publish(random_lg(np.random.default_rng(6), T, HAND.dim, version=3).to_msg())
        assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 3, 20)
        sim.publish_frame()  # only joint_states (empty effort) and cylinder_states: a complete frame now
        ok, summary = run_episode(ros)
        assert ok and summary["ticks"] == T, summary
        assert wait_for(lambda: any(Sample.from_msg(m).sample_id == summary["sample_id"] for m in samples), 10)
        sample = next(s for s in map(Sample.from_msg, samples) if s.sample_id == summary["sample_id"])
        assert list(sample.observations) == ["tendon_force"]
        values = {kv.key: kv.value for kv in newest(diagnostics).values}
        assert values["hand_driver"] == "bare_hand" and values["policies_deactivated"] == "1"
    finally:
        ros.close()
        proc.stop()


def test_a_sensor_publisher_the_controller_cannot_receive_for_its_qos_is_named_on_diagnostics():
    """The frame path's subscriptions have no QoS event handlers (each costs wait-set work at
    every wake-up): a best-effort joint_states publisher, which a lockstep controller's reliable
    subscription never matches, is reported on /diagnostics from the graph, by topic and node."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "policy", domain, params={
        names.PARAM_TIMING: "lockstep", names.PARAM_STATE_LAYOUT: "hand", "diagnostics_period_s": 0.2})
    ros = rosgraph.TestNode(domain, name="best_effort_driver")
    try:
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        assert wait_for(lambda: newest(diagnostics) is not None, 20), proc.log()
        assert "incompatible QoS" not in newest(diagnostics).message
        ros.node.create_publisher(JointState, names.JOINT_STATES,
                                  QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))

        def reported() -> bool:
            status = newest(diagnostics)
            return status is not None and "incompatible QoS" in status.message

        assert wait_for(reported, 20), proc.log()
        status = newest(diagnostics)
        assert status.level == DiagnosticStatus.ERROR
        assert "/adroit/joint_states from /adroit/best_effort_driver" in status.message, status.message
        assert status.message.endswith("best_effort_driver: Best effort publisher and reliable subscription"), \
            status.message
    finally:
        ros.close()
        proc.stop()
