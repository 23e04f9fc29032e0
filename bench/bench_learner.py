"""Wall time of one learner iteration's computation (prior, fit, cost, trajectory update).

Data: a random stable linear-Gaussian plant of the paper's size (dx = 100, du = 40,
T = 100, N = 5 samples per iteration) sampled under the learner's own controllers,
so the prior's pool grows over iterations as in a run and eta is warm-started.
Prints the median per part over the iterations after the first, for the paper
size with the GMM and the single-Gaussian prior, then how the total grows with dx
and with T. Figures only; nothing is asserted.

Run: source env.sh && python bench/bench_learner.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from adroit_learner_node.algorithm.config import config_from_dict
from adroit_learner_node.algorithm.costs import ActionCost, CostFunction, StateTarget
from adroit_learner_node.algorithm.iteration import TrajectoryLearner
from results import recorded

PARTS = ("prior_s", "fit_s", "cost_s", "update_s", "total_s")


def plant(rng: np.random.Generator, dx: int, du: int) -> tuple[np.ndarray, np.ndarray]:
    """A (dx, dx) with spectral radius 0.98 and a (dx, du) B."""
    A = np.eye(dx) + 0.3 / np.sqrt(dx) * rng.standard_normal((dx, dx))
    A *= 0.98 / np.max(np.abs(np.linalg.eigvals(A)))
    return A, 0.3 / np.sqrt(du) * rng.standard_normal((dx, du))


def rollout(rng, A, B, ctrl, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    T, du, dx = ctrl.K.shape
    X, U = np.zeros((n, T + 1, dx)), np.zeros((n, T, du))
    X[:, 0] = 0.01 * rng.standard_normal((n, dx))
    for t in range(T):
        U[:, t] = X[:, t] @ ctrl.K[t].T + ctrl.k[t] + rng.standard_normal((n, du)) @ ctrl.chol[t].T
        X[:, t + 1] = X[:, t] @ A.T + np.clip(U[:, t], -1, 1) @ B.T + 0.01 * rng.standard_normal((n, dx))
    return list(zip(X, U))


def run(dx: int, du: int, T: int, n: int, iterations: int, prior: str, seed: int = 0) -> dict[str, float]:
    """Median timings over iterations 2..K of a learner on the random plant."""
    rng = np.random.default_rng(seed)
    A, B = plant(rng, dx, du)
    cost = CostFunction((StateTarget("state", slice(0, dx), np.ones(dx), 1.0, 10.0), ActionCost("action", 1e-3)))
    learner = TrajectoryLearner(config_from_dict({"prior": {"kind": prior}}), cost, T, dx, du)
    reports = [learner.update(rollout(rng, A, B, learner.controller, n))[1] for _ in range(iterations)]
    later = reports[1:]
    figures = {p: statistics.median(getattr(r.timings, p) for r in later) for p in PARTS}
    figures["dual_iterations"] = statistics.median(r.dual_iterations for r in later)
    return figures


def line(label: str, f: dict[str, float]) -> str:
    parts = "  ".join(f"{p[:-2]} {f[p]:6.3f}" for p in PARTS)
    return f"{label:<28} {parts}  (eta trials {f['dual_iterations']:.0f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer iterations and sizes")
    args = parser.parse_args()
    iters = 3 if args.quick else 6
    print("median wall time in s per iteration (iterations 2..%d), N=5, du=40" % iters)
    for prior in ("gmm", "gaussian"):
        print(line(f"dx=100 T=100 prior={prior}", run(100, 40, 100, 5, iters, prior)))
    sizes = (50, 100) if args.quick else (25, 50, 100, 200)
    for dx in sizes:
        print(line(f"dx={dx} T=100 prior=gmm", run(dx, 40, 100, 5, 3, "gmm")))
    for T in sizes:
        print(line(f"dx=100 T={T} prior=gmm", run(100, 40, T, 5, 3, "gmm")))


if __name__ == "__main__":
    with recorded("bench_learner"):
        main()
