"""The policy node's state machine (`PolicySession`) driven with synthetic sensor messages, no ROS."""

from __future__ import annotations

import numpy as np
import pytest
from adroit_msgs_py.layout import HAND, N_CYLINDERS, N_JOINTS, N_TOUCH
from adroit_msgs_py.stamps import NS_PER_S
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_policy_node.controller import PolicyRefused
from adroit_policy_node.episode import (
    SAFE_COMMAND,
    VENT_COMMAND,
    EpisodeConfig,
    summary,
)
from adroit_policy_node.frames import build_frame
from adroit_policy_node.health import LEVEL_ERROR, LEVEL_OK, LEVEL_WARN, RECENT_S
from adroit_policy_node.noise import smoothed_noise
from adroit_policy_node.schedule import FrameSyncedSchedule
from adroit_policy_node.episode import FRESH_SEED, episode_config
from adroit_policy_node.session import PolicySession, SessionOutputs
from policy_factories import random_lg

from adroit_msgs_py import names

T = 5
PERIOD_NS = round(CONTROL_PERIOD_S * NS_PER_S)


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Recorder:
    """The session's outputs, kept; `refuse` makes `command` refuse like the node's encoder."""

    def __init__(self) -> None:
        self.commands: list[np.ndarray] = []
        self.samples = []
        self.activated = []
        self.logs: list[tuple[str, str]] = []
        self.ended = []
        self.refuse = False

    def command(self, u: np.ndarray) -> None:
        if self.refuse:
            raise ValueError("valve_commands: refused")
        self.commands.append(np.array(u))

    def outputs(self) -> SessionOutputs:
        return SessionOutputs(command=self.command, sample=self.samples.append,
                              activated=self.activated.append, log=lambda *a: self.logs.append(a))


def make(timing: str = names.TIMING_LOCKSTEP, **kwargs):
    out, clock = Recorder(), Clock()
    session = PolicySession(HAND, timing, out.outputs(), meta={"timing": timing}, clock=clock, **kwargs)
    return session, out, clock


