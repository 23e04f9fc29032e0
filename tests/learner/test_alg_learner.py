"""The whole learner on a linear-Gaussian toy plant; sample hygiene; checkpoints; the policy payload."""

from __future__ import annotations

import numpy as np
import pytest

from adroit_learner_node.algorithm import lqg
from adroit_learner_node.algorithm.config import LearnerConfig, config_from_dict
from adroit_learner_node.algorithm.costs import ActionCost, CostFunction, StateTarget
from adroit_learner_node.algorithm.dynamics import LinearDynamics
from adroit_learner_node.algorithm.init_policy import demo_controller, initial_state_noise
from adroit_learner_node.algorithm.iteration import TrajectoryLearner
from adroit_learner_node.algorithm.step_size import worse_than_best

DX, DU, T, N = 4, 2, 20, 5
A = np.array([[1, 0.1, 0, 0], [0, 0.95, 0.1, 0], [0, 0, 1, 0.1], [0, 0, 0, 0.9]])
B = np.array([[0, 0], [0.1, 0], [0, 0], [0, 0.1]])
X0, X0_STD, NOISE = np.array([0.0, 0.0, 0.5, 0.0]), 0.01, 0.01
COST = CostFunction((StateTarget("state", slice(0, DX), np.array([1.0, 0.0, -0.5, 0.0]), 1.0, 10.0),
                     ActionCost("action", 1e-2)))


def true_dynamics() -> LinearDynamics:
    F = np.broadcast_to(np.concatenate([A, B], 1), (T, DX, DX + DU)).copy()
    W = np.broadcast_to(NOISE**2 * np.eye(DX), (T, DX, DX)).copy()
    return LinearDynamics(F, np.zeros((T, DX)), W, X0, X0_STD**2 * np.eye(DX))


def rollout(rng, ctrl, n=N):
    """n samples of the plant under a controller: (n, T+1, dx) states, (n, T, du) actions."""
    X, U = np.zeros((n, T + 1, DX)), np.zeros((n, T, DU))
    X[:, 0] = X0 + X0_STD * rng.standard_normal((n, DX))
    for t in range(T):
        U[:, t] = X[:, t] @ ctrl.K[t].T + ctrl.k[t] + rng.standard_normal((n, DU)) @ ctrl.chol[t].T
        X[:, t + 1] = X[:, t] @ A.T + U[:, t] @ B.T + NOISE * rng.standard_normal((n, DX))
    return X, U


def exact_cost(K, k) -> float:
    """Expected cost of the deterministic law u = K x + k on the true plant (the cost is quadratic: exact)."""
    qc = COST.expand(np.zeros((1, T + 1, DX)), np.zeros((1, T, DU)))
    return float(np.sum(lqg.expected_cost(qc, lqg.forward(true_dynamics(), K, k, np.zeros((T, DU, DU))))))


def lqr_optimum() -> float:
    qc = COST.expand(np.zeros((1, T + 1, DX)), np.zeros((1, T, DU)))
    bw = lqg.backward(qc.Czz, qc.cz, qc.Cxx_final, qc.cx_final, true_dynamics())
    return exact_cost(bw.K, bw.k)


def learn(config: LearnerConfig, iterations: int, seed: int = 1):
    learner, rng, reports = TrajectoryLearner(config, COST, T, DX, DU), np.random.default_rng(seed), []
    for _ in range(iterations):
        X, U = rollout(rng, learner.controller)
        reports.append(learner.update(list(zip(X, U)))[1])
    return learner, reports


@pytest.mark.parametrize("prior", [{"kind": "gaussian"}, {"kind": "gmm", "min_points_per_cluster": 100}])
def test_learner_converges_to_within_a_few_percent_of_the_lqr_optimum(prior):
    learner, reports = learn(config_from_dict({"prior": prior}), iterations=15)
    optimum = lqr_optimum()
    assert exact_cost(np.zeros((T, DU, DX)), np.zeros((T, DU))) > 2 * optimum      # the start is far off
    assert exact_cost(learner.controller.K, learner.controller.k) < 1.03 * optimum
    assert reports[-1].cost_mean < 0.6 * reports[0].cost_mean
    assert all(r.converged and abs(r.kl - r.epsilon) < 0.1 * r.epsilon for r in reports)
    assert reports[0].predicted_improvement is None and reports[1].predicted_improvement is not None


def test_non_finite_samples_are_excluded_reported_and_never_propagated():
    learner = TrajectoryLearner(LearnerConfig(), COST, T, DX, DU)
    X, U = rollout(np.random.default_rng(2), learner.controller)
    X[1, 7, 2], U[3, 4, 0] = np.nan, np.inf
    ids = ["s0", "s1", "s2", "s3", "s4"]
    samples = [type("S", (), {"states": x, "actions": u, "sample_id": i})() for x, u, i in zip(X, U, ids)]
    policy, report = learner.update(samples)
    assert report.excluded == ("s1", "s3") and report.n_samples == 3 and report.updated
    assert np.isfinite(report.cost_mean) and np.isfinite(report.kl)
    for array in learner.state_dict().values():
        assert np.all(np.isfinite(array))
    assert np.all(np.isfinite(policy.K)) and np.all(np.isfinite(policy.k))


def test_an_iteration_without_enough_finite_samples_keeps_the_controller():
    learner = TrajectoryLearner(LearnerConfig(), COST, T, DX, DU)
    X, U = rollout(np.random.default_rng(3), learner.controller)
    X[:, 3] = np.nan
    X[0] = X0
    before = learner.policy()
    policy, report = learner.update(list(zip(X, U)))
    assert not report.updated and report.n_samples == 1 and len(report.excluded) == 4
    np.testing.assert_array_equal(policy.K, before.K)
    assert policy.version == before.version and learner.iteration == 0


