"""Task costs with analytic derivatives, named terms, and the averaged quadratic expansion.

A trajectory has states x_0 .. x_T and actions u_0 .. u_{T-1}. Its cost is

    J = sum_{t<T} l_t(x_t, u_t) + l_T(x_T),    l_t = sum_terms w_t * term_t,

where each term has a running weight (t < T) and a final weight (t = T; the
final step has no action, so action terms have no final weight). Terms:

    StateTarget   w ||x[s] - c_t||^2   on a named slice s of x, with a constant
                  target c or a time-varying one c_t (e.g. a demonstration's q_t);
                  a one-element slice gives the scalar-height term w (z - z*)^2;
    ActionCost    w ||u||^2.

Both are quadratic, so their Hessians are the same for every sample:
d/dx = 2 w (x[s] - c_t) on s, d2/dx2 = 2 w I on the s-block.

Expansion (paper section 5.1): around each sample i, l_t(z) ~ l_i + g_i^T (z - z_i)
+ 1/2 (z - z_i)^T H (z - z_i) with z = [x; u]; averaged over samples and written
in absolute coordinates,

    l_t(z) ~ 1/2 z^T C_t z + z^T c_t + c0_t,   C_t = H_t,
    c_t = mean_i (g_i - H_t z_i),   c0_t = mean_i (l_i - g_i^T z_i + 1/2 z_i^T H_t z_i),

and the same in x alone at t = T. See `QuadraticCost` for the shapes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adroit_msgs_py.layout import StateLayout

OBJECT_POSITION_AXES = ("x", "y", "z")
"""Element order of the ``obj_pos`` slice (as `StateLayout.names` gives it)."""


@dataclass(frozen=True)
class QuadraticCost:
    """Averaged second-order cost model in absolute coordinates.

    Attributes:
        Czz: (T, dx+du, dx+du) running Hessians over z = [x; u].
        cz: (T, dx+du) running linear terms.
        c0: (T,) running constants.
        Cxx_final: (dx, dx) final Hessian.
        cx_final: (dx,) final linear term.
        c0_final: final constant.
    """

    Czz: np.ndarray
    cz: np.ndarray
    c0: np.ndarray
    Cxx_final: np.ndarray
    cx_final: np.ndarray
    c0_final: float

    @property
    def dx(self) -> int:
        return self.cx_final.shape[0]

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The fields as named arrays (for a checkpoint)."""
        return {f"{prefix}{n}": np.asarray(getattr(self, n)) for n in _QC_FIELDS}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], prefix: str) -> QuadraticCost:
        values = [np.asarray(arrays[f"{prefix}{n}"]) for n in _QC_FIELDS]
        return cls(*values[:-1], float(values[-1]))


_QC_FIELDS = ("Czz", "cz", "c0", "Cxx_final", "cx_final", "c0_final")


@dataclass(frozen=True)
class TermExpansion:
    """One term on N trajectories.

    Attributes:
        value: (N, T+1) weighted cost per step (the final step at index T).
        lx: (N, T+1, dx) gradients in x.
        lu: (N, T, du) gradients in u.
        lxx: (T+1, dx, dx) Hessians in x (the same for every sample).
        luu: (T, du, du) Hessians in u.
    """

    value: np.ndarray
    lx: np.ndarray
    lu: np.ndarray
    lxx: np.ndarray
    luu: np.ndarray


def _step_weights(weight: float, final_weight: float, T: int) -> np.ndarray:
    """(T+1,) the running weight for t < T and the final weight at T."""
    w = np.full(T + 1, float(weight))
    w[T] = final_weight
    return w


