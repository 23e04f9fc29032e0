"""The controller node in lockstep against a scripted sim in the test process.

One controller process serves the whole module. The scripted sim publishes
known frames, so the tests can check every bad input's treatment exactly.
"""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64MultiArray

from adroit_msgs_py import names, qos
from adroit_msgs_py.sensors import to_double_array
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_msgs_py.payloads import Sample
from adroit_policy_node.episode_action import CANCELED
from adroit_policy_node.noise import smoothed_noise
from graph_helpers import (
    module_domain_id,
    ScriptedSim,
    answer,
    get_param,
    latest_status,
    run_episode,
    set_params,
    start_episode,
)
from policy_factories import random_lg, random_nn, random_set
import rosgraph
from rosgraph import NodeProcess, wait_for

pytestmark = pytest.mark.graph
NODE = "/adroit/policy"
T = 20


@pytest.fixture(scope="module")
def graph():
    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "policy", domain, params={
        names.PARAM_TIMING: "lockstep", names.PARAM_STATE_LAYOUT: "hand_object",
        names.PARAM_EPISODE_TICKS: T, "episode.frame_timeout_s": 2.0, "diagnostics_period_s": 0.2})
    ros = rosgraph.TestNode(domain)
    try:
        sim = ScriptedSim(ros, seed=1)
        policy_pub = ros.node.create_publisher(Float64MultiArray, names.POLICY, qos.POLICY)
        samples = ros.collect(Float64MultiArray, names.SAMPLES, qos.SAMPLES)
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        assert sim.wait_matched(), proc.log()
        yield ros, sim, policy_pub, samples, diagnostics, proc
    finally:
        ros.close()
        proc.stop()
        print(proc.log_path.read_text(errors="replace")[-3000:])


def send_policy(graph, policy) -> None:
    ros, _, pub, *_ = graph
    pub.publish(policy.to_msg())
    assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == policy.version, 20)


def take_sample(samples: list, sample_id: str) -> Sample:
    assert wait_for(lambda: any(Sample.from_msg(m).sample_id == sample_id for m in samples), 20)
    return next(s for s in map(Sample.from_msg, samples) if s.sample_id == sample_id)


def status(graph, predicate=lambda s: True) -> dict:
    diagnostics = graph[4]
    assert wait_for(lambda: (s := latest_status(diagnostics, NODE)) is not None and predicate(s), 10)
    return latest_status(diagnostics, NODE)


def episode(graph, **params) -> tuple[bool, dict]:
    ros, sim, *_ = graph
    if params:
        assert all(r.successful for r in set_params(ros, "policy", params))
    sim.publish_frame()
    return run_episode(ros)


def test_noise_off_sample_is_K_x_plus_k_and_every_frame_answered_once(graph):
    ros, sim, _, samples, _, _ = graph
    policy = random_lg(np.random.default_rng(10), T, HAND_OBJECT.dim, version=1)
    send_policy(graph, policy)
    n_before = len(sim.commands)
    ok, summary = episode(graph, **{names.PARAM_EPISODE_NOISE_SCALE: 0.0})
    assert ok and summary["fault"] is None and summary["ticks"] == T
    sample = take_sample(samples, summary["sample_id"])
    expected = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    np.testing.assert_allclose(sample.actions, expected, rtol=0, atol=1e-9)
    assert wait_for(lambda: len(sim.commands) == n_before + T, 5)  # T commands, none for the final frame
    np.testing.assert_array_equal(np.array(sim.commands[n_before:]), sample.actions)
    np.testing.assert_allclose(np.diff(sample.stamps), 0.05, atol=1e-12)
    assert sample.observations["tactile"].shape == (T + 1, 21)
    assert sample.meta["policy_version"] == "1" and sample.meta["timing"] == "lockstep"


def test_noise_on_sample_carries_the_documented_sequence_of_its_seed(graph):
    ros, sim, _, samples, _, _ = graph
    policy = random_lg(np.random.default_rng(11), T, HAND_OBJECT.dim, version=2)
    send_policy(graph, policy)
    ok, summary = episode(graph, **{names.PARAM_EPISODE_NOISE_SCALE: 1.0, names.PARAM_EPISODE_NOISE_SEED: 1234})
    assert ok, summary
    sample = take_sample(samples, summary["sample_id"])
    mean = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    eps = smoothed_noise(1234, T, 40, 2.0)
    np.testing.assert_allclose(sample.actions - mean, np.einsum("tij,tj->ti", policy.chol, eps), atol=1e-9)
    assert sample.meta["noise_seed"] == "1234" and sample.meta["clipped"] == "0"


