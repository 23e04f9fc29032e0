"""Pickup figures, in process: prints them and writes the runs and success maps to OUT.

    python bench/bench_pickup.py [--out OUT] [--iterations 10] [--trials 100] [--learn-seeds 0 1 2]
                                 [--init teleop|commands]

1. the scripted operator's demonstration at 0 deg, and its success over headings;
2. the replayed demonstration over +-15 deg (random headings, small initial noise);
3. 10 iterations of learning from the demonstration, then the learned policy over +-15 deg,
   for each learner seed of --learn-seeds (default 0, the `adroit learn` default);
4. 10 iterations from scratch with the paper's cost, then its policy over +-15 deg.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_learner_node import evaluate
from adroit_learner_node.tasks import pickup
from adroit_learner_node.demo.operator import demonstrate
from adroit_learner_node.demo.replay import replay_policy
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.run import LearningRun, RunSettings
from adroit_learner_node.tasks import make_task
from adroit_policy_node.policy_files import save_policy
from results import recorded


def learn(variant: str, demo, out: Path, iterations: int, seed: int = 0, init: str = "teleop") -> Path:
    task = make_task("pickup", variant, demo=demo)
    config = pickup.learner_config()
    initial = pickup.demo_learner(config, task, demo, init) if variant == "demo" else None
    run = LearningRun(task, InProcessSampleSource(task.sim, task.layout),
                      RunSettings(iterations, 5, seed, out, demo_init=init), config, initial=initial)
    for row in run.run():
        print(f"  {variant} it {row['iteration']}: cost {row['cost_mean']:.1f}, samples' success "
              f"{row['success_rate']:.1f}, lift {row['lift_height_m']:.3f} m", flush=True)
    return out / "policy.npz"


def success_over(policy_path: Path, out: Path, trials: int, title: str) -> dict:
    trials_ = evaluate.make_trials(evaluate.random_angles(trials, (-15.0, 15.0), 0), 1, 0)
    rows = evaluate.run_trials(policy_path, trials_, None, 0.01, workers=2)
    summary = evaluate.summarize(rows, policy_path, title, "pickup_scratch", {})
    evaluate.plot_success_map(rows, out, title)
    print(f"{title}: {summary['successes']}/{summary['trials']} over +-15 deg", flush=True)
    return summary


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=None,
                        help="a new directory for the runs and success maps (default: a fresh temporary one)")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--learn-seeds", type=int, nargs="+", default=[0],
                        help="learner seeds of the runs from the demonstration (the trials are the same)")
    parser.add_argument("--init", choices=pickup.DEMO_INITS, default="teleop",
                        help="the runs' first controller: the demonstration's teleop law or its commands")
    args = parser.parse_args()
    args.out = args.out or Path(tempfile.mkdtemp(prefix="bench_pickup_"))
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    headings = {deg: pickup.evaluate(demonstrate(math.radians(deg)).x, HAND_OBJECT).success
                for deg in range(-30, 31, 5)}
    print("operator success by heading (deg):", headings)
    demo = demonstrate(0.0)
    print("operator at 0 deg:", pickup.evaluate(demo.x, HAND_OBJECT))
    replay = save_policy(args.out / "replay.npz", replay_policy(demo))
    results = {"operator_by_heading": headings,
               "replay": success_over(replay, args.out / "map_replay.png", args.trials, "replayed demonstration")}
    for seed in args.learn_seeds:
        suffix = "" if seed == args.learn_seeds[0] else f"_seed{seed}"
        learned = learn("demo", demo, args.out / f"from_demo{suffix}", args.iterations, seed, args.init)
        results[f"learned{suffix}"] = success_over(learned, args.out / f"map_learned{suffix}.png", args.trials,
                                                   f"learned from demo (seed {seed})")
    scratch = learn("scratch", None, args.out / "from_scratch", args.iterations)
    results["scratch"] = success_over(scratch, args.out / "map_scratch.png", args.trials, "from scratch")
    (args.out / "results.json").write_text(json.dumps(results, indent=2, default=str) + "\n")
    print(f"done in {time.monotonic() - start:.0f} s; {args.out}")


if __name__ == "__main__":
    with recorded("bench_pickup"):
        main()
