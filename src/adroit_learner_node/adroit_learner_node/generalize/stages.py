"""The stages of a generalization study, and the jobs they hand to the pool's processes.

1. demonstrations: the scripted operator's demonstration per condition and its open-loop replay;
2. local policies: per condition, the teleop law its learning starts from, and the local policy
   learned from its demonstration (a `LearningRun`, checkpointed every iteration);
3. network data: `nn_samples` episodes of each local policy, with its exploration noise;
4. networks: each network distilled from them (`distill`), selected or merged from its trainings,
   and the nearest-neighbor set over the local policies;
5. evaluations: every `Evaluation` of `StudyPlan` (then the report, `report.write_report`).

Each artifact is written atomically and a stage skips what exists, so an interrupted study
resumes where it stopped. A stage advances the study's progress bar in work units
(`WORK_UNITS`).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import threadpoolctl

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_msgs_py.payloads import Sample
from adroit_msgs_py.policy_payloads import NearestNeighborPolicySet
from adroit_learner_node import seeds
from adroit_learner_node.algorithm.config import TrajOptConfig
from adroit_learner_node.demo.operator import demonstrate
from adroit_learner_node.demo.replay import replay_policy
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.generalize.distill import distill, ensemble, resolve_device
from adroit_learner_node.generalize.figures import rate
from adroit_learner_node.generalize.plan import Evaluation, NEAREST_NEIGHBOR, StudyPlan
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.outputs import atomic_save_npz, atomic_write, atomic_write_text, load_npz
from adroit_learner_node.progress import Progress
from adroit_learner_node.run import LearningRun, RunSettings
from adroit_learner_node.tasks import make_task, pickup, task_config
from adroit_policy_node.episode import OBS_TACTILE
from adroit_policy_node.policy_files import load_policy, save_policy

WORK_UNITS = {"demo": 2.0, "iteration": 8.0, "network": 110.0, "episode": 1.0}
"""Progress units of each kind of work: its core-seconds over an evaluation episode's (about 0.36 s)."""


def units(kind: str, count: float = 1.0) -> float:
    """`count` pieces of work of `kind` in progress units."""
    return WORK_UNITS[kind] * count


def atomic_policy(path: Path, policy) -> Path:
    """Write `policy` to `path` atomically (`outputs.atomic_write`): `save_policy` picks the format by the
    suffix, so it writes a scratch file of the same name whose bytes then replace `path`."""
    path = Path(path)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.stem}.") as scratch:
        written = save_policy(Path(scratch) / path.name, policy)
        with open(written, "rb") as src:
            atomic_write(path, lambda f: shutil.copyfileobj(src, f))
    return path


# -- work done in the pool's processes ------------------------------------------------------------


@dataclass(frozen=True)
class DemoJob:
    """A demonstration at `yaw_deg`, written to `demo` with its open-loop replay policy `replay`."""

    yaw_deg: float
    demo: Path
    replay: Path


@dataclass(frozen=True)
class LearnJob:
    """A condition's local policy: learned from `demo` in the run directory `run`, written to
    `local`; `start` is the controller its learning starts from, built as `init` says
    (`pickup.DEMO_INITS`)."""

    demo: Path
    run: Path
    local: Path
    start: Path
    iterations: int
    samples: int
    horizon: int | None
    kl_step: float
    seed: int
    over_budget: str = TrajOptConfig.over_budget
    heading_spread_deg: float = 0.0
    init_noise: float = 0.0
    init: str = "teleop"
    variance: float = pickup.DEMO_VARIANCE


@dataclass(frozen=True)
class TrainJob:
    """One training of a network on the (samples file, local policy file) pairs `data`."""

    data: tuple[tuple[Path, Path], ...]
    config: object  # a `distill.DistillConfig` (torch is imported only where it trains)
    policy: Path
    report: Path
    network_samples: str = "all"
    device: str = "cpu"


def demo_job(job: DemoJob) -> Path:
    """Demonstrate at the job's heading; write its demonstration and replay (atomically)."""
    demo = demonstrate(math.radians(job.yaw_deg))
    atomic_policy(job.replay, replay_policy(demo))
    tr.save_demo(job.demo, demo)
    return job.demo


