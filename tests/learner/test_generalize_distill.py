"""Distillation of local policies into a network: observation selection, determinism, validation loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adroit_msgs_py.layout import HAND_OBJECT, N_CYLINDERS, N_TOUCH
from adroit_msgs_py.payloads import LinearGaussianPolicy, Sample
from adroit_msgs_py.policy_payloads import (SELECTOR_FULL_STATE, SELECTOR_PROPRIO, SELECTOR_PROPRIO_TOUCH, timed,
                                           untimed, with_time)
from adroit_learner_node.generalize import distill as ds
from adroit_policy_node.episode import OBS_TACTILE
from adroit_policy_node.nn_policy import NeuralNetworkController

LAY = HAND_OBJECT
TUBE_SEGMENTS = ("obj_pos", "obj_rot", "obj_linvel", "obj_angvel")
T = 12


def local_policy(seed: int) -> LinearGaussianPolicy:
    rng = np.random.default_rng(seed)
    return LinearGaussianPolicy(K=0.05 * rng.standard_normal((T, N_CYLINDERS, LAY.dim)),
                                k=0.3 * rng.standard_normal((T, N_CYLINDERS)),
                                chol=np.zeros((T, N_CYLINDERS, N_CYLINDERS)), dt=0.05)


def steady_policy(seed: int) -> LinearGaussianPolicy:
    """A local policy whose gains do not change over time: a target a time-invariant network can learn."""
    p = local_policy(seed)
    return LinearGaussianPolicy(K=np.repeat(p.K[:1], T, axis=0), k=np.repeat(p.k[:1], T, axis=0),
                                chol=p.chol, dt=p.dt)


def sample(seed: int) -> Sample:
    rng = np.random.default_rng(1000 + seed)
    return Sample(states=rng.standard_normal((T + 1, LAY.dim)), actions=np.zeros((T, N_CYLINDERS)),
                  stamps=0.05 * np.arange(T + 1), sample_id=f"s{seed}",
                  observations={OBS_TACTILE: rng.uniform(0, 2, (T + 1, N_TOUCH))})


def with_tube_moved(s: Sample, rng: np.random.Generator) -> Sample:
    """The same sample with the tube's pose and velocities replaced by other values."""
    states = np.array(s.states)
    for seg in TUBE_SEGMENTS:
        states[:, LAY.slice(seg)] += rng.uniform(-1, 1, states[:, LAY.slice(seg)].shape)
    return Sample(states=states, actions=s.actions, stamps=s.stamps, sample_id=s.sample_id,
                  observations=dict(s.observations))


@pytest.mark.parametrize("selector, dim", [(SELECTOR_PROPRIO_TOUCH, 24 + 24 + 40 + N_TOUCH),
                                           (SELECTOR_PROPRIO, 24 + 24 + 40),
                                           (with_time(SELECTOR_PROPRIO_TOUCH), 24 + 24 + 40 + N_TOUCH + 1),
                                           (with_time(SELECTOR_PROPRIO), 24 + 24 + 40 + 1)])
def test_blind_network_input_never_carries_the_tube_pose(selector, dim):
    rng = np.random.default_rng(0)
    samples = [sample(i) for i in range(3)]
    moved = [with_tube_moved(s, rng) for s in samples]
    policies = [local_policy(i) for i in range(3)]
    a = ds.build_dataset(samples, policies, LAY, selector)
    b = ds.build_dataset(moved, policies, LAY, selector)
    assert a.inputs.shape == (3 * T, dim)
    np.testing.assert_array_equal(a.inputs, b.inputs)  # the network's input tensor ignores the tube
    assert not np.allclose(a.targets, b.targets)  # while the local policies did see it
    touch = slice(-N_TOUCH - 1, -1) if timed(selector) else slice(-N_TOUCH, None)
    if untimed(selector) == SELECTOR_PROPRIO_TOUCH:
        np.testing.assert_array_equal(a.inputs[:T, touch], samples[0].observations[OBS_TACTILE][:T])
    if timed(selector):  # the last input is the control step of each row's sample
        np.testing.assert_array_equal(a.inputs[:, -1], np.tile(np.arange(T), 3))


