"""``adroit generalize``: the paper's section 8 as one resumable study.

    adroit generalize --out DIR [--conditions 10] [--span-deg 180] [--iterations 10] [--trials 100]
                      [--workers W] [--resume] [--seed S] [--nn-samples 50] [--max-epochs 60]

Conditions: `conditions` tube headings evenly spanning `span_deg` (cell
centres: -span/2 + span (i + 1/2) / n, so for 10 over 180 deg: -81, -63, ..., 81;
a tube has no front, so -90 and 90 deg are the same tube). Stages, each writing
its artefacts atomically and skipped when they exist (``--resume``):

1. demos: the scripted operator's demonstration per condition (``conditions/cNN/demo.npz``,
   and its open-loop replay ``replay.npz``);
2. locals: a local policy per condition learned from its demonstration
   (pickup task, variant demo; with `learn_cell` from episodes spread over the condition's
   cell; `LearningRun` checkpoints every iteration in ``conditions/cNN/run``, ``local.npz``
   when finished), and the controller its learning starts from, the demonstration's
   teleop law (``start.npz``);
3. samples: `nn_samples` episodes of each local policy (with `nn_data_cell` from headings
   over its cell), with its exploration noise times `nn_noise_scale` (``conditions/cNN/samples.npz``);
4. networks: the four networks of `NETWORKS` distilled from them (`distill`), each the
   ensemble of `nn_ensemble` trainings (``networks/<name>_seedJ.npz``, merged into ``policies/<name>.npz``);
5. evaluations (``evals/<name>/<label>.jsonl``): see `Study.evaluations`;
6. figures, tables, ``report.md`` and ``summary.json`` (always rewritten).

Independent work (conditions, networks, trials) runs in a pool of `workers`
processes; one tqdm bar shows the whole study (stage, condition, iteration,
time left).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_msgs_py.policy_payloads import SELECTOR_FULL_STATE, SELECTOR_PROPRIO, SELECTOR_PROPRIO_TOUCH, with_time
from adroit_learner_node.algorithm.config import OVER_BUDGET, TrajOptConfig
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.generalize.figures import rate


@dataclass(frozen=True)
class NetworkSpec:
    """One network of the study: name, inputs, size, and the paper's figure and number."""

    name: str
    selector: str
    hidden_layers: int
    width: int
    paper_figure: str
    paper_success: float | None
    paper_note: str


NETWORKS: tuple[NetworkSpec, ...] = (
    NetworkSpec("nn_full", SELECTOR_FULL_STATE, 6, 150, "17", None,
                "below nearest neighbour (no number given)"),
    NetworkSpec("nn_blind_touch", SELECTOR_PROPRIO_TOUCH, 6, 150, "18", 0.74, "74 %"),
    NetworkSpec("nn_small", SELECTOR_PROPRIO_TOUCH, 4, 80, "19", None, "clearly below the 6x150 network"),
    NetworkSpec("nn_proprio", SELECTOR_PROPRIO, 6, 150, "20", None, "nearly the same as with touch (~74 %)"),
)
PAPER_NEAREST = 0.908
"""Paper figure 15: nearest-neighbour success on random rod orientations."""


NETWORK_SAMPLES = ("successful", "all")
"""Which episodes of the local policies the networks learn from (`StudySettings.network_samples`)."""


