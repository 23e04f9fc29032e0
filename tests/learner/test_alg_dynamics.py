"""Dynamics regression, the GMM / Gaussian priors and the prior's weight against known systems."""

from __future__ import annotations

import numpy as np
import pytest

from adroit_learner_node.algorithm import lqg
from adroit_learner_node.algorithm.config import DynamicsConfig, PriorConfig
from adroit_learner_node.algorithm.dynamics import fit_dynamics
from adroit_learner_node.algorithm.fit_selection import prior_weights, select_fit
from adroit_learner_node.algorithm.gmm_prior import (GaussianPrior, GMMPrior, make_prior, mixture_moments,
                                                     transition_tuples)


def stable_system(rng: np.random.Generator, dx: int, du: int, T: int, time_varying: bool):
    """(T, dx, dx+du) slopes and (T, dx) offsets of x' = A_t x + B_t u + c_t, spectral radius < 1."""
    A = np.eye(dx) + 0.3 / np.sqrt(dx) * rng.standard_normal((T if time_varying else 1, dx, dx))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)), axis=1)[:, None, None]
    B = rng.standard_normal((A.shape[0], dx, du)) / np.sqrt(du)
    F = np.broadcast_to(np.concatenate([A, B], axis=2), (T, dx, dx + du)).copy()
    f = np.broadcast_to(0.1 * rng.standard_normal((A.shape[0], dx)), (T, dx)).copy()
    return F, f


def rollouts(rng, F, f, n: int, noise: float, u_scale: float = 0.3):
    """n trajectories under random actions: (n, T+1, dx) states and (n, T, du) actions."""
    T, dx = f.shape
    du = F.shape[2] - dx
    X, U = np.zeros((n, T + 1, dx)), u_scale * rng.standard_normal((n, T, du))
    X[:, 0] = 0.3 * rng.standard_normal((n, dx))
    for t in range(T):
        z = np.concatenate([X[:, t], U[:, t]], axis=1)
        X[:, t + 1] = z @ F[t].T + f[t] + noise * rng.standard_normal((n, dx))
    return X, U


def test_regression_recovers_known_time_varying_dynamics():
    rng = np.random.default_rng(0)
    F, f = stable_system(rng, dx=3, du=2, T=6, time_varying=True)
    X, U = rollouts(rng, F, f, n=4000, noise=0.05)
    dyn = fit_dynamics(X, U, None, regularization=1e-8, x0_var_floor=1e-6)
    np.testing.assert_allclose(dyn.F, F, atol=0.02)
    np.testing.assert_allclose(dyn.f, f, atol=0.01)
    np.testing.assert_allclose(dyn.cov, np.broadcast_to(0.05 ** 2 * np.eye(3), dyn.cov.shape), atol=3e-4)
    np.testing.assert_allclose(dyn.x0_mean, X[:, 0].mean(axis=0))


def test_gaussian_prior_regression_recovers_time_invariant_dynamics_from_few_samples():
    rng = np.random.default_rng(1)
    F, f = stable_system(rng, dx=4, du=2, T=50, time_varying=False)
    X, U = rollouts(rng, F, f, n=5, noise=0.01)
    prior = GaussianPrior(PriorConfig(kind="gaussian"))
    prior.update(X, U)
    dyn = fit_dynamics(X, U, prior.evaluate(np.swapaxes(transition_tuples(X, U), 0, 1)), 1e-6, 1e-6)
    plain = fit_dynamics(X, U, None, 1e-6, 1e-6)
    # 5 points per step span 4 of 6 directions of [x, u]: the prior fills the rest.
    assert np.mean(np.abs(dyn.F - F)) < 0.02 < 0.1 < np.mean(np.abs(plain.F - F))
    assert np.max(np.abs(dyn.F - F)) < 0.2


def heldout_error(dyn, X, U) -> float:
    """Mean squared one-step prediction error on other trajectories."""
    return float(np.mean((dyn.predict(X, U) - X[:, 1:]) ** 2))


