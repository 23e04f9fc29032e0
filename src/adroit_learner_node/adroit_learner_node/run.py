"""A learning run: Algorithm 1 over iterations, with metrics, checkpoints, resume and outputs.

`LearningRun.run()` repeats: sample the current policy N times through a
`SampleSource` (seeds fixed by the run seed, iteration and sample index), update
it with `TrajectoryLearner`, append the iteration's metrics, checkpoint
atomically, redraw the learning curve. A run directory holds:

    metrics.jsonl      one JSON object per iteration
    checkpoint.npz     the learner's state after the last finished iteration
    learning_curve.png
    policy.npz         the returned policy: the best sampled iterate so far (`returned_iterate`;
                       loadable by the controller and `adroit evaluate`)
    run.json           what was run: the run's identity (`run_identity`) and its iterations

`resume=True` continues from ``checkpoint.npz``, which also holds the metrics
rows (``metrics.jsonl`` is rewritten from it), so a run killed at any moment
loses at most the iteration in progress. A resume is refused (`RunMismatch`,
naming each difference) unless the run asked for has the directory's identity:
task, variant, layout, horizon, cost, closed valves, sim, seed, samples, noise,
heading spread, the demonstration start (`demo_init`), and the learner
configuration (by digest); `check_run_dir` makes that check, and the one for a
used directory without resume, before anything in the directory is written.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adroit_msgs_py.layout import CYLINDER_NAMES
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_learner_node.algorithm.config import LearnerConfig, load_config
from adroit_learner_node.algorithm.iteration import TrajectoryLearner
from adroit_learner_node import seeds
from adroit_learner_node.outputs import MetricsLog, atomic_save_npz, atomic_write_json, load_npz, plot_learning_curve
from adroit_learner_node.sample_source import EpisodeRequest, SampleSource
from adroit_learner_node.tasks import TaskSpec, pickup, task_config
from adroit_policy_node.policy_files import save_policy

RETURNED_PREFIX = "returned_policy."
"""Checkpoint entries holding the returned iterate's policy, one per `LinearGaussianPolicy` field."""
ROWS_KEY = "run_metrics_rows"
"""Checkpoint entry holding the metrics rows (JSON strings) of the finished iterations."""
IDENTITY_KEY = "run_identity"
"""Checkpoint entry holding the run's identity (a JSON string), for a directory without run.json."""
RUN_INFO = "run.json"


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
        demo_init: how a run that learns from a demonstration builds its first controller
            (`pickup.DEMO_INITS`): "teleop", the teleop law that made the demonstration, or
            "commands", its commands with small noise (the paper's initialization).
    """

    iterations: int
    samples: int
    seed: int
    out_dir: Path
    resume: bool = False
    noise_sigma: float = 2.0
    heading_spread_deg: float = 0.0
    demo_init: str = "teleop"

    def __post_init__(self) -> None:
        # Each message starts with the field's name: `adroit learn` turns it into its option's.
        if self.demo_init not in pickup.DEMO_INITS:
            raise ValueError(f"demo_init: expected one of {', '.join(pickup.DEMO_INITS)}, got {self.demo_init!r}")
        if not (math.isfinite(self.heading_spread_deg) and 0 <= self.heading_spread_deg <= 90):
            raise ValueError(f"heading_spread_deg: expected a value in [0, 90], got {self.heading_spread_deg}")
        for name in ("iterations", "samples"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if not 0 <= self.seed < 200_000:
            raise ValueError(f"seed: expected 0 <= seed < 200000, got {self.seed}")


def returned_iterate(rows: list[dict]) -> tuple[int, str]:
    """Which sampled iterate a run returns after `rows`, and why.

    Iterate i is the controller that collected iteration i's samples; its row holds their
    ``cost_mean``, ``cost_std`` and ``n_samples``, and the ``initial_state_noise`` they started
    with. Only the iterates sampled like the last one compare (delayed robustification raises
    the noise, and with it the costs). Among them the lowest mean cost is the best; the returned
    iterate is the latest whose mean is within one standard error of the best's: a later
    iterate that the samples cannot tell from the best is preferred, and no iterate worse than
    the best by more than that noise is ever returned. The final update, never sampled, is not
    a candidate (the checkpoint keeps it for a resume).
    """
    if not rows:
        raise ValueError("returned_iterate: no iterations yet")
    noise = rows[-1].get("initial_state_noise", 0.0)
    candidates = [i for i, r in enumerate(rows) if r.get("initial_state_noise", 0.0) == noise]
    best = min(candidates, key=lambda i: (rows[i]["cost_mean"], -i))
    b = rows[best]
    noise_of_best = b["cost_std"] / math.sqrt(max(b["n_samples"], 1))
    returned = max(i for i in candidates if rows[i]["cost_mean"] <= b["cost_mean"] + noise_of_best)
    among = f"iterations {candidates[0]}-{candidates[-1]}" if len(candidates) > 1 else f"iteration {candidates[0]}"
    if returned == best:
        why = f"lowest mean sample cost of {among} ({b['cost_mean']:.6g})"
    else:
        why = (f"latest within one standard error ({noise_of_best:.3g}) of the lowest mean sample cost of "
               f"{among} ({b['cost_mean']:.6g} at iteration {best}): {rows[returned]['cost_mean']:.6g}")
    return returned, why


class RunError(RuntimeError):
    """The run cannot go on; the message says why."""


class RunMismatch(ValueError):
    """A run directory holds another run than the one asked for; the message names each difference."""


IDENTITY_LABELS = {
    "task": "task", "variant": "variant", "layout": "state layout", "horizon": "horizon",
    "cost_digest": "task cost (e.g. another --target or demonstration)", "closed_valves": "closed valves",
    "sim_params": "sim settings", "seed": "seed", "samples": "samples", "noise_sigma": "noise smoothing",
    "heading_spread_deg": "heading spread (deg)", "config_digest": "learner configuration",
    "demo_init": "first controller from the demonstration (--init)",
}
"""The entries of a run's identity (`run_identity`), in order, with the words a refusal uses for them."""


def _canonical(value: object) -> object:
    """`value` as plain JSON data: dataclasses by field, arrays by dtype, shape and content digest."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {"type": type(value).__name__,
                **{f.name: _canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        return {"dtype": array.dtype.str, "shape": list(array.shape),
                "sha256": hashlib.sha256(array.tobytes()).hexdigest()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, slice):
        return [value.start, value.stop, value.step]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    # A function or other object: its type only, as its repr may hold an address that differs per process.
    return type(value).__qualname__


def digest(value: object) -> str:
    """A short content digest of `value` (a configuration, a cost), equal across processes."""
    text = json.dumps(_canonical(value), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_identity(task: TaskSpec, settings: RunSettings, config: LearnerConfig) -> dict:
    """What a run directory's checkpoint belongs to (keys of `IDENTITY_LABELS`), as JSON data:
    a resume with anything else would mix two runs' samples in one learner."""
    identity = {
        "task": task.name, "variant": task.variant, "layout": task.layout.name, "horizon": int(task.horizon),
        "cost_digest": digest(task.cost), "closed_valves": list(task.closed_valves),
        "sim_params": task.sim.ros_parameters(changed_only=True), "seed": int(settings.seed),
        "samples": int(settings.samples), "noise_sigma": float(settings.noise_sigma),
        "heading_spread_deg": float(settings.heading_spread_deg), "config_digest": digest(config),
        "demo_init": settings.demo_init,
    }
    return json.loads(json.dumps(_canonical(identity)))


def stored_identity(out: Path) -> dict | None:
    """The identity recorded in run directory `out` (run.json, else the checkpoint), or None.

    A run.json written before the identity had all its entries holds only some: those are compared."""
    info_path, checkpoint = Path(out) / RUN_INFO, Path(out) / "checkpoint.npz"
    if info_path.is_file():
        try:
            info = json.loads(info_path.read_text())
        except ValueError as exc:
            raise RunMismatch(f"{info_path}: not JSON ({exc}); cannot check the run it holds") from exc
        return {**{k: info[k] for k in IDENTITY_LABELS if k in info}, **({"config": info["config"]}
                                                                          if "config" in info else {})}
    if checkpoint.is_file():
        try:
            with np.load(checkpoint, allow_pickle=False) as data:  # reads this one entry only
                return json.loads(str(data[IDENTITY_KEY])) if IDENTITY_KEY in data.files else None
        except (OSError, ValueError, EOFError) as exc:
            raise RunMismatch(f"{checkpoint}: not a readable checkpoint ({exc})") from exc
    return None


def _flat(values: object, prefix: str = "") -> dict[str, object]:
    if not isinstance(values, dict):
        return {prefix: values}
    return {k: v for key, sub in values.items() for k, v in _flat(sub, f"{prefix}{key}.").items()}


def _config_difference(stored: dict | None, config: LearnerConfig) -> str:
    """The configuration fields that differ, e.g. ``traj_opt.kl_step 0.2 there, 0.5 asked``."""
    if not isinstance(stored, dict):
        return "differs from the one the run was started with"
    there, asked = _flat(stored), _flat(json.loads(json.dumps(_canonical(dataclasses.asdict(config)))))
    fields = sorted(k for k in there.keys() | asked.keys() if there.get(k) != asked.get(k))
    if not fields:
        return "differs from the one the run was started with"
    return "; ".join(f"{k.rstrip('.')} {there.get(k)!r} there, {asked.get(k)!r} asked" for k in fields)


def check_run_dir(out: Path, identity: dict, resume: bool, config: LearnerConfig | None = None) -> None:
    """Refuse to use run directory `out` for the run `identity` (`run_identity`) before anything in
    it is written: without `resume`, one that holds a run (FileExistsError); with it, one that holds
    another run (`RunMismatch`, naming each difference). `config` names the configuration's fields."""
    out = Path(out)
    if not resume:
        if MetricsLog(out / "metrics.jsonl").read():
            raise FileExistsError(f"{out} already holds a run; pass --resume or choose another --out")
        return
    stored = stored_identity(out)
    if stored is None:
        return
    differences = []
    for key, label in IDENTITY_LABELS.items():
        if key in stored and stored[key] != identity.get(key):
            if key == "config_digest":
                text = _config_difference(stored.get("config"), config) if config else "differs"
            elif key == "cost_digest":
                text = "differs"
            else:
                text = f"{stored[key]!r} there, {identity.get(key)!r} asked"
            differences.append(f"{label}: {text}")
    if differences:
        raise RunMismatch(f"--resume: {out} holds another run ({stored.get('task')} {stored.get('variant')}): "
                          + "; ".join(differences) + ". Nothing in it was changed; resume with the run's own "
                          "settings or choose another --out")


def learner_config(task: TaskSpec, path: str | Path | None = None) -> LearnerConfig:
    """The learner configuration of a run of `task`: the YAML at `path` if given, else the task's
    own (`task_config`; the pickup's with its demonstration variance)."""
    if path:
        return load_config(path)
    config = task_config(task.name)
    return pickup.learner_config(config) if task.name == "pickup" else config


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
        # Checked before anything is written: a refused run leaves the directory as it was.
        self.identity = run_identity(self.task, self.settings, self.config)
        check_run_dir(self.out, self.identity, self.settings.resume, self.config)
        self.out.mkdir(parents=True, exist_ok=True)
        if self.settings.resume and self.checkpoint_path.exists():
            state = load_npz(self.checkpoint_path)
            learner = TrajectoryLearner.from_state_dict(state, self.config, self.task.cost)
            self.rows = [json.loads(str(r)) for r in state.get(ROWS_KEY, [])]
            self.returned = _policy_from_entries(state)
            self.metrics.rewrite(self.rows)
            self._write_run_info()  # the same identity; the iterations asked now
            return learner
        self.rows = []
        self.returned = None
        self.metrics.rewrite(self.rows)
        self._write_run_info()
        dx, du = self.task.layout.dim, len(CYLINDER_NAMES)
        return initial or TrajectoryLearner(self.config, self.task.cost, self.task.horizon, dx, du)

    def _write_run_info(self) -> None:
        info = {**self.identity, "iterations": self.settings.iterations,
                "config": json.loads(json.dumps(_canonical(dataclasses.asdict(self.config))))}
        atomic_write_json(self.out / RUN_INFO, info)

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
        sampled, requests = self.policy(), self.requests(it)
        results = self.source.collect(sampled, requests)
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
               "initial_state_noise": requests[0].init_noise_fraction, "wall_s": time.monotonic() - start}
        row.update({f"time_{k}": v for k, v in row.pop("timings").items()})
        row["returned_iteration"], row["returned_why"] = returned_iterate([*self.rows, row])
        if self.returned is None and row["returned_iteration"] != it:  # a checkpoint that kept no returned policy
            row["returned_iteration"], row["returned_why"] = it, "the first iterate this run kept"
        if row["returned_iteration"] == it:
            self.returned = sampled
        self.rows.append(row)
        # The checkpoint carries the metrics too: whatever moment a kill comes, the
        # checkpoint and metrics.jsonl describe the same finished iterations after resume.
        atomic_save_npz(self.checkpoint_path, {**self.learner.state_dict(), **_policy_entries(self.returned),
                                               ROWS_KEY: np.array([json.dumps(r) for r in self.rows]),
                                               IDENTITY_KEY: np.array(json.dumps(self.identity))})
        self.metrics.append(row)
        plot_learning_curve(self.rows, self.out / "learning_curve.png", self.task.title, self.task.figure_key)
        self.save_policy()
        self.on_iteration(row)
        return row

    def save_policy(self) -> Path:
        """policy.npz: the returned iterate (`returned_iterate`); before any iteration, the first controller."""
        return save_policy(self.out / "policy.npz", self.returned if self.returned is not None else self.policy())


def _policy_entries(policy: LinearGaussianPolicy | None) -> dict[str, np.ndarray]:
    """`policy` as checkpoint entries (`RETURNED_PREFIX`); none for None."""
    if policy is None:
        return {}
    return {RETURNED_PREFIX + f.name: np.asarray(getattr(policy, f.name)) for f in dataclasses.fields(policy)
            if getattr(policy, f.name) is not None}


def _policy_from_entries(state: dict) -> LinearGaussianPolicy | None:
    """The policy `_policy_entries` stored in a checkpoint, or None (a checkpoint without one)."""
    entries = {k[len(RETURNED_PREFIX):]: v for k, v in state.items() if k.startswith(RETURNED_PREFIX)}
    if not entries:
        return None
    scalars = {"dt": float, "version": int}
    return LinearGaussianPolicy(**{k: scalars[k](v) if k in scalars else np.asarray(v) for k, v in entries.items()})