class Sensors:
    """Seeded hand sensor messages: one set per frame, and the frames they make."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)
        self.stamp_ns = 0
        self.frames = []

    def send(self, session: PolicySession, received_s: float, only: str | None = None) -> None:
        self.stamp_ns += PERIOD_NS
        rng = self.rng
        msgs = {
            names.JOINT_STATES: {"q": rng.uniform(-0.2, 0.5, N_JOINTS), "qdot": rng.normal(0, 0.1, N_JOINTS),
                                 "joint_effort": rng.normal(0, 0.01, N_JOINTS)},
            names.CYLINDER_STATES: {"pressure": rng.uniform(50, 300, N_CYLINDERS),
                                    "tendon_force": rng.uniform(0, 40, N_CYLINDERS)},
            names.TACTILE_STATES: {"tactile": rng.uniform(0, 2, N_TOUCH)},
        }
        if only is None:
            merged = {k: v for m in msgs.values() for k, v in m.items()}
            self.frames.append(build_frame(HAND, self.stamp_ns, merged))
        for stream, values in msgs.items():
            if only is None or stream == only:
                session.on_message(stream, self.stamp_ns, values, received_s)


def lg(version: int = 1, horizon: int = T, seed: int = 0):
    return random_lg(np.random.default_rng(seed), horizon, HAND.dim, version=version)


def ready(timing: str = names.TIMING_LOCKSTEP, policy=None, **kwargs):
    session, out, clock = make(timing, **kwargs)
    session.activate(session.validate(policy or lg(), T))
    return session, out, clock


def quiet(ticks: int = T, **kwargs) -> EpisodeConfig:
    return EpisodeConfig(ticks=ticks, noise_scale=0.0, **kwargs)


def test_lockstep_episode_answers_each_frame_once_and_records_u_equals_K_x_plus_k():
    policy = lg()
    session, out, clock = ready(policy=policy)
    sensors = Sensors()
    sensors.send(session, clock.now)  # before the episode: kept as its x_0, not answered
    assert out.commands == [] and session.fresh is not None
    episode = session.begin(quiet(), on_end=out.ended.append)
    assert len(out.commands) == 1 and session.fresh is None
    for t in range(1, T + 1):
        clock.now += CONTROL_PERIOD_S
        sensors.send(session, clock.now)
    assert out.ended == [episode] and session.episode is None
    assert len(out.commands) == T  # none for the final frame x_T
    (sample,) = out.samples
    np.testing.assert_array_equal(sample.states, np.stack([f.x for f in sensors.frames]))
    expected = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    np.testing.assert_allclose(sample.actions, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.array(out.commands), sample.actions)
    np.testing.assert_allclose(np.diff(sample.stamps), CONTROL_PERIOD_S, atol=1e-12)
    assert sample.sample_id == episode.sample_id and sample.meta["timing"] == names.TIMING_LOCKSTEP
    assert sample.meta["policy_version"] == "1"
    assert episode.summary(clock.now) == summary(episode.sample_id, None, T, T * CONTROL_PERIOD_S)
    status = session.status()
    assert not status.warn and status.message == "ok"
    assert status.values["episodes"] == "1" and status.values["commands"] == str(T)
    assert status.values["episode_running"] == "False"


def test_noise_is_the_documented_sequence_of_the_seed():
    policy = lg()
    session, out, clock = ready(policy=policy)
    sensors = Sensors(1)
    session.begin(EpisodeConfig(ticks=T, noise_seed=42, noise_scale=0.5))
    for _ in range(T + 1):
        sensors.send(session, clock.now)
    (sample,) = out.samples
    mean = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    eps = smoothed_noise(42, T, 40, 2.0)
    np.testing.assert_allclose(sample.actions - mean, 0.5 * np.einsum("tij,tj->ti", policy.chol, eps), atol=1e-12)
    assert sample.meta["noise_seed"] == "42"


def test_an_episode_is_refused_without_a_policy_while_one_runs_and_for_a_short_horizon():
    session, out, _ = make()
    assert "no policy yet" in session.refusal(T) and "policy_file" in session.refusal(T)
    with pytest.raises(RuntimeError, match="no policy yet"):
        session.begin(quiet())
    session.activate(session.validate(lg(horizon=T), T))
    assert session.refusal(T) is None
    assert session.refusal(T + 1) == f"refused: linear_gaussian v1: horizon {T} is shorter than episode.ticks {T + 1}"
    episode = session.begin(quiet())
    assert session.refusal(T) == f"refused: episode {episode.sample_id} is running; one episode at a time"
    assert summary(None, session.refusal(T), 0, 0.0) == {
        "sample_id": None, "ticks": 0, "wall_s": 0.0, "fault": session.refusal(T)}


def test_a_canceled_episode_ends_at_once_without_a_sample_and_is_not_a_fault():
    session, out, clock = ready(policy=lg(version=4))
    assert session.refusal(T, policy_version=4) is None
    assert session.refusal(T, policy_version=3) == "refused: policy version 3 is not active (active: 4)"
    sensors = Sensors(5)
    sensors.send(session, clock.now)
    episode = session.begin(quiet(), on_end=out.ended.append)
    sensors.send(session, clock.now)
    assert session.cancel(episode, "canceled by the client")
    assert out.ended == [episode] and session.episode is None and out.samples == []
    assert episode.summary(clock.now)["fault"] == "canceled by the client" and episode.ticks == 2
    assert not session.cancel(episode, "again")  # it has ended: nothing to cancel
    values = session.status().values
    assert values["canceled"] == "1" and values["faults"] == "0" and session.status().level == LEVEL_OK
    assert session.refusal(T) is None  # the next episode may start


def test_a_policy_during_an_episode_applies_after_it_and_at_once_between_episodes():
    session, out, clock = ready(policy=lg(version=1))
    assert [c.version for c in out.activated] == [1]
    sensors = Sensors(2)
    session.begin(quiet())
    sensors.send(session, clock.now)
    session.accept_policy(session.validate(lg(version=2, seed=5), T))
    assert session.controller.version == 1 and session.pending.version == 2
    assert session.status().values["pending_policy_version"] == "2"
    assert ("info", "policy v2 queued until the episode ends") in out.logs
    for _ in range(T):
        sensors.send(session, clock.now)
    assert out.samples[0].meta["policy_version"] == "1"
    assert session.controller.version == 2 and session.pending is None
    assert [c.version for c in out.activated] == [1, 2]
    session.accept_policy(session.validate(lg(version=3, seed=6), T))
    assert session.controller.version == 3 and session.counters.policies_accepted == 2


def test_a_refused_policy_is_counted_and_the_previous_one_kept():
    session, out, clock = ready(policy=lg(version=4))
    with pytest.raises(PolicyRefused, match="state dimension 100 does not match layout 'hand'"):
        session.validate(random_lg(np.random.default_rng(0), T, 100), T)
    with pytest.raises(PolicyRefused, match=f"shorter than episode.ticks {T}"):
        session.validate(lg(horizon=T - 1), T)
    session.refuse_policy("K: non-finite values")
    assert session.controller.version == 4
    status = session.status()
    assert status.level == LEVEL_WARN and status.message == "policy refused: K: non-finite values"
    assert status.values["policies_refused"] == "1" and status.values["last_refusal"] == "K: non-finite values"
    assert ("error", "policy refused, keeping the previous one: K: non-finite values") in out.logs
    clock.now += RECENT_S + 0.1  # the level follows current problems; the counters stay
    status = session.status()
    assert status.level == LEVEL_OK and status.message == "ok" and status.values["policies_refused"] == "1"


def test_non_finite_policy_output_ends_the_episode_and_nothing_is_sent_for_it():
    policy = lg()
    K = np.array(policy.K)
    K[3] = 1e308  # finite gains whose product with x overflows at step 3
    session, out, clock = ready(policy=type(policy)(K=K, k=policy.k, chol=policy.chol, dt=policy.dt, version=1))
    sensors = Sensors(3)
    episode = session.begin(quiet(), on_end=out.ended.append)
    for _ in range(4):
        sensors.send(session, clock.now)
    assert out.ended == [episode] and out.samples == [] and len(out.commands) == 3
    assert "policy stopped" in episode.fault and "non-finite command" in episode.fault
    answer = episode.summary(clock.now)
    assert answer["sample_id"] is None and answer["ticks"] == 3 and answer["fault"] == episode.fault
    status = session.status()
    assert status.values["non_finite_blocked"] == "1" and status.values["faults"] == "1"
    assert status.level == LEVEL_ERROR and status.message == f"episode {episode.sample_id}: {episode.fault}"
    sensors.send(session, clock.now)  # after the episode: kept for the next one, not answered
    assert len(out.commands) == 3 and session.fresh.stamp_ns == sensors.stamp_ns


def test_a_command_the_encoder_refuses_is_counted_not_sent():
    session, out, clock = ready()
    out.refuse = True
    session.begin(quiet())
    Sensors().send(session, clock.now)
    assert out.commands == []
    assert session.counters.non_finite_blocked == 1 and session.counters.commands == 0
    assert out.logs[-1] == ("error", "command not sent: valve_commands: refused")


def test_lockstep_watchdog_ends_an_episode_without_frames():
    session, out, clock = ready()
    episode = session.begin(quiet(), on_end=out.ended.append)
    clock.now += 1.0
    session.watchdog(2.0)
    assert session.episode is episode
    clock.now += 1.5
    session.watchdog(2.0)
    assert out.ended == [episode] and episode.fault == "no fresh frame within 2.0 s (reset the sim first)"
    sensors = Sensors(4)
    episode = session.begin(quiet())
    sensors.send(session, clock.now)
    clock.now += 2.5
    session.watchdog(2.0)
    assert episode.fault == "stalled: no frame for 2.0 s" and episode.ticks == 1


def test_malformed_parts_are_counted_and_their_warnings_throttled():
    session, out, clock = make()
    for _ in range(3):
        session.malformed(names.JOINT_STATES, "names differ")
    session.on_message(names.TACTILE_STATES, 0, {"tactile": np.zeros(3)}, clock.now)
    Sensors().send(session, clock.now, only=names.JOINT_STATES)
    assert session.counters.malformed[names.JOINT_STATES] == 3
    warnings = [m for level, m in out.logs if level == "warning"]
    assert warnings == [f"dropped malformed {names.JOINT_STATES} message: names differ"]
    clock.now += 1.0
    session.malformed(names.TACTILE_STATES, "short")
    assert out.logs[-1] == ("warning", f"dropped malformed {names.TACTILE_STATES} message: short")
    status = session.status()
    assert status.level == LEVEL_WARN and status.message == f"dropped malformed {names.TACTILE_STATES} message: short"
    assert status.values[f"malformed.{names.TACTILE_STATES}"] == "1"


def test_realtime_ticks_send_the_safe_command_outside_an_episode_and_when_stale():
    session, out, clock = ready(names.TIMING_REALTIME, max_sensor_age_s=lambda: 0.1)
    session.tick()  # nothing received yet: every stream is stale
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)
    assert session.counters.stale_ticks == 1 and session.stale_now == session.streams
    sensors = Sensors(5)
    sensors.send(session, clock.now)
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)
    assert session.stale_now == () and session.counters.stale_ticks == 1
    episode = session.begin(quiet(), on_end=out.ended.append)
    session.tick()
    assert np.any(out.commands[-1] != 0.0)
    clock.now += 0.2  # no message since: stale, the episode ends with a fault
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)
    assert out.ended == [episode] and episode.fault.startswith("stale sensors:")
    status = session.status()
    assert status.values["stale_streams"] == ",".join(session.streams)
    assert status.level == LEVEL_ERROR and status.message.startswith("episode ")  # the fault, then what is stale
    assert "; stale sensors now: ['joint_states'" in status.message
    sensors.send(session, clock.now)
    session.tick()
    clock.now += RECENT_S + 0.1
    sensors.send(session, clock.now)
    session.tick()  # fresh again, the fault is old: nothing is wrong now
    assert session.status().level == LEVEL_OK and session.status().values["stale_ticks"] == "2"
    assert [level for level, m in out.logs if m.startswith("stale sensors")] == ["warning"]  # throttled


def test_realtime_episode_computes_on_the_newest_frame_and_holds_the_safe_command_after_it():
    policy = lg()
    session, out, clock = ready(names.TIMING_REALTIME, policy=policy, max_sensor_age_s=lambda: 1.0)
    sensors = Sensors(6)
    sensors.send(session, clock.now)
    episode = session.begin(quiet(), on_end=out.ended.append)
    assert out.commands == []  # realtime starts on the next tick, not on a kept frame
    for _ in range(T + 1):
        sensors.send(session, clock.now)
        clock.now += CONTROL_PERIOD_S
        session.tick()
    assert out.ended == [episode] and episode.fault is None
    (sample,) = out.samples
    np.testing.assert_array_equal(sample.states, np.stack([f.x for f in sensors.frames[1:]]))
    np.testing.assert_allclose(sample.actions, np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k,
                               atol=1e-12)
    np.testing.assert_array_equal(np.array(out.commands[:T]), sample.actions)
    np.testing.assert_array_equal(out.commands[T], SAFE_COMMAND)  # the tick that recorded x_T holds
    assert len(out.commands) == T + 1
    values = session.status().values
    assert values["period_p50_ms"] == f"{CONTROL_PERIOD_S * 1e3:.3f}" and "compute_p99_ms" in values


def run_realtime_episode(session, sensors, clock, out) -> None:
    episode = session.begin(quiet(), on_end=out.ended.append)
    while session.episode is episode:
        sensors.send(session, clock.now)
        clock.now += CONTROL_PERIOD_S
        session.tick()


def test_realtime_valves_hold_after_an_episode_then_vent_until_the_next():
    vent_after = {"s": 2.0}
    session, out, clock = ready(names.TIMING_REALTIME, max_sensor_age_s=lambda: 1.0,
                                vent_after_s=lambda: vent_after["s"])
    sensors = Sensors(8)
    clock.now += 100.0  # long before any episode: the start-up state holds, it never vents
    sensors.send(session, clock.now)
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)
    assert session.status().values["valves_between_episodes"] == "hold"
    run_realtime_episode(session, sensors, clock, out)
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)  # the tick that recorded x_T holds
    clock.now += 1.9
    sensors.send(session, clock.now)
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)
    clock.now += 0.2  # 2.1 s after the episode: vent
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], VENT_COMMAND)
    assert session.status().values["valves_between_episodes"] == "vent"
    clock.now += 1.0  # stale sensors outside an episode vent too
    session.tick()
    assert session.stale_now and np.array_equal(out.commands[-1], VENT_COMMAND)
    n = len(out.commands)
    run_realtime_episode(session, sensors, clock, out)  # the next episode's commands replace the vent
    np.testing.assert_array_equal(np.array(out.commands[n:n + T]), out.samples[-1].actions)
    clock.now += 3.0
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], VENT_COMMAND)
    session.accept_policy(session.validate(lg(version=2), T))  # a client prepares an episode: hold again
    sensors.send(session, clock.now)
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], SAFE_COMMAND)
    vent_after["s"] = 0.0  # read on each tick; 0 vents at once after the episode
    run_realtime_episode(session, sensors, clock, out)
    np.testing.assert_array_equal(out.commands[-1], VENT_COMMAND)


def test_a_fault_holds_first_and_lockstep_sends_nothing_between_episodes():
    session, out, clock = ready(names.TIMING_REALTIME, max_sensor_age_s=lambda: 0.1, vent_after_s=lambda: 1.0)
    sensors = Sensors(9)
    sensors.send(session, clock.now)
    episode = session.begin(quiet(), on_end=out.ended.append)
    session.tick()
    clock.now += 0.2  # stale: the episode ends with a fault, the valves hold
    session.tick()
    assert episode.fault.startswith("stale sensors") and np.array_equal(out.commands[-1], SAFE_COMMAND)
    clock.now += 1.0
    session.tick()
    np.testing.assert_array_equal(out.commands[-1], VENT_COMMAND)
    lockstep, lout, lclock = ready(vent_after_s=lambda: 0.0)
    lsensors = Sensors(10)
    lsensors.send(lockstep, lclock.now)
    lockstep.begin(quiet(), on_end=lout.ended.append)
    for _ in range(T):
        lsensors.send(lockstep, lclock.now)
    assert len(lout.commands) == T and lout.ended
    lclock.now += 10.0
    lsensors.send(lockstep, lclock.now)
    assert len(lout.commands) == T and "valves_between_episodes" not in lockstep.status().values


def test_status_says_what_is_on_active_policy():
    session, _, _ = ready()
    assert session.status().values["active_policy"] == "linear_gaussian v1 (on active_policy)"
    session._deactivate("sensor 'touch' is not measured")
    assert session.status().values["active_policy"] == (
        "none: dropped (sensor 'touch' is not measured); nothing on active_policy")


def test_realtime_synced_schedule_ticks_on_complete_frames():
    schedule = FrameSyncedSchedule(CONTROL_PERIOD_S)
    session, out, clock = ready(names.TIMING_REALTIME, schedule=schedule, max_sensor_age_s=lambda: 1.0)
    sensors = Sensors(7)
    sensors.send(session, clock.now)
    assert len(out.commands) == 1 and schedule.synced_ticks == 1
    clock.now += 0.01
    sensors.send(session, clock.now)  # too early for the next deadline
    assert len(out.commands) == 1
    session.on_check(clock.now + 2 * CONTROL_PERIOD_S)  # no frame near the deadline: the fallback ticks
    assert len(out.commands) == 2 and schedule.fallback_ticks == 1
    values = session.status().values
    assert values["synced_ticks"] == "1" and values["fallback_ticks"] == "1"


def test_episode_config_draws_a_fresh_seed_only_when_asked():
    config = episode_config(7, 3, 0.5, 1.0)
    assert config == EpisodeConfig(ticks=7, noise_seed=3, noise_scale=0.5, noise_sigma=1.0)
    seeds = {episode_config(7, FRESH_SEED, 0.5).noise_seed for _ in range(3)}
    assert len(seeds) == 3 and all(s >= 0 for s in seeds)


def test_timing_must_be_known():
    with pytest.raises(ValueError, match="timing"):
        PolicySession(HAND, "sometimes")
