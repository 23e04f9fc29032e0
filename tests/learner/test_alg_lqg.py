"""The LQG backward/forward passes and the KL-constrained update against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from adroit_learner_node.algorithm import lqg, traj_opt
from adroit_learner_node.algorithm.config import TrajOptConfig
from adroit_learner_node.algorithm.costs import QuadraticCost
from adroit_learner_node.algorithm.dynamics import LinearDynamics
from adroit_learner_node.algorithm.lqg import LinearGaussianController, NotPositiveDefinite


def random_spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return scale * (a @ a.T / n + 0.5 * np.eye(n))


def lq_problem(rng: np.random.Generator, dx: int = 4, du: int = 2, T: int = 12):
    """A time-varying linear-Gaussian system with a random convex quadratic cost (with x-u cross terms)."""
    A = np.eye(dx) + 0.2 * rng.standard_normal((T, dx, dx))
    B = 0.5 * rng.standard_normal((T, dx, du))
    a = 0.1 * rng.standard_normal((T, dx))
    W = np.stack([random_spd(rng, dx, 0.01) for _ in range(T)])
    dyn = LinearDynamics(np.concatenate([A, B], axis=2), a, W, rng.standard_normal(dx), random_spd(rng, dx, 0.1))
    Czz = np.stack([random_spd(rng, dx + du) for _ in range(T)])
    cost = QuadraticCost(Czz, rng.standard_normal((T, dx + du)), rng.standard_normal(T),
                         random_spd(rng, dx), rng.standard_normal(dx), 0.3)
    return dyn, cost


def riccati(dyn: LinearDynamics, cost: QuadraticCost):
    """Textbook finite-horizon LQR for x' = A x + B u + a + w with cost 1/2 [x;u]^T [[Q, N^T], [N, R]] [x;u] + q x + r u + c.

    Returns gains K, k and the value function V_t(x) = 1/2 x^T P_t x + p_t^T x + s_t
    (s includes the noise terms 1/2 tr(P W)).
    """
    T, dx = dyn.f.shape
    P, p, s = cost.Cxx_final, cost.cx_final, cost.c0_final
    Ks, ks, Ps, ps, ss = [], [], [P], [p], [s]
    for t in reversed(range(T)):
        A, B, a = dyn.F[t][:, :dx], dyn.F[t][:, dx:], dyn.f[t]
        Q, Nm, R = cost.Czz[t][:dx, :dx], cost.Czz[t][dx:, :dx], cost.Czz[t][dx:, dx:]
        q, r = cost.cz[t][:dx], cost.cz[t][dx:]
        pa = p + P @ a
        H = R + B.T @ P @ B
        G = Nm + B.T @ P @ A
        h = r + B.T @ pa
        K = -np.linalg.solve(H, G)
        k = -np.linalg.solve(H, h)
        s = s + cost.c0[t] + 0.5 * np.trace(P @ dyn.cov[t]) + p @ a + 0.5 * a @ P @ a + 0.5 * h @ k
        P, p = Q + A.T @ P @ A + G.T @ K, q + A.T @ pa + G.T @ k
        P = 0.5 * (P + P.T)
        Ks.append(K), ks.append(k), Ps.append(P), ps.append(p), ss.append(s)
    rev = lambda xs: np.array(xs[::-1])  # noqa: E731
    return rev(Ks), rev(ks), rev(Ps), rev(ps), rev(ss)


def policy_quadratic(prev: LinearGaussianController) -> tuple[np.ndarray, np.ndarray]:
    """M (T, dz, dz) and v (T, dz) of -log p_hat(u|x) = 1/2 z^T M z + z^T v + const: the KL term in
    absolute coordinates (traj_opt's module docstring), the reference the deviation coordinates are
    checked against."""
    P, K, k = prev.precision, prev.K, prev.k
    PK = P @ K
    KtPK = np.swapaxes(K, 1, 2) @ PK
    M = np.block([[KtPK, -np.swapaxes(PK, 1, 2)], [-PK, P]])
    Pk = np.einsum("tij,tj->ti", P, k)
    v = np.concatenate([np.einsum("tji,tj->ti", K, Pk), -Pk], axis=1)
    return M, v


def vague_controller(T: int, dx: int, du: int) -> LinearGaussianController:
    """A previous controller with negligible precision: the KL term is switched off."""
    return LinearGaussianController.from_covariance(np.zeros((T, du, dx)), np.zeros((T, du)),
                                                    np.broadcast_to(1e14 * np.eye(du), (T, du, du)).copy())


def random_controller(rng: np.random.Generator, T: int, dx: int, du: int) -> LinearGaussianController:
    cov = np.stack([random_spd(rng, du, 0.2) for _ in range(T)])
    return LinearGaussianController.from_covariance(0.3 * rng.standard_normal((T, du, dx)),
                                                    0.3 * rng.standard_normal((T, du)), cov)


def test_backward_pass_with_kl_term_off_is_the_riccati_solution():
    rng = np.random.default_rng(1)
    dyn, cost = lq_problem(rng)
    T, dx = dyn.f.shape
    K, k, P, p, s = riccati(dyn, cost)
    M, v = policy_quadratic(vague_controller(T, dx, cost.cz.shape[1] - dx))
    bw = lqg.backward(cost.Czz / 1.0 + M, cost.cz + v, cost.Cxx_final, cost.cx_final, dyn)
    np.testing.assert_allclose(bw.K, K, rtol=0, atol=1e-8)
    np.testing.assert_allclose(bw.k, k, rtol=0, atol=1e-8)
    np.testing.assert_allclose(bw.Vxx, P, rtol=0, atol=1e-8)
    np.testing.assert_allclose(bw.vx, p, rtol=0, atol=1e-8)


def absolute_solve(cost: QuadraticCost, dyn: LinearDynamics, prev: LinearGaussianController, eta: float):
    """The dual's solution in absolute coordinates: the backward pass on C/eta + M, c/eta + v."""
    M, v = policy_quadratic(prev)
    bw = lqg.backward(cost.Czz / eta + M, cost.cz / eta + v, cost.Cxx_final / eta, cost.cx_final / eta, dyn)
    return LinearGaussianController.from_covariance(bw.K, bw.k, bw.cov)


@pytest.mark.parametrize("eta", [0.3, 3.0, 30.0])
def test_the_dual_solved_in_deviation_coordinates_is_the_absolute_solution(eta):
    rng = np.random.default_rng(12)
    dyn, cost = lq_problem(rng)
    prev = random_controller(rng, *dyn.f.shape, 2)
    new, ref = traj_opt.DualProblem(cost, dyn, prev, TrajOptConfig()).solve(eta), absolute_solve(cost, dyn, prev, eta)
    for a, b in ((new.K, ref.K), (new.k, ref.k), (new.cov, ref.cov)):
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-10 * np.abs(b).max())


