"""`adroit evaluate POLICY_OR_DEMO --scene pickup ...`: success of a controller over tube headings.

    adroit evaluate POLICY_OR_DEMO --scene pickup (--headings A0:A1:STEP | A,B,C | --random N [--heading-range A0:A1])
                    [--trials M] --out DIR [--seed S] [--demo FILE] [--init-noise F] [--workers W]

POLICY_OR_DEMO is a policy file (``.npz``/``.pt``, e.g. a run's ``policy.npz``)
or a demonstration recording (``.mcap``), replayed open-loop. Each heading
(degrees; from ``--headings`` or ``--random N`` uniform in ``--heading-range``) gets M
trials whose initial state carries small noise (``--init-noise``, a fraction
of each variable's range, as the sim's ``initial_state.noise_fraction``), each
with its own seed: what the paper randomizes. Trials run in parallel, one
process per core, each with its own in-process MuJoCo driver; the results
depend only on the arguments and the seed. The controller runs its mean
(no exploration noise).

Writes DIR/summary.json (success_rate, trials, mean_cost, cost, per-angle
results), DIR/trials.jsonl (one line per trial) and DIR/success_map.png
(the paper's figure 12: rod angle on x, successes as green circles, failures
as red crosses). mean_cost uses the shaping cost of the demonstration
(POLICY_OR_DEMO itself, or ``--demo``) if there is one, else the paper's
from-scratch cost.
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
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.outputs import atomic_write_json, atomic_write_text
from adroit_learner_node.parallel import process_pool
from adroit_learner_node.sample_source import EpisodeError, EpisodeRequest
from adroit_learner_node.tasks import make_task, pickup
from adroit_policy_node.policy_files import load_policy


@dataclass(frozen=True)
class Trial:
    """One trial: the tube heading (deg) and the initial-state seed."""

    index: int
    angle_deg: float
    seed: int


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


def _init_worker(subject: str, demo_path: str, init_noise: float) -> None:
    """Per process: the subject, the task (cost) and a driver of its own."""

    policy, demo, _ = load_subject(Path(subject))
    if demo_path:

        demo = load_demo(demo_path)
    task = make_task("pickup", "demo" if demo is not None else "scratch", demo=demo, horizon=policy.horizon)
    _WORKER.update(policy=policy, task=task, noise=init_noise,
                   source=InProcessSampleSource(task.sim, task.layout))


def run_trial(trial: Trial) -> dict:
    """One trial in this worker; returns its JSON-able result."""

    task, policy = _WORKER["task"], _WORKER["policy"]
    request = EpisodeRequest(noise_seed=trial.seed, noise_scale=0.0, init_seed=trial.seed,
                             init_noise_fraction=_WORKER["noise"], heading_rad=math.radians(trial.angle_deg))
    row = {"index": trial.index, "angle_deg": trial.angle_deg, "seed": trial.seed}
    try:
        sample = _WORKER["source"].run(policy, request)
    except EpisodeError as exc:
        return {**row, "success": False, "error": str(exc), "cost": None}
    outcome = pickup.evaluate(sample.states, task.layout)
    cost = float(task.cost.total(sample.states[None], sample.actions[None])[0])
    return {**row, **outcome.to_dict(), "cost": cost}


def run_trials(subject: Path, trials: list[Trial], demo: Path | None, init_noise: float,
               workers: int) -> list[dict]:
    """All trials, in parallel over `workers` processes, in trial order."""
    args = (str(subject), str(demo) if demo else "", init_noise)
    if workers <= 1:
        _init_worker(*args)
        return [run_trial(t) for t in trials]
    with process_pool(workers, initializer=_init_worker, initargs=args) as pool:
        return list(pool.map(run_trial, trials, chunksize=max(1, len(trials) // (4 * workers))))


def summarize(rows: list[dict], subject: Path, kind: str, cost_name: str, args: dict) -> dict:
    """summary.json's content."""
    per_angle: dict[float, list[dict]] = {}
    for r in rows:
        per_angle.setdefault(r["angle_deg"], []).append(r)
    costs = [r["cost"] for r in rows if r["cost"] is not None]
    return {
        "subject": str(subject), "kind": kind, "scene": "pickup", "trials": len(rows),
        "successes": int(sum(r["success"] for r in rows)),
        "success_rate": float(np.mean([r["success"] for r in rows])),
        "mean_cost": float(np.mean(costs)) if costs else None, "cost": cost_name,
        "mean_lift_height_m": float(np.mean([r.get("height_m", 0.0) for r in rows])),
        "per_angle": [{"angle_deg": a, "trials": len(rs), "success_rate": float(np.mean([r["success"] for r in rs]))}
                      for a, rs in sorted(per_angle.items())],
        "arguments": args,
    }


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
    parser.add_argument("--scene", choices=["pickup"], required=True)
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--headings", metavar="HEADINGS",
                       help="tube headings, degrees: A0:A1:STEP (A1 included when on the grid) or A,B,C")
    which.add_argument("--random", type=int, help="N headings uniform in --heading-range")
    parser.add_argument("--heading-range", default="-15:15", help="A0:A1 degrees for --random (default %(default)s)")
    parser.add_argument("--trials", type=int, default=1, help="trials per heading")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--demo", type=Path, default=None, help="demonstration whose shaping cost mean_cost uses")
    parser.add_argument("--init-noise", type=float, default=0.01,
                        help="initial-state noise, fraction of each variable's range (default %(default)s)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: cores)")


def run(args) -> int:
    """Run the trials and write DIR/summary.json, DIR/trials.jsonl, DIR/success_map.png."""
    if not 0 <= args.seed < 20_000:
        raise ValueError(f"--seed: expected 0 <= seed < 20000, got {args.seed}")
    headings = (parse_headings(args.headings) if args.headings is not None
                else random_angles(args.random, parse_range(args.heading_range), args.seed))
    trials = make_trials(headings, args.trials, args.seed)
    _, demo, kind = load_subject(args.subject)  # fail here, not in a worker, on a bad file
    args.out.mkdir(parents=True, exist_ok=True)
    rows = run_trials(args.subject, trials, args.demo, args.init_noise, max(1, args.workers))
    cost_name = "pickup_demo" if (demo is not None or args.demo) else "pickup_scratch"
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                if k in ("headings", "random", "range", "trials", "seed", "demo", "init_noise")}
    summary = summarize(rows, args.subject, kind, cost_name, settings)
    atomic_write_json(args.out / "summary.json", summary)
    atomic_write_text(args.out / "trials.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    plot_success_map(rows, args.out / "success_map.png", f"{args.subject.name} ({kind})")
    cost = "none" if summary["mean_cost"] is None else f"{summary['mean_cost']:.4g}"
    print(f"{args.subject}: success {summary['successes']}/{summary['trials']} "
          f"({summary['success_rate']:.0%}), mean cost {cost}; outputs in {args.out}")
    return 0
