"""The controller node in realtime against sensor streams scripted by the test: safe command, staleness."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64MultiArray

import rosgraph
from adroit_msgs_py import names, qos
from adroit_msgs_py.layout import HAND
from adroit_msgs_py.payloads import Sample
from graph_helpers import module_domain_id, ScriptedSim, SensorStream, answer, get_param, latest_status, run_episode, set_params, start_episode
from policy_factories import random_lg
from rosgraph import NodeProcess, wait_for

pytestmark = pytest.mark.graph
NODE = "/adroit/policy"
T = 10


@pytest.fixture(scope="module")
def graph():
    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "policy", domain, params={
        names.PARAM_TIMING: "realtime", names.PARAM_STATE_LAYOUT: "hand", names.PARAM_EPISODE_TICKS: T,
        names.PARAM_MAX_SENSOR_AGE: 1.0, names.PARAM_EPISODE_NOISE_SCALE: 0.0, "diagnostics_period_s": 0.2})
    ros = rosgraph.TestNode(domain)
    try:
        sim = ScriptedSim(ros, seed=2, object_layout=False)
        sim.auto_answer = False
        commands = ros.collect(Float64MultiArray, names.VALVE_COMMANDS, qos.COMMAND)
        samples = ros.collect(Float64MultiArray, names.SAMPLES, qos.SAMPLES)
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        policy_pub = ros.node.create_publisher(Float64MultiArray, names.POLICY, qos.POLICY)
        yield ros, sim, commands, samples, diagnostics, policy_pub
    finally:
        ros.close()
        proc.stop()
        print(proc.log_path.read_text(errors="replace")[-3000:])


def fresh_sensors(diagnostics: list) -> bool:
    """Wait until the controller's last tick found no stale stream."""
    return wait_for(lambda: (s := latest_status(diagnostics, NODE)) is not None and s["stale_streams"] == "", 10)


def nonzero_after(commands: list, n: int) -> bool:
    return any(np.any(np.array(c.data) != 0.0) for c in commands[n:])


def test_without_sensors_the_node_holds_the_safe_command_and_reports_staleness(graph):
    ros, sim, commands, _, diagnostics, _ = graph
    assert wait_for(lambda: len(commands) >= 5, 20)
    assert all(np.all(np.array(c.data) == 0.0) for c in commands)
    assert wait_for(lambda: (s := latest_status(diagnostics, NODE)) is not None and int(s["stale_ticks"]) > 0, 10)
    # No frame ever came: every tick was the schedule's fallback, so the rate held without sensors.
    assert wait_for(lambda: int(latest_status(diagnostics, NODE)["fallback_ticks"]) >= 5, 10)
    assert int(latest_status(diagnostics, NODE)["synced_ticks"]) == 0


def test_realtime_episode_records_the_commands_it_sent(graph):
    ros, sim, commands, samples, diagnostics, policy_pub = graph
    policy = random_lg(np.random.default_rng(20), T, HAND.dim, version=1)
    policy_pub.publish(policy.to_msg())
    assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 1, 20)
    sensors = SensorStream(sim)
    try:
        assert fresh_sensors(diagnostics)
        n = len(commands)
        ok, summary = run_episode(ros)
        assert ok and summary["ticks"] == T, summary
        assert wait_for(lambda: any(Sample.from_msg(m).sample_id == summary["sample_id"] for m in samples), 10)
        sample = next(s for s in map(Sample.from_msg, samples) if s.sample_id == summary["sample_id"])
        expected = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
        np.testing.assert_allclose(sample.actions, expected, atol=1e-9)
        first = n + next(i for i, c in enumerate(commands[n:]) if np.any(np.array(c.data) != 0.0))
        assert wait_for(lambda: len(commands) > first + T + 2, 10)
        np.testing.assert_array_equal(np.array([c.data for c in commands[first:first + T]]), sample.actions)
        assert np.all(np.array(commands[first + T].data) == 0.0)  # back to the safe command
        assert np.all(np.diff(sample.stamps) > 0)  # each tick computed on a new frame
        synced = int(latest_status(diagnostics, NODE)["synced_ticks"])
        assert wait_for(lambda: int(latest_status(diagnostics, NODE)["synced_ticks"]) > synced, 5)  # on frames
    finally:
        sensors.stop()


def test_stale_sensors_during_an_episode_end_it_with_the_safe_command(graph):
    ros, sim, commands, _, diagnostics, policy_pub = graph
    long_t = 400  # 20 s: the sensors go stale (1 s) long before it could end
    policy_pub.publish(random_lg(np.random.default_rng(21), long_t, HAND.dim, version=2).to_msg())
    assert wait_for(lambda: get_param(ros, "policy", names.PARAM_POLICY_VERSION) == 2, 20)
    assert all(r.successful for r in set_params(ros, "policy", {names.PARAM_EPISODE_TICKS: long_t}))
    sensors = SensorStream(sim)
    assert fresh_sensors(diagnostics)
    n = len(commands)
    future = start_episode(ros)
    assert wait_for(lambda: nonzero_after(commands, n), 10)
    sensors.stop()
    assert wait_for(future.done, 20)
    ok, summary = answer(future)
    assert not ok and "stale sensors" in summary["fault"] and summary["sample_id"] is None
    n = len(commands)
    assert wait_for(lambda: len(commands) > n + 3, 10)
    assert all(np.all(np.array(c.data) == 0.0) for c in commands[n:])
    assert "stale sensors" in latest_status(diagnostics, NODE)["last_fault"]


def _level(diagnostics: list) -> int | None:
    for array in reversed(diagnostics):
        for status in array.status:
            if status.name == NODE:
                return status.level
    return None


def test_diagnostics_levels_clear_and_counters_stay_values(graph):
    from adroit_policy_node.health import RECENT_S
    from diagnostic_msgs.msg import DiagnosticStatus

    ros, sim, _, _, diagnostics, policy_pub = graph
    sensors = SensorStream(sim)
    try:
        assert fresh_sensors(diagnostics)
        # Stale ticks happened (the start-up without sensors): a count, not a level.
        assert wait_for(lambda: _level(diagnostics) == DiagnosticStatus.OK, RECENT_S + 5)
        status = latest_status(diagnostics, NODE)
        assert int(status["stale_ticks"]) > 0 and status["_message"] == "ok"
        wrong = random_lg(np.random.default_rng(22), T, HAND.dim + 12, version=9)  # a hand_object policy
        policy_pub.publish(wrong.to_msg())
        assert wait_for(lambda: _level(diagnostics) == DiagnosticStatus.WARN, 10)
        assert "refused" in latest_status(diagnostics, NODE)["_message"]
        assert wait_for(lambda: _level(diagnostics) == DiagnosticStatus.OK, RECENT_S + 5)  # the refusal passed
    finally:
        sensors.stop()