def mp_gains(cost: QuadraticCost, dyn: LinearDynamics, prev: LinearGaussianController, eta: float) -> np.ndarray:
    """(T, du, dx) gains of the dual's solution at `eta`, in 50-digit arithmetic (mpmath)."""
    import mpmath as mp

    M, _ = policy_quadratic(prev)
    dx = dyn.f.shape[1]
    with mp.workdps(50):
        e = mp.mpf(eta)
        V, gains = mp.matrix(cost.Cxx_final.tolist()) / e, []
        for t in reversed(range(len(M))):
            F = mp.matrix(dyn.F[t].tolist())
            Q = mp.matrix(cost.Czz[t].tolist()) / e + mp.matrix(M[t].tolist()) + F.T * V * F
            K = -(mp.inverse(Q[dx:, dx:]) * Q[dx:, :dx])
            V = Q[:dx, :dx] + Q[:dx, dx:] * K
            V = (V + V.T) / 2
            gains.append(np.array(K.tolist(), dtype=float))
    return np.array(gains[::-1])


def test_deviation_coordinates_keep_the_update_precise_under_a_stiff_previous_controller():
    """Large gains and a small exploration noise (the teleop's start: |K_hat| ~ 1e2, P ~ 1e5) at a large
    eta: in absolute coordinates the value function is the difference of terms ~ K_hat^T P K_hat,
    and its rounding error is of the order of the update itself."""
    rng = np.random.default_rng(1)
    dx, du, T = 4, 2, 30
    dyn, cost = lq_problem(rng, dx, du, T)
    A = 0.9 * np.eye(dx) + 0.1 * rng.standard_normal((T, dx, dx))
    dyn = LinearDynamics(np.concatenate([A, 0.1 * rng.standard_normal((T, dx, du))], axis=2), dyn.f, dyn.cov,
                         dyn.x0_mean, dyn.x0_cov)
    prev = LinearGaussianController.from_covariance(100.0 * rng.standard_normal((T, du, dx)),
                                                    rng.standard_normal((T, du)),
                                                    np.broadcast_to(1e-5 * np.eye(du), (T, du, du)).copy())
    eta = 1e6
    exact = mp_gains(cost, dyn, prev, eta)
    scale = np.abs(exact - prev.K).max()
    err_new = np.abs(traj_opt.DualProblem(cost, dyn, prev, TrajOptConfig()).solve(eta).K - exact).max() / scale
    err_abs = np.abs(absolute_solve(cost, dyn, prev, eta).K - exact).max() / scale
    assert err_new < 1e-6
    assert err_new < err_abs / 4


