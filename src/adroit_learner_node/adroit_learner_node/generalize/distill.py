"""Distillation of local policies into one neural-network policy (paper section 8.4).

Data: every sample of every local policy contributes its T steps,

    input_t  = features(selector, x_t, obs_t)                      (n_in,)
    target_t = clip(K_t x_t + k_t (+ nominal terms), -1, 1)         (40,) valve units

i.e. the mean action the sample's own local controller commands at the state
the sample visited (the paper trains on the local policies' actions).

Gain augmentation (`DistillConfig.augment`, ours, not the paper's): each step
also gives `augment` perturbed copies,

    x'_t = x_t + delta,  delta ~ N(0, diag(scale * sigma_t)^2),  target'_t = clip(K_t x'_t + k_t ...)

where sigma_t is the spread of the same local policy's samples at step t, per
state variable, and the tube's pose and velocities are not perturbed (the hand
cannot move them without contact; the blind networks do not see them). A label
at x'_t costs no simulation: it is the local controller's own feedback law.
The copies teach the network the controllers' gains K_t within the spread of
their data, not only their values on it: plain regression on the visited
states fits the values (validation MSE ~1e-4) and leaves the slopes free, and
in closed loop the slopes are what keep the hand on the trajectory. The mean
rather than the executed action: the samples are taken with the controllers'
exploration noise, so they cover a neighborhood of each trajectory, and the
mean action there is the controller's feedback correction back toward its
trajectory; the executed action would teach the network the noise as well. The
clip is the one the controller applies before the valves.

Training: inputs normalized by the training split's mean and standard
deviation (stored with the weights in the exported `NeuralNetworkPolicy`);
mean-squared error, fused Adam with its step decayed along a cosine from
`learning_rate` to 0 over `max_epochs`; a held-out validation split of whole
trajectories (adjacent steps of one trajectory are near copies, so a split by
step would leak); early stopping on the validation loss, keeping the best
epoch's weights. The cosine is why a few epochs suffice: with the study's four
augmented copies an epoch passes five times over each step, and a step that
shrinks to 0 settles where a constant one keeps jumping between epochs
(`bench/bench_distill.py` compares the two). Deterministic for a seed on each
device: the split, the initialization and the batch order come from the seed
(the order from a CPU generator, the same on every device), torch runs
single-threaded with deterministic algorithms.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import torch
from adroit_msgs_py.layout import COMMAND_LIMIT, StateLayout
from adroit_msgs_py.payloads import LinearGaussianPolicy, Sample
from adroit_msgs_py.policy_payloads import SELECTORS, NeuralNetworkPolicy
from adroit_learner_node.generalize.settings import DEVICES
from adroit_policy_node.episode import OBS_TACTILE
from adroit_policy_node.nn_policy import (
    MLPConfig,
    build_mlp,
    feature_dim,
    features,
    policy_from_module,
)
from scipy.linalg import block_diag
from torch import nn

MIN_INPUT_STD = 1e-6
"""Features whose training spread is below this (e.g. a touch sensor never touched) are scaled by 1."""


LR_SCHEDULES = ("constant", "cosine")
"""`DistillConfig.lr_schedule`: Adam's step size held, or decayed along a cosine to 0 over `max_epochs`."""


@dataclass(frozen=True)
class DistillConfig:
    """How to train one network.

    Attributes:
        selector: network inputs, one of `adroit_msgs_py.policy_payloads.SELECTORS`.
        hidden_layers, width: architecture (paper: 6 x 150 ReLU).
        max_epochs: upper bound on passes over the training split (and the cosine's length).
        patience: stop after this many epochs without a better validation loss.
        min_improvement: a validation loss counts as better only when it is below the best by
            more than this fraction of it (0: any decrease counts).
        batch_size: steps per Adam update.
        learning_rate: Adam step size (the schedule's start).
        lr_schedule: one of `LR_SCHEDULES`.
        weight_decay: L2 penalty of Adam.
        val_fraction: share of the trajectories held out for validation.
        seed: seed of the split, the initialization, the batch order and the augmentation.
        augment: perturbed copies of every step labeled by its local controller (0 = none,
            the paper's plain regression; see the module docstring).
        augment_scale: their perturbation, times the spread of the local policy's samples.
    """

    selector: str
    hidden_layers: int = 6
    width: int = 150
    max_epochs: int = 6
    patience: int = 3
    min_improvement: float = 0.0
    batch_size: int = 256
    learning_rate: float = 2e-3
    lr_schedule: str = "cosine"
    weight_decay: float = 0.0
    val_fraction: float = 0.15
    seed: int = 0
    augment: int = 0
    augment_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.selector not in SELECTORS:
            raise ValueError(f"selector: expected one of {sorted(SELECTORS)}, got {self.selector!r}")
        MLPConfig(self.hidden_layers, self.width)
        if self.max_epochs < 1 or self.patience < 1 or self.batch_size < 1:
            raise ValueError(f"max_epochs, patience, batch_size: expected >= 1, got {self}")
        if not (self.learning_rate > 0 and self.weight_decay >= 0 and 0 < self.val_fraction < 1):
            raise ValueError(f"learning_rate > 0, weight_decay >= 0, 0 < val_fraction < 1 expected, got {self}")
        if not (0 <= self.augment <= 100 and math.isfinite(self.augment_scale) and self.augment_scale >= 0):
            raise ValueError(f"augment in 0..100 and a finite augment_scale >= 0 expected, got {self}")
        if self.lr_schedule not in LR_SCHEDULES or not 0 <= self.min_improvement < 1:
            raise ValueError(f"lr_schedule in {LR_SCHEDULES} and 0 <= min_improvement < 1 expected, got {self}")

    @property
    def mlp(self) -> MLPConfig:
        return MLPConfig(self.hidden_layers, self.width)


