"""Linear-Gaussian controllers and the LQG backward and forward passes (paper section 5.1).

Controller: p(u_t | x_t) = N(K_t x_t + k_t, C_t), in absolute coordinates.

Backward pass, for a quadratic cost 1/2 z^T C_t z + z^T c_t (z = [x; u]), terminal
1/2 x^T V_T x + x^T v_T, and dynamics x' = F_t z + f_t + w:

    Q_zz = C_t + F_t^T V_{t+1} F_t,         q_z = c_t + F_t^T (v_{t+1} + V_{t+1} f_t)
    K_t = -Q_uu^{-1} Q_ux,   k_t = -Q_uu^{-1} q_u,   C_t = Q_uu^{-1}
    V_t = Q_xx + Q_xu K_t,   v_t = q_x + Q_xu k_t.

The mean (K, k) is the LQR controller; C_t = Q_uu^{-1} makes it the maximum-entropy
optimum (Levine & Koltun 2013). A Q_uu that is not positive definite raises
`NotPositiveDefinite` (the Cholesky factorisation is checked, never assumed).

Forward pass: the state-action marginals z_t ~ N(mu_t, S_t),

    mu_u = K mu_x + k,   S_xu = S_x K^T,   S_uu = K S_x K^T + C,
    mu_x' = F mu_z + f,  S_x' = F S_z F^T + W,

and the expected cost of a quadratic model under them (exact for a quadratic
cost; the "Laplace" estimate of GPS):
E l_t = 1/2 tr(C_t S_t) + 1/2 mu_t^T C_t mu_t + mu_t^T c_t + c0_t.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs

from adroit_learner_node.algorithm.costs import QuadraticCost
from adroit_learner_node.algorithm.dynamics import LinearDynamics


class NotPositiveDefinite(ArithmeticError):
    """Q_uu (or a covariance derived from it) is not positive definite."""

    def __init__(self, t: int | None, what: str = "Q_uu") -> None:
        super().__init__(f"{what} not positive definite" + ("" if t is None else f" at t={t}"))
        self.t = t


@dataclass(frozen=True)
class LinearGaussianController:
    """p(u_t | x_t) = N(K_t x_t + k_t, cov_t).

    Attributes:
        K: (T, du, dx) gains.
        k: (T, du) offsets.
        cov: (T, du, du) covariances.
        chol: (T, du, du) lower Cholesky factors of cov.
        precision: (T, du, du) inverses of cov.
    """

    K: np.ndarray
    k: np.ndarray
    cov: np.ndarray
    chol: np.ndarray
    precision: np.ndarray

    @classmethod
    def from_covariance(cls, K: np.ndarray, k: np.ndarray, cov: np.ndarray) -> LinearGaussianController:
        """Build from (T, du, du) covariances; raises `NotPositiveDefinite` if one is not PD."""
        cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
        try:
            chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise NotPositiveDefinite(None, "controller covariance") from None
        if not np.all(np.isfinite(chol)) or np.any(np.diagonal(chol, axis1=1, axis2=2) <= 0):
            raise NotPositiveDefinite(None, "controller covariance")
        eye = np.eye(cov.shape[1])
        inv_chol = np.linalg.solve(chol, eye)
        return cls(K, k, cov, chol, np.swapaxes(inv_chol, 1, 2) @ inv_chol)

    @property
    def horizon(self) -> int:
        return self.K.shape[0]

    @property
    def dx(self) -> int:
        return self.K.shape[2]

    @property
    def du(self) -> int:
        return self.K.shape[1]

    def logdet(self) -> np.ndarray:
        """(T,) log det cov_t."""
        return 2.0 * np.sum(np.log(np.diagonal(self.chol, axis1=1, axis2=2)), axis=1)

    def mean(self, t: int, x: np.ndarray) -> np.ndarray:
        """(du,) mean action at step t for (dx,) state x."""
        return self.K[t] @ x + self.k[t]


@dataclass(frozen=True)
class BackwardPass:
    """Result of `backward`.

    Attributes:
        K: (T, du, dx) and k: (T, du) gains; cov: (T, du, du) = Q_uu^{-1}.
        Vxx: (T+1, dx, dx) and vx: (T+1, dx) value-function terms (index T: terminal).
    """

    K: np.ndarray
    k: np.ndarray
    cov: np.ndarray
    Vxx: np.ndarray
    vx: np.ndarray


def q_function(Czz: np.ndarray, cz: np.ndarray, F: np.ndarray, f: np.ndarray, Vxx: np.ndarray,
               vx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Q_zz (dz, dz) and q_z (dz,) of one step from the next step's (dx, dx) Vxx and (dx,) vx."""
    FtV = F.T @ Vxx
    Qzz = Czz + FtV @ F
    return 0.5 * (Qzz + Qzz.T), cz + F.T @ vx + FtV @ f


