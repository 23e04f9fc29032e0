"""ROS-free controller core: noise, policy execution, nearest-neighbor choice, episodes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.ndimage import gaussian_filter1d

from adroit_msgs_py.layout import HAND, HAND_OBJECT
from adroit_msgs_py.policy_payloads import NearestNeighborPolicySet
from adroit_policy_node.controller import PolicyRefused, check_horizon
from adroit_policy_node.episode import EpisodeConfig, EpisodeRunner, PolicyFault
from adroit_policy_node.factory import build_controller
from adroit_policy_node.nearest import key_of
from adroit_policy_node.nn_policy import MLPConfig, build_mlp, feature_dim, features, policy_from_module
from adroit_policy_node.noise import smoothed_noise
from policy_factories import random_frame, random_lg, random_nn, random_set


def test_noise_is_the_documented_smoothed_renormalized_sequence():
    eps = smoothed_noise(7, 50, 40, 2.0)
    raw = np.random.default_rng(7).standard_normal((50, 40))
    smooth = gaussian_filter1d(raw, 2.0, axis=0, mode="reflect")
    np.testing.assert_array_equal(eps, smooth / np.sqrt(np.var(smooth, axis=0)))
    np.testing.assert_allclose(np.var(eps, axis=0), 1.0)
    np.testing.assert_array_equal(eps, smoothed_noise(7, 50, 40, 2.0))
    assert not np.allclose(eps, smoothed_noise(8, 50, 40, 2.0))


def test_noise_is_temporally_correlated():
    eps = smoothed_noise(0, 2000, 4, 2.0)
    lag1 = np.mean(eps[1:] * eps[:-1]) / np.mean(eps * eps)
    # A Gaussian kernel of sigma s gives a lag-1 correlation of exp(-1/(4 s^2)) = 0.94 at s = 2.
    assert lag1 == pytest.approx(np.exp(-1 / 16), abs=0.02)


@pytest.mark.parametrize("bad", [dict(seed=-1), dict(T=0), dict(sigma=-1.0), dict(sigma=np.nan)])
def test_noise_rejects_bad_arguments(bad):
    args = dict(seed=0, T=10, du=3, sigma=2.0) | bad
    with pytest.raises(ValueError):
        smoothed_noise(**args)


def _run(controller, config, frames):
    runner = EpisodeRunner(controller, config, "s0")
    actions = [runner.act(f) for f in frames[:-1]]
    return np.array(actions), runner.finish(frames[-1])


def test_lg_without_noise_executes_K_x_plus_k():
    rng = np.random.default_rng(1)
    policy = random_lg(rng, 10, HAND.dim)
    frames = [random_frame(rng, HAND, stamp_ns=50_000_000 * t) for t in range(11)]
    _, sample = _run(build_controller(policy, HAND), EpisodeConfig(ticks=10, noise_scale=0.0), frames)
    expected = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    np.testing.assert_allclose(sample.actions, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sample.stamps, np.arange(11) * 0.05, rtol=0, atol=1e-15)
    assert sample.observations["tactile"].shape == (11, 21)
    assert sample.meta["policy_version"] == "1" and sample.meta["clipped"] == "0"


def test_lg_deviation_form_around_nominal():
    rng = np.random.default_rng(2)
    policy = random_lg(rng, 5, HAND.dim, nominal=True)
    frames = [random_frame(rng, HAND) for _ in range(6)]
    _, sample = _run(build_controller(policy, HAND), EpisodeConfig(ticks=5, noise_scale=0.0), frames)
    dev = sample.states[:-1] - policy.x_nominal
    expected = policy.u_nominal + policy.k + np.einsum("tij,tj->ti", policy.K, dev)
    np.testing.assert_allclose(sample.actions, expected, atol=1e-12)


def test_noise_on_adds_scale_times_chol_times_documented_eps():
    rng = np.random.default_rng(3)
    policy = random_lg(rng, 20, HAND.dim)
    frames = [random_frame(rng, HAND) for _ in range(21)]
    config = EpisodeConfig(ticks=20, noise_seed=11, noise_scale=0.5)
    _, sample = _run(build_controller(policy, HAND), config, frames)
    mean = np.einsum("tij,tj->ti", policy.K, sample.states[:-1]) + policy.k
    eps = smoothed_noise(11, 20, 40, 2.0)
    np.testing.assert_allclose(sample.actions - mean, 0.5 * np.einsum("tij,tj->ti", policy.chol, eps), atol=1e-12)
    assert sample.meta["noise_seed"] == "11"


def test_commands_are_clipped_and_recorded_as_sent():
    rng = np.random.default_rng(4)
    policy = random_lg(rng, 3, HAND.dim, gain=10.0)
    frames = [random_frame(rng, HAND) for _ in range(4)]
    actions, sample = _run(build_controller(policy, HAND), EpisodeConfig(ticks=3, noise_scale=0.0), frames)
    assert np.all(np.abs(actions) <= 1.0)
    np.testing.assert_array_equal(sample.actions, actions)
    assert int(sample.meta["clipped"]) > 0


def test_non_finite_command_is_a_fault_and_never_returned():
    rng = np.random.default_rng(5)
    policy = random_lg(rng, 3, HAND.dim)
    policy.K.setflags(write=True)
    policy.K[1] = 1e308  # finite gains whose product overflows
    runner = EpisodeRunner(build_controller(policy, HAND), EpisodeConfig(ticks=3, noise_scale=0.0), "s")
    frame = random_frame(rng, HAND)
    frame.x[:] = np.abs(frame.x) + 1.0
    runner.act(frame)
    with pytest.raises(PolicyFault, match="non-finite command"):
        runner.act(frame)
    assert runner.t == 1


def test_controller_refuses_mismatched_policies():
    rng = np.random.default_rng(6)
    with pytest.raises(PolicyRefused, match="state dimension 100 does not match layout 'hand'"):
        build_controller(random_lg(rng, 2, 100), HAND)
    with pytest.raises(PolicyRefused, match="expected 40 actions, got 3"):
        build_controller(random_lg(rng, 2, 88, du=3), HAND)
    with pytest.raises(PolicyRefused, match="gives 88 inputs"):
        build_controller(random_nn(rng, 90, selector="proprio"), HAND_OBJECT)
    with pytest.raises(PolicyRefused, match="key segment 'obj_rot' is not in layout 'hand'"):
        build_controller(random_set(rng, 2, 2, 88), HAND)
    with pytest.raises(PolicyRefused, match="horizon 2 is shorter than episode.ticks 5"):
        check_horizon(build_controller(random_lg(rng, 2, 88), HAND), 5)


def test_nearest_neighbor_picks_the_policy_of_the_nearest_initial_orientation():
    rng = np.random.default_rng(7)
    policy_set = random_set(rng, 5, 4, HAND_OBJECT.dim)  # keys: yaw -90, -45, 0, 45, 90 deg
    controller = build_controller(policy_set, HAND_OBJECT)
    for yaw, expected in ((-1.5, 0), (-0.9, 1), (0.3, 2), (0.5, 3), (1.4, 4)):
        frames = [random_frame(rng, HAND_OBJECT) for _ in range(5)]
        frames[0].x[HAND_OBJECT.slice("obj_rot")] = (0.0, 0.0, yaw)
        _, sample = _run(controller, EpisodeConfig(ticks=4, noise_scale=0.0), frames)
        assert sample.meta["nearest_index"] == str(expected)
        chosen = policy_set.policies[expected]
        np.testing.assert_allclose(
            sample.actions, np.einsum("tij,tj->ti", chosen.K, sample.states[:-1]) + chosen.k, atol=1e-12)


def test_nearest_neighbor_key_is_configurable():
    rng = np.random.default_rng(8)
    base = random_set(rng, 3, 2, HAND_OBJECT.dim)
    keys = np.array([[0.0, 0.0, 0.1], [0.1, 0.0, 0.1], [0.2, 0.0, 0.1]])
    policy_set = NearestNeighborPolicySet(base.policies, keys, key_segments=("obj_pos",))
    controller = build_controller(policy_set, HAND_OBJECT)
    x0 = np.zeros(HAND_OBJECT.dim)
    x0[HAND_OBJECT.slice("obj_pos")] = (0.16, 0.0, 0.1)
    np.testing.assert_array_equal(key_of(HAND_OBJECT, ("obj_pos",), x0), (0.16, 0.0, 0.1))
    assert controller.select(x0) == 2


@pytest.mark.parametrize("selector, layout, n_in", [
    ("full_state", HAND_OBJECT, 100), ("proprio_touch", HAND_OBJECT, 109), ("proprio", HAND_OBJECT, 88),
    ("full_state", HAND, 88), ("proprio_touch", HAND, 109), ("proprio_touch+time", HAND_OBJECT, 110),
    ("full_state+time", HAND, 89), ("proprio+time", HAND_OBJECT, 89)])
def test_nn_policy_matches_a_numpy_forward_pass(selector, layout, n_in):
    rng = np.random.default_rng(9)
    assert feature_dim(selector, layout) == n_in
    policy = random_nn(rng, n_in, selector=selector)
    controller = build_controller(policy, layout)
    assert controller.horizon is None
    frame = random_frame(rng, layout)
    t = 37
    base = selector.removesuffix("+time")
    if base == "full_state":
        f = frame.x
    else:
        parts = [frame.x[layout.slice(s)] for s in ("q", "qdot", "pressure")]
        f = np.concatenate(parts + ([frame.observations["tactile"]] if base == "proprio_touch" else []))
    if selector.endswith("+time"):  # the control step is the last input
        f = np.append(f, t)
        with pytest.raises(ValueError, match="control step"):
            features(selector, layout, frame.x, frame.observations)
    h = (f - policy.input_mean) / policy.input_std
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        h = w @ h + b
        h = np.maximum(h, 0.0) if i < len(policy.weights) - 1 else h
    episode, _ = controller.start_episode(frame.x, frame.observations)
    np.testing.assert_allclose(episode.mean(t, frame.x, frame.observations), h, atol=1e-12)


@pytest.mark.parametrize("selector", ["full_state", "proprio_touch", "proprio", "proprio_touch+time", "proprio+time"])
def test_features_of_stacked_frames_are_those_of_each_frame(selector):
    rng = np.random.default_rng(4)
    frames = [random_frame(rng, HAND_OBJECT) for _ in range(5)]
    xs = np.stack([f.x for f in frames])
    obs = {"tactile": np.stack([f.observations["tactile"] for f in frames])}
    steps = np.arange(3, 8)
    stacked = features(selector, HAND_OBJECT, xs, obs, steps)
    one_by_one = [features(selector, HAND_OBJECT, f.x, f.observations, int(t)) for f, t in zip(frames, steps)]
    assert stacked.shape == (5, feature_dim(selector, HAND_OBJECT))
    np.testing.assert_array_equal(stacked, np.stack(one_by_one))


def test_default_mlp_is_six_by_150_and_exports_to_a_payload():
    module = build_mlp(100, 40)
    assert [m.out_features for m in module if isinstance(m, torch.nn.Linear)] == [150] * 6 + [40]
    policy = policy_from_module(module, np.zeros(100), np.ones(100), "full_state", version=4)
    assert policy.hidden_sizes == (150,) * 6
    x = np.random.default_rng(0).normal(size=100)
    with torch.no_grad():
        expected = module(torch.from_numpy(x)).numpy()
    controller = build_controller(policy, HAND_OBJECT)
    np.testing.assert_allclose(controller.mean(0, x, {}), expected, atol=1e-12)
    assert len(build_mlp(10, 2, MLPConfig(hidden_layers=2, width=8))) == 5