@dataclass(frozen=True)
class Dataset:
    """Supervised pairs from samples of local policies.

    Attributes:
        inputs: (M, n_in) network features, M = total steps over all samples.
        targets: (M, du) local controllers' mean actions, clipped to the valve range.
        groups: (M,) index of the trajectory each row comes from.
        selector: the selector that made `inputs`.
    """

    inputs: np.ndarray
    targets: np.ndarray
    groups: np.ndarray
    selector: str


@dataclass(frozen=True)
class TrainReport:
    """What training did: per-epoch losses (normalized-input MSE in valve units^2) and the kept epoch."""

    train_loss: tuple[float, ...]
    val_loss: tuple[float, ...]
    best_epoch: int
    initial_val_loss: float
    n_train: int
    n_val: int
    config: DistillConfig

    @property
    def best_val_loss(self) -> float:
        return self.val_loss[self.best_epoch]

    def to_dict(self) -> dict:
        out = asdict(self)
        out["best_val_loss"] = self.best_val_loss
        return out


def sample_features(selector: str, layout: StateLayout, sample: Sample) -> np.ndarray:
    """(T, n_in) network inputs of a sample's steps 0..T-1 (the frames its actions answered; a `timed`
    selector's last column is the step t)."""
    T, obs = sample.horizon, sample.observations
    frames = {OBS_TACTILE: obs[OBS_TACTILE][:T]} if OBS_TACTILE in obs else {}
    return np.asarray(features(selector, layout, sample.states[:T], frames, np.arange(T)), dtype=np.float64)


def mean_actions(policy: LinearGaussianPolicy, states: np.ndarray) -> np.ndarray:
    """(T, du) clipped mean actions of `policy` at states (>= T, dx), step by step."""
    T = policy.horizon
    dx = states[:T] - policy.x_nominal
    u = policy.u_nominal + policy.k + np.einsum("tux,tx->tu", policy.K, dx)
    return np.clip(u, -COMMAND_LIMIT, COMMAND_LIMIT)


def build_dataset(samples: Sequence[Sample], policies: Sequence[LinearGaussianPolicy], layout: StateLayout,
                  selector: str) -> Dataset:
    """Pairs (features, local mean action) of every step of every sample; `policies[i]` ran `samples[i]`."""
    if len(samples) != len(policies) or not samples:
        raise ValueError(f"expected one local policy per sample, got {len(samples)} samples, {len(policies)} policies")
    inputs, targets, groups = [], [], []
    for i, (sample, policy) in enumerate(zip(samples, policies)):
        if sample.horizon != policy.horizon:
            raise ValueError(f"sample {i}: {sample.horizon} steps, its policy {policy.horizon}")
        inputs.append(sample_features(selector, layout, sample))
        targets.append(mean_actions(policy, sample.states))
        groups.append(np.full(sample.horizon, i))
    data = Dataset(np.concatenate(inputs), np.concatenate(targets), np.concatenate(groups), selector)
    expected = feature_dim(selector, layout)
    if data.inputs.shape[1] != expected:
        raise AssertionError(f"{selector}: built {data.inputs.shape[1]} features, expected {expected}")
    return data


TUBE_SEGMENTS = ("obj_pos", "obj_rot", "obj_linvel", "obj_angvel")
"""State segments the gain augmentation leaves alone."""