def solve_step(Qzz: np.ndarray, qz: np.ndarray, dx: int, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K (du, dx), k (du,) and C = Q_uu^{-1} (du, du) from one Cholesky factorisation of Q_uu."""
    L, info = dpotrf(Qzz[dx:, dx:], lower=1, clean=1)
    if info != 0 or not np.isfinite(L[-1, -1]):
        raise NotPositiveDefinite(t)
    du = Qzz.shape[0] - dx
    rhs = np.concatenate([Qzz[dx:, :dx], qz[dx:, None], np.eye(du)], axis=1)
    X, _ = dpotrs(L, rhs, lower=1)
    return -X[:, :dx], -X[:, dx], X[:, dx + 1:]


def backward(Czz: np.ndarray, cz: np.ndarray, Vxx_final: np.ndarray, vx_final: np.ndarray,
             dyn: LinearDynamics) -> BackwardPass:
    """LQG backward pass.

    Args:
        Czz: (T, dz, dz) and cz: (T, dz) running cost.
        Vxx_final: (dx, dx) and vx_final: (dx,) terminal cost.
        dyn: dynamics (its F and f).

    Raises:
        NotPositiveDefinite: naming the first (latest) step whose Q_uu is not PD.
    """
    T, dx = cz.shape[0], vx_final.shape[0]
    du = cz.shape[1] - dx
    K, k, cov = np.empty((T, du, dx)), np.empty((T, du)), np.empty((T, du, du))
    Vxx, vx = np.empty((T + 1, dx, dx)), np.empty((T + 1, dx))
    Vxx[T], vx[T] = Vxx_final, vx_final
    for t in range(T - 1, -1, -1):
        Qzz, qz = q_function(Czz[t], cz[t], dyn.F[t], dyn.f[t], Vxx[t + 1], vx[t + 1])
        K[t], k[t], cov[t] = solve_step(Qzz, qz, dx, t)
        V = Qzz[:dx, :dx] + Qzz[:dx, dx:] @ K[t]
        Vxx[t], vx[t] = 0.5 * (V + V.T), qz[:dx] + Qzz[:dx, dx:] @ k[t]
    return BackwardPass(K, k, cov, Vxx, vx)


@dataclass(frozen=True)
class Marginals:
    """State-action marginals of a controller under dynamics.

    Attributes:
        mu: (T, dz) means of z_t = [x_t; u_t].
        sigma: (T, dz, dz) covariances of z_t.
        mu_final: (dx,) and sigma_final: (dx, dx) of x_T.
    """

    mu: np.ndarray
    sigma: np.ndarray
    mu_final: np.ndarray
    sigma_final: np.ndarray


def forward(dyn: LinearDynamics, K: np.ndarray, k: np.ndarray, cov: np.ndarray) -> Marginals:
    """Propagate p(x_0) through (T, du, dx) K, (T, du) k, (T, du, du) cov and `dyn`."""
    T, du, dx = K.shape
    mu, sigma = np.empty((T, dx + du)), np.empty((T, dx + du, dx + du))
    mx, Sx = dyn.x0_mean, dyn.x0_cov
    for t in range(T):
        KS = K[t] @ Sx
        sigma[t, :dx, :dx], sigma[t, dx:, :dx], sigma[t, :dx, dx:] = Sx, KS, KS.T
        sigma[t, dx:, dx:] = KS @ K[t].T + cov[t]
        mu[t, :dx], mu[t, dx:] = mx, K[t] @ mx + k[t]
        mx = dyn.F[t] @ mu[t] + dyn.f[t]
        S = dyn.F[t] @ sigma[t] @ dyn.F[t].T + dyn.cov[t]
        Sx = 0.5 * (S + S.T)
    return Marginals(mu, sigma, mx, Sx)


def expected_cost(cost: QuadraticCost, marg: Marginals) -> np.ndarray:
    """(T+1,) expected cost per step of the quadratic model under the marginals (index T: final)."""
    running = (0.5 * np.einsum("tij,tji->t", cost.Czz, marg.sigma)
               + 0.5 * np.einsum("ti,tij,tj->t", marg.mu, cost.Czz, marg.mu)
               + np.einsum("ti,ti->t", marg.mu, cost.cz) + cost.c0)
    m, S = marg.mu_final, marg.sigma_final
    final = 0.5 * np.sum(cost.Cxx_final * S) + 0.5 * m @ cost.Cxx_final @ m + m @ cost.cx_final + cost.c0_final
    return np.append(running, final)


def controller_marginals(dyn: LinearDynamics, ctrl: LinearGaussianController) -> Marginals:
    """`forward` for a controller object."""
    return forward(dyn, ctrl.K, ctrl.k, ctrl.cov)


def model_spread(marg: Marginals, states: np.ndarray, var_floor: float) -> float:
    """How many times wider than the samples a fit predicts the states under a controller.

    max over t < T of sqrt(tr Sigma_t / max(tr S_t, dx var_floor)), with Sigma_t the state
    covariance of the controller under the fit (`marg`, from `controller_marginals`) and S_t
    the (ML) covariance of the (N, T+1, dx) `states` that controller produced. About 1 for a
    fit that reproduces its samples' spread; a fit that is unstable in closed loop (while the
    system is not) is orders of magnitude above it, and the KL it measures is inflated as
    much (docs/learner.md).
    """
    T, dx = marg.mu.shape[0], np.asarray(states).shape[2]
    predicted = np.trace(marg.sigma[:, :dx, :dx], axis1=1, axis2=2)
    x = np.asarray(states)[:, :T]
    observed = np.sum(np.var(x, axis=0), axis=1)
    with np.errstate(over="ignore", invalid="ignore"):
        ratio = np.sqrt(np.maximum(predicted, 0.0) / np.maximum(observed, dx * var_floor))
    return float(np.max(ratio)) if np.all(np.isfinite(ratio)) else float("inf")