def local_learning(job: LearnJob):
    """(task, learner configuration, first learner) of a condition's local policy."""
    demo = tr.load_demo_npz(job.demo)
    task = make_task("pickup", "demo", demo=demo, horizon=job.horizon)
    config = pickup.learner_config(task_config("pickup"))
    config = replace(config, traj_opt=replace(config.traj_opt, kl_step=job.kl_step, over_budget=job.over_budget),
                     init_policy=replace(config.init_policy, demo_variance=job.variance))
    if job.init_noise > 0:
        config = replace(config, init_policy=replace(config.init_policy, initial_state_noise=job.init_noise,
                                                     robustify_from_iteration=0))
    return task, config, pickup.demo_learner(config, task, demo, job.init)


def learn_job(job: LearnJob) -> Path:
    """A local policy from a demonstration: `LearningRun` with resume, then the local policy file."""
    task, config, learner = local_learning(job)
    source = InProcessSampleSource(task.sim, task.layout)
    settings = RunSettings(job.iterations, job.samples, job.seed, job.run, resume=True,
                           heading_spread_deg=job.heading_spread_deg, demo_init=job.init)
    try:
        LearningRun(task, source, settings, config, initial=learner).run()
    finally:
        source.close()
    atomic_policy(job.local, load_policy(job.run / "policy.npz"))
    return job.local


def start_job(job: LearnJob) -> Path:
    """The controller a local policy's learning starts from (`LearnJob.init`), as its start file."""
    atomic_policy(job.start, local_learning(job)[2].policy())
    return job.start


def training_data(data: tuple[tuple[Path, Path], ...], network_samples: str) -> tuple[list, list, int]:
    """(samples, the local policy that ran each, episodes available) that a network learns from:
    the (samples file, local policy file) pairs `data`, chosen by `network_samples`."""
    samples, policies = [], []
    for sample_file, local_file in data:
        local = load_policy(local_file)
        for s in load_samples(sample_file):
            samples.append(s)
            policies.append(local)
    chosen = select_samples(samples, network_samples)
    return [samples[i] for i in chosen], [policies[i] for i in chosen], len(samples)


def train_job(job: TrainJob) -> Path:
    """Distill one network from the sample files; write its policy and training record."""
    threadpoolctl.threadpool_limits(1)
    samples, policies, available = training_data(job.data, job.network_samples)
    policy, report = distill(samples, policies, HAND_OBJECT, job.config, job.device)
    record = {**report.to_dict(), "episodes_available": available, "episodes_used": len(samples),
              "network_samples": job.network_samples, "device": str(resolve_device(job.device))}
    atomic_write_text(job.report, json.dumps(record, indent=1, default=str) + "\n")
    atomic_policy(job.policy, policy)
    return job.policy


def choose_candidate(rates: list[float]) -> int:
    """Index of the highest selection success; ties go to the lowest index (the first seed)."""
    if not rates:
        raise ValueError("no candidate network to choose from")
    return int(np.argmax(rates))


def select_samples(samples: list, mode: str) -> list[int]:
    """Indices of the episodes the networks learn from (see `StudySettings.network_samples`)."""
    if mode == "all":
        return list(range(len(samples)))
    ok = [i for i, s in enumerate(samples) if pickup.evaluate(s.states, HAND_OBJECT).success]
    # Two trajectories at least: the validation split holds one out.
    return ok if len(ok) >= 2 else list(range(len(samples)))


def load_samples(path: Path) -> list:
    """The `Sample`s of a samples.npz written by the network data stage."""
    a = load_npz(path)
    return [Sample(states=a["states"][i], actions=a["actions"][i], stamps=a["stamps"][i],
                   sample_id=f"{Path(path).parent.name}-{i}", observations={OBS_TACTILE: a["tactile"][i]})
            for i in range(len(a["states"]))]


# -- the stages -----------------------------------------------------------------------------------