def augment_dataset(data: Dataset, samples: Sequence[Sample], policies: Sequence[LinearGaussianPolicy],
                    layout: StateLayout, copies: int, scale: float, seed: int) -> Dataset:
    """`data` (from `build_dataset` on the same samples) with `copies` perturbed copies of every step.

    Samples that share a policy object are one local policy's; their per-step spread
    sets the perturbation (see the module docstring). Each copy keeps its source
    trajectory's group, so the validation split still holds out whole trajectories.
    """
    if copies == 0 or scale == 0:
        return data
    hand = np.ones(layout.dim, dtype=bool)
    for seg in TUBE_SEGMENTS:
        if seg in dict(layout.segments):
            hand[layout.slice(seg)] = False
    spread: dict[int, np.ndarray] = {}
    for key in {id(p) for p in policies}:
        states = np.stack([s.states for s, p in zip(samples, policies) if id(p) == key])
        spread[key] = states.std(axis=0) * scale * hand
    rng = np.random.default_rng(np.random.SeedSequence((seed, 23)))
    inputs, targets, groups = [data.inputs], [data.targets], [data.groups]
    for i, (sample, policy) in enumerate(zip(samples, policies)):
        for _ in range(copies):
            states = sample.states + rng.standard_normal(sample.states.shape) * spread[id(policy)]
            moved = Sample(states=states, actions=sample.actions, stamps=sample.stamps, sample_id=sample.sample_id,
                           observations=sample.observations)
            inputs.append(sample_features(data.selector, layout, moved))
            targets.append(mean_actions(policy, states))
            groups.append(np.full(sample.horizon, i))
    return Dataset(np.concatenate(inputs), np.concatenate(targets), np.concatenate(groups), data.selector)


def split_groups(groups: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train_mask, val_mask) (M,) holding out whole trajectories, at least one each side."""
    ids = np.unique(groups)
    if len(ids) < 2:
        raise ValueError("validation split: need at least two trajectories")
    rng = np.random.default_rng(np.random.SeedSequence((seed, 11)))
    n_val = min(len(ids) - 1, max(1, int(round(val_fraction * len(ids)))))
    val_ids = rng.choice(ids, size=n_val, replace=False)
    val = np.isin(groups, val_ids)
    return ~val, val


def normalization(inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean (n_in,), std (n_in,)) of training inputs; near-constant features get std 1."""
    mean = inputs.mean(axis=0)
    std = inputs.std(axis=0)
    return mean, np.where(std < MIN_INPUT_STD, 1.0, std)


def resolve_device(device: str) -> torch.device:
    """The torch device of `device` (`DEVICES`); "cuda" without a GPU torch can use is refused."""
    if device not in DEVICES:
        raise ValueError(f"--device: expected one of {', '.join(DEVICES)}, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: torch sees no CUDA GPU here (torch.cuda.is_available() is False)")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(device)


@contextlib.contextmanager
def deterministic_torch(seed: int) -> Iterator[torch.Generator]:
    """Single-threaded, deterministic torch with a seeded generator; restores the caller's settings.

    The generator is a CPU one on every device, so the batch order does not depend on the device.
    """
    # cuBLAS is deterministic only with a fixed workspace; it reads the variable when it starts.
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(seed)
    try:
        yield torch.Generator().manual_seed(seed)
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(det)


def _loss(module: nn.Module, x: torch.Tensor, y: torch.Tensor, batch: int = 8192) -> float:
    """Mean-squared error of `module` on (x, y), evaluated in chunks without gradients."""
    with torch.no_grad():
        total = sum(((module(x[i:i + batch]) - y[i:i + batch]) ** 2).sum() for i in range(0, len(x), batch))
    return float(total) / (len(x) * y.shape[1])


def _step_sizes(config: DistillConfig, steps_per_epoch: int) -> np.ndarray:
    """Adam's step size at every update of `max_epochs` epochs."""
    total = config.max_epochs * steps_per_epoch
    if config.lr_schedule == "constant":
        return np.full(total, config.learning_rate)
    return config.learning_rate * 0.5 * (1.0 + np.cos(np.pi * np.arange(total) / total))


def _epoch(module: nn.Module, opt: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor,
           batch: int, gen: torch.Generator, step_sizes: np.ndarray) -> float:
    """One pass over (x, y) in a seeded random order, one step size per update; the mean batch loss."""
    order = torch.randperm(len(x), generator=gen).to(x.device)
    losses = []
    for step, i in enumerate(range(0, len(x), batch)):
        idx = order[i:i + batch]
        for group in opt.param_groups:
            group["lr"] = float(step_sizes[step])
        opt.zero_grad()
        loss = ((module(x[idx]) - y[idx]) ** 2).mean()
        loss.backward()
        opt.step()
        losses.append(loss.detach())
    return float(torch.stack(losses).mean())