@dataclass(frozen=True)
class StudySettings:
    """Everything the study's results depend on (`workers`, `resume` and `videos` excepted).

    Attributes:
        out: the study directory.
        conditions, span_deg: tube headings (see the module docstring).
        iterations, samples: of each local policy's learning run (paper: 10 iterations, N = 5).
        kl_step: the local policies' KL budget per time step (the learner's trust region,
            epsilon = kl_step * T before step adaptation). 0.1, a fifth of the learner's
            general default: from the teleop law the first step at 0.5 raised the cost of
            most conditions and lost successes (docs/generalize.md).
        over_budget: the local policies' `TrajOptConfig.over_budget`: "keep" (default) keeps the
            previous controller when the dual search ends over the KL budget; "nearest" takes the
            controller nearest it (docs/learner_algorithm.md).
        trials: per evaluation cell (neighbourhood, whole range, random orientations).
        cv_trials: per cross-validation cell at a named condition (default trials // 5, >= 2).
        nn_samples: episodes of each local policy in the networks' training data (paper: 50).
        nn_noise_scale: multiplier of the local policies' exploration noise (std) in those
            episodes. The networks learn the mean action at the visited states, so wider
            noise shows them the local policies' corrections further from their trajectories
            (noise injection against behaviour cloning's compounding error); 1 = the
            policies' own noise. Measured on the default study: docs/generalize.md.
        nn_augment, nn_augment_scale: gain augmentation of the networks' data (ours, not
            the paper's; `distill.augment_dataset`): perturbed copies of every step, within
            `nn_augment_scale` times the local policy's spread, labelled by its controller;
            0 copies = the paper's plain regression.
        nn_seeds, nn_select_trials: each network is trained with `nn_seeds` seeds, and the one
            that succeeds most often in `nn_select_trials` closed-loop trials on headings of its
            own (not the evaluations') is kept; 1 = a single training, no selection.
        nn_ensemble: each network is the mean of this many trainings (seeds as `nn_seeds`
            uses them), merged into one wider MLP (`distill.ensemble`; ours, the paper trains
            one); 1 = a single training. Not together with `nn_seeds` > 1.
        nn_time: the networks also take the episode's control step t (the `+time` selectors;
            ours, the paper's networks are time-invariant). The local controllers they imitate
            are time-varying, and all conditions start from the same hand pose, so before
            contact a time-invariant network cannot tell when the operator's strategies curl,
            turn or lift. Measured on the default study: docs/generalize.md.
        learn_cell: each local policy learns from episodes spread over its whole cell: headings
            uniform within +- half a cell of its condition and `init_noise`, from the first
            iteration (ours; False = every learning episode at the condition's heading without
            noise, which is how the paper's section 7 learns one policy). The nearest-neighbour
            policy deploys a local policy over its whole cell, and learning at one heading lost
            the start's success elsewhere in it (docs/generalize.md).
        nn_data_cell: the networks' data episodes of each local policy start at headings uniform
            within +- half a cell of its condition (ours; False = all at the condition's heading).
            The networks then see every heading, each labelled by the local policy that nearest
            neighbour deploys there, and not only the ten conditions' (docs/generalize.md).
        horizon: episode length T, steps of 50 ms (default: the demonstration's, 120).
        init_noise: initial-state noise of every trial, fraction of each variable's range.
        caveat_noise: the randomised initial state of the caveat study (hand joints and
            pressures +- this fraction of their ranges; the sim also moves the tube by it).
        networks: the networks to distil; max_epochs bounds their training.
        network_samples: "all" (default, as the paper: every episode of every local
            policy) or "successful": only the episodes that pick the tube up (the
            success rule), since a failing episode teaches a network to fail (the
            paper trained its full-state network on 7 of its 10 conditions). If fewer
            than two succeed, every episode is used. Measured on the default study:
            no clear difference (docs/generalize.md).
        seed: study seed (0 <= seed < 1000).
        videos: rollout videos in the report: nearest neighbour and the blind network on the same
            random-orientation trials, those nearest this many of the named conditions (0 = none;
            they change no result, so they are not part of the study's identity).
        workers: processes; resume: continue in an existing `out`.
    """

    out: Path
    conditions: int = 10
    span_deg: float = 180.0
    iterations: int = 10
    samples: int = 5
    kl_step: float = 0.1
    over_budget: str = TrajOptConfig.over_budget
    trials: int = 100
    cv_trials: int | None = None
    nn_samples: int = 50
    nn_noise_scale: float = 1.0
    nn_augment: int = 4
    nn_augment_scale: float = 1.0
    nn_seeds: int = 1
    nn_select_trials: int = 30
    nn_ensemble: int = 3
    nn_time: bool = True
    learn_cell: bool = True
    nn_data_cell: bool = True
    horizon: int | None = None
    init_noise: float = 0.01
    caveat_noise: float = 0.05
    networks: tuple[NetworkSpec, ...] = NETWORKS
    max_epochs: int = 60
    network_samples: str = "all"
    seed: int = 0
    videos: int = field(default=4, compare=False)
    workers: int = field(default_factory=tr.default_workers, compare=False)
    resume: bool = field(default=False, compare=False)

    def __post_init__(self) -> None:
        if not 1 <= self.conditions <= 100:
            raise ValueError(f"--conditions: expected 1..100, got {self.conditions}")
        if not (math.isfinite(self.span_deg) and 0 < self.span_deg <= 180):
            raise ValueError(f"--span-deg: expected a value in (0, 180], got {self.span_deg}")
        for name in ("iterations", "samples", "trials", "nn_samples", "max_epochs", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')}: expected >= 1, got {getattr(self, name)}")
        if not 0 <= self.seed < 1000:
            raise ValueError(f"--seed: expected 0..999, got {self.seed}")
        if not 0 <= self.videos <= 4:
            raise ValueError(f"--videos: expected 0..4 (one per named condition), got {self.videos}")
        if self.horizon is not None and self.horizon < 1:
            raise ValueError(f"--horizon: expected >= 1 steps, got {self.horizon}")
        if self.network_samples not in NETWORK_SAMPLES:
            raise ValueError(f"--network-samples: expected one of {NETWORK_SAMPLES}, got {self.network_samples!r}")
        if not (math.isfinite(self.nn_noise_scale) and self.nn_noise_scale >= 0):
            raise ValueError(f"--nn-noise-scale: expected a finite value >= 0, got {self.nn_noise_scale}")
        if not (0 <= self.nn_augment <= 100 and math.isfinite(self.nn_augment_scale) and self.nn_augment_scale >= 0):
            raise ValueError(f"--nn-augment in 0..100 and a finite --nn-augment-scale >= 0 expected, got "
                             f"{self.nn_augment}, {self.nn_augment_scale}")
        if self.over_budget not in OVER_BUDGET:
            raise ValueError(f"--over-budget: expected one of {list(OVER_BUDGET)}, got {self.over_budget!r}")
        if not (math.isfinite(self.kl_step) and self.kl_step > 0):
            raise ValueError(f"--kl-step: expected a finite value > 0, got {self.kl_step}")
        if not (1 <= self.nn_seeds <= 10 and self.nn_select_trials >= 1):
            raise ValueError(f"--nn-seeds in 1..10 and --nn-select-trials >= 1 expected, got "
                             f"{self.nn_seeds}, {self.nn_select_trials}")
        if not 1 <= self.nn_ensemble <= 10:
            raise ValueError(f"--nn-ensemble: expected 1..10, got {self.nn_ensemble}")
        if self.nn_ensemble > 1 and self.nn_seeds > 1:
            raise ValueError("--nn-ensemble and --nn-seeds: choose one (an ensemble keeps every training, "
                             "selection keeps one); set the other to 1")
        if self.conditions * self.nn_samples < 2:
            raise ValueError("the validation split needs at least two training trajectories")

    @property
    def trainings(self) -> int:
        """Trainings per network: the selection's candidates or the ensemble's members."""
        return max(self.nn_seeds, self.nn_ensemble)

    @property
    def cell_trials(self) -> int:
        return self.cv_trials or max(2, self.trials // 5)

    def identity(self) -> dict:
        """The settings that the artefacts depend on, as JSON, and the operator's strategies' digest."""
        # `out` and the fields that take no part in comparing two settings (workers, resume, videos)
        ignored = {"out"} | {f.name for f in fields(self) if not f.compare}
        d = {k: v for k, v in asdict(self).items() if k not in ignored}
        d["networks"] = [asdict(n) for n in self.networks]
        d["operator"] = operator_digest()
        return d


def operator_digest() -> str:
    """A digest of the scripted operator's strategies and demonstration length: every
    demonstration, and so everything after it, depends on them, and ``--resume`` must not mix
    the artefacts of two operators."""
    import hashlib

    from adroit_learner_node.demo import operator

    return hashlib.sha256(repr((operator.DEMO_DURATION_S, operator.STRATEGIES)).encode()).hexdigest()[:16]


def condition_angles(n: int, span_deg: float) -> list[float]:
    """(n,) headings, deg: centres of n equal cells over [-span/2, span/2]."""
    return [round(-span_deg / 2 + span_deg * (i + 0.5) / n, 6) for i in range(n)]


def named_conditions(n: int) -> list[int]:
    """Four conditions spread over the range (fewer if n < 4): the cross-validation's columns."""
    return sorted({int(round(v)) for v in np.linspace(0, n - 1, min(4, n))})


def uniform_angles(n: int, lo: float, hi: float, seed: tuple[int, ...]) -> list[float]:
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    return [float(a) for a in rng.uniform(lo, hi, n)]


def atomic_text(path: Path, text: str) -> Path:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def atomic_policy(path: Path, policy) -> Path:
    from adroit_policy_node.policy_files import save_policy

    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    save_policy(tmp, policy)
    os.replace(tmp, path)
    return path


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


# -- work done in the pool's processes ------------------------------------------------------------


def demo_job(job: tuple[float, str, str]) -> str:
    """Demonstrate at heading `yaw_deg`; write demo.npz and replay.npz (atomically)."""
    from adroit_learner_node.demo.operator import demonstrate
    from adroit_learner_node.demo.replay import replay_policy

    yaw_deg, demo_path, replay_path = job
    demo = demonstrate(math.radians(yaw_deg))
    atomic_policy(Path(replay_path), replay_policy(demo))
    tr.save_demo(Path(demo_path), demo)
    return demo_path


def _local_learning(job: dict):
    """(task, learner configuration, first learner) of a condition's local policy."""
    from adroit_learner_node import pickup
    from adroit_learner_node.tasks import make_task, task_config

    demo = tr.load_demo_npz(Path(job["demo"]))
    task = make_task("pickup", "demo", demo=demo, horizon=job["horizon"])
    config = pickup.learner_config(task_config("pickup"))
    config = replace(config, traj_opt=replace(config.traj_opt, kl_step=job["kl_step"],
                                              over_budget=job.get("over_budget", TrajOptConfig.over_budget)))
    if job.get("init_noise", 0.0) > 0:
        config = replace(config, init_policy=replace(config.init_policy, initial_state_noise=job["init_noise"],
                                                     robustify_from_iteration=0))
    return task, config, pickup.demo_learner(config, task, demo)


def learn_job(job: dict) -> str:
    """A local policy from a demonstration: `LearningRun` with resume, then local.npz."""
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.run import LearningRun, RunSettings
    from adroit_policy_node.policy_files import load_policy

    task, config, learner = _local_learning(job)
    source = InProcessSampleSource(task.sim_params, task.layout)
    settings = RunSettings(job["iterations"], job["samples"], job["seed"], Path(job["run"]), resume=True,
                           yaw_spread_deg=job.get("yaw_spread_deg", 0.0))
    try:
        LearningRun(task, source, settings, config, initial=learner).run()
    finally:
        source.close()
    atomic_policy(Path(job["local"]), load_policy(Path(job["run"]) / "policy.npz"))
    return job["local"]


def start_job(job: dict) -> str:
    """The controller a local policy's learning starts from (the teleop law), as start.npz."""
    atomic_policy(Path(job["start"]), _local_learning(job)[2].policy())
    return job["start"]


def train_job(job: dict) -> str:
    """Distil one network from the sample files; write its policy and training.json."""
    import threadpoolctl

    from adroit_learner_node.generalize.distill import distill
    from adroit_policy_node.policy_files import load_policy

    threadpoolctl.threadpool_limits(1)
    samples, policies = [], []
    for sample_file, local_file in job["data"]:
        local = load_policy(Path(local_file))
        for s in load_samples(Path(sample_file)):
            samples.append(s)
            policies.append(local)
    chosen = select_samples(samples, job.get("network_samples", "all"))
    policy, report = distill([samples[i] for i in chosen], [policies[i] for i in chosen], HAND_OBJECT, job["config"])
    record = {**report.to_dict(), "episodes_available": len(samples), "episodes_used": len(chosen),
              "network_samples": job.get("network_samples", "all")}
    atomic_text(Path(job["report"]), json.dumps(record, indent=1, default=str) + "\n")
    atomic_policy(Path(job["policy"]), policy)
    return job["policy"]


def choose_candidate(rates: list[float]) -> int:
    """Index of the highest selection success; ties go to the lowest index (the first seed)."""
    if not rates:
        raise ValueError("no candidate network to choose from")
    return int(np.argmax(rates))


def select_samples(samples: list, mode: str) -> list[int]:
    """Indices of the episodes the networks learn from (see `StudySettings.network_samples`)."""
    from adroit_learner_node import pickup

    if mode == "all":
        return list(range(len(samples)))
    ok = [i for i, s in enumerate(samples) if pickup.evaluate(s.states, HAND_OBJECT).success]
    # Two trajectories at least: the validation split holds one out.
    return ok if len(ok) >= 2 else list(range(len(samples)))


def load_samples(path: Path) -> list:
    """The `Sample`s of a samples.npz written by the samples stage."""
    from adroit_msgs_py.payloads import Sample
    from adroit_learner_node.outputs import load_npz
    from adroit_policy_node.episode import OBS_TACTILE

    a = load_npz(path)
    return [Sample(states=a["states"][i], actions=a["actions"][i], stamps=a["stamps"][i],
                   sample_id=f"{path.parent.name}-{i}", observations={OBS_TACTILE: a["tactile"][i]})
            for i in range(len(a["states"]))]


# -- the study ------------------------------------------------------------------------------------


CELL_POLICIES = {"fig12a_demo": "replay.npz", "fig12b_local": "local.npz", "fig12c_start": "start.npz"}
"""The policy file each evaluation group of a condition's own cell (figure 12) evaluates."""


@dataclass(frozen=True)
class Evaluation:
    """Trials of one policy, written to ``evals/<group>/<label>.jsonl``."""

    group: str
    label: str
    specs: tuple[tr.TrialSpec, ...]


class Progress:
    """One tqdm bar over the whole study, in work units (about one episode each).

    The weights are core-seconds per unit of work over those of an evaluation episode
    (about 0.36 s), measured on the default study: a learning iteration of 5 samples about
    3 s, one network training of the default size 130–220 s (early stopping decides; with 80,
    the bar's time left read more than two hours during the networks stage).
    """

    UNITS = {"demo": 2.0, "iteration": 8.0, "network": 600.0, "episode": 1.0}

    def __init__(self, total: float):
        from tqdm import tqdm

        self.bar = tqdm(total=round(total), unit="u", dynamic_ncols=True, smoothing=0.05,
                        bar_format="{desc} |{bar}| {percentage:3.0f}% [{elapsed}<{remaining}] {postfix}")

    def stage(self, name: str) -> None:
        self.bar.set_description_str(name)

    def advance(self, kind: str, count: float = 1.0, **post) -> None:
        self.bar.update(round(self.UNITS[kind] * count))
        if post:
            self.bar.set_postfix(post, refresh=False)

    def close(self) -> None:
        self.bar.close()


class Study:
    """The directory layout, the stages and the results of one study."""

    def __init__(self, settings: StudySettings):
        self.s = settings
        self.out = Path(settings.out)
        self.angles = condition_angles(settings.conditions, settings.span_deg)
        self.half_cell = settings.span_deg / (2 * settings.conditions)
        self.random_angles = uniform_angles(settings.trials, -settings.span_deg / 2, settings.span_deg / 2,
                                            (settings.seed, 1))
        self.timings: dict[str, float] = {}

    @property
    def horizon(self) -> int:
        """T of every episode: `StudySettings.horizon`, else the scripted demonstration's length."""
        from adroit_learner_node.demo.operator import ScriptedOperator

        return self.s.horizon or ScriptedOperator(0.0).steps

    # paths
    def cdir(self, i: int) -> Path:
        return self.out / "conditions" / f"c{i:02d}"

    def path(self, i: int, name: str) -> Path:
        return self.cdir(i) / name

    def net_policy(self, name: str) -> Path:
        return self.out / "policies" / f"{name}.npz"

    def net_report(self, name: str) -> Path:
        """The deployed network's training record (the report reads it)."""
        return self.out / "networks" / f"{name}.json"

    def eval_path(self, ev: Evaluation) -> Path:
        return self.out / "evals" / ev.group / f"{ev.label}.jsonl"

    # set-up
    def prepare(self) -> None:
        if self.out.exists() and not self.out.is_dir():
            raise NotADirectoryError(f"--out {self.out}: exists and is not a directory")
        info = self.out / "study.json"
        if info.exists():
            if not self.s.resume:
                raise FileExistsError(f"{self.out} already holds a study; pass --resume or choose another --out")
            before, now = json.loads(info.read_text()), self.s.identity()
            if before != now:
                differ = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
                raise ValueError(f"{info}: the study there was run with other settings ({', '.join(differ)}); "
                                 "choose another --out")
        for d in ["policies", "evals", "figures", "tables", "networks"]:
            (self.out / d).mkdir(parents=True, exist_ok=True)
        for i in range(self.s.conditions):
            self.cdir(i).mkdir(parents=True, exist_ok=True)
        atomic_text(info, json.dumps(self.s.identity(), indent=1) + "\n")

    def run(self) -> dict:
        """Every stage, then the report; returns summary.json's content."""
        self.prepare()
        progress = Progress(self.total_units())
        try:
            with tr.TrialPool(self.s.workers) as pool:
                for name, stage in (("1/6 demonstrations", self.demos), ("2/6 local policies", self.local_policies),
                                    ("3/6 network data", self.network_data), ("4/6 networks", self.networks),
                                    ("5/6 evaluations", self.evaluate_all)):
                    progress.stage(name)
                    start = time.monotonic()
                    stage(pool, progress)
                    self.record_time(name, time.monotonic() - start)
            progress.stage("6/6 report")
            from adroit_learner_node.generalize.report import write_report

            summary = write_report(self)
        finally:
            progress.close()
        return summary

    def record_time(self, stage: str, seconds: float) -> None:
        """Add `seconds` to the stage's wall time, summed over every invocation (``timings.json``)."""
        path = self.out / "timings.json"
        self.timings = json.loads(path.read_text()) if path.exists() else {}
        self.timings[stage] = round(self.timings.get(stage, 0.0) + seconds, 1)
        atomic_text(path, json.dumps(self.timings) + "\n")

    def total_units(self) -> float:
        s, u = self.s, Progress.UNITS
        n_eval = s.conditions * s.trials * 4 + s.trials * (3 + 2 * len(s.networks))
        n_eval += (s.conditions + 2) * len(named_conditions(s.conditions)) * s.cell_trials
        if s.nn_seeds > 1:
            n_eval += len(s.networks) * s.nn_seeds * s.nn_select_trials
        return (s.conditions * (u["demo"] + u["iteration"] * s.iterations + s.nn_samples)
                + u["network"] * len(s.networks) * s.trainings + n_eval)

    # stages
    def demos(self, pool: tr.TrialPool, progress: Progress) -> None:
        jobs = [(a, str(self.path(i, "demo.npz")), str(self.path(i, "replay.npz"))) for i, a in enumerate(self.angles)]
        pending = [j for j in jobs if not (Path(j[1]).exists() and Path(j[2]).exists())]
        progress.advance("demo", len(jobs) - len(pending))
        pool.map(demo_job, pending, lambda: progress.advance("demo"))

    def learning_jobs(self) -> list[dict]:
        """The jobs of the local policies' learning (`learn_job`), one per condition."""
        return [dict(demo=str(self.path(i, "demo.npz")), run=str(self.path(i, "run")),
                     local=str(self.path(i, "local.npz")), start=str(self.path(i, "start.npz")),
                     iterations=self.s.iterations, samples=self.s.samples, horizon=self.s.horizon,
                     kl_step=self.s.kl_step, over_budget=self.s.over_budget, seed=self.s.seed * 100 + i,
                     yaw_spread_deg=self.half_cell if self.s.learn_cell else 0.0,
                     init_noise=self.s.init_noise if self.s.learn_cell else 0.0) for i in range(self.s.conditions)]

    def local_policies(self, pool: tr.TrialPool, progress: Progress) -> None:
        jobs = self.learning_jobs()
        for job in jobs:  # no simulation: the teleop law is written down from the demonstration
            if not Path(job["start"]).exists():
                start_job(job)
        pending = {i: j for i, j in enumerate(jobs) if not Path(j["local"]).exists()}
        progress.advance("iteration", (len(jobs) - len(pending)) * self.s.iterations)
        if pool.executor is None:
            for i, job in pending.items():
                learn_job(job)
                progress.advance("iteration", self.s.iterations, condition=i)
            return
        futures = {pool.executor.submit(learn_job, j): i for i, j in pending.items()}
        seen = {i: 0 for i in pending}
        while futures:
            done, _ = wait(futures, timeout=2.0, return_when=FIRST_COMPLETED)
            for i in seen:
                n = self._iterations_done(i)
                if n > seen[i]:
                    progress.advance("iteration", n - seen[i], condition=i, iteration=n)
                    seen[i] = n
            for f in done:
                f.result()
                futures.pop(f)

    def _iterations_done(self, i: int) -> int:
        path = self.path(i, "run") / "metrics.jsonl"
        return min(self.s.iterations, len(path.read_text().splitlines())) if path.exists() else 0

    def network_data(self, pool: tr.TrialPool, progress: Progress) -> None:
        for i, yaw in enumerate(self.angles):
            target = self.path(i, "samples.npz")
            if target.exists():
                progress.advance("episode", self.s.nn_samples)
                continue
            specs = [tr.TrialSpec(str(self.path(i, "local.npz")), a, self.sample_seed(i, k), self.s.init_noise,
                                  noise_scale=self.s.nn_noise_scale) for k, a in enumerate(self.data_angles(i))]
            arrays = pool.map(tr.run_sample, specs, lambda: progress.advance("episode", condition=i))
            from adroit_learner_node.outputs import atomic_save_npz

            atomic_save_npz(target, {k: np.stack([a[k] for a in arrays]) for k in arrays[0]})

    def data_angles(self, i: int) -> list[float]:
        """The headings of condition i's episodes in the networks' data (`StudySettings.nn_data_cell`)."""
        if not self.s.nn_data_cell:
            return [self.angles[i]] * self.s.nn_samples
        return self.cell_angles(i, self.s.nn_samples, 5)

    def sample_seed(self, i: int, k: int) -> int:
        return tr.TRIAL_SEED_BASE + self.s.seed * 1_000_000 + 900_000 + i * 1000 + k

    def distill_config(self, net: NetworkSpec, j: int = 0):
        """The `DistillConfig` of one network's j-th training (torch is imported only here and in the workers)."""
        from adroit_learner_node.generalize.distill import DistillConfig

        return DistillConfig(self.selector(net), net.hidden_layers, net.width, max_epochs=self.s.max_epochs,
                             seed=self.s.seed + 1000 * j, augment=self.s.nn_augment,
                             augment_scale=self.s.nn_augment_scale)

    def selector(self, net: NetworkSpec) -> str:
        """The inputs of `net` in this study: its selector, followed by the control step with `nn_time`."""
        return with_time(net.selector) if self.s.nn_time else net.selector

    def candidate(self, name: str, j: int) -> tuple[Path, Path]:
        """(policy, training report) of a network's j-th training; with one training, the network's own files."""
        if self.s.trainings == 1:
            return self.net_policy(name), self.net_report(name)
        return self.out / "networks" / f"{name}_seed{j}.npz", self.out / "networks" / f"{name}_seed{j}.json"

    def selection_evaluations(self) -> list[Evaluation]:
        """Closed-loop trials of every candidate network on the selection headings."""
        angles = uniform_angles(self.s.nn_select_trials, -self.s.span_deg / 2, self.s.span_deg / 2,
                                (self.s.seed, 3))
        return [Evaluation("selection", f"{n.name}_seed{j}", self.specs(self.candidate(n.name, j)[0], angles,
                                                                         self.seed0(300), self.s.init_noise, None))
                for n in self.s.networks for j in range(self.s.nn_seeds)]

    def select_networks(self, pool: tr.TrialPool, progress: Progress) -> None:
        """Keep each network's most successful training (ties: the lowest seed) as policies/<name>.npz."""
        self.run_evaluations(self.selection_evaluations(), pool, progress)
        for n in self.s.networks:
            rates = [rate(self.results("selection", f"{n.name}_seed{j}")) for j in range(self.s.nn_seeds)]
            best = choose_candidate(rates)
            policy, report = self.candidate(n.name, best)
            record = {**json.loads(report.read_text()), "selection_success": rates, "selected": best,
                      "selection_trials": self.s.nn_select_trials}
            atomic_text(self.net_report(n.name), json.dumps(record, indent=1) + "\n")
            if not self.net_policy(n.name).exists():
                from adroit_policy_node.policy_files import load_policy

                atomic_policy(self.net_policy(n.name), load_policy(policy))

    def networks(self, pool: tr.TrialPool, progress: Progress) -> None:
        data = [(str(self.path(i, "samples.npz")), str(self.path(i, "local.npz"))) for i in range(self.s.conditions)]
        jobs = [dict(data=data, config=self.distill_config(n, j), policy=str(self.candidate(n.name, j)[0]),
                     report=str(self.candidate(n.name, j)[1]), network_samples=self.s.network_samples)
                for n in self.s.networks for j in range(self.s.trainings)]
        pending = [j for j in jobs if not (Path(j["policy"]).exists() and Path(j["report"]).exists())]
        progress.advance("network", len(jobs) - len(pending))
        pool.map(train_job, pending, lambda: progress.advance("network"))
        if self.s.nn_seeds > 1:
            self.select_networks(pool, progress)
        if self.s.nn_ensemble > 1:
            self.merge_networks()
        self.nearest_neighbour()

    def merge_networks(self) -> None:
        """Each network as the ensemble of its trainings (policies/<name>.npz); its record lists the members'."""
        from adroit_learner_node.generalize.distill import ensemble
        from adroit_policy_node.policy_files import load_policy

        for n in self.s.networks:
            members = [self.candidate(n.name, j) for j in range(self.s.nn_ensemble)]
            reports = [json.loads(report.read_text()) for _, report in members]
            record = {**reports[0], "ensemble_members": len(members),
                      "member_best_val_loss": [r["best_val_loss"] for r in reports],
                      "member_seeds": [r["config"]["seed"] for r in reports]}
            atomic_text(self.net_report(n.name), json.dumps(record, indent=1) + "\n")
            if not self.net_policy(n.name).exists():
                atomic_policy(self.net_policy(n.name), ensemble([load_policy(policy) for policy, _ in members]))

    def nearest_neighbour(self) -> Path:
        """The nearest-neighbour set over the local policies, keyed by each demonstration's initial obj_rot."""
        from adroit_msgs_py.policy_payloads import NearestNeighbourPolicySet
        from adroit_policy_node.policy_files import load_policy

        path = self.net_policy("nearest_neighbour")
        if not path.exists():
            locals_ = tuple(load_policy(self.path(i, "local.npz")) for i in range(self.s.conditions))
            keys = np.stack([tr.load_demo_npz(self.path(i, "demo.npz")).x[0, HAND_OBJECT.slice("obj_rot")]
                             for i in range(self.s.conditions)])
            atomic_policy(path, NearestNeighbourPolicySet(policies=locals_, keys=keys))
        return path

    # evaluations
    def specs(self, policy: Path, angles: list[float], seed0: int, noise: float, cost_of: int | None) -> tuple:
        demo = str(self.path(cost_of, "demo.npz")) if cost_of is not None else ""
        return tuple(tr.TrialSpec(str(policy), a, seed0 + k, noise, demo, ticks=self.horizon)
                     for k, a in enumerate(angles))

    def seed0(self, block: int) -> int:
        return tr.TRIAL_SEED_BASE + self.s.seed * 1_000_000 + block * 1000

    def neighbourhood(self, i: int) -> list[float]:
        return self.cell_angles(i, self.s.trials, 2)

    def cell_angles(self, i: int, n: int, stream: int) -> list[float]:
        """(n,) headings uniform within +- half a cell of condition i, drawn from the study's seed and `stream`."""
        a = self.angles[i]
        return uniform_angles(n, a - self.half_cell, a + self.half_cell, (self.s.seed, stream, i))

    def first_evaluations(self) -> list[Evaluation]:
        """Figures 12a, 12b (and the learner's start beside it), 14, 15, 17-20 and the cross-validation
        cells at named conditions."""
        s = self.s
        evs = [self.cell_evaluation(group, i) for i in range(s.conditions) for group in CELL_POLICIES]
        for i in range(s.conditions):
            evs.append(Evaluation("fig14_local_range", f"c{i:02d}", self.specs(
                self.path(i, "local.npz"), self.random_angles, self.seed0(0), s.init_noise, i)))
        for name in ["nearest_neighbour"] + [n.name for n in s.networks]:
            evs.append(Evaluation("random", name, self.specs(self.net_policy(name), self.random_angles,
                                                             self.seed0(0), s.init_noise, None)))
        for label, policy in self.cv_rows():
            for j in named_conditions(s.conditions):
                evs.append(Evaluation("cross_validation", f"{label}@c{j:02d}", self.specs(
                    policy, [self.angles[j]] * s.cell_trials, self.seed0(200 + j), s.init_noise, j)))
        return evs

    def cell_evaluation(self, group: str, i: int) -> Evaluation:
        """Condition i's policy of `group` (`CELL_POLICIES`) in its own cell: the same headings and seeds
        for the demonstration's replay, the local policy and its start."""
        return Evaluation(group, f"c{i:02d}", self.specs(self.path(i, CELL_POLICIES[group]), self.neighbourhood(i),
                                                         self.seed0(10 + i), self.s.init_noise, i))

    def cv_rows(self) -> list[tuple[str, Path]]:
        """(label, policy) rows of the cross-validation table: every local policy, nearest neighbour, blind network."""
        rows = [(f"local c{i:02d}", self.path(i, "local.npz")) for i in range(self.s.conditions)]
        rows.append(("nearest neighbour", self.net_policy("nearest_neighbour")))
        blind = [n.name for n in self.s.networks if n.name == "nn_blind_touch"]
        return rows + [(name, self.net_policy(name)) for name in blind]

    def caveat_evaluations(self) -> list[Evaluation]:
        """The paper's caveat: the same random orientations with the initial hand pose randomised."""
        names = ["nearest_neighbour", *[n.name for n in self.s.networks]]
        evs = [Evaluation("caveat", n, self.specs(self.net_policy(n), self.random_angles, self.seed0(0),
                                                  self.s.caveat_noise, None)) for n in names]
        best = self.best_local()
        evs.append(Evaluation("caveat", "best_local", self.specs(self.path(best, "local.npz"), self.random_angles,
                                                                 self.seed0(0), self.s.caveat_noise, None)))
        return evs

    def best_local(self) -> int:
        """The local policy with the highest success over the whole range (figure 14)."""
        rates = [rate(self.results("fig14_local_range", f"c{i:02d}")) for i in range(self.s.conditions)]
        return int(np.argmax(rates))

    def results(self, group: str, label: str) -> list[dict]:
        return read_jsonl(self.out / "evals" / group / f"{label}.jsonl")

    def evaluate_all(self, pool: tr.TrialPool, progress: Progress) -> None:
        self.run_evaluations(self.first_evaluations(), pool, progress)
        self.run_evaluations(self.caveat_evaluations(), pool, progress)

    def run_evaluations(self, evs: list[Evaluation], pool: tr.TrialPool, progress: Progress) -> None:
        """Run the pending evaluations' trials in one pool pass; write each evaluation's file."""
        pending = [e for e in evs if not self.eval_path(e).exists()]
        progress.advance("episode", sum(len(e.specs) for e in evs if e not in pending))
        specs = [spec for e in pending for spec in e.specs]
        bounds = np.cumsum([0] + [len(e.specs) for e in pending])
        results: list[dict] = []
        written = 0
        for row in pool.imap(tr.run_trial, specs):
            results.append(row)
            progress.advance("episode", evaluation=pending[written].group)
            if len(results) == bounds[written + 1]:
                self._write_evaluation(pending[written], results[bounds[written]:])
                written += 1

    def _write_evaluation(self, ev: Evaluation, rows: list[dict]) -> None:
        path = self.eval_path(ev)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_text(path, "".join(json.dumps({"label": ev.label, **r}) + "\n" for r in rows))


# -- one condition's demonstration, measured as the study measures it -------------------------------


@dataclass(frozen=True)
class CellMeasure:
    """A demonstration's results in its condition's cell (`measure_cell`).

    Attributes:
        heading_deg, half_cell_deg: the condition's heading and the cell's half-width, deg.
        demo_success: whether the demonstration itself picks the tube up (the success rule).
        rows: the trial rows of each evaluation group (figure 12c's, and 12b's if learned).
    """

    heading_deg: float
    half_cell_deg: float
    demo_success: bool
    rows: dict[str, list[dict]]

    def success(self, group: str) -> float:
        return rate(self.rows[group])

    def by_part(self, group: str, parts: int = 6) -> list[tuple[int, int]]:
        """(successes, trials) in each of `parts` equal parts of the cell, from its lowest heading up."""
        lo, width = self.heading_deg - self.half_cell_deg, 2 * self.half_cell_deg / parts
        counts = [[0, 0] for _ in range(parts)]
        for r in self.rows[group]:
            part = counts[min(parts - 1, max(0, int((r["yaw_deg"] - lo) // width)))]
            part[0] += int(r["success"])
            part[1] += 1
        return [(a, b) for a, b in counts]


def measure_cell(settings: StudySettings, i: int, strategy=None, pool: tr.TrialPool | None = None,
                 learn: bool = False, only: Sequence[int] | None = None) -> CellMeasure:
    """Condition i demonstrated by `strategy` (an operator `Strategy`; None: the practised one that
    the study's operator plays), measured in its cell exactly as the study measures it.

    In `settings.out`, a directory of its own, the demonstration is recorded, its teleop law
    written down (`start_job`) and, with `learn`, the local policy learned from it (`learn_job`);
    each is evaluated on condition i's cell trials (`Study.cell_evaluation`: figure 12c's, and
    12b's). So whether a strategy found by practice would raise the study's cell can be known
    in about 20 s per 100 trials on one core, without a study: for the practised strategy the
    rows are the study's own. `only`: the indices of the cell's trials to run (None: all), so two
    strategies can be compared on the trials where they differ. Refuses a directory that already
    holds a measurement of condition i, and indices outside the cell's trials.
    """
    from adroit_learner_node import pickup
    from adroit_learner_node.demo.operator import ScriptedOperator, demonstrate

    study = Study(settings)
    if not 0 <= i < settings.conditions:
        raise ValueError(f"condition {i}: the study has conditions 0..{settings.conditions - 1}")
    if study.path(i, "demo.npz").exists():
        raise FileExistsError(f"{study.cdir(i)} already holds a measurement; choose another directory")
    if only is not None and not all(0 <= k < settings.trials for k in only):
        raise ValueError(f"only: trial indices must be in 0..{settings.trials - 1}, got {list(only)}")
    study.cdir(i).mkdir(parents=True, exist_ok=True)
    yaw = math.radians(study.angles[i])
    demo = demonstrate(yaw, None if strategy is None else ScriptedOperator(yaw, strategy))
    tr.save_demo(study.path(i, "demo.npz"), demo)
    job = study.learning_jobs()[i]
    start_job(job)
    groups = ["fig12c_start"]
    if learn:
        learn_job(job)
        groups.append("fig12b_local")
    with tr.TrialPool(1) if pool is None else nullcontext(pool) as trials:
        specs = {g: study.cell_evaluation(g, i).specs for g in groups}
        rows = {g: trials.map(tr.run_trial, v if only is None else [v[k] for k in only]) for g, v in specs.items()}
    return CellMeasure(study.angles[i], study.half_cell, bool(pickup.evaluate(demo.x, HAND_OBJECT).success), rows)


def add_generalize_arguments(parser: argparse.ArgumentParser) -> None:
    d = StudySettings(out=Path("."))
    parser.add_argument("--out", type=Path, required=True, help="study directory")
    parser.add_argument("--conditions", type=int, default=d.conditions, help="tube headings (default %(default)s)")
    parser.add_argument("--span-deg", type=float, default=d.span_deg, help="range they span, deg (default %(default)s)")
    parser.add_argument("--iterations", type=int, default=d.iterations, help="per local policy (default %(default)s)")
    parser.add_argument("--samples", type=int, default=d.samples, help="episodes per iteration (default %(default)s)")
    parser.add_argument("--over-budget", choices=OVER_BUDGET, default=d.over_budget,
                        help="a local policy's update whose KL search ends over the budget: keep the previous "
                             "controller, or take the one nearest the budget (default %(default)s)")
    parser.add_argument("--kl-step", type=float, default=d.kl_step,
                        help="the local policies' KL budget per time step (default %(default)s)")
    parser.add_argument("--trials", type=int, default=d.trials, help="per evaluation (default %(default)s)")
    parser.add_argument("--nn-samples", type=int, default=d.nn_samples,
                        help="episodes of each local policy for the networks (default %(default)s)")
    parser.add_argument("--nn-noise-scale", type=float, default=d.nn_noise_scale,
                        help="exploration noise of the local policies in the networks' data, times their "
                             "own (default %(default)s)")
    parser.add_argument("--nn-augment", type=int, default=d.nn_augment,
                        help="perturbed copies of every step in the networks' data, labelled by the local "
                             "controllers; 0 = plain regression, as the paper (default %(default)s)")
    parser.add_argument("--nn-augment-scale", type=float, default=d.nn_augment_scale,
                        help="their perturbation, times the spread of each local policy's samples "
                             "(default %(default)s)")
    parser.add_argument("--nn-seeds", type=int, default=d.nn_seeds,
                        help="trainings of each network, the most successful in closed loop kept "
                             "(default %(default)s: one, no selection)")
    parser.add_argument("--nn-select-trials", type=int, default=d.nn_select_trials,
                        help="closed-loop trials per candidate on headings of their own (default %(default)s)")
    parser.add_argument("--nn-ensemble", type=int, default=d.nn_ensemble,
                        help="trainings averaged into each network (one wider MLP); 1 = a single "
                             "training, as the paper (default %(default)s)")
    parser.add_argument("--nn-time", action=argparse.BooleanOptionalAction, default=d.nn_time,
                        help="the networks also take the episode's control step; --no-nn-time = "
                             "time-invariant, as the paper (default %(default)s)")
    parser.add_argument("--nn-data-cell", action=argparse.BooleanOptionalAction, default=d.nn_data_cell,
                        help="the networks' data episodes start over each local policy's cell; "
                             "--no-nn-data-cell = at its condition's heading (default %(default)s)")
    parser.add_argument("--learn-cell", action=argparse.BooleanOptionalAction, default=d.learn_cell,
                        help="local policies learn from episodes spread over their cell (headings and "
                             "initial-state noise); --no-learn-cell = all at the condition's heading, "
                             "as the paper's section 7 (default %(default)s)")
    parser.add_argument("--max-epochs", type=int, default=d.max_epochs, help="training bound (default %(default)s)")
    parser.add_argument("--network-samples", choices=NETWORK_SAMPLES, default=d.network_samples,
                        help="episodes the networks learn from: those that pick the tube up, or all "
                             "(default %(default)s)")
    parser.add_argument("--horizon", type=int, default=None, help="episode steps (default: the demonstration's)")
    parser.add_argument("--workers", type=int, default=d.workers, help="processes (default: cores)")
    parser.add_argument("--videos", type=int, default=d.videos,
                        help="rollout videos of nearest neighbour and the blind network at this many named "
                             "conditions' headings, 0 = none (default %(default)s)")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--resume", action="store_true", help="continue the study in --out")


def run_generalize(args) -> int:
    # Every option of add_generalize_arguments is named after its StudySettings field.
    settings = StudySettings(**{f.name: getattr(args, f.name) for f in fields(StudySettings) if hasattr(args, f.name)})
    start = time.monotonic()
    summary = Study(settings).run()
    keys = ("nearest_neighbor_success", "nn_full_success", "nn_blind_touch_success", "nn_small_success",
            "nn_proprio_success", "best_local_success")
    print(json.dumps({k: summary.get(k) for k in keys}))
    print(f"done in {time.monotonic() - start:.0f} s; report: {args.out / 'report.md'}")
    return 0