@pytest.mark.parametrize("kind", ["gmm", "gaussian"])
def test_prior_fits_a_100_dimensional_system_from_5_samples_far_better_than_none(kind):
    rng = np.random.default_rng(2)
    F, f = stable_system(rng, dx=100, du=40, T=100, time_varying=False)
    history = rollouts(rng, F, f, n=15, noise=0.01)      # earlier iterations' samples, pooled by the prior
    X, U = rollouts(rng, F, f, n=5, noise=0.01)
    Xh, Uh = rollouts(rng, F, f, n=5, noise=0.01)
    prior = (GMMPrior if kind == "gmm" else GaussianPrior)(PriorConfig(kind=kind))
    prior.update(*history)
    prior.update(X, U)
    with_prior = fit_dynamics(X, U, prior.evaluate(np.swapaxes(transition_tuples(X, U), 0, 1)), 1e-6, 1e-6)
    without = fit_dynamics(X, U, None, 1e-6, 1e-6)
    err_prior, err_none = heldout_error(with_prior, Xh, Uh), heldout_error(without, Xh, Uh)
    assert err_prior < 0.01 * err_none
    assert err_prior < 2 * 0.01 ** 2          # near the true noise variance


def test_gmm_uses_several_clusters_when_the_pool_is_large_enough():
    rng = np.random.default_rng(3)
    F, f = stable_system(rng, dx=3, du=1, T=50, time_varying=False)
    prior = GMMPrior(PriorConfig(min_points_per_cluster=100, max_clusters=4))
    prior.update(*rollouts(rng, F, f, n=10, noise=0.05))
    assert len(prior.means) == 4
    np.testing.assert_allclose(prior.weights.sum(), 1.0)
    X, U = rollouts(rng, F, f, n=5, noise=0.05)
    niw = prior.evaluate(np.swapaxes(transition_tuples(X, U), 0, 1))
    assert niw.mu0.shape == (50, 7) and niw.Phi.shape == (50, 7, 7)
    assert np.all(np.linalg.eigvalsh(niw.Phi) > 0)


def test_mixture_moments_follow_the_law_of_total_covariance():
    rng = np.random.default_rng(4)
    means, covs = rng.standard_normal((3, 2)), np.stack([np.eye(2) * s for s in (0.5, 1.0, 2.0)])
    w = np.array([[0.2, 0.3, 0.5]])
    mu, sigma = mixture_moments(w, means, covs)
    pts = np.concatenate([rng.multivariate_normal(m, c, size=int(200_000 * wi))
                          for m, c, wi in zip(means, covs, w[0])])
    np.testing.assert_allclose(mu[0], pts.mean(axis=0), atol=0.01)
    np.testing.assert_allclose(sigma[0], np.cov(pts, rowvar=False), atol=0.02)


def test_pool_keeps_only_the_most_recent_trajectories():
    rng = np.random.default_rng(5)
    F, f = stable_system(rng, dx=2, du=1, T=5, time_varying=False)
    prior = GaussianPrior(PriorConfig(kind="gaussian", max_trajectories=3))
    batches = [rollouts(rng, F, f, n=2, noise=0.1) for _ in range(3)]
    for X, U in batches:
        prior.update(X, U)
    np.testing.assert_array_equal(prior.pool.states, np.concatenate([batches[1][0][1:], batches[2][0]]))


# -- the prior's weight, chosen from the samples (fit_selection) ---------------------------------

SW_DX, SW_DU, SW_T = 6, 3, 40


def _switching_plant(seed: int = 0):
    """A piecewise-linear plant: past x[0] = 0.2 a contact holds the first state back."""
    rng = np.random.default_rng(seed)
    free = np.eye(SW_DX) * 0.98 + 0.05 * np.diag(np.ones(SW_DX - 1), 1)
    contact = free.copy()
    contact[:, 0] *= 0.5
    contact[0, 0] = 0.9
    B = 0.1 * rng.standard_normal((SW_DX, SW_DU))

    def step(x, u, switching=True):
        touching = (x[:, :1] > 0.2) & switching
        return np.where(touching, x @ contact.T, x @ free.T) + u @ B.T
    return step


def _sampling_controller(variance: float, seed: int = 0) -> lqg.LinearGaussianController:
    rng = np.random.default_rng(seed)
    K = np.broadcast_to(-0.05 * rng.standard_normal((SW_DU, SW_DX)), (SW_T, SW_DU, SW_DX)).copy()
    k = np.broadcast_to(np.array([1.0, 0.3, -0.2]), (SW_T, SW_DU)).copy()
    cov = np.broadcast_to(variance * np.eye(SW_DU), (SW_T, SW_DU, SW_DU)).copy()
    return lqg.LinearGaussianController.from_covariance(K, k, cov)


