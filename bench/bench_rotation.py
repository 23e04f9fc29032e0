"""Rotation across seeds, in process: prints one line per run and a summary, or the paper's table 2.

    python bench/bench_rotation.py [--variants cw ccw] [--seeds 0 1 2 3 4] [--iterations 15] [--out DIR]
    python bench/bench_rotation.py --table [--seeds 0] [--trials 5] [--out DIR]

Each run is `studies.learn_job`: `LearningRun` on `make_task("rotation", V)` with the
shipped rotation configuration (`task_config("rotation")`), 5 samples per iteration, σ = 2,
through `InProcessSampleSource` (the same samples the ROS graph produces for the same
policy). Runs go to one spawned process per core. Per run it prints the success
rate, the mean final angle error (deg) and the drops of every iteration; the
summary counts the runs whose last iteration has at least 4 of 5 successes.

`--table` learns every rotation variant (each seed of `--seeds`, default 0) and writes table 2
as ours (results/bench_rotation_table.txt): per variant, the last iteration's successes of 5,
its final angle error and drops, then `adroit evaluate`'s rollouts of the returned policy
(`--trials`, 1 % initial-state noise, mean actions): their success, how many fingers touched the
tube (`rotation.fingers_in_contact`) and how far the wrist moved (`rotation.wrist_travel`).
One object, the tube: the scene has no other yet.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from adroit_learner_node.parallel import process_pool, worker_count
from results import recorded


def learn(variant: str, seed: int, iterations: int, out: str) -> dict:
    from adroit_learner_node.studies import learn_job
    from adroit_learner_node.tasks import task_config

    started = time.perf_counter()
    rows = learn_job(dict(task="rotation", variant=variant, options={}, iterations=iterations, samples=5,
                          seed=seed, out=str(Path(out) / f"{variant}-seed{seed}"), sigma=2.0,
                          config=task_config("rotation")))
    return {"variant": variant, "seed": seed, "wall_s": time.perf_counter() - started,
            "success": [r["success_rate"] for r in rows], "error": [r["final_object_angle_error_deg"] for r in rows],
            "dropped": [r["dropped"] for r in rows]}


def table_row(variant: str, seed: int, iterations: int, trials: int, out: str) -> dict:
    """One variant's run, then its returned policy's rollouts: a row of table 2."""
    import numpy as np

    from adroit_learner_node import evaluate
    from adroit_learner_node.tasks import make_task, rotation

    row = learn(variant, seed, iterations, out)
    policy = Path(out) / f"{variant}-seed{seed}" / "policy.npz"
    trials_ = evaluate.task_trials(trials, seed)
    rows = evaluate.run_trials(policy, trials_, evaluation=evaluate.Evaluation("rotation", variant, rollouts=True))
    rolls = evaluate.rollout_arrays(rows)
    lay = make_task("rotation", variant).layout
    row.update(eval_success=float(rolls["success"].mean()), eval_dropped=int(rolls["dropped"].sum()),
               fingers=float(np.mean([rotation.fingers_in_contact(t) for t in rolls["touch"]])),
               wrist_rad=float(np.max([rotation.wrist_travel(s, lay) for s in rolls["states"]])))
    return row


def table(args, out: str) -> None:
    from adroit_learner_node.tasks import TASKS

    jobs = [(v, s) for v in TASKS["rotation"] for s in args.seeds]
    print(f"table 2: {len(jobs)} runs of {args.iterations} x 5, object tube, in {out}", flush=True)
    print("| variant | seed | last iteration: successes of 5 | final error (deg) | drops | "
          f"returned policy: successes of {args.trials} | drops | fingers in contact | wrist travel (rad) |")
    print("|---|---|---|---|---|---|---|---|---|")
    with process_pool(worker_count(len(jobs))) as pool:
        for future in [pool.submit(table_row, v, s, args.iterations, args.trials, out) for v, s in jobs]:
            r = future.result()
            print(f"| {r['variant']} | {r['seed']} | {r['success'][-1] * 5:.0f} | {r['error'][-1]:.1f} | "
                  f"{r['dropped'][-1]} | {r['eval_success'] * args.trials:.0f} | {r['eval_dropped']} | "
                  f"{r['fingers']:.1f} | {r['wrist_rad']:.3f} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=["cw", "ccw"])
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="default 0 1 2 3 4; with --table, 0")
    parser.add_argument("--iterations", type=int, default=15)
    parser.add_argument("--table", action="store_true", help="every variant: the paper's table 2")
    parser.add_argument("--trials", type=int, default=5, help="--table: evaluation trials per returned policy")
    parser.add_argument("--out", default=None,
                        help="run directories (default: a temporary directory; runs already there are resumed)")
    args = parser.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="bench_rotation_")
    if args.table:
        args.seeds = args.seeds or [0]
        return table(args, out)
    args.seeds = args.seeds or [0, 1, 2, 3, 4]
    jobs = [(v, s) for v in args.variants for s in args.seeds]
    print(f"{len(jobs)} runs of {args.iterations} x 5 in {out}", flush=True)
    results = []
    with process_pool(worker_count(len(jobs))) as pool:
        futures = [pool.submit(learn, v, s, args.iterations, out) for v, s in jobs]
        for future in futures:
            r = future.result()
            results.append(r)
            print(f"{r['variant']:7s} seed {r['seed']}: success " + " ".join(f"{x:.1f}" for x in r["success"])
                  + " | error " + " ".join(f"{x:.0f}" for x in r["error"])
                  + " | drops " + " ".join(str(x) for x in r["dropped"]) + f" | {r['wall_s']:.0f} s", flush=True)
    for variant in args.variants:
        mine = [r for r in results if r["variant"] == variant]
        met = sum(r["success"][-1] >= 0.8 for r in mine)
        print(f"{variant}: {met} of {len(mine)} runs end with >= 4 of 5 successes; last-iteration error "
              + ", ".join(f"{r['error'][-1]:.0f}" for r in mine) + " deg")


if __name__ == "__main__":
    with recorded("bench_rotation_table" if "--table" in sys.argv else "bench_rotation"):
        main()