def test_deployed_blind_network_ignores_the_tube_pose():
    data = [sample(i) for i in range(4)]
    policy, _ = ds.distill(data, [local_policy(i) for i in range(4)], LAY,
                           ds.DistillConfig(SELECTOR_PROPRIO_TOUCH, 2, 16, max_epochs=2))
    controller = NeuralNetworkController(policy, LAY)
    x, tactile = data[0].states[3], data[0].observations[OBS_TACTILE][3]
    moved = with_tube_moved(data[0], np.random.default_rng(1)).states[3]
    assert np.array_equal(controller.mean(3, x, {OBS_TACTILE: tactile}),
                          controller.mean(3, moved, {OBS_TACTILE: tactile}))


def test_full_state_input_is_the_state():
    s = sample(0)
    data = ds.build_dataset([s], [local_policy(0)], LAY, SELECTOR_FULL_STATE)
    np.testing.assert_array_equal(data.inputs, s.states[:T])


def test_targets_are_the_local_policies_clipped_mean_actions():
    s, p = sample(0), local_policy(0)
    expected = np.clip([p.mean_action(t, s.states[t]) for t in range(T)], -1, 1)
    np.testing.assert_allclose(ds.mean_actions(p, s.states), expected, atol=1e-12)


def test_validation_split_holds_out_whole_trajectories():
    groups = np.repeat(np.arange(20), 5)
    train, val = ds.split_groups(groups, 0.15, seed=3)
    assert not set(groups[train]) & set(groups[val]) and len(set(groups[val])) == 3


def test_training_is_deterministic_for_a_seed_and_reduces_validation_loss():
    samples = [sample(i) for i in range(12)]
    policies = [steady_policy(0)] * 12
    config = ds.DistillConfig(SELECTOR_FULL_STATE, 2, 32, max_epochs=15, batch_size=32, seed=5)
    torch.manual_seed(123)  # the caller's stream must not matter
    a, report_a = ds.distill(samples, policies, LAY, config)
    torch.manual_seed(456)
    b, report_b = ds.distill(samples, policies, LAY, config)
    for wa, wb in zip(a.weights, b.weights):
        np.testing.assert_array_equal(wa, wb)
    assert report_a.val_loss == report_b.val_loss
    assert report_a.best_val_loss < 0.8 * report_a.initial_val_loss
    c, _ = ds.distill(samples, policies, LAY, ds.DistillConfig(SELECTOR_FULL_STATE, 2, 32, max_epochs=15,
                                                               batch_size=32, seed=6))
    assert not np.array_equal(a.weights[0], c.weights[0])
    assert a.input_dim == LAY.dim and a.hidden_sizes == (32, 32) and math.isfinite(report_a.best_val_loss)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU that torch can use")
def test_training_on_the_gpu_is_deterministic_for_a_seed_and_lands_near_the_cpu():
    samples = [sample(i) for i in range(12)]
    config = ds.DistillConfig(SELECTOR_FULL_STATE, 2, 32, max_epochs=15, batch_size=32, seed=5)
    a, report_a = ds.distill(samples, [steady_policy(0)] * 12, LAY, config, device="cuda")
    b, report_b = ds.distill(samples, [steady_policy(0)] * 12, LAY, config, device="cuda")
    for wa, wb in zip(a.weights, b.weights):
        np.testing.assert_array_equal(wa, wb)
    _, on_cpu = ds.distill(samples, [steady_policy(0)] * 12, LAY, config, device="cpu")
    assert report_a.val_loss == report_b.val_loss
    assert report_a.best_val_loss == pytest.approx(on_cpu.best_val_loss, rel=0.2)


def test_early_stopping_keeps_the_best_epoch():
    samples = [sample(i) for i in range(6)]
    config = ds.DistillConfig(SELECTOR_PROPRIO, 2, 64, max_epochs=40, patience=2, batch_size=16,
                              learning_rate=3e-3)
    _, report = ds.distill(samples, [steady_policy(1)] * 6, LAY, config)
    assert report.best_val_loss == min(report.val_loss)
    assert len(report.val_loss) <= report.best_epoch + 1 + config.patience


def test_the_cosine_schedule_decays_from_the_learning_rate_to_zero_and_the_constant_one_holds():
    config = ds.DistillConfig(SELECTOR_PROPRIO, max_epochs=4, learning_rate=2e-3)
    steps = ds._step_sizes(config, steps_per_epoch=5)
    assert steps.shape == (20,) and steps[0] == 2e-3 and np.all(np.diff(steps) < 0) and 0 < steps[-1] < 2e-5
    np.testing.assert_allclose(steps[10], 1e-3)  # half way down at half the updates
    flat = ds._step_sizes(ds.DistillConfig(SELECTOR_PROPRIO, max_epochs=4, lr_schedule="constant"), 5)
    np.testing.assert_array_equal(flat, np.full(20, config.learning_rate))