def _rollouts(step, ctrl, n: int, rng, switching=True, x0_std=0.01):
    X, U = np.zeros((n, SW_T + 1, SW_DX)), np.zeros((n, SW_T, SW_DU))
    X[:, 0] = x0_std * rng.standard_normal((n, SW_DX))
    for t in range(SW_T):
        U[:, t] = X[:, t] @ ctrl.K[t].T + ctrl.k[t] + rng.standard_normal((n, SW_DU)) @ ctrl.chol[t].T
        X[:, t + 1] = step(X[:, t], U[:, t], switching) + 0.002 * rng.standard_normal((n, SW_DX))
    return X, U


def _spread_ratios(dyn, ctrl, X) -> np.ndarray:
    """Per step, sqrt(predicted / sampled) total state variance under `ctrl`."""
    marg = lqg.forward(dyn, ctrl.K, ctrl.k, ctrl.cov)
    predicted = np.trace(marg.sigma[:, :SW_DX, :SW_DX], axis1=1, axis2=2)
    return np.sqrt(predicted / X[:, :SW_T].var(axis=0).sum(axis=1))


def _pooled_fit(switching: bool, kind: str, samples: int = 10):
    step, ctrl, rng = _switching_plant(), _sampling_controller(1e-3), np.random.default_rng(1)
    prior = make_prior(PriorConfig(kind=kind, min_points_per_cluster=40, max_clusters=20))
    for _ in range(4):  # earlier iterations fill the pool
        prior.update(*_rollouts(step, ctrl, 5, rng, switching))
    X, U = _rollouts(step, ctrl, samples, rng, switching)
    prior.update(X, U)
    niw = prior.evaluate(np.swapaxes(transition_tuples(X, U), 0, 1))
    return select_fit(X, U, niw, ctrl, DynamicsConfig()), ctrl, X


@pytest.mark.parametrize("kind", ["gmm", "gaussian"])
@pytest.mark.parametrize("switching", [False, True], ids=["linear", "switching"])
def test_the_fit_predicts_the_samples_spread_within_a_factor_of_2(kind, switching):
    fit, ctrl, X = _pooled_fit(switching, kind)
    if switching:
        touching = X[:, :, 0] > 0.2
        assert np.all(touching.any(axis=1)) and not touching[:, 0].any()  # every sample makes contact
    ratios = _spread_ratios(fit.dyn, ctrl, X)
    assert np.all((ratios > 0.5) & (ratios < 2.0)), ratios
    assert fit.model_spread == pytest.approx(ratios.max())


def test_a_prior_wrong_in_closed_loop_is_weighted_down_until_the_fit_reproduces_the_samples():
    step, ctrl, rng = _switching_plant(), _sampling_controller(1e-3), np.random.default_rng(3)
    prior = make_prior(PriorConfig(kind="gaussian"))

    def diverging(x, u, switching):  # the pool's data come from a plant that diverges, and widely
        return 1.1 * step(x, u, switching)
    prior.update(*_rollouts(diverging, _sampling_controller(1e-2), 20, rng, x0_std=0.3))
    X, U = _rollouts(step, ctrl, 12, rng)  # enough samples to measure every slope
    niw = prior.evaluate(np.swapaxes(transition_tuples(X, U), 0, 1))
    config = DynamicsConfig(min_prior_weight=1e-8)
    fit = select_fit(X, U, niw, ctrl, config)
    assert fit.full_prior_spread > 10                        # at full weight the prior's slopes win
    assert fit.prior_weight < 1 and fit.model_spread <= 2.0  # a lower weight gives the data theirs
    assert np.all(_spread_ratios(fit.dyn, ctrl, X) > 0.5)
    off = select_fit(X, U, niw, ctrl, DynamicsConfig(max_model_spread=0))
    assert off.prior_weight == 1 and off.model_spread == fit.full_prior_spread


def test_prior_weights_step_by_half_decades_down_to_the_floor():
    assert prior_weights(1e-2) == pytest.approx([1, 10**-0.5, 0.1, 10**-1.5, 0.01])
    assert prior_weights(1.0) == [1.0]
