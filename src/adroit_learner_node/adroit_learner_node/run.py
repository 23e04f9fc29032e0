"""A learning run: Algorithm 1 over iterations, with metrics, checkpoints, resume and outputs.

`LearningRun.run()` repeats: sample the current policy N times through a
`SampleSource` (seeds fixed by the run seed, iteration and sample index), update
it with `TrajectoryLearner`, append the iteration's metrics, checkpoint
atomically, redraw the learning curve. A run directory holds:

    metrics.jsonl      one JSON object per iteration
    checkpoint.npz     the learner's state after the last finished iteration
    learning_curve.png
    policy.npz         the latest policy (loadable by the controller and `adroit evaluate`)
    run.json           what was run (task, variant, seeds, sizes)

`resume=True` continues from ``checkpoint.npz``, which also holds the metrics
rows (``metrics.jsonl`` is rewritten from it), so a run killed at any moment
loses at most the iteration in progress.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adroit_msgs_py.layout import CYLINDER_NAMES
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.algorithm.iteration import TrajectoryLearner
from adroit_learner_node import seeds
from adroit_learner_node.outputs import MetricsLog, atomic_save_npz, atomic_write_json, load_npz, plot_learning_curve
from adroit_learner_node.sample_source import EpisodeRequest, SampleSource
from adroit_learner_node.tasks import TaskSpec
from adroit_policy_node.policy_files import save_policy

ROWS_KEY = "run_metrics_rows"
"""Checkpoint entry holding the metrics rows (JSON strings) of the finished iterations."""


@dataclass(frozen=True)
class RunSettings:
    """What to run.

    Attributes:
        iterations: K, iterations of Algorithm 1.
        samples: N, episodes per iteration.
        seed: run seed; every episode's noise and initial-state seeds derive from it.
        out_dir: the run directory.
        resume: continue from the checkpoint in `out_dir`.
        noise_sigma: smoothing of the exploration noise in steps (paper: 2; 0 = white).
        heading_spread_deg: each episode's tube heading is drawn uniform within +- this of the
            task's own (its ``initial_state.heading_rad``, 0 if unset), seeded by the episode;
            0 = every episode at the task's heading. A local policy that will be deployed over
            a range of headings learns from that range (docs/generalization.md).
    """

    iterations: int
    samples: int
    seed: int
    out_dir: Path
    resume: bool = False
    noise_sigma: float = 2.0
    heading_spread_deg: float = 0.0

    def __post_init__(self) -> None:
        # Each message starts with the field's name: `adroit learn` turns it into its option's.
        if not (math.isfinite(self.heading_spread_deg) and 0 <= self.heading_spread_deg <= 90):
            raise ValueError(f"heading_spread_deg: expected a value in [0, 90], got {self.heading_spread_deg}")
        for name in ("iterations", "samples"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if not 0 <= self.seed < 200_000:
            raise ValueError(f"seed: expected 0 <= seed < 200000, got {self.seed}")


class RunError(RuntimeError):
    """The run cannot go on; the message says why."""


def close_valves(policy: LinearGaussianPolicy, cylinders: tuple[str, ...]) -> LinearGaussianPolicy:
    """`policy` with the valves of `cylinders` held at 0 (no mean, no noise)."""
    if not cylinders:
        return policy
    rows = [CYLINDER_NAMES.index(c) for c in cylinders]
    K, k, chol, u_nom = (np.array(a) for a in (policy.K, policy.k, policy.chol, policy.u_nominal))
    K[:, rows], k[:, rows], u_nom[:, rows] = 0.0, 0.0, 0.0
    chol[:, rows, :] = 0.0
    chol[:, :, rows] = 0.0
    return LinearGaussianPolicy(K=K, k=k, chol=chol, dt=policy.dt, x_nominal=policy.x_nominal,
                                u_nominal=u_nom, version=policy.version)


class LearningRun:
    """Algorithm 1 on `task` with samples from `source`; see the module docstring."""

    def __init__(self, task: TaskSpec, source: SampleSource, settings: RunSettings, config: LearnerConfig,
                 on_iteration: Callable[[dict], None] | None = None,
                 initial: TrajectoryLearner | None = None):
        self.task, self.source, self.settings, self.config = task, source, settings, config
        self.on_iteration = on_iteration or (lambda row: None)
        self.out = Path(settings.out_dir)
        self.metrics = MetricsLog(self.out / "metrics.jsonl")
        self.learner = self._start(initial)

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.npz"

    def _start(self, initial: TrajectoryLearner | None) -> TrajectoryLearner:
        self.out.mkdir(parents=True, exist_ok=True)
        if self.settings.resume and self.checkpoint_path.exists():
            state = load_npz(self.checkpoint_path)
            learner = TrajectoryLearner.from_state_dict(state, self.config, self.task.cost)
            self.rows = [json.loads(str(r)) for r in state.get(ROWS_KEY, [])]
            self.metrics.rewrite(self.rows)
            return learner
        if self.metrics.read() and not self.settings.resume:
            raise FileExistsError(f"{self.out} already holds a run; pass --resume or choose another --out")
        self.rows = []
        self.metrics.rewrite(self.rows)
        self._write_run_info()
        dx, du = self.task.layout.dim, len(CYLINDER_NAMES)
        return initial or TrajectoryLearner(self.config, self.task.cost, self.task.horizon, dx, du)

    def _write_run_info(self) -> None:
        info = {"task": self.task.name, "variant": self.task.variant, "horizon": self.task.horizon,
                "layout": self.task.layout.name, "iterations": self.settings.iterations,
                "samples": self.settings.samples, "seed": self.settings.seed, "sim_params": self.task.sim.ros_parameters(changed_only=True),
                "heading_spread_deg": self.settings.heading_spread_deg}
        atomic_write_json(self.out / "run.json", info)

    def requests(self, iteration: int) -> list[EpisodeRequest]:
        """The N episodes of `iteration`: distinct noise and initial-state seeds."""
        noise = self.learner.initial_state_noise()
        episode_seeds = [seeds.learning_episode(self.settings.seed, iteration, self.settings.samples, j)
                         for j in range(self.settings.samples)]
        return [EpisodeRequest(noise_seed=s, init_seed=s, init_noise_fraction=noise,
                               heading_rad=self.episode_heading(s), noise_sigma=self.settings.noise_sigma)
                for s in episode_seeds]

    def episode_heading(self, episode_seed: int) -> float | None:
        """The tube heading of one episode, rad: None (the task's own) without a spread."""
        spread = math.radians(self.settings.heading_spread_deg)
        if spread == 0:
            return None
        center = self.task.sim.heading_rad
        return center + float(seeds.stream(episode_seed, seeds.HEADING_STREAM).uniform(-spread, spread))

    def policy(self) -> LinearGaussianPolicy:
        return close_valves(self.learner.policy(), self.task.closed_valves)

    def run(self) -> list[dict]:
        """Iterate until `settings.iterations` are done; returns all metrics rows."""
        while self.learner.iteration < self.settings.iterations:
            self.step()
        self.save_policy()
        return self.rows

    def step(self) -> dict:
        """One iteration: sample, update, record."""
        start = time.monotonic()
        it = self.learner.iteration
        results = self.source.collect(self.policy(), self.requests(it))
        samples = [r for r in results if not isinstance(r, Exception)]
        failures = [str(r) for r in results if isinstance(r, Exception)]
        if not samples:
            raise RunError(f"iteration {it}: every episode failed: {failures}")
        _, report = self.learner.update(samples)
        if not report.updated:
            raise RunError(f"iteration {it}: only {report.n_samples} usable samples "
                           f"(excluded {list(report.excluded)}, failed {failures})")
        states = np.stack([s.states for s in samples])
        row = {**report.to_dict(), "failed_episodes": failures, **self.task.figures(states),
               "wall_s": time.monotonic() - start}
        row.update({f"time_{k}": v for k, v in row.pop("timings").items()})
        self.rows.append(row)
        # The checkpoint carries the metrics too: whatever moment a kill comes, the
        # checkpoint and metrics.jsonl describe the same finished iterations after resume.
        atomic_save_npz(self.checkpoint_path, {**self.learner.state_dict(),
                                               ROWS_KEY: np.array([json.dumps(r) for r in self.rows])})
        self.metrics.append(row)
        plot_learning_curve(self.rows, self.out / "learning_curve.png", self.task.title, self.task.figure_key)
        self.save_policy()
        self.on_iteration(row)
        return row

    def save_policy(self) -> Path:
        return save_policy(self.out / "policy.npz", self.policy())
