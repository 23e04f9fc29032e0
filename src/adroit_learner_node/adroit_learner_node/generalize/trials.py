"""Pickup trials of many policies, in parallel worker processes, in process (no ROS).

A `TrialSpec` names a policy file, the tube heading, the initial-state noise
and the seed; a worker keeps one `InProcessSampleSource` and a cache of loaded
policies and demonstration costs, so a pool serves every evaluation of a study.
Each trial runs the controller's mean (``noise_scale`` 0) unless the spec asks
for exploration, and reports the pickup rule's outcome (`adroit_learner_node.tasks.pickup`),
the shaping cost of the spec's condition and the tube's actual initial heading
(the initial-state noise also turns the tube a little, so maps plot this one).

`collect_samples` runs the same way but returns the recorded arrays: the
training data of the networks.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from adroit_msgs_py.geometry import heading_of_rotvec
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_learner_node.algorithm.costs import pickup_demo_cost
from adroit_learner_node.demo.operator import pickup_settings
from adroit_learner_node.demo.trajectory import DemoTrajectory
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.outputs import atomic_save_npz, load_npz
from adroit_learner_node.parallel import process_pool
from adroit_learner_node.sample_source import EpisodeError, EpisodeRequest
from adroit_learner_node.tasks import pickup
from adroit_policy_node.controller import check_horizon
from adroit_policy_node.episode import EpisodeConfig, OBS_TACTILE, PolicyFault, run_driver_episode
from adroit_policy_node.factory import build_controller
from adroit_policy_node.policy_files import load_policy


@dataclass(frozen=True)
class TrialSpec:
    """One pickup episode.

    Attributes:
        policy: policy file (``.npz``) to run.
        yaw_deg: requested tube heading, deg.
        seed: initial-state (and exploration) noise seed.
        init_noise: initial-state noise, fraction of each state variable's range.
        cost_demo: demonstration file (``.npz``, `save_demo`) whose shaping cost is reported, or "".
        noise_scale: exploration: multiplier of the policy's covariance (0 = mean actions).
        ticks: episode length in control steps (required by time-invariant network policies;
            0 = the policy's own horizon).
    """

    policy: str
    yaw_deg: float
    seed: int
    init_noise: float = 0.01
    cost_demo: str = ""
    noise_scale: float = 0.0
    ticks: int = 0


def save_demo(path: Path, demo) -> Path:
    """Write a `DemoTrajectory` atomically as ``.npz`` (x, u, q_hat, dt, yaw and, if any, glove)."""
    glove = {} if demo.glove is None else {"glove": np.asarray(demo.glove)}
    atomic_save_npz(path, {"x": demo.x, "u": demo.u, "q_hat": demo.q_hat, "dt": np.array(demo.dt),
                           "heading_rad": np.array(demo.heading), **glove})
    return path


def load_demo_npz(path: Path):
    """The `DemoTrajectory` written by `save_demo`."""

    a = load_npz(Path(path))
    return DemoTrajectory(x=a["x"], u=a["u"], q_hat=a["q_hat"], dt=float(a["dt"]),
                          heading=float(a["heading_rad"]), glove=a.get("glove"), source=str(path))


_WORKER: dict = {}


def init_worker() -> None:
    """Per process: one thread for BLAS and torch (the pool already uses every core), one driver."""
    import threadpoolctl
    import torch


    threadpoolctl.threadpool_limits(1)
    torch.set_num_threads(1)
    _WORKER.update(source=InProcessSampleSource(pickup_settings(0.0), HAND_OBJECT), policies={}, costs={})


def _policy(path: str):

    if path not in _WORKER["policies"]:
        _WORKER["policies"][path] = load_policy(Path(path))
    return _WORKER["policies"][path]


def _cost(path: str, horizon: int):

    key = (path, horizon)
    if key not in _WORKER["costs"]:
        _WORKER["costs"][key] = pickup_demo_cost(HAND_OBJECT, load_demo_npz(Path(path)).trimmed(horizon).q_hat)
    return _WORKER["costs"][key]


def _episode(spec: TrialSpec):
    """Run one episode on this worker's driver.

    `InProcessSampleSource.run` takes the episode length from ``policy.horizon``,
    which a time-invariant network policy does not have; this mirrors its reset
    and episode with an explicit length (`TrialSpec.ticks`).
    """

    if not _WORKER:
        init_worker()
    source, policy = _WORKER["source"], _policy(spec.policy)
    request = EpisodeRequest(noise_seed=spec.seed, noise_scale=spec.noise_scale, init_seed=spec.seed,
                             init_noise_fraction=spec.init_noise, heading_rad=math.radians(spec.yaw_deg))
    controller = build_controller(policy, HAND_OBJECT)
    ticks = spec.ticks or controller.horizon
    if not ticks:
        raise ValueError(f"{spec.policy}: a time-invariant policy needs TrialSpec.ticks")
    check_horizon(controller, ticks)
    source.reset(request)
    config = EpisodeConfig(ticks=ticks, noise_seed=spec.seed, noise_scale=spec.noise_scale,
                           noise_sigma=request.noise_sigma)
    try:
        return run_driver_episode(source.driver, controller, HAND_OBJECT, config, f"trial-{spec.seed}")
    except PolicyFault as exc:
        raise EpisodeError(str(exc)) from exc


def run_trial(spec: TrialSpec) -> dict:
    """One trial; its JSON-able result (the spec, the outcome, ``angle_deg`` the actual initial heading)."""

    try:
        sample = _episode(spec)
    except EpisodeError as exc:
        return {**asdict(spec), "angle_deg": spec.yaw_deg, "success": False, "error": str(exc), "cost": None}
    return _trial_row(spec, sample)


def trial_states(spec: TrialSpec) -> tuple[dict, np.ndarray]:
    """One trial run again in this process: its `run_trial` row and its states (T+1, 100), e.g. to render it."""
    sample = _episode(spec)
    return _trial_row(spec, sample), np.asarray(sample.states)


def _trial_row(spec: TrialSpec, sample) -> dict:

    row = asdict(spec)
    yaw0 = math.degrees(heading_of_rotvec(sample.states[0, HAND_OBJECT.slice("obj_rot")]))
    cost = None
    if spec.cost_demo:
        cost = float(_cost(spec.cost_demo, sample.horizon).total(sample.states[None], sample.actions[None])[0])
    return {**row, **pickup.evaluate(sample.states, HAND_OBJECT).to_dict(), "angle_deg": yaw0, "cost": cost}


def run_sample(spec: TrialSpec) -> dict[str, np.ndarray]:
    """One episode's recorded arrays: states (T+1, 100), actions (T, 40), tactile (T+1, 21), stamps (T+1,)."""
    sample = _episode(spec)
    return {"states": np.asarray(sample.states), "actions": np.asarray(sample.actions),
            "tactile": np.asarray(sample.observations[OBS_TACTILE]), "stamps": np.asarray(sample.stamps)}


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


class TrialPool:
    """A pool of spawned trial workers (or this process for ``workers <= 1``), or a Ray cluster's
    tasks (`cluster`, an address)."""

    def __init__(self, workers: int, cluster: str | None = None):
        self.workers = max(1, workers)
        # Spawned, not forked (`adroit_learner_node.parallel`): a fork can inherit a lock held by a
        # DDS or BLAS thread of the parent and hang.
        use_pool = self.workers > 1 or cluster is not None
        self._pool = process_pool(self.workers, initializer=init_worker, cluster=cluster) if use_pool else None

    @property
    def executor(self) -> Executor | None:
        """The process pool (or the cluster's executor), or None when work runs in this process."""
        return self._pool

    def imap(self, fn: Callable, specs: Sequence, on_done: Callable[[], None] = lambda: None) -> Iterator:
        """fn over `specs`, yielding results in order, calling `on_done` after each."""
        if self._pool is None:
            results = map(fn, specs)
        else:
            chunk = max(1, min(8, len(specs) // (4 * self.workers)))
            results = self._pool.map(fn, specs, chunksize=chunk)
        for result in results:
            on_done()
            yield result

    def map(self, fn: Callable, specs: Sequence, on_done: Callable[[], None] = lambda: None) -> list:
        """fn over `specs` as a list in order."""
        return list(self.imap(fn, specs, on_done))

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> TrialPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