def test_a_validation_loss_that_improves_too_little_does_not_reset_the_patience():
    samples = [sample(i) for i in range(6)]
    base = dict(selector=SELECTOR_PROPRIO, hidden_layers=2, width=64, max_epochs=40, patience=2, batch_size=16,
                learning_rate=3e-4, lr_schedule="constant")
    _, every = ds.distill(samples, [steady_policy(1)] * 6, LAY, ds.DistillConfig(**base))
    _, enough = ds.distill(samples, [steady_policy(1)] * 6, LAY, ds.DistillConfig(**base, min_improvement=0.5))
    assert len(enough.val_loss) < len(every.val_loss)
    assert enough.val_loss == every.val_loss[:len(enough.val_loss)]  # the same run, stopped sooner
    assert enough.best_val_loss == min(enough.val_loss)


@pytest.mark.parametrize("change", [{"lr_schedule": "linear"}, {"min_improvement": 1.0},
                                    {"min_improvement": -0.1}])
def test_a_bad_training_recipe_is_refused(change):
    with pytest.raises(ValueError, match="lr_schedule"):
        ds.DistillConfig(SELECTOR_PROPRIO, **change)


def test_training_on_a_device_torch_cannot_use_is_refused_naming_it():
    with pytest.raises(ValueError, match="--device: expected one of auto, cpu, cuda"):
        ds.resolve_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="--device cuda: torch sees no CUDA GPU"):
            ds.resolve_device("cuda")
        assert ds.resolve_device("auto") == torch.device("cpu")


def test_networks_learn_from_the_episodes_that_pick_the_tube_up_unless_fewer_than_two_do():
    from adroit_learner_node.generalize.stages import select_samples

    def episode(z: float, i: int) -> Sample:
        states = np.zeros((7, LAY.dim))
        states[:, LAY.slice("obj_pos")] = [0.01, 0.11, z]  # tube along x, at rest, center at z
        return Sample(states=states, actions=np.zeros((6, N_CYLINDERS)), stamps=np.arange(7) * 0.05,
                      sample_id=f"s{i}")

    lifted, resting = 0.10, 0.025
    samples = [episode(z, i) for i, z in enumerate([lifted, resting, lifted, resting, lifted])]
    assert select_samples(samples, "successful") == [0, 2, 4]
    assert select_samples(samples, "all") == [0, 1, 2, 3, 4]
    one = [episode(z, i) for i, z in enumerate([resting, lifted, resting])]
    assert select_samples(one, "successful") == [0, 1, 2]  # the validation split needs two


def test_gain_augmentation_labels_perturbed_hand_states_with_their_local_controller():
    samples = [sample(i) for i in range(8)]
    policies = [local_policy(0)] * 4 + [local_policy(1)] * 4
    plain = ds.build_dataset(samples, policies, LAY, SELECTOR_FULL_STATE)
    data = ds.augment_dataset(plain, samples, policies, LAY, copies=3, scale=0.5, seed=2)
    n = len(plain.inputs)
    assert data.inputs.shape == (4 * n, LAY.dim)
    np.testing.assert_array_equal(data.inputs[:n], plain.inputs)
    np.testing.assert_array_equal(data.groups, np.concatenate([plain.groups, np.repeat(np.arange(8), 3 * T)]))
    tube = np.zeros(LAY.dim, dtype=bool)
    for seg in TUBE_SEGMENTS:
        tube[LAY.slice(seg)] = True
    # copy c of sample i: rows n + (3 i + c) T ...; its targets are its controller's clipped mean action there
    for i in (0, 5):
        for c in range(3):
            rows = slice(n + (3 * i + c) * T, n + (3 * i + c + 1) * T)
            x = data.inputs[rows]
            np.testing.assert_array_equal(x[:, tube], samples[i].states[:T, tube])
            assert np.all(x[:, ~tube] != samples[i].states[:T, ~tube])
            np.testing.assert_allclose(data.targets[rows], ds.mean_actions(policies[i], x), atol=1e-12)
    # the perturbation is scale times the spread of the policy's own samples, per step and variable
    spread = np.stack([s.states for s in samples[:4]]).std(axis=0)[:T]
    many = ds.augment_dataset(plain, samples, policies, LAY, copies=200, scale=0.5, seed=2)
    dev = np.stack([many.inputs[n + (200 * 0 + c) * T: n + (200 * 0 + c + 1) * T] - samples[0].states[:T]
                    for c in range(200)])
    ratio = dev.std(axis=0)[:, ~tube] / (0.5 * spread[:, ~tube])
    assert 0.8 < np.median(ratio) < 1.2
    again = ds.augment_dataset(plain, samples, policies, LAY, copies=3, scale=0.5, seed=2)
    np.testing.assert_array_equal(again.inputs, data.inputs)
    assert ds.augment_dataset(plain, samples, policies, LAY, copies=0, scale=0.5, seed=2) is plain


