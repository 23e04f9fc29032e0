"""`adroit evaluate POLICY_OR_DEMO --task TASK ...`: success of a controller in any task.

    adroit evaluate POLICY_OR_DEMO --task TASK [--variant V] [--target NAME] [--object O] [--trials M] --out DIR
                    [--rollouts] [--seed S] [--init-noise F] [--workers W] [--cluster ADDRESS]
                    pickup: (--headings A0:A1:STEP | A,B,C | --random N [--heading-range A0:A1]) [--demo FILE]

POLICY_OR_DEMO is a policy file (``.npz``/``.pt``, e.g. a run's ``policy.npz``)
or a demonstration recording (``.mcap``, pickup), replayed open-loop. The task's
variant (and, for positioning, `--target`; for rotation, `--object`) sets the scene, the cost and the
success rule (docs/learner.md). Every trial starts from the task's initial state
with small noise (``--init-noise``, a fraction of each variable's range, as the
sim's ``initial_state.noise_fraction``), each with its own seed; a pickup trial
also at its tube heading (degrees; ``--headings``, or ``--random N`` uniform in
``--heading-range``, M trials per heading). Trials run in parallel, one process
per core, each with its own in-process MuJoCo driver; the results depend only on
the arguments and the seed. The controller runs its mean (no exploration noise).

Writes DIR/summary.json (success_rate, drop_rate, trials, mean_cost, the task's
mean figures; for pickup also per-heading results), DIR/trials.jsonl (one line
per trial), for pickup DIR/success_map.png (the paper's figure 12: rod angle on
x, successes as green circles, failures as red crosses), and with
``--rollouts`` DIR/rollouts.npz: ``states`` (M, T+1, dx), ``actions`` (M, T, 40),
``touch`` (M, T+1, 21, the contract's touch-site order), ``success`` (M,) and
``dropped`` (M,); a trial whose episode failed has NaN rows. mean_cost is the
task's cost; for pickup the shaping cost of the demonstration (POLICY_OR_DEMO
itself, or ``--demo``) if there is one, else the paper's from-scratch cost.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adroit_learner_node import seeds
from adroit_learner_node.demo.replay import load_demo, replay_policy
from adroit_learner_node.cluster import cluster_address
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.outputs import atomic_write_json, atomic_write_text
from adroit_learner_node.parallel import process_pool
from adroit_learner_node.sample_source import EpisodeError, EpisodeRequest
from adroit_learner_node.tasks import TASKS, make_task, pickup
from adroit_learner_node.tasks.positioning import POSITIONING_TARGETS
from adroit_msgs_py.layout import N_CYLINDERS, N_TOUCH
from adroit_policy_node.episode import OBS_TACTILE
from adroit_sim_node.scenes import OBJECTS
from adroit_policy_node.policy_files import load_policy


@dataclass(frozen=True)
class Trial:
    """One trial: the tube heading (deg; None: the task's own) and the initial-state seed."""

    index: int
    angle_deg: float | None
    seed: int


@dataclass(frozen=True)
class Evaluation:
    """What every trial of one evaluation shares (a worker's set-up).

    Attributes:
        task, variant, target: the task (`tasks.TASKS`), its variant (None: the default) and,
            for positioning, the target pose (None: the default).
        object: for rotation, the object in the hand (None: the default, `scenes.DEFAULT_OBJECT`).
        demo: for pickup, the demonstration whose shaping cost the trials report.
        init_noise: initial-state noise, a fraction of each variable's range.
        rollouts: whether each trial also returns its states, actions and touch forces.
    """

    task: str = "pickup"
    variant: str | None = None
    target: str | None = None
    demo: Path | None = None
    init_noise: float = 0.01
    rollouts: bool = False
    object: str | None = None


def parse_headings(text: str) -> list[float]:
    """``A0:A1:STEP`` (deg, A1 included when on the grid) or ``A,B,C`` (deg) -> the headings.
    Values may be negative (``-15:15:5``, ``-10,0,10``)."""
    if ":" not in text:
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(f"--headings: expected A0:A1:STEP or A,B,C in degrees, got {text!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"--headings: expected finite headings, got {text!r}")
        return values
    try:
        a0, a1, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--headings: expected A0:A1:STEP or A,B,C in degrees, got {text!r}") from None
    if not (math.isfinite(a0) and math.isfinite(a1) and step > 0 and a1 >= a0):
        raise ValueError(f"--headings: expected A0 <= A1 and STEP > 0, got {text!r}")
    n = int(math.floor((a1 - a0) / step + 1e-9)) + 1
    return [round(a0 + i * step, 9) for i in range(n)]


def parse_range(text: str) -> tuple[float, float]:
    """``A0:A1`` (deg) -> (A0, A1)."""
    try:
        a0, a1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--heading-range: expected A0:A1 in degrees, got {text!r}") from None
    if a1 < a0:
        raise ValueError(f"--heading-range: expected A0 <= A1, got {text!r}")
    return a0, a1


def make_trials(angles: list[float], trials_per_angle: int, seed: int) -> list[Trial]:
    """Every heading `trials_per_angle` times, with distinct seeds derived from `seed`."""
    if trials_per_angle < 1:
        raise ValueError(f"--trials: expected >= 1, got {trials_per_angle}")
    headings = [a for a in angles for _ in range(trials_per_angle)]
    return [Trial(i, a, seeds.evaluation_trial(seed, i)) for i, a in enumerate(headings)]


def task_trials(n: int, seed: int) -> list[Trial]:
    """n trials at the task's own initial state, each with its own seed."""
    return [Trial(i, None, seeds.evaluation_trial(seed, i)) for i in range(n)]


def random_angles(n: int, bounds: tuple[float, float], seed: int) -> list[float]:
    """`n` headings uniform in `bounds` (deg), from `seed`."""
    if n < 1:
        raise ValueError(f"--random: expected >= 1, got {n}")
    return seeds.uniform_headings(n, bounds[0], bounds[1], seed, seeds.EVALUATION_HEADING_STREAM)


def load_subject(path: Path):
    """(policy, demo or None, kind) of a policy file or a demonstration recording."""

    if path.suffix.lower() == ".mcap":
        demo = load_demo(path)
        return replay_policy(demo), demo, "demonstration (open-loop replay)"

    return load_policy(path), None, "policy"


_WORKER: dict = {}


def evaluation_task(evaluation: Evaluation, policy, demo):
    """The task the trials run in: its scene, cost and success rule, over the policy's horizon
    (a pickup's shaping cost from `evaluation.demo` if given, else from the subject's `demo`)."""
    if evaluation.demo:
        demo = load_demo(evaluation.demo)
    if evaluation.task == "pickup":
        return make_task("pickup", "demo" if demo is not None else "scratch", demo=demo, horizon=policy.horizon)
    options = {"horizon": policy.horizon}
    if evaluation.task == "positioning" and evaluation.target is not None:
        options["target"] = evaluation.target
    if evaluation.object is not None:
        options["object"] = evaluation.object
    return make_task(evaluation.task, evaluation.variant, **options)


def _init_worker(subject: str, evaluation: Evaluation) -> None:
    """Per process: the subject, the task and a driver of its own."""
    policy, demo, _ = load_subject(Path(subject))
    task = evaluation_task(evaluation, policy, demo)
    _WORKER.update(policy=policy, task=task, evaluation=evaluation,
                   source=InProcessSampleSource(task.sim, task.layout))


def run_trial(trial: Trial) -> dict:
    """One trial in this worker; returns its JSON-able result (and, with rollouts, its
    arrays under ``"rollout"``)."""
    task, policy, evaluation = _WORKER["task"], _WORKER["policy"], _WORKER["evaluation"]
    heading = None if trial.angle_deg is None else math.radians(trial.angle_deg)
    request = EpisodeRequest(noise_seed=trial.seed, noise_scale=0.0, init_seed=trial.seed,
                             init_noise_fraction=evaluation.init_noise, heading_rad=heading)
    row = {"index": trial.index, "angle_deg": trial.angle_deg, "seed": trial.seed}
    try:
        sample = _WORKER["source"].run(policy, request)
    except EpisodeError as exc:
        return {**row, "success": False, "dropped": False, "error": str(exc), "cost": None}
    figures = task.figures(sample.states[None])
    row.update(success=figures.pop("success_rate") == 1.0, dropped=figures.pop("dropped", 0) > 0, **figures)
    if task.name == "pickup":
        row.update({k: v for k, v in pickup.evaluate(sample.states, task.layout).to_dict().items() if k != "success"})
    row["cost"] = float(task.cost.total(sample.states[None], sample.actions[None])[0])
    if evaluation.rollouts:
        touch = sample.observations.get(OBS_TACTILE, np.full((len(sample.states), N_TOUCH), np.nan))
        row["rollout"] = {"states": sample.states, "actions": sample.actions, "touch": touch}
    return row


def run_trials(subject: Path, trials: list[Trial], demo: Path | None = None, init_noise: float = 0.01,
               workers: int = 1, evaluation: Evaluation | None = None, cluster: str | None = None) -> list[dict]:
    """All trials, in parallel over `workers` processes (or the Ray `cluster`'s), in trial order
    (`evaluation`, when given, replaces `demo` and `init_noise`; the default is a pickup)."""
    evaluation = evaluation or Evaluation(demo=demo, init_noise=init_noise)
    args = (str(subject), evaluation)
    if workers <= 1 and cluster is None:
        _init_worker(*args)
        return [run_trial(t) for t in trials]
    with process_pool(workers, initializer=_init_worker, initargs=args, cluster=cluster) as pool:
        return list(pool.map(run_trial, trials, chunksize=max(1, len(trials) // (4 * workers))))


def rollout_arrays(rows: list[dict]) -> dict[str, np.ndarray]:
    """rollouts.npz's arrays from the rows of `run_trials` with rollouts (NaN rows where a trial failed)."""
    shapes = next((r["rollout"] for r in rows if "rollout" in r), None)
    if shapes is None:
        raise ValueError("rollouts: no trial ran an episode")
    arrays = {k: np.full((len(rows), *np.shape(v)), np.nan) for k, v in shapes.items()}
    for i, r in enumerate(rows):
        for k, v in r.get("rollout", {}).items():
            arrays[k][i] = v
    arrays["success"] = np.array([bool(r["success"]) for r in rows])
    arrays["dropped"] = np.array([bool(r["dropped"]) for r in rows])
    return arrays


def summarize(rows: list[dict], subject: Path, kind: str, cost_name: str, args: dict, task: str = "pickup",
              variant: str | None = None) -> dict:
    """summary.json's content."""
    costs = [r["cost"] for r in rows if r["cost"] is not None]
    summary = {
        "subject": str(subject), "kind": kind, "task": task, "variant": variant, "trials": len(rows),
        "successes": int(sum(r["success"] for r in rows)),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "drops": int(sum(r["dropped"] for r in rows)),
        "drop_rate": float(np.mean([r["dropped"] for r in rows])),
        "failed_episodes": int(sum("error" in r for r in rows)),
        "mean_cost": float(np.mean(costs)) if costs else None, "cost": cost_name,
    }
    ran = [r for r in rows if "error" not in r]
    for key in sorted({k for r in ran for k, v in r.items() if isinstance(v, float) and k not in ("cost", "angle_deg")}):
        summary[f"mean_{key}"] = float(np.mean([r[key] for r in ran if key in r]))
    if task == "pickup":
        summary["scene"] = "pickup"
        summary["mean_lift_height_m"] = float(np.mean([r.get("height_m", 0.0) for r in rows]))
        per_angle: dict[float, list[dict]] = {}
        for r in rows:
            per_angle.setdefault(r["angle_deg"], []).append(r)
        summary["per_angle"] = [{"angle_deg": a, "trials": len(rs),
                                 "success_rate": float(np.mean([r["success"] for r in rs]))}
                                for a, rs in sorted(per_angle.items())]
    summary["arguments"] = args
    return summary


def plot_success_map(rows: list[dict], out: Path, title: str) -> Path:
    """The paper's figure 12: rod angle (deg) on x, green circles succeed, red crosses fail."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r["angle_deg"] for r in rows if r["success"]]
    bad = [r["angle_deg"] for r in rows if not r["success"]]
    fig, ax = plt.subplots(figsize=(7, 1.8))
    ax.scatter(ok, np.zeros(len(ok)), marker="o", facecolors="none", edgecolors="green", label="success")
    ax.scatter(bad, np.zeros(len(bad)), marker="x", color="red", label="failure")
    ax.set_yticks([])
    ax.set_xlabel("rod angle (deg)")
    rate = len(ok) / max(len(rows), 1)
    ax.set_title(f"{title}: {rate:.0%} of {len(rows)}", fontsize=9)
    ax.legend(loc="upper right", fontsize=7, ncols=2)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("subject", type=Path, metavar="POLICY_OR_DEMO", help="policy file or demonstration .mcap")
    parser.add_argument("--task", choices=sorted(TASKS), default=None, help="the task (required)")
    parser.add_argument("--scene", choices=["pickup"], default=None, help="the same as --task pickup")
    parser.add_argument("--variant", default=None, help="the task's variant (default: its first)")
    parser.add_argument("--object", choices=list(OBJECTS), default=None, help="rotation: the object (default tube)")
    parser.add_argument("--target", choices=sorted(POSITIONING_TARGETS), default=None,
                        help="positioning: the target pose (default: curl)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--headings", metavar="HEADINGS",
                       help="pickup: tube headings, degrees: A0:A1:STEP (A1 included when on the grid) or A,B,C")
    which.add_argument("--random", type=int, help="pickup: N headings uniform in --heading-range")
    parser.add_argument("--heading-range", default="-15:15", help="A0:A1 degrees for --random (default %(default)s)")
    parser.add_argument("--trials", type=int, default=None,
                        help="trials (pickup: per heading, default 1; other tasks: default 20)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--rollouts", action="store_true",
                        help="also write rollouts.npz: states, actions, touch forces, success, dropped")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--demo", type=Path, default=None, help="pickup: demonstration whose shaping cost mean_cost uses")
    parser.add_argument("--init-noise", type=float, default=0.01,
                        help="initial-state noise, fraction of each variable's range (default %(default)s)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: cores)")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run the trials as tasks of the Ray cluster at ADDRESS (host:port; default "
                             "RAY_ADDRESS if set, else local processes)")


def checked(args) -> tuple[str, list[Trial]]:
    """The task and its trials, or ValueError naming the first option that does not fit."""
    if args.scene and args.task not in (None, args.scene):
        raise ValueError(f"--scene {args.scene} and --task {args.task}: give one")
    task = args.task or args.scene
    if task is None:
        raise ValueError("--task: expected one of " + ", ".join(sorted(TASKS)))
    if args.variant is not None and args.variant not in TASKS[task]:
        raise ValueError(f"--variant: {task} has {list(TASKS[task])}, got {args.variant!r}")
    if args.target is not None and task != "positioning":
        raise ValueError(f"--target: only positioning has target poses, not {task}")
    if args.object is not None and task != "rotation":
        raise ValueError(f"--object: only rotation takes another object, not {task}")
    if not 0 <= args.seed < 20_000:
        raise ValueError(f"--seed: expected 0 <= seed < 20000, got {args.seed}")
    if args.trials is not None and args.trials < 1:
        raise ValueError(f"--trials: expected >= 1, got {args.trials}")
    if not (math.isfinite(args.init_noise) and 0 <= args.init_noise <= 1):
        raise ValueError(f"--init-noise: expected a fraction in [0, 1], got {args.init_noise}")
    if task != "pickup":
        for name in ("headings", "random", "demo"):
            if getattr(args, name) is not None:
                raise ValueError(f"--{name}: a pickup option; {task} starts from its own initial state")
        return task, task_trials(args.trials or 20, args.seed)
    if args.headings is None and args.random is None:
        raise ValueError("pickup: give the tube headings, --headings A0:A1:STEP | A,B,C or --random N")
    headings = (parse_headings(args.headings) if args.headings is not None
                else random_angles(args.random, parse_range(args.heading_range), args.seed))
    return task, make_trials(headings, args.trials or 1, args.seed)


def run(args) -> int:
    """Run the trials and write DIR/summary.json, DIR/trials.jsonl (and the success map, the rollouts)."""
    task, trials = checked(args)
    cluster = cluster_address(args.cluster)
    policy, demo, kind = load_subject(args.subject)  # fail here, not in a worker, on a bad file
    if demo is not None and task != "pickup":
        raise ValueError(f"{args.subject}: a demonstration replays in pickup, not {task}")
    evaluation = Evaluation(task, args.variant, args.target, args.demo, args.init_noise, args.rollouts, args.object)
    expected = evaluation_task(evaluation, policy, demo)
    if getattr(policy, "K", None) is not None and policy.K.shape[-1] != expected.layout.dim:
        raise ValueError(f"{args.subject}: a policy of {policy.K.shape[-1]} state variables; "
                         f"{expected.title} has {expected.layout.dim}")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = run_trials(args.subject, trials, workers=max(1, args.workers), evaluation=evaluation,
                      cluster=cluster)
    cost_name = f"{task}_{expected.variant}"  # pickup: pickup_demo (a shaping cost) or pickup_scratch
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                if k in ("task", "variant", "target", "object", "headings", "random", "heading_range", "trials", "seed", "demo",
                         "init_noise", "rollouts")}
    if args.rollouts:
        arrays = rollout_arrays(rows)
        if arrays["actions"].shape[2] != N_CYLINDERS or arrays["touch"].shape[2] != N_TOUCH:
            raise RuntimeError(f"rollouts: actions {arrays['actions'].shape}, touch {arrays['touch'].shape}")
        np.savez_compressed(args.out / "rollouts.npz", **arrays)
    rows = [{k: v for k, v in r.items() if k != "rollout"} for r in rows]
    summary = summarize(rows, args.subject, kind, cost_name, settings, task, expected.variant)
    atomic_write_json(args.out / "summary.json", summary)
    atomic_write_text(args.out / "trials.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    if task == "pickup":
        plot_success_map(rows, args.out / "success_map.png", f"{args.subject.name} ({kind})")
    cost = "none" if summary["mean_cost"] is None else f"{summary['mean_cost']:.4g}"
    print(f"{args.subject} in {expected.title}: success {summary['successes']}/{summary['trials']} "
          f"({summary['success_rate']:.0%}), drops {summary['drops']}, mean cost {cost}; outputs in {args.out}")
    return 0