def test_nearest_neighbor_and_nn_policies_run_through_the_node(graph):
    ros, sim, _, samples, _, _ = graph
    policy_set = random_set(np.random.default_rng(12), 5, T, HAND_OBJECT.dim, version=3)
    send_policy(graph, policy_set)
    assert all(r.successful for r in set_params(ros, "policy", {names.PARAM_EPISODE_NOISE_SCALE: 0.0}))
    sim.publish_frame(yaw=0.7)  # nearest key: yaw 45 deg, policy 3
    ok, summary = run_episode(ros)
    assert ok, summary
    sample = take_sample(samples, summary["sample_id"])
    chosen = policy_set.policies[3]
    assert sample.meta["nearest_index"] == "3"
    np.testing.assert_allclose(sample.actions, np.einsum("tij,tj->ti", chosen.K, sample.states[:-1]) + chosen.k,
                               atol=1e-9)
    send_policy(graph, random_nn(np.random.default_rng(13), 109, selector="proprio_touch", version=4))
    ok, summary = episode(graph)
    assert ok and take_sample(samples, summary["sample_id"]).meta["policy_kind"] == "neural_network"


@pytest.mark.parametrize("case", ["dx", "horizon", "schema", "nan", "du"])
def test_invalid_policy_is_refused_and_the_previous_kept(graph, case):
    ros, _, pub, *_ = graph
    rng = np.random.default_rng(14)
    send_policy(graph, random_lg(rng, T, HAND_OBJECT.dim, version=5))
    refused_before = int(status(graph)["policies_refused"])
    if case == "dx":
        msg, reason = random_lg(rng, T, 88, version=6).to_msg(), "state dimension 88 does not match"
    elif case == "horizon":
        msg, reason = random_lg(rng, T - 1, 100, version=6).to_msg(), f"shorter than episode.ticks {T}"
    elif case == "du":
        msg, reason = random_lg(rng, T, 100, du=20, version=6).to_msg(), "expected 40 actions, got 20"
    elif case == "schema":
        msg = random_lg(rng, T, 100, version=6).to_msg()
        msg.layout.dim[0].label = "schema=Gains/1"
        reason = "unknown policy schema 'Gains/1'"
    else:
        msg = random_lg(rng, T, 100, version=6).to_msg()
        data = np.array(msg.data)
        data[3] = np.nan
        msg.data = to_double_array(data)
        reason = "K: non-finite values"
    pub.publish(msg)
    s = status(graph, lambda s: int(s["policies_refused"]) > refused_before)
    assert reason in s["last_refusal"]
    assert get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 5
    ok, summary = episode(graph)
    assert ok, summary


def test_policy_update_during_an_episode_applies_after_it(graph):
    ros, sim, pub, samples, _, _ = graph
    rng = np.random.default_rng(15)
    send_policy(graph, random_lg(rng, T, HAND_OBJECT.dim, version=7))
    sim.auto_answer = False
    n = len(sim.commands)
    sim.publish_frame()
    future = start_episode(ros)
    assert wait_for(lambda: len(sim.commands) == n + 1, 10)
    pub.publish(random_lg(rng, T, HAND_OBJECT.dim, version=8).to_msg())
    assert wait_for(lambda: status(graph)["pending_policy_version"] == "8", 10)
    assert get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 7
    refused = run_episode(ros)  # a second request while one runs
    assert refused[0] is False and "one episode at a time" in refused[1]["fault"]
    sim.auto_answer = True
    sim.publish_frame()
    assert wait_for(future.done, 30)
    ok, summary = answer(future)
    assert ok, summary
    assert take_sample(samples, summary["sample_id"]).meta["policy_version"] == "7"
    assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 8, 10)


def test_malformed_sensor_message_is_dropped_counted_and_its_frame_not_answered(graph):
    ros, sim, _, samples, _, _ = graph
    send_policy(graph, random_lg(np.random.default_rng(16), T, HAND_OBJECT.dim, version=9))
    before = status(graph)
    sim.auto_answer = False
    n = len(sim.commands)
    sim.publish_frame()
    future = start_episode(ros)
    assert wait_for(lambda: len(sim.commands) == n + 1, 10)
    sim.publish_frame(malformed=names.JOINT_STATES)
    sim.publish_frame(malformed=names.MOCAP_OBJECT_POSE)
    s = status(graph, lambda s: int(s["malformed.mocap/object_pose"]) > int(before["malformed.mocap/object_pose"]))
    assert int(s["malformed.joint_states"]) == int(before["malformed.joint_states"]) + 1
    assert len(sim.commands) == n + 1  # incomplete frames get no answer
    sim.auto_answer = True
    sim.publish_frame()
    assert wait_for(future.done, 30)
    ok, summary = answer(future)
    assert ok and summary["ticks"] == T
    assert take_sample(samples, summary["sample_id"]).horizon == T


