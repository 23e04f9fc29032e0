"""Random policies and frames for the controller tests."""

from __future__ import annotations

import numpy as np

from adroit_msgs_py.layout import ACTION_DIM, N_TOUCH, StateLayout
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_msgs_py.policy_payloads import NearestNeighborPolicySet, NeuralNetworkPolicy
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_policy_node.episode import Frame, observation_names

DT = CONTROL_PERIOD_S


def random_lg(rng: np.random.Generator, T: int, dx: int, du: int = ACTION_DIM, gain: float = 1e-3,
              noise: float = 0.05, nominal: bool = False, version: int = 1) -> LinearGaussianPolicy:
    """A random policy whose mean stays well inside [-1, 1] for states of order 1."""
    chol = np.tril(rng.normal(0.0, noise / 4, (T, du, du)), -1) + noise * np.eye(du)
    kwargs = {}
    if nominal:
        kwargs = {"x_nominal": rng.normal(size=(T, dx)), "u_nominal": rng.uniform(-0.2, 0.2, (T, du))}
    return LinearGaussianPolicy(K=rng.normal(0.0, gain, (T, du, dx)), k=rng.uniform(-0.3, 0.3, (T, du)),
                                chol=chol, dt=DT, version=version, **kwargs)


def random_nn(rng: np.random.Generator, n_in: int, du: int = ACTION_DIM, hidden=(16, 16),
              selector: str = "full_state", version: int = 2) -> NeuralNetworkPolicy:
    sizes = [n_in, *hidden, du]
    weights = tuple(rng.normal(0, 1 / np.sqrt(a), (b, a)) for a, b in zip(sizes[:-1], sizes[1:]))
    biases = tuple(rng.normal(0, 0.1, b) for b in sizes[1:])
    return NeuralNetworkPolicy(weights=weights, biases=biases, input_mean=rng.normal(size=n_in),
                               input_std=rng.uniform(0.5, 2.0, n_in), selector=selector, version=version)


def random_set(rng: np.random.Generator, n: int, T: int, dx: int, version: int = 3) -> NearestNeighborPolicySet:
    policies = tuple(random_lg(rng, T, dx) for _ in range(n))
    yaws = np.linspace(-np.pi / 2, np.pi / 2, n)
    keys = np.stack([np.zeros(n), np.zeros(n), yaws], axis=1)
    return NearestNeighborPolicySet(policies=policies, keys=keys, version=version)


def random_frame(rng: np.random.Generator, layout: StateLayout, stamp_ns: int = 0) -> Frame:
    sizes = {"tactile": N_TOUCH, "joint_effort": 24, "tendon_force": 40, "markers": 6}
    obs = {name: rng.normal(size=sizes[name]) for name in observation_names(layout)}
    return Frame(stamp_ns=stamp_ns, x=rng.normal(size=layout.dim), observations=obs)
