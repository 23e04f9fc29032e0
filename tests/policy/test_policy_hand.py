"""The controller follows what the hand measures (hand_info): streams, observations, policy refusal. No ROS."""

from __future__ import annotations

import numpy as np
import pytest
from adroit_msgs_py.layout import HAND, HAND_OBJECT, N_CYLINDERS, N_JOINTS
from adroit_policy_node.controller import PolicyRefused
from adroit_policy_node.episode import (
    OBS_TENDON_FORCE,
    EpisodeConfig,
    frame_from_reading,
    run_driver_episode,
)
from adroit_policy_node.factory import build_controller
from adroit_policy_node.health import LEVEL_ERROR
from adroit_policy_node.nn_policy import feature_dim
from adroit_policy_node.session import PolicySession, SessionOutputs
from adroit_sim_node.driver import SENSOR_PRESSURE_RATE, Capabilities, DriverConfig
from adroit_sim_node.mock_driver import MockDriver
from adroit_sim_node.scenes import InitialState, scene_config
from policy_factories import random_lg, random_nn

from adroit_msgs_py import names

T = 3
BARE = Capabilities("bare_hand", can_reset=False, can_step=False, measures=frozenset({SENSOR_PRESSURE_RATE}),
                    stamps="system")
"""A hand without touch, joint effort or motion capture."""


class Outputs:
    def __init__(self) -> None:
        self.samples, self.deactivated, self.logs = [], [], []

    def session(self, layout=HAND) -> PolicySession:
        clock = iter(np.arange(1000.0, 2000.0, 0.01))
        return PolicySession(layout, names.TIMING_LOCKSTEP, SessionOutputs(
            sample=self.samples.append, deactivated=self.deactivated.append,
            log=lambda *a: self.logs.append(a)), clock=lambda: next(clock))


def send_bare_frame(session: PolicySession, stamp_ns: int, rng) -> None:
    """What a sim with `BARE` publishes: empty joint effort, no tactile_states."""
    session.on_message(names.JOINT_STATES, stamp_ns, {"q": rng.uniform(0, 0.3, N_JOINTS),
                                                      "qdot": np.zeros(N_JOINTS), "joint_effort": None}, 0.0)
    session.on_message(names.CYLINDER_STATES, stamp_ns, {"pressure": rng.uniform(50, 200, N_CYLINDERS),
                                                         "tendon_force": np.ones(N_CYLINDERS)}, 0.0)


def touch_nn(version: int = 2):
    return random_nn(np.random.default_rng(1), feature_dim("proprio_touch", HAND), selector="proprio_touch",
                     version=version)


def test_a_hand_without_touch_or_effort_makes_frames_and_samples_without_them():
    out = Outputs()
    session = out.session()
    assert names.TACTILE_STATES in session.streams  # before hand_info: every sensor assumed
    session.set_hand(BARE)
    assert session.streams == (names.JOINT_STATES, names.CYLINDER_STATES)
    session.activate(session.validate(random_lg(np.random.default_rng(0), T, HAND.dim), T))
    rng = np.random.default_rng(2)
    send_bare_frame(session, 1, rng)
    session.begin(EpisodeConfig(ticks=T, noise_scale=0.0))
    for k in range(T):
        send_bare_frame(session, 2 + k, rng)
    (sample,) = out.samples
    assert list(sample.observations) == [OBS_TENDON_FORCE]  # left out, not zeros
    values = session.status().values
    assert values["hand_driver"] == "bare_hand" and values["streams"] == "joint_states,cylinder_states"
    assert session.status().message == "ok"


def test_a_policy_reading_a_missing_sensor_is_refused_and_an_active_one_deactivated():
    out = Outputs()
    session = out.session()
    session.activate(session.validate(touch_nn(), T))  # before hand_info: accepted
    session.set_hand(BARE)
    reason = ("neural_network v2 needs sensor 'touch' (selector 'proprio_touch' reads the touch forces), "
              "which driver 'bare_hand' does not measure (it measures pressure_rate)")
    assert session.controller is None and out.deactivated == [reason]
    assert session.refusal(T) == f"refused: no policy: the last one was deactivated: {reason}"
    status = session.status()
    assert status.level == LEVEL_ERROR and status.message == f"policy deactivated: {reason}"
    with pytest.raises(PolicyRefused, match="needs sensor 'touch'.*driver 'bare_hand'"):
        session.validate(touch_nn(3), T)
    session.accept_policy(session.validate(random_lg(np.random.default_rng(0), T, HAND.dim, version=4), T))
    assert session.controller.version == 4 and session.refusal(T) is None


def test_an_object_layout_without_motion_capture_refuses_every_policy():
    out = Outputs()
    session = out.session(HAND_OBJECT)
    session.set_hand(BARE)
    assert session.streams == (names.JOINT_STATES, names.CYLINDER_STATES)
    send_bare_frame(session, 1, np.random.default_rng(3))
    assert session.fresh is None and session.counters.malformed[names.JOINT_STATES] == 0  # no frame, no noise
    with pytest.raises(PolicyRefused, match="needs sensor 'object_pose' .state layout 'hand_object' holds the "
                                            "object's pose., which driver 'bare_hand' does not measure"):
        session.validate(random_lg(np.random.default_rng(0), T, HAND_OBJECT.dim), T)
    status = session.status()
    assert status.level == LEVEL_ERROR and "needs sensor 'object_pose'" in status.message
    assert ("error", status.message) in out.logs


def test_in_process_episodes_on_a_hand_without_touch_record_no_tactile_and_refuse_touch_policies():
    driver = MockDriver()  # measures effort, pressure rate and object pose; no touch
    driver.configure(DriverConfig(scene=scene_config("positioning")))
    driver.activate()
    driver.reset(InitialState())
    assert "tactile" not in frame_from_reading(driver.read(), HAND).observations
    policy = random_lg(np.random.default_rng(4), T, HAND.dim)
    sample = run_driver_episode(driver, build_controller(policy, HAND), HAND,
                                EpisodeConfig(ticks=T, noise_scale=0.0), "inproc-0")
    assert sorted(sample.observations) == ["joint_effort", "tendon_force"]
    with pytest.raises(PolicyRefused, match="needs sensor 'touch'.*driver 'mock'"):
        run_driver_episode(driver, build_controller(touch_nn(), HAND), HAND, EpisodeConfig(ticks=T), "inproc-1")
    driver.deactivate()