def test_a_resent_part_is_not_answered_but_a_reset_frame_with_the_same_stamp_is(graph):
    ros, sim, *_ = graph
    send_policy(graph, random_lg(np.random.default_rng(17), T, HAND_OBJECT.dim, version=10))
    sim.auto_answer = False
    n = len(sim.commands)
    sim.publish_frame()
    future = start_episode(ros)
    assert wait_for(lambda: len(sim.commands) == n + 1, 10)
    partial_before = int(status(graph)["partial_frames"])
    sim.publish_frame(stamp_ns=sim.stamp_ns, only=names.JOINT_STATES)  # a re-sent part of frame 0
    sim.publish_frame()  # frame 1 completes; the stray part can no longer complete
    assert wait_for(lambda: len(sim.commands) == n + 2, 10)
    assert wait_for(lambda: int(status(graph)["partial_frames"]) > partial_before, 10)
    assert len(sim.commands) == n + 2  # the stray part was never answered
    # The sim's reset does not advance time: a complete frame with the last stamp is a new frame.
    sim.publish_frame(stamp_ns=sim.stamp_ns)
    assert wait_for(lambda: len(sim.commands) == n + 3, 10)
    sim.auto_answer = True
    sim.publish_frame()
    assert wait_for(future.done, 30) and answer(future)[0]


def test_non_finite_policy_output_is_stopped_reported_and_never_published(graph):
    ros, sim, *_ = graph
    policy = random_lg(np.random.default_rng(18), T, HAND_OBJECT.dim, version=11)
    K = np.array(policy.K)
    K[3] = 1e308  # finite gains whose product with x overflows at step 3
    send_policy(graph, type(policy)(K=K, k=policy.k, chol=policy.chol, dt=policy.dt, version=11))
    n = len(sim.commands)
    ok, summary = episode(graph, **{names.PARAM_EPISODE_NOISE_SCALE: 0.0})
    assert not ok and "non-finite command" in summary["fault"] and summary["sample_id"] is None
    assert summary["ticks"] == 3
    assert wait_for(lambda: int(status(graph)["non_finite_blocked"]) >= 1, 10)
    assert len(sim.commands) == n + 3
    assert all(np.all(np.isfinite(c)) for c in sim.commands)


def test_run_episode_without_a_fresh_frame_fails_with_a_reason(graph):
    ros, *_ = graph
    send_policy(graph, random_lg(np.random.default_rng(19), T, HAND_OBJECT.dim, version=12))
    ok, summary = run_episode(ros)
    assert not ok and "no fresh frame" in summary["fault"]


def test_policy_version_parameter_is_not_writable_by_clients(graph):
    ros, *_ = graph
    result = set_params(ros, "policy", {names.PARAM_POLICY_VERSION: 99})[0]
    assert not result.successful and "set by the node" in result.reason
    result = set_params(ros, "policy", {names.PARAM_EPISODE_TICKS: 0})[0]
    assert not result.successful


def test_run_episode_is_an_action_with_feedback_cancel_and_a_version_check(graph):
    ros, sim, *_ = graph
    send_policy(graph, random_lg(np.random.default_rng(19), T, HAND_OBJECT.dim, version=13))
    # A goal for a version that is not active is aborted at once, with the reason.
    ok, summary = run_episode(ros, policy_version=12)
    assert not ok and "policy version 12 is not active (active: 13)" in summary["fault"]
    # An episode that waits for frames reports its progress and can be canceled: no sample, no fault.
    before = status(graph)
    sim.auto_answer = False
    n = len(sim.commands)
    sim.publish_frame()
    goal = start_episode(ros, policy_version=13)
    assert wait_for(lambda: len(sim.commands) == n + 1, 10)
    assert wait_for(lambda: goal.feedback, 5), "no feedback while the episode ran"
    assert goal.feedback[-1] == (1, T)
    goal.cancel()
    assert wait_for(goal.done, 10)
    ok, summary = answer(goal)
    assert not ok and summary["fault"] == CANCELED and summary["sample_id"] is None and summary["ticks"] == 1
    after = status(graph, lambda s: s["episode_running"] == "False")
    assert int(after["canceled"]) == int(before["canceled"]) + 1 and after["faults"] == before["faults"]
    sim.auto_answer = True
    ok, summary = episode(graph)  # the controller takes the next goal as usual
    assert ok and summary["ticks"] == T, summary