def test_augmented_blind_inputs_still_never_carry_the_tube_pose():
    rng = np.random.default_rng(3)
    samples = [sample(i) for i in range(3)]
    moved = [with_tube_moved(s, rng) for s in samples]
    policies = [local_policy(0)] * 3
    a = ds.augment_dataset(ds.build_dataset(samples, policies, LAY, SELECTOR_PROPRIO_TOUCH), samples, policies,
                           LAY, copies=2, scale=1.0, seed=0)
    b = ds.augment_dataset(ds.build_dataset(moved, policies, LAY, SELECTOR_PROPRIO_TOUCH), moved, policies,
                           LAY, copies=2, scale=1.0, seed=0)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    assert not np.allclose(a.targets, b.targets)


def test_gain_augmentation_fits_the_controller_away_from_its_samples_better():
    """Samples that barely vary: the plain fit sees the controller's values, the augmented one its gains too."""
    policy = steady_policy(2)
    rng = np.random.default_rng(7)
    base = rng.standard_normal((T + 1, LAY.dim))

    def near(seed, spread=0.05):
        r = np.random.default_rng(seed)
        return Sample(states=base + spread * r.standard_normal(base.shape), actions=np.zeros((T, N_CYLINDERS)),
                      stamps=0.05 * np.arange(T + 1), sample_id=f"n{seed}",
                      observations={OBS_TACTILE: np.zeros((T + 1, N_TOUCH))})

    samples = [near(i) for i in range(10)]
    probe = [near(100 + i, spread=0.1) for i in range(10)]  # twice as far out as the data
    truth = np.concatenate([ds.mean_actions(policy, s.states) for s in probe])
    errors = {}
    for copies in (0, 8):
        config = ds.DistillConfig(SELECTOR_FULL_STATE, 2, 64, max_epochs=30, batch_size=64, seed=1,
                                  augment=copies, augment_scale=2.0)
        net, _ = ds.distill(samples, [policy] * 10, LAY, config)
        controller = NeuralNetworkController(net, LAY)
        pred = np.concatenate([[controller.mean(t, s.states[t], {}) for t in range(T)] for s in probe])
        errors[copies] = float(np.sqrt(np.mean((np.clip(pred, -1, 1) - truth) ** 2)))
    assert errors[8] < 0.7 * errors[0], errors


def test_an_ensemble_is_one_mlp_that_outputs_its_members_mean():
    from adroit_policy_node.nn_policy import MLPConfig, build_mlp, module_from_policy, policy_from_module

    rng = np.random.default_rng(3)
    n_in, du = 9, 4
    members = [policy_from_module(build_mlp(n_in, du, MLPConfig(3, 6), seed=s), rng.normal(size=n_in),
                                  rng.uniform(0.5, 2.0, n_in), SELECTOR_FULL_STATE) for s in range(3)]
    merged = ds.ensemble(members)
    assert [w.shape for w in merged.weights] == [(18, n_in), (18, 18), (18, 18), (du, 18)]
    feats = rng.normal(size=(25, n_in))

    def outputs(policy):
        z = torch.from_numpy((feats - policy.input_mean) / policy.input_std)
        return module_from_policy(policy)(z).detach().numpy()

    each = [outputs(m) for m in members]
    np.testing.assert_allclose(outputs(merged), np.mean(each, axis=0), atol=1e-12)
    assert np.abs(each[0] - each[1]).max() > 1e-3  # the members differ, so the mean is not any one of them
    assert ds.ensemble(members[:1]).weights[0].shape == (6, n_in)
    with pytest.raises(ValueError, match="share the selector"):
        ds.ensemble([members[0], policy_from_module(build_mlp(n_in, du, MLPConfig(2, 6)), np.zeros(n_in),
                                                    np.ones(n_in), SELECTOR_FULL_STATE)])
    with pytest.raises(ValueError, match="no member"):
        ds.ensemble([])