@dataclass(frozen=True)
class StateTarget:
    """w_t ||x[index] - target_t||^2.

    Attributes:
        name: the term's name in reports.
        index: slice of x (from a `StateLayout`).
        target: (k,) constant or (T+1, k) time-varying target.
        weight: running weight.
        final_weight: weight at t = T.
    """

    name: str
    index: slice
    target: np.ndarray
    weight: float
    final_weight: float

    def expand(self, states: np.ndarray, actions: np.ndarray) -> TermExpansion:
        """Value and derivatives on (N, T+1, dx) states and (N, T, du) actions."""
        N, T1, dx = states.shape
        w = _step_weights(self.weight, self.final_weight, T1 - 1)
        err = states[:, :, self.index] - np.broadcast_to(self.target, (T1, self._k(dx)))
        lx = np.zeros_like(states)
        lx[:, :, self.index] = 2.0 * w[None, :, None] * err
        lxx = np.zeros((T1, dx, dx))
        idx = np.arange(dx)[self.index]
        lxx[:, idx, idx] = 2.0 * w[:, None]
        du = actions.shape[2]
        return TermExpansion(w * np.sum(err * err, axis=2), lx, np.zeros_like(actions), lxx,
                             np.zeros((T1 - 1, du, du)))

    def _k(self, dx: int) -> int:
        return len(range(dx)[self.index])


@dataclass(frozen=True)
class ActionCost:
    """w ||u_t||^2 for t < T."""

    name: str
    weight: float

    def expand(self, states: np.ndarray, actions: np.ndarray) -> TermExpansion:
        """Value and derivatives on (N, T+1, dx) states and (N, T, du) actions."""
        N, T, du = actions.shape
        value = np.zeros((N, T + 1))
        value[:, :T] = self.weight * np.sum(actions * actions, axis=2)
        luu = np.broadcast_to(2.0 * self.weight * np.eye(du), (T, du, du)).copy()
        return TermExpansion(value, np.zeros_like(states), 2.0 * self.weight * actions,
                             np.zeros((T + 1, states.shape[2], states.shape[2])), luu)


CostTerm = StateTarget | ActionCost