def learning_jobs(plan: StudyPlan) -> list[LearnJob]:
    """The jobs of the local policies' learning (`learn_job`), one per condition."""
    s = plan.s
    return [LearnJob(demo=plan.path(i, "demo.npz"), run=plan.path(i, "run"), local=plan.path(i, "local.npz"),
                     start=plan.path(i, "start.npz"), iterations=s.iterations, samples=s.samples, horizon=s.horizon,
                     kl_step=s.kl_step, over_budget=s.over_budget, seed=seeds.local_policy_run(s.seed, i),
                     heading_spread_deg=plan.half_cell if s.learn_cell else 0.0,
                     init_noise=s.init_noise if s.learn_cell else 0.0, init=s.local_init,
                     variance=s.local_variance)
            for i in range(s.conditions)]


def demos(plan: StudyPlan, pool: tr.TrialPool, progress: Progress) -> None:
    jobs = [DemoJob(a, plan.path(i, "demo.npz"), plan.path(i, "replay.npz")) for i, a in enumerate(plan.angles)]
    pending = [j for j in jobs if not (j.demo.exists() and j.replay.exists())]
    progress.advance(units("demo", len(jobs) - len(pending)))
    pool.map(demo_job, pending, lambda: progress.advance(units("demo")))


def local_policies(plan: StudyPlan, pool: tr.TrialPool, progress: Progress) -> None:
    jobs = learning_jobs(plan)
    for job in jobs:  # no simulation: the teleop law is written down from the demonstration
        if not job.start.exists():
            start_job(job)
    pending = {i: j for i, j in enumerate(jobs) if not j.local.exists()}
    progress.advance(units("iteration", (len(jobs) - len(pending)) * plan.s.iterations))
    if pool.executor is None:
        for i, job in pending.items():
            learn_job(job)
            progress.advance(units("iteration", plan.s.iterations), condition=i)
        return
    futures = {pool.executor.submit(learn_job, j): i for i, j in pending.items()}
    seen = {i: 0 for i in pending}
    while futures:
        done, _ = wait(futures, timeout=2.0, return_when=FIRST_COMPLETED)
        for i in seen:
            n = _iterations_done(plan, i)
            if n > seen[i]:
                progress.advance(units("iteration", n - seen[i]), condition=i, iteration=n)
                seen[i] = n
        for f in done:
            f.result()
            futures.pop(f)


def _iterations_done(plan: StudyPlan, i: int) -> int:
    path = plan.path(i, "run") / "metrics.jsonl"
    return min(plan.s.iterations, len(path.read_text().splitlines())) if path.exists() else 0


def network_data(plan: StudyPlan, pool: tr.TrialPool, progress: Progress) -> None:
    s = plan.s
    for i in range(s.conditions):
        target = plan.path(i, "samples.npz")
        if target.exists():
            progress.advance(units("episode", s.nn_samples))
            continue
        specs = [tr.TrialSpec(str(plan.path(i, "local.npz")), a, plan.sample_seed(i, k), s.init_noise,
                              noise_scale=s.nn_noise_scale) for k, a in enumerate(plan.data_angles(i))]
        arrays = pool.map(tr.run_sample, specs, lambda: progress.advance(units("episode"), condition=i))
        atomic_save_npz(target, {k: np.stack([a[k] for a in arrays]) for k in arrays[0]})


def networks(plan: StudyPlan, pool: tr.TrialPool, progress: Progress) -> None:
    s = plan.s
    data = tuple((plan.path(i, "samples.npz"), plan.path(i, "local.npz")) for i in range(s.conditions))
    jobs = [TrainJob(data, plan.distill_config(n, j), *plan.candidate(n.name, j), network_samples=s.network_samples,
                     device=s.device)
            for n in s.networks for j in range(s.trainings)]
    pending = [j for j in jobs if not (j.policy.exists() and j.report.exists())]
    progress.advance(units("network", len(jobs) - len(pending)))
    pool.map(train_job, pending, lambda: progress.advance(units("network")))
    if s.nn_seeds > 1:
        select_networks(plan, pool, progress)
    if s.nn_ensemble > 1:
        merge_networks(plan)
    nearest_neighbor(plan)


