"""Rotation across seeds (issue 5 target), in-process: prints one line per run and a summary.

    python bench/bench_rotation.py [--variants cw ccw] [--seeds 0 1 2 3 4] [--iterations 15] [--out DIR]

Each run is `studies.learn_job`: `LearningRun` on `make_task("rotation", V)` with the
shipped rotation configuration (`task_config("rotation")`), 5 samples per iteration, σ = 2,
through `InProcessSampleSource` (the same samples the ROS graph produces for the same
policy). Runs go to one spawned process per core. Per run it prints the success
rate, the mean final angle error (deg) and the drops of every iteration; the
summary counts the runs whose last iteration has at least 4 of 5 successes.
"""

from __future__ import annotations

import argparse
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=["cw", "ccw"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--iterations", type=int, default=15)
    parser.add_argument("--out", default=None,
                        help="run directories (default: a temporary directory; runs already there are resumed)")
    args = parser.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="bench_rotation_")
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
    with recorded("bench_rotation"):
        main()