def train(data: Dataset, config: DistillConfig, device: str = "cpu"
          ) -> tuple[nn.Sequential, np.ndarray, np.ndarray, TrainReport]:
    """Fit an MLP to `data` on `device` (`DEVICES`); returns (float64 CPU module with the best weights,
    input mean, input std, report). The result is deterministic for a seed on each device."""
    where = resolve_device(device)
    train_mask, val_mask = split_groups(data.groups, config.val_fraction, config.seed)
    mean, std = normalization(data.inputs[train_mask])
    z = torch.from_numpy(((data.inputs - mean) / std).astype(np.float32))
    y = torch.from_numpy(data.targets.astype(np.float32))
    xt, yt, xv, yv = (a.to(where) for a in (z[train_mask], y[train_mask], z[val_mask], y[val_mask]))
    steps_per_epoch = math.ceil(len(xt) / config.batch_size)
    step_sizes = _step_sizes(config, steps_per_epoch).reshape(config.max_epochs, steps_per_epoch)
    with deterministic_torch(config.seed) as gen:
        module = build_mlp(z.shape[1], y.shape[1], config.mlp, seed=config.seed).float().to(where)
        opt = torch.optim.Adam(module.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay,
                               fused=True)
        initial = _loss(module, xv, yv)
        best, best_epoch, best_state, train_hist, val_hist = math.inf, 0, None, [], []
        for epoch in range(config.max_epochs):
            train_hist.append(_epoch(module, opt, xt, yt, config.batch_size, gen, step_sizes[epoch]))
            val_hist.append(_loss(module, xv, yv))
            if val_hist[-1] < best:
                if val_hist[-1] < best * (1.0 - config.min_improvement):
                    best_epoch = epoch  # patience counts from the last epoch that improved enough
                best, best_state = val_hist[-1], {k: v.detach().clone() for k, v in module.state_dict().items()}
            if epoch - best_epoch >= config.patience:
                break
        module.load_state_dict(best_state)
    report = TrainReport(tuple(train_hist), tuple(val_hist), int(np.argmin(val_hist)), initial,
                         int(train_mask.sum()), int(val_mask.sum()), config)
    return module.cpu().double(), mean, std, report


def distill(samples: Sequence[Sample], policies: Sequence[LinearGaussianPolicy], layout: StateLayout,
            config: DistillConfig, device: str = "cpu") -> tuple[NeuralNetworkPolicy, TrainReport]:
    """Train a network on `device` on the local policies' mean actions and export it as a payload."""
    data = build_dataset(samples, policies, layout, config.selector)
    data = augment_dataset(data, samples, policies, layout, config.augment, config.augment_scale, config.seed)
    module, mean, std, report = train(data, config, device)
    return policy_from_module(module, mean, std, config.selector), report


def ensemble(members: Sequence[NeuralNetworkPolicy]) -> NeuralNetworkPolicy:
    """One MLP whose output is the mean of the members' outputs (same depth, inputs and selector).

    The members become parallel blocks: the first layers are stacked (each folded onto the
    first member's input normalization), the hidden layers are block-diagonal and the last
    layers sit side by side, scaled by 1/K. ReLU acts element-wise, so every block computes
    its member exactly, and the payload stays a plain `NeuralNetworkPolicy` that any
    controller runs.
    """
    if not members:
        raise ValueError("ensemble: no member networks")
    first = members[0]
    if any(m.selector != first.selector or len(m.weights) != len(first.weights)
           or m.weights[0].shape[1] != first.weights[0].shape[1] or m.weights[-1].shape[0] != first.weights[-1].shape[0]
           for m in members):
        raise ValueError("ensemble: members must share the selector, the depth and the input and output sizes")
    mean, std = first.input_mean, first.input_std
    # z_k = (f - mean_k) / std_k = z_0 * std_0 / std_k + (mean_0 - mean_k) / std_k
    firsts = [(m.weights[0] * (std / m.input_std), m.biases[0] + m.weights[0] @ ((mean - m.input_mean) / m.input_std))
              for m in members]
    if len(first.weights) == 1:  # a single linear layer: the mean of the members' maps
        weights, biases = [np.mean([w for w, _ in firsts], axis=0)], [np.mean([b for _, b in firsts], axis=0)]
    else:
        weights = [np.concatenate([w for w, _ in firsts])]
        biases = [np.concatenate([b for _, b in firsts])]
        for layer in range(1, len(first.weights) - 1):
            weights.append(block_diag(*(m.weights[layer] for m in members)))
            biases.append(np.concatenate([m.biases[layer] for m in members]))
        weights.append(np.concatenate([m.weights[-1] for m in members], axis=1) / len(members))
        biases.append(np.mean([m.biases[-1] for m in members], axis=0))
    return NeuralNetworkPolicy(weights=tuple(weights), biases=tuple(biases), input_mean=mean, input_std=std,
                               selector=first.selector, chol=first.chol, version=first.version)