def test_forward_pass_cost_of_the_lqr_controller_equals_the_riccati_cost_to_go():
    rng = np.random.default_rng(2)
    dyn, cost = lq_problem(rng)
    K, k, P, p, s = riccati(dyn, cost)
    marg = lqg.forward(dyn, K, k, np.zeros((len(k), k.shape[1], k.shape[1])))
    m0, S0 = dyn.x0_mean, dyn.x0_cov
    value = 0.5 * m0 @ P[0] @ m0 + p[0] @ m0 + s[0] + 0.5 * np.trace(P[0] @ S0)
    assert np.sum(lqg.expected_cost(cost, marg)) == pytest.approx(value, rel=1e-10, abs=1e-8)


def simulate_log_ratio(rng, dyn, new, prev, n):
    """Monte-Carlo samples of sum_t log p(u_t|x_t) - log p_hat(u_t|x_t) under the new controller."""
    T, dx = dyn.f.shape
    x = rng.multivariate_normal(dyn.x0_mean, dyn.x0_cov, size=n)
    total = np.zeros(n)
    for t in range(T):
        u = x @ new.K[t].T + new.k[t] + rng.standard_normal((n, new.du)) @ new.chol[t].T
        total += gauss_logpdf(u, x @ new.K[t].T + new.k[t], new.chol[t])
        total -= gauss_logpdf(u, x @ prev.K[t].T + prev.k[t], prev.chol[t])
        noise = rng.multivariate_normal(np.zeros(dx), dyn.cov[t], size=n)
        x = np.concatenate([x, u], axis=1) @ dyn.F[t].T + dyn.f[t] + noise
    return total


def gauss_logpdf(u, mean, chol):
    z = np.linalg.solve(chol, (u - mean).T)
    return -0.5 * np.sum(z * z, axis=0) - np.log(np.diag(chol)).sum()


def test_closed_form_kl_matches_monte_carlo():
    rng = np.random.default_rng(3)
    dyn, cost = lq_problem(rng, T=8)
    T, dx = dyn.f.shape
    prev = random_controller(rng, T, dx, 2)
    new = traj_opt.DualProblem(cost, dyn, prev, TrajOptConfig()).trial(3.0).controller
    closed = np.sum(traj_opt.kl_per_step(lqg.controller_marginals(dyn, new), new, prev))
    mc = simulate_log_ratio(rng, dyn, new, prev, 40_000)
    stderr = mc.std() / np.sqrt(len(mc))
    assert closed > 0.1
    assert abs(mc.mean() - closed) < 4 * stderr + 0.01 * closed


@pytest.mark.parametrize("epsilon", [0.05, 1.0, 20.0])
@pytest.mark.parametrize("eta0", [1e-6, 1.0, 1e6])
def test_eta_search_meets_the_kl_budget_within_ten_percent(epsilon, eta0):
    rng = np.random.default_rng(4)
    dyn, cost = lq_problem(rng)
    T, dx = dyn.f.shape
    prev = random_controller(rng, T, dx, 2)
    result = traj_opt.update_trajectory(cost, dyn, prev, epsilon, eta0, TrajOptConfig())
    assert result.converged
    assert abs(result.kl - epsilon) < 0.1 * epsilon
    kl = np.sum(traj_opt.kl_per_step(lqg.controller_marginals(dyn, result.controller), result.controller, prev))
    assert kl == pytest.approx(result.kl)


def test_larger_kl_budget_buys_lower_expected_cost():
    rng = np.random.default_rng(5)
    dyn, cost = lq_problem(rng)
    prev = random_controller(rng, *dyn.f.shape, 2)
    costs = [np.sum(lqg.expected_cost(cost, lqg.controller_marginals(dyn, traj_opt.update_trajectory(
        cost, dyn, prev, eps, 1.0, TrajOptConfig()).controller))) for eps in (0.1, 1.0, 10.0)]
    assert costs[0] > costs[1] > costs[2]


def concave_action_cost(rng: np.random.Generator):
    """A cost whose action Hessian is negative definite: Q_uu is not PD for small eta."""
    dyn, cost = lq_problem(rng)
    dx = dyn.f.shape[1]
    Czz = cost.Czz.copy()
    Czz[:, dx:, dx:] -= 50.0 * np.eye(Czz.shape[1] - dx)
    return dyn, QuadraticCost(Czz, cost.cz, cost.c0, cost.Cxx_final, cost.cx_final, cost.c0_final)