@dataclass(frozen=True)
class CostFunction:
    """A sum of named terms."""

    terms: tuple[CostTerm, ...]

    def __post_init__(self) -> None:
        names = [t.name for t in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"cost terms must have distinct names, got {names}")

    def term_totals(self, states: np.ndarray, actions: np.ndarray) -> dict[str, np.ndarray]:
        """Each term's total cost per trajectory, name -> (N,)."""
        return {t.name: t.expand(states, actions).value.sum(axis=1) for t in self.terms}

    def total(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """(N,) total cost J of each trajectory."""
        return sum(self.term_totals(states, actions).values())

    def expand(self, states: np.ndarray, actions: np.ndarray) -> QuadraticCost:
        """The `QuadraticCost` averaged over N trajectories ((N, T+1, dx), (N, T, du))."""
        parts = [t.expand(states, actions) for t in self.terms]
        value, lx, lu = (sum(getattr(p, f) for p in parts) for f in ("value", "lx", "lu"))
        lxx, luu = sum(p.lxx for p in parts), sum(p.luu for p in parts)
        T = actions.shape[1]
        H = _block_hessian(lxx[:T], luu)
        z = np.concatenate([states[:, :T], actions], axis=2)
        g = np.concatenate([lx[:, :T], lu], axis=2)
        cz, c0 = _absolute_terms(value[:, :T], g, H, z)
        cx_f, c0_f = _absolute_terms(value[:, T:], lx[:, T:], lxx[T:], states[:, T:])
        return QuadraticCost(H, cz, c0, lxx[T], cx_f[0], float(c0_f[0]))


def _block_hessian(lxx: np.ndarray, luu: np.ndarray) -> np.ndarray:
    """(T, dz, dz) Hessians from (T, dx, dx) and (T, du, du) blocks (these terms have no x-u cross terms)."""
    T, dx, du = lxx.shape[0], lxx.shape[1], luu.shape[1]
    H = np.zeros((T, dx + du, dx + du))
    H[:, :dx, :dx], H[:, dx:, dx:] = lxx, luu
    return H


def _absolute_terms(value: np.ndarray, grad: np.ndarray, hess: np.ndarray, z: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Linear (T, d) and constant (T,) terms of the sample-averaged expansion in absolute z.

    Args:
        value: (N, T) costs at the samples; grad: (N, T, d); hess: (T, d, d); z: (N, T, d).
    """
    Hz = np.einsum("tij,ntj->nti", hess, z)
    c = np.mean(grad - Hz, axis=0)
    c0 = np.mean(value - np.sum(grad * z, axis=2) + 0.5 * np.sum(z * Hz, axis=2), axis=0)
    return c, c0


def object_height_slice(layout: StateLayout) -> slice:
    """The one-element slice of x holding the object's height z."""
    start = layout.slice("obj_pos").start + OBJECT_POSITION_AXES.index("z")
    return slice(start, start + 1)


def positioning_cost(layout: StateLayout, q_target: np.ndarray, joint: float = 1.0,
                     action: float = 1e-3, final_joint: float = 10.0) -> CostFunction:
    """Paper 6.1: ||q - q*||^2 + 0.001 ||u||^2, final 10 ||q - q*||^2."""
    return CostFunction((StateTarget("joint", layout.slice("q"), np.asarray(q_target, float), joint, final_joint),
                         ActionCost("action", action)))


def rotation_cost(layout: StateLayout, q_target: np.ndarray, pos_target: np.ndarray, rot_target: np.ndarray,
                  joint: float = 0.01, action: float = 1e-3, position: float = 1.0, rotation: float = 10.0,
                  final_scale: float = 2.0) -> CostFunction:
    """Paper 6.2: 0.01||q-q*||^2 + 0.001||u||^2 + ||p-p*||^2 + 10||r-r*||^2, final 2x the state terms."""
    return CostFunction((
        StateTarget("joint", layout.slice("q"), np.asarray(q_target, float), joint, final_scale * joint),
        ActionCost("action", action),
        StateTarget("object_position", layout.slice("obj_pos"), np.asarray(pos_target, float),
                    position, final_scale * position),
        StateTarget("object_rotation", layout.slice("obj_rot"), np.asarray(rot_target, float),
                    rotation, final_scale * rotation),
    ))


def pickup_demo_cost(layout: StateLayout, q_demo: np.ndarray, height: float = 0.12, joint: float = 1.0,
                     action: float = 0.1, lift: float = 50.0) -> CostFunction:
    """Paper 7.4: ||q - q_hat_t||^2 + 0.1||u||^2 + 50 (z - 0.12)^2, the final step the same.

    Args:
        q_demo: (T+1, n_joints) the demonstration's hand poses.
    """
    return CostFunction((
        StateTarget("demo_joint", layout.slice("q"), np.asarray(q_demo, float), joint, joint),
        ActionCost("action", action),
        StateTarget("object_height", object_height_slice(layout), np.array([height]), lift, lift),
    ))


def pickup_scratch_cost(layout: StateLayout, q_grasp: np.ndarray, pos_target: np.ndarray,
                        rot_target: np.ndarray, alphas: Sequence[float] = (1.0, 1e-3, 1.0, 10.0),
                        final_scale: float = 1.0) -> CostFunction:
    """Paper 7.4 (from scratch): a1||q-q*||^2 + a2||u||^2 + a3||p-p*||^2 + a4||r-r*||^2.

    The paper gives no alpha values (it reports that no tuning made this work);
    the defaults mirror the rotation task's weights.
    """
    a1, a2, a3, a4 = (float(a) for a in alphas)
    return CostFunction((
        StateTarget("joint", layout.slice("q"), np.asarray(q_grasp, float), a1, final_scale * a1),
        ActionCost("action", a2),
        StateTarget("object_position", layout.slice("obj_pos"), np.asarray(pos_target, float), a3, final_scale * a3),
        StateTarget("object_rotation", layout.slice("obj_rot"), np.asarray(rot_target, float), a4, final_scale * a4),
    ))
