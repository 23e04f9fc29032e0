"""The paper's studies of section 6, as commands that write their figures.

* ``adroit study smoothing`` (paper figure 6): the same task learned with
  exploration noise smoothed by Gaussian kernels of several widths σ (in
  steps; 0 is white noise); the cost per iteration for each σ.
* ``adroit study robustness`` (paper figure 7): a controller trained with
  delayed robustification (initial-state noise from iteration 10) and one
  trained from the same initial state every time, each tested with 5, 10 and
  20 % initial-state noise (20 trials each, exploration off); the object's
  orientation about the vertical over time and the number of drops.

Learning runs in process (`InProcessSampleSource`, the same samples as the ROS
graph), the independent runs in parallel, one process per core.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from adroit_msgs_py import geometry
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_learner_node import seeds
from adroit_learner_node.algorithm.config import LearnerConfig, load_config
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.outputs import atomic_write_json
from adroit_learner_node.parallel import process_pool, worker_count
from adroit_learner_node.run import LearningRun, RunSettings
from adroit_learner_node.sample_source import EpisodeRequest
from adroit_learner_node.tasks import make_task, task_config
from adroit_policy_node.policy_files import load_policy

def learn_job(job: dict) -> list[dict]:
    """One in-process learning run (a worker process's job: task, variant, options, iterations,
    samples, seed, out, sigma, config); returns its metrics rows."""
    task = make_task(job["task"], job["variant"], **job["options"])
    source = InProcessSampleSource(task.sim, task.layout)
    settings = RunSettings(job["iterations"], job["samples"], job["seed"], Path(job["out"]),
                           resume=True, noise_sigma=job["sigma"])
    try:
        return LearningRun(task, source, settings, job["config"]).run()
    finally:
        source.close()


def smoothing_study(task: str, variant: str | None, sigmas: list[float], iterations: int, samples: int,
                    seed: int, out: Path, config: LearnerConfig, options: dict | None = None) -> dict:
    """Learn `task` once per σ; write ``noise_smoothing.png`` and ``summary.json`` in `out`."""
    jobs = [dict(task=task, variant=variant, options=options or {}, iterations=iterations, samples=samples,
                 seed=seed, out=str(out / f"sigma_{s:g}"), sigma=float(s), config=config) for s in sigmas]
    with process_pool(worker_count(len(jobs))) as pool:
        curves = {s: [r["cost_mean"] for r in rows] for s, rows in zip(sigmas, pool.map(learn_job, jobs))}
    summary = {"task": task, "variant": variant, "iterations": iterations, "samples": samples,
               "cost_mean_by_sigma": {f"{s:g}": c for s, c in curves.items()}}
    atomic_write_json(out / "summary.json", summary)
    _plot_curves(curves, out / "noise_smoothing.png", f"{make_task(task, variant, **(options or {})).title}: "
                 "exploration-noise smoothing (paper fig. 6)")
    return summary


def _plot_curves(curves: dict[float, list[float]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for sigma, costs in curves.items():
        ax.plot(range(len(costs)), costs, "o-", label=f"σ = {sigma:g} steps" if sigma else "white noise")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean cost per episode")
    ax.set_title(title, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _test(job: dict) -> dict:
    """Trials of a trained policy at one initial-state noise level, exploration off."""
    task = make_task(job["task"], job["variant"], **job["options"])
    policy = load_policy(Path(job["policy"]))
    source = InProcessSampleSource(task.sim, task.layout)
    # Trial i of training seed s starts from the same state for both controllers (paired).
    trials = [EpisodeRequest(noise_seed=0, noise_scale=0.0, init_seed=seeds.study_test_trial(job["first_trial"] + i),
                             init_noise_fraction=job["level"]) for i in range(job["trials"])]
    try:
        samples = source.collect(policy, [EpisodeRequest(noise_seed=0, noise_scale=0.0)] + trials)
    finally:
        source.close()
    lay = task.layout
    states = np.stack([s.states for s in samples])
    figures = task.figures(states[1:])
    drops = [bool(task.figures(x[None])["dropped"]) for x in states[1:]]
    return {"label": job["label"], "level": job["level"], "seed": job["seed"],
            "dropped": sum(drops), "drops": drops, "success_rate": figures["success_rate"],
            "reference_yaw_deg": geometry.unwrapped_yaw_deg(states[0][:, lay.slice("obj_rot")]).tolist(),
            "yaw_deg": [geometry.unwrapped_yaw_deg(x[:, lay.slice("obj_rot")]).tolist() for x in states[1:]]}


WITH, WITHOUT = "with delayed robustification", "without (same initial state)"
"""The two trainings of the robustness study."""


def exact_paired_test(only_with: int, only_without: int) -> float:
    """One-sided exact McNemar test: the probability, if both trainings drop alike, of `only_without`
    or more of the `only_with + only_without` discordant pairs going against "without"."""
    from scipy.stats import binomtest

    n = only_with + only_without
    return 1.0 if n == 0 else float(binomtest(only_without, n, 0.5, alternative="greater").pvalue)


def robustness_study(task: str, variant: str | None, levels: list[float], trials: int, iterations: int,
                     samples: int, seed: int, out: Path, config: LearnerConfig, train_noise: float,
                     robustify_from: int, options: dict | None = None,
                     training_seeds: list[int] | None = None) -> dict:
    """Train with and without delayed robustification for each of `training_seeds` (default
    [seed]), test both at every level on the same initial states; write ``robustness.png``,
    ``trials.json`` and ``summary.json`` (pooled drops per level and an exact paired test)."""
    training_seeds = list(training_seeds or [seed])
    robust = replace(config, init_policy=replace(config.init_policy, initial_state_noise=train_noise,
                                                 robustify_from_iteration=robustify_from))
    plain = replace(config, init_policy=replace(config.init_policy, initial_state_noise=0.0))
    base = dict(task=task, variant=variant, options=options or {}, iterations=iterations, samples=samples, sigma=2.0)
    runs = {(label, s): dict(base, seed=s, config=cfg,
                             out=str(out / (name if len(training_seeds) == 1 else f"{name}_seed{s}")))
            for label, name, cfg in ((WITH, "robustified", robust), (WITHOUT, "plain", plain))
            for s in training_seeds}
    with process_pool(worker_count(len(runs))) as pool:
        list(pool.map(learn_job, runs.values()))
        tests = [dict(task=task, variant=variant, options=options or {}, label=label, seed=s, level=level,
                      trials=trials, first_trial=k * trials, policy=str(Path(job["out"]) / "policy.npz"))
                 for (label, s), job in runs.items() for level in levels for k in [training_seeds.index(s)]]
        results = list(pool.map(_test, tests))
    summary = {"task": task, "variant": variant, "train_noise": train_noise, "robustify_from": robustify_from,
               "trials": trials, "seeds": training_seeds, "trials_per_level": trials * len(training_seeds)}
    tested = {(r["label"], r["seed"], r["level"]): r for r in results}
    pooled = {label: {f"{lv:g}": sum(tested[label, s, lv]["dropped"] for s in training_seeds) for lv in levels}
              for label in (WITH, WITHOUT)}
    summary["drops"] = pooled
    summary["drops_with"], summary["drops_without"] = pooled[WITH], pooled[WITHOUT]
    summary["success_rate"] = {label: {f"{lv:g}": float(np.mean([tested[label, s, lv]["success_rate"]
                                                                 for s in training_seeds])) for lv in levels}
                               for label in (WITH, WITHOUT)}
    tests_by_level = {}
    for lv in levels:
        # Trial i of a seed started from the same state under both trainings: a pair.
        pairs = [pair for s in training_seeds
                 for pair in zip(tested[WITH, s, lv]["drops"], tested[WITHOUT, s, lv]["drops"])]
        only_with, only_without = sum(a and not b for a, b in pairs), sum(b and not a for a, b in pairs)
        tests_by_level[f"{lv:g}"] = {"test": "exact McNemar, one-sided (fewer drops with)", "pairs": len(pairs),
                                     "only_with": only_with, "only_without": only_without,
                                     "p_value": exact_paired_test(only_with, only_without)}
    summary["paired_tests"] = tests_by_level
    atomic_write_json(out / "summary.json", summary)
    atomic_write_json(out / "trials.json", results)
    _plot_robustness(results, [WITH, WITHOUT], levels, out / "robustness.png")
    return summary


def _plot_robustness(results: list[dict], labels: list[str], levels: list[float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(labels), len(levels), figsize=(4 * len(levels), 3.2 * len(labels)),
                             squeeze=False)
    for r in results:
        ax = axes[labels.index(r["label"]), levels.index(r["level"])]
        t = np.arange(len(r["reference_yaw_deg"])) * CONTROL_PERIOD_S
        for yaw in r["yaw_deg"]:
            ax.plot(t, yaw, color="tab:blue", alpha=0.4, lw=0.8)
        ax.plot(t, r["reference_yaw_deg"], color="k", lw=2)
        # A dropped tube rolls on the floor; keep the axes on the in-hand range.
        ref = np.asarray(r["reference_yaw_deg"])
        ax.set_ylim(ref.min() - 90.0, ref.max() + 90.0)
        cell = [x for x in results if (x["label"], x["level"]) == (r["label"], r["level"])]
        dropped, total = sum(x["dropped"] for x in cell), sum(len(x["yaw_deg"]) for x in cell)
        ax.set_title(f"{r['label']}\n{r['level']:.0%} noise: {dropped}/{total} dropped", fontsize=8)
        ax.set_xlabel("time (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("tube orientation about vertical (deg)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``adroit study smoothing|robustness``."""
    sub = parser.add_subparsers(dest="study", required=True)
    for name, text in (("smoothing", "paper figure 6: exploration-noise smoothing"),
                       ("robustness", "paper figure 7: delayed robustification")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--task", default="rotation")
        p.add_argument("--variant", default=None)
        p.add_argument("--iterations", type=int, default=15)
        p.add_argument("--samples", type=int, default=5)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--horizon", type=int, default=None, help="episode length T (default: the task's)")
        p.add_argument("--config", type=Path, default=None)
        p.add_argument("--out", type=Path, required=True)
    sub.choices["smoothing"].add_argument("--sigmas", type=float, nargs="+", default=[0.0, 1.0, 2.0, 4.0])
    rob = sub.choices["robustness"]
    rob.add_argument("--levels", type=float, nargs="+", default=[0.05, 0.10, 0.20])
    rob.add_argument("--trials", type=int, default=20)
    rob.add_argument("--train-noise", type=float, default=0.025,
                     help="initial-state noise of delayed robustification (paper: about 2.5 %%)")
    rob.add_argument("--robustify-from", type=int, default=10)
    rob.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                     help="training seeds; each trains both controllers, tested on its own trials")


def run(args: argparse.Namespace) -> int:
    """``adroit study``: run the chosen study and print its figures."""
    args.out.mkdir(parents=True, exist_ok=True)
    config = load_config(args.config) if args.config else task_config(args.task)
    options = {"horizon": args.horizon} if args.horizon else {}
    common = dict(task=args.task, variant=args.variant, iterations=args.iterations, samples=args.samples,
                  seed=args.seed, out=args.out, config=config, options=options)
    if args.study == "smoothing":
        summary = smoothing_study(sigmas=args.sigmas, **common)
        print(json.dumps(summary["cost_mean_by_sigma"]))
        print(f"figure: {args.out / 'noise_smoothing.png'}")
    else:
        summary = robustness_study(levels=args.levels, trials=args.trials, train_noise=args.train_noise,
                                   robustify_from=args.robustify_from, training_seeds=args.seeds, **common)
        print(json.dumps({"drops_with": summary["drops_with"], "drops_without": summary["drops_without"],
                          "trials_per_level": summary["trials_per_level"],
                          "p_values": {k: round(v["p_value"], 4) for k, v in summary["paired_tests"].items()}}))
        print(f"figure: {args.out / 'robustness.png'}")
    return 0