def test_non_pd_q_uu_raises_eta_instead_of_failing():
    rng = np.random.default_rng(6)
    dyn, cost = concave_action_cost(rng)
    T, dx = dyn.f.shape
    prev = random_controller(rng, T, dx, 2)
    problem = traj_opt.DualProblem(cost, dyn, prev, TrajOptConfig())
    with pytest.raises(NotPositiveDefinite):
        problem.solve(1e-3)
    result = traj_opt.update_trajectory(cost, dyn, prev, 5.0, 1e-3, TrajOptConfig())
    assert result.eta_raises > 0
    assert result.eta > 1e-3
    assert np.all(np.isfinite(result.controller.K))
    assert np.all(np.linalg.eigvalsh(result.controller.cov) > 0)
    assert result.kl <= 5.0 * 1.1


def test_a_failing_cholesky_of_the_new_covariance_also_raises_eta(monkeypatch):
    rng = np.random.default_rng(7)
    dyn, cost = lq_problem(rng)
    prev = random_controller(rng, *dyn.f.shape, 2)
    real = LinearGaussianController.from_covariance.__func__

    def fragile(cls, K, k, cov):
        if np.max(np.linalg.eigvalsh(cov)) < 0.05:      # stands in for a near-singular Q_uu^{-1}
            raise NotPositiveDefinite(None, "controller covariance")
        return real(cls, K, k, cov)

    monkeypatch.setattr(LinearGaussianController, "from_covariance", classmethod(fragile))
    problem = traj_opt.DualProblem(cost, dyn, prev, TrajOptConfig())
    trial = problem.trial(1e-4)
    assert trial.raised and trial.eta > 1e-4
    assert np.max(np.linalg.eigvalsh(trial.controller.cov)) >= 0.05


def test_no_admissible_eta_keeps_the_previous_controller_instead_of_failing(monkeypatch):
    """If every eta up to max_eta leaves Q_uu indefinite, the update returns p_hat itself (KL 0)."""
    rng = np.random.default_rng(8)
    dyn, cost = lq_problem(rng)
    prev = random_controller(rng, *dyn.f.shape, 2)

    def never_pd(self, eta):
        raise NotPositiveDefinite(3)

    monkeypatch.setattr(traj_opt.DualProblem, "solve", never_pd)
    config = TrajOptConfig(max_eta=1e4)
    with pytest.raises(traj_opt.NoFeasibleEta, match="up to eta=10000"):
        traj_opt.DualProblem(cost, dyn, prev, config).trial(1.0)
    result = traj_opt.update_trajectory(cost, dyn, prev, 5.0, 1.0, config)
    assert result.kept_previous and not result.converged
    assert result.controller is prev and result.kl == 0.0 and result.eta == 1.0
    assert result.eta_raises > 0


@pytest.mark.parametrize("over_budget", ["nearest", "keep"])
def test_a_search_ending_over_the_budget_keeps_the_previous_controller_unless_asked(over_budget):
    """One pass from a far eta ends far over the budget: "keep" (the default) returns p_hat, "nearest"
    that controller."""
    rng = np.random.default_rng(9)
    dyn, cost = lq_problem(rng)
    prev = random_controller(rng, *dyn.f.shape, 2)
    config = TrajOptConfig(max_dual_iterations=1, over_budget=over_budget)
    result = traj_opt.update_trajectory(cost, dyn, prev, 0.05, 1e-6, config)
    nearest = traj_opt.update_trajectory(cost, dyn, prev, 0.05, 1e-6,
                                         TrajOptConfig(max_dual_iterations=1, over_budget="nearest"))
    assert nearest.kl > 10 * 0.05 and not nearest.converged and not nearest.kept_previous
    assert TrajOptConfig().over_budget == "keep"
    if over_budget == "keep":
        assert result.kept_previous and result.controller is prev and result.kl == 0.0 and result.eta == 1e-6
    else:
        assert result.controller is not prev and result.kl == nearest.kl
    # Within the budget nothing changes: the converged search returns its controller either way.
    met = traj_opt.update_trajectory(cost, dyn, prev, 0.05, 1e-6, TrajOptConfig(over_budget=over_budget))
    assert met.converged and not met.kept_previous and abs(met.kl - 0.05) < 0.1 * 0.05
    with pytest.raises(ValueError, match="over_budget"):
        TrajOptConfig(over_budget="always")
