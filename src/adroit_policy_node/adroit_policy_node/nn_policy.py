"""The neural-network policy (paper section 8.4): a ReLU MLP on selected, normalized features.

    f = features(selector, x, obs[, t])     see `adroit_msgs_py.policy_payloads.SELECTORS`
    z = (f - input_mean) / input_std
    u = W_L relu(... relu(W_1 z + b_1) ...) + b_L

The network is time-invariant, unless its selector is `timed` (``...+time``): then the
episode's control step t (0 at the first frame) is its last feature. It runs in torch in float64, so the node's
output equals the learner's evaluation of the same payload. The learner builds
a network with `build_mlp`, trains it, and exports it with `policy_from_module`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from adroit_msgs_py.layout import N_TOUCH, StateLayout
from adroit_msgs_py.policy_payloads import (
    SELECTOR_FULL_STATE,
    SELECTOR_PROPRIO,
    SELECTOR_PROPRIO_TOUCH,
    NeuralNetworkPolicy,
    timed,
    untimed,
)
from adroit_sim_node.driver import SENSOR_TOUCH
from torch import nn

from adroit_policy_node.controller import (
    KIND_NEURAL_NETWORK,
    EpisodeController,
    Observations,
    PolicyRefused,
)
from adroit_policy_node.episode import OBS_TACTILE

KIND = KIND_NEURAL_NETWORK
PROPRIO_SEGMENTS = ("q", "qdot", "pressure")


@dataclass(frozen=True)
class MLPConfig:
    """Architecture of the policy network; the paper's default is 6 hidden layers of 150 ReLU units."""

    hidden_layers: int = 6
    width: int = 150

    def __post_init__(self) -> None:
        if not 0 <= self.hidden_layers <= 63 or self.width < 1:
            raise ValueError(f"MLPConfig: expected 0..63 hidden layers of >= 1 units, got {self}")


def feature_dim(selector: str, layout: StateLayout) -> int:
    """Length of the feature vector of `selector` under `layout`."""
    clock = int(timed(selector))
    base = untimed(selector)
    if base == SELECTOR_FULL_STATE:
        return layout.dim + clock
    proprio = sum(layout.slice(s).stop - layout.slice(s).start for s in PROPRIO_SEGMENTS)
    return proprio + (N_TOUCH if base == SELECTOR_PROPRIO_TOUCH else 0) + clock


def features(selector: str, layout: StateLayout, x: np.ndarray, obs: Observations,
             t: int | np.ndarray | None = None) -> np.ndarray:
    """The network input (..., feature_dim) for states x (..., dx), the frames' observations and, for a
    `timed` selector, their control steps t (a scalar, or one per row of x).

    One frame (x of shape (dx,)) gives one feature vector; a stack of frames (T, dx), with
    observations and steps stacked the same way, gives all their features in one call.
    """
    base = untimed(selector)
    if base == SELECTOR_FULL_STATE:
        parts = [x]
    else:
        parts = [x[..., layout.slice(s)] for s in PROPRIO_SEGMENTS]
        if base == SELECTOR_PROPRIO_TOUCH:
            parts.append(obs[OBS_TACTILE])
        elif base != SELECTOR_PROPRIO:
            raise ValueError(f"unknown selector {selector!r}")
    if timed(selector):
        if t is None:
            raise ValueError(f"selector {selector!r}: the network takes the control step t; none given")
        parts.append(np.broadcast_to(np.asarray(t, dtype=np.float64)[..., None], x.shape[:-1] + (1,)))
    return np.concatenate(parts, axis=-1) if len(parts) > 1 else parts[0]


def build_mlp(n_in: int, n_out: int, config: MLPConfig = MLPConfig(), seed: int = 0) -> nn.Sequential:
    """A freshly initialized float64 MLP n_in -> config.hidden_layers x config.width (ReLU) -> n_out."""
    generator_state = torch.random.get_rng_state()
    torch.manual_seed(seed)
    sizes = [n_in] + [config.width] * config.hidden_layers + [n_out]
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1], dtype=torch.float64))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    torch.random.set_rng_state(generator_state)  # a seed argument must not disturb the caller's stream
    return nn.Sequential(*layers)


def _linear_layers(module: nn.Sequential) -> list[nn.Linear]:
    linears = [m for m in module if isinstance(m, nn.Linear)]
    others = [m for m in module if not isinstance(m, (nn.Linear, nn.ReLU))]
    if others or not linears:
        raise ValueError(f"expected a Sequential of Linear and ReLU layers, got {module}")
    return linears


def policy_from_module(module: nn.Sequential, input_mean: np.ndarray, input_std: np.ndarray,
                       selector: str, chol: np.ndarray | None = None, version: int = 0) -> NeuralNetworkPolicy:
    """Export a trained Linear/ReLU Sequential with its input normalization as a payload."""
    linears = _linear_layers(module)
    return NeuralNetworkPolicy(
        weights=tuple(m.weight.detach().double().numpy() for m in linears),
        biases=tuple(m.bias.detach().double().numpy() for m in linears),
        input_mean=input_mean, input_std=input_std, selector=selector, chol=chol, version=version,
    )


def module_from_policy(policy: NeuralNetworkPolicy) -> nn.Sequential:
    """The float64 torch network of a payload, in eval mode."""
    layers: list[nn.Module] = []
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        linear = nn.Linear(w.shape[1], w.shape[0], dtype=torch.float64)
        with torch.no_grad():
            linear.weight.copy_(torch.tensor(w))
            linear.bias.copy_(torch.tensor(b))
        layers.append(linear)
        if i < len(policy.weights) - 1:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers).eval()


class NeuralNetworkController:
    """A `NeuralNetworkPolicy` validated against a layout; its own episode controller."""

    kind = KIND

    def __init__(self, policy: NeuralNetworkPolicy, layout: StateLayout):
        expected = feature_dim(policy.selector, layout)
        if policy.input_dim != expected:
            raise PolicyRefused(
                f"{KIND}: selector {policy.selector!r} under layout {layout.name!r} gives {expected} "
                f"inputs, the network takes {policy.input_dim}"
            )
        self.policy = policy
        self.layout = layout
        self.version = policy.version
        self.du = policy.du
        self.horizon: int | None = None
        self.sensors: dict[str, str] = (
            {SENSOR_TOUCH: f"selector {policy.selector!r} reads the touch forces"}
            if untimed(policy.selector) == SELECTOR_PROPRIO_TOUCH else {})
        self.network = module_from_policy(policy)

    def start_episode(self, x0: np.ndarray, obs0: Observations) -> tuple[EpisodeController, dict[str, str]]:
        return self, {"selector": self.policy.selector}

    def mean(self, t: int, x: np.ndarray, obs: Observations) -> np.ndarray:
        """(du,) network output for state x (dx,) and observations (needs ``"tactile"`` for proprio_touch)."""
        z = (features(self.policy.selector, self.layout, x, obs, t) - self.policy.input_mean) / self.policy.input_std
        with torch.inference_mode():
            return self.network(torch.from_numpy(z)).numpy()

    def chol(self, t: int) -> np.ndarray:
        return self.policy.chol