def select_networks(plan: StudyPlan, pool: tr.TrialPool, progress: Progress) -> None:
    """Keep each network's most successful training (ties: the lowest seed) as policies/<name>.npz."""
    run_evaluations(plan, plan.selection_evaluations(), pool, progress)
    for n in plan.s.networks:
        rates = [rate(plan.results("selection", f"{n.name}_seed{j}")) for j in range(plan.s.nn_seeds)]
        best = choose_candidate(rates)
        policy, report = plan.candidate(n.name, best)
        record = {**json.loads(report.read_text()), "selection_success": rates, "selected": best,
                  "selection_trials": plan.s.nn_select_trials}
        atomic_write_text(plan.net_report(n.name), json.dumps(record, indent=1) + "\n")
        if not plan.net_policy(n.name).exists():
            atomic_policy(plan.net_policy(n.name), load_policy(policy))


def merge_networks(plan: StudyPlan) -> None:
    """Each network as the ensemble of its trainings (policies/<name>.npz); its record lists the members'."""
    for n in plan.s.networks:
        members = [plan.candidate(n.name, j) for j in range(plan.s.nn_ensemble)]
        reports = [json.loads(report.read_text()) for _, report in members]
        record = {**reports[0], "ensemble_members": len(members),
                  "member_best_val_loss": [r["best_val_loss"] for r in reports],
                  "member_seeds": [r["config"]["seed"] for r in reports]}
        atomic_write_text(plan.net_report(n.name), json.dumps(record, indent=1) + "\n")
        if not plan.net_policy(n.name).exists():
            atomic_policy(plan.net_policy(n.name), ensemble([load_policy(policy) for policy, _ in members]))


def nearest_neighbor(plan: StudyPlan) -> Path:
    """The nearest-neighbor set over the local policies, keyed by each demonstration's initial obj_rot."""
    path = plan.net_policy(NEAREST_NEIGHBOR)
    if not path.exists():
        locals_ = tuple(load_policy(plan.path(i, "local.npz")) for i in range(plan.s.conditions))
        keys = np.stack([tr.load_demo_npz(plan.path(i, "demo.npz")).x[0, HAND_OBJECT.slice("obj_rot")]
                         for i in range(plan.s.conditions)])
        atomic_policy(path, NearestNeighborPolicySet(policies=locals_, keys=keys))
    return path


def evaluations(plan: StudyPlan, pool: tr.TrialPool, progress: Progress) -> None:
    run_evaluations(plan, plan.first_evaluations(), pool, progress)
    run_evaluations(plan, plan.caveat_evaluations(), pool, progress)


def run_evaluations(plan: StudyPlan, evs: list[Evaluation], pool: tr.TrialPool, progress: Progress) -> None:
    """Run the pending evaluations' trials in one pool pass; write each evaluation's file."""
    pending = [e for e in evs if not plan.eval_path(e).exists()]
    progress.advance(units("episode", sum(len(e.specs) for e in evs if e not in pending)))
    specs = [spec for e in pending for spec in e.specs]
    bounds = np.cumsum([0] + [len(e.specs) for e in pending])
    results: list[dict] = []
    written = 0
    for row in pool.imap(tr.run_trial, specs):
        results.append(row)
        progress.advance(units("episode"), evaluation=pending[written].group)
        if len(results) == bounds[written + 1]:
            write_evaluation(plan, pending[written], results[bounds[written]:])
            written += 1


def write_evaluation(plan: StudyPlan, ev: Evaluation, rows: list[dict]) -> None:
    path = plan.eval_path(ev)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "".join(json.dumps({"label": ev.label, **r}) + "\n" for r in rows))


def record_time(out: Path, stage: str, seconds: float) -> dict[str, float]:
    """Add `seconds` to the stage's wall time, summed over every invocation (``timings.json``); the timings."""
    path = out / "timings.json"
    timings = json.loads(path.read_text()) if path.exists() else {}
    timings[stage] = round(timings.get(stage, 0.0) + seconds, 1)
    atomic_write_text(path, json.dumps(timings) + "\n")
    return timings