def test_a_sample_of_the_wrong_shape_is_a_loud_error():
    learner = TrajectoryLearner(LearnerConfig(), COST, T, DX, DU)
    with pytest.raises(ValueError, match="expected states"):
        learner.update([(np.zeros((T, DX)), np.zeros((T, DU)))])


@pytest.mark.parametrize("kind", ["gmm", "gaussian", "none"])
def test_checkpoint_round_trip_continues_exactly(tmp_path, kind):
    config = config_from_dict({"prior": {"kind": kind, "min_points_per_cluster": 50}})
    learner, _ = learn(config, iterations=3)
    path = tmp_path / "ckpt.npz"
    np.savez(path, **learner.state_dict())
    with np.load(path, allow_pickle=False) as data:
        resumed = TrajectoryLearner.from_state_dict(dict(data), config, COST)
    X, U = rollout(np.random.default_rng(9), learner.controller)
    p1, r1 = learner.update(list(zip(X, U)))
    p2, r2 = resumed.update(list(zip(X, U)))
    np.testing.assert_allclose(p2.K, p1.K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(p2.k, p1.k, rtol=1e-9, atol=1e-12)
    assert (p2.version, r2.step_mult, r2.eta) == pytest.approx((p1.version, r1.step_mult, r1.eta))


def test_published_policy_in_deviation_form_is_the_learned_control_law():
    learner, _ = learn(LearnerConfig(), iterations=2)
    policy, ctrl = learner.policy(), learner.controller
    x = np.random.default_rng(4).standard_normal(DX)
    for t in (0, T - 1):
        np.testing.assert_allclose(policy.mean_action(t, x), ctrl.K[t] @ x + ctrl.k[t])
    np.testing.assert_allclose(policy.covariance(), ctrl.cov)
    assert policy.version == 2 and policy.dt == LearnerConfig().dt


def test_delayed_robustification_switches_on_at_the_configured_iteration():
    config = config_from_dict({"init_policy": {"initial_state_noise": 0.05, "robustify_from_iteration": 3}})
    assert [initial_state_noise(i, config.init_policy) for i in range(5)] == [0, 0, 0, 0.05, 0.05]
    assert initial_state_noise(9, LearnerConfig().init_policy) == 0.0


def test_demonstration_controller_follows_the_demo_with_small_noise():
    u_demo = np.random.default_rng(5).uniform(-1, 1, (T, DU))
    ctrl = demo_controller(u_demo, DX, LearnerConfig().init_policy)
    np.testing.assert_array_equal(ctrl.k, u_demo)
    np.testing.assert_allclose(ctrl.cov[0], 0.01 * np.eye(DU))
    with pytest.raises(ValueError, match="u_demo"):
        demo_controller(np.full((T, DU), np.nan), DX, LearnerConfig().init_policy)


def test_model_spread_is_one_for_the_true_model_and_large_for_a_fit_unstable_in_closed_loop():
    """The ratio of predicted to sampled state spread, against a plant whose spread is known."""
    rng = np.random.default_rng(12)
    ctrl = lqg.LinearGaussianController.from_covariance(
        np.zeros((T, DU, DX)), np.zeros((T, DU)), np.broadcast_to(0.01 * np.eye(DU), (T, DU, DU)).copy())
    X, _ = rollout(rng, ctrl, n=2000)
    assert lqg.model_spread(lqg.controller_marginals(true_dynamics(), ctrl), X, 1e-6) == pytest.approx(1.0, abs=0.1)
    # A model whose state transition is 1.3x the plant's grows its spread ~1.3x per step; the samples do not.
    true = true_dynamics()
    F = true.F.copy()
    F[:, :, :DX] *= 1.3
    unstable = LinearDynamics(F, true.f, true.cov, true.x0_mean, true.x0_cov)
    assert lqg.model_spread(lqg.controller_marginals(unstable, ctrl), X, 1e-6) > 50.0
    # Every learner iteration reports it; fitted from 5 samples of this plant it stays near 1.
    _, reports = learn(config_from_dict({"prior": {"kind": "gaussian"}}), 3)
    assert all(0.3 < r.model_spread < 3.0 for r in reports), [r.model_spread for r in reports]
    assert "model_spread" in reports[0].to_dict()


@pytest.mark.parametrize("reject_above_se", [1.0, 0.0])
def test_an_iterate_worse_than_the_best_beyond_its_noise_is_not_updated_from(reject_above_se):
    config = config_from_dict({"prior": {"kind": "gaussian"}, "step_size": {"reject_above_se": reject_above_se}})
    learner, rng = TrajectoryLearner(config, COST, T, DX, DU), np.random.default_rng(6)
    first = learner.controller
    _, r0 = learner.update(list(zip(*rollout(rng, learner.controller))))
    X, U = rollout(rng, learner.controller)
    X[:, 1:, 0] += 3.0  # these samples end far from the target: a loss well beyond their noise
    _, r1 = learner.update(list(zip(X, U)))
    assert r1.cost_mean > r0.cost_mean + 5 * r1.cost_std
    assert r0.update_from == 0
    assert r1.update_from == (0 if reject_above_se else 1)
    assert learner._best.iteration == 0 and learner._best.controller is first


def test_worse_than_best_is_beyond_the_standard_error_of_the_difference():
    assert not worse_than_best(11.0, 1.0, 10.0, 0.5, 1.0)     # 1.0 < hypot(1, 0.5)
    assert worse_than_best(12.0, 1.0, 10.0, 0.5, 1.0)         # 2.0 > 1.118
    assert not worse_than_best(12.0, 1.0, 10.0, 0.5, 2.0)
    assert not worse_than_best(100.0, 1.0, 10.0, 0.5, 0.0)    # 0: every iterate is updated from
