"""The episode runner on a hand driver in-process (the learner's sample source path)."""

from __future__ import annotations

import numpy as np
import pytest

from adroit_msgs_py.layout import HAND, HAND_OBJECT
from adroit_policy_node.episode import EpisodeConfig, run_driver_episode
from adroit_policy_node.factory import build_controller
from adroit_policy_node.noise import smoothed_noise
from policy_factories import random_lg

sim_driver = pytest.importorskip("adroit_sim_node.driver", reason="the sim package provides the drivers")


def _driver(scene: str):
    from adroit_sim_node.scenes import InitialState, scene_config

    driver = sim_driver.create_driver("mujoco")
    driver.configure(sim_driver.DriverConfig(scene=scene_config(scene)))
    driver.activate()
    driver.reset(InitialState())
    return driver


@pytest.mark.parametrize("scene, layout", [("positioning", HAND), ("rotation", HAND_OBJECT)])
def test_driver_episode_records_what_it_executed(scene, layout):
    policy = random_lg(np.random.default_rng(40), 10, layout.dim, version=1)
    config = EpisodeConfig(ticks=10, noise_seed=3, noise_scale=1.0)
    sample = run_driver_episode(_driver(scene), build_controller(policy, layout), layout, config, "inproc-0")
    mean = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    noise = np.einsum("tij,tj->ti", policy.chol, smoothed_noise(3, 10, 40))
    np.testing.assert_allclose(sample.actions, np.clip(mean + noise, -1, 1), atol=1e-12)
    np.testing.assert_allclose(np.diff(sample.stamps), 0.05, atol=1e-9)
    assert sample.states.shape == (11, layout.dim) and sample.observations["tactile"].shape == (11, 21)
    assert ("markers" in sample.observations) == layout.has_object
