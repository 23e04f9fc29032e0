"""Rotation across seeds, in process: prints one line per run and a summary, or the paper's table 2.

    python bench/bench_rotation.py [--variants cw ccw] [--seeds 0 1 2 3 4] [--iterations 15] [--out DIR]
    python bench/bench_rotation.py --table [--objects tube rod ...] [--seeds 0] [--trials 5] [--out DIR]
    python bench/bench_rotation.py --fingers
    python bench/bench_rotation.py --through-graph [--variants cw ccw cw-no-wrist] [--seeds 0]

Each run is `studies.learn_job`: `LearningRun` on `make_task("rotation", V)` with the
shipped rotation configuration (`task_config("rotation")`), 5 samples per iteration, σ = 2,
through `InProcessSampleSource` (the same samples the ROS graph produces for the same
policy). Runs go to one spawned process per core. Per run it prints the success
rate, the mean final angle error (deg) and the drops of every iteration; the
summary counts the runs whose last iteration has at least 4 of 5 successes.

`--table` learns every rotation variant on every object (`--objects`, default all four of
`scenes.OBJECTS`; each seed of `--seeds`, default 0) and writes table 2 as ours
(results/bench_rotation_table.txt): per variant and object, the last iteration's successes of 5,
its final angle error and drops, then `adroit evaluate`'s rollouts of the returned policy
(`--trials`, 1 % initial-state noise, mean actions): their success, how many fingers touched the
object (`rotation.fingers_in_contact`) and how far the wrist moved (`rotation.wrist_travel`),
and a count of the variant-object pairs whose last iteration has at least 4 of 5 successes.

`--fingers` shows that the fingers alone turn the object either way: with the wrist locked, the
joint servo takes the fingers and thumb to `scenes.FINGERS_TURN_ANTICLOCKWISE` (then, from the
start again, to `scenes.FINGERS_TURN_CLOCKWISE`) over 1.5 s and holds it to 2.5 s, on each
object (results/bench_rotation_fingers.txt): how far the object turned about the vertical, which
fingers touched it, how far the wrist moved, and whether it stayed in the hand; the tube's
start, middle and end frames of the anticlockwise turn go to docs/img/rotation_fingers.png.

`--through-graph` learns each variant twice with the same seed: with `adroit learn rotation`
through the lockstep ROS graph (a sim node and a controller node, one worker), and in
process (as above). Per variant it prints the first iteration whose mean cost differs (none,
when the graph gives the in-process result), the largest cost difference, and whether the
returned policies are equal, bit for bit (results/bench_rotation_graph.txt).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from adroit_learner_node.parallel import process_pool, worker_count
from results import recorded


def run_name(variant: str, obj: str, seed: int) -> str:
    return f"{variant}-{obj}-seed{seed}"


def learn(variant: str, seed: int, iterations: int, out: str, obj: str = "tube") -> dict:
    from adroit_learner_node.studies import learn_job
    from adroit_learner_node.tasks import task_config

    started = time.perf_counter()
    rows = learn_job(dict(task="rotation", variant=variant, options={"object": obj}, iterations=iterations,
                          samples=5, seed=seed, out=str(Path(out) / run_name(variant, obj, seed)), sigma=2.0,
                          config=task_config("rotation")))
    return {"variant": variant, "object": obj, "seed": seed, "wall_s": time.perf_counter() - started,
            "success": [r["success_rate"] for r in rows], "error": [r["final_object_angle_error_deg"] for r in rows],
            "dropped": [r["dropped"] for r in rows]}


def table_row(variant: str, obj: str, seed: int, iterations: int, trials: int, out: str) -> dict:
    """One variant's run on one object, then its returned policy's rollouts: a row of table 2."""
    import numpy as np

    from adroit_learner_node import evaluate
    from adroit_learner_node.tasks import make_task, rotation

    row = learn(variant, seed, iterations, out, obj)
    policy = Path(out) / run_name(variant, obj, seed) / "policy.npz"
    trials_ = evaluate.task_trials(trials, seed)
    rows = evaluate.run_trials(policy, trials_, evaluation=evaluate.Evaluation("rotation", variant, rollouts=True,
                                                                              object=obj))
    rolls = evaluate.rollout_arrays(rows)
    lay = make_task("rotation", variant).layout
    row.update(eval_success=float(rolls["success"].mean()), eval_dropped=int(rolls["dropped"].sum()),
               fingers=float(np.mean([rotation.fingers_in_contact(t) for t in rolls["touch"]])),
               wrist_rad=float(np.max([rotation.wrist_travel(s, lay) for s in rolls["states"]])))
    return row


def table(args, out: str) -> None:
    from adroit_learner_node.tasks import TASKS

    jobs = [(v, o, s) for v in TASKS["rotation"] for o in args.objects for s in args.seeds]
    print(f"table 2: {len(jobs)} runs of {args.iterations} x 5, objects {' '.join(args.objects)}, in {out}",
          flush=True)
    print("| variant | object | seed | last iteration: successes of 5 | final error (deg) | drops | "
          f"returned policy: successes of {args.trials} | drops | fingers in contact | wrist travel (rad) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    learned = 0
    with process_pool(worker_count(len(jobs))) as pool:
        for future in [pool.submit(table_row, v, o, s, args.iterations, args.trials, out) for v, o, s in jobs]:
            r = future.result()
            learned += r["success"][-1] >= 0.8 and r["dropped"][-1] == 0
            print(f"| {r['variant']} | {r['object']} | {r['seed']} | {r['success'][-1] * 5:.0f} | "
                  f"{r['error'][-1]:.1f} | {r['dropped'][-1]} | {r['eval_success'] * args.trials:.0f} | "
                  f"{r['eval_dropped']} | {r['fingers']:.1f} | {r['wrist_rad']:.3f} |", flush=True)
    print(f"learned (last iteration >= 4 of 5 successes, no drop): {learned} of {len(jobs)}")


def finger_turn(obj: str, posture, frames: list | None = None) -> dict:
    """The finger-only turn of `obj` (see the module docstring); appends rendered frames if given."""
    import math

    import numpy as np

    from adroit_msgs_py.layout import TOUCH_SITE_NAMES, WRIST_JOINTS
    from adroit_sim_node import scenes
    from adroit_sim_node.joint_servo import JointServo
    from adroit_sim_node.mocap import NoiseConfig
    from adroit_sim_node.model import tendon_jacobian
    from adroit_sim_node.settings import SimSettings, open_driver

    settings = SimSettings(scene="rotation", object=obj, locked_joints=",".join(WRIST_JOINTS),
                           noise=NoiseConfig.zero())
    driver = open_driver(settings)
    driver.reset(settings.initial_state(draw=0))
    camera = None
    if frames is not None:
        from adroit_sim_node.render import PalmCamera

        camera = PalmCamera(driver, 480, 360)
        camera.camera.azimuth, camera.camera.elevation, camera.camera.distance = 90.0, -60.0, 0.5

    def yaw() -> float:
        ends = driver.read().markers
        return math.degrees(math.atan2(ends[0][1] - ends[1][1], ends[0][0] - ends[1][0]))

    servo = JointServo(tendon_jacobian(driver.hand.model))
    reading = driver.read()
    q0, yaw0, touched = reading.q.copy(), yaw(), set()
    goal = np.array(posture)
    goal[:2] = q0[:2]
    for tick in range(50):
        if camera is not None and tick in (0, 25):
            frames.append(camera.frame())
        driver.write(servo.command(reading.q, q0 + min(tick / 30, 1.0) * (goal - q0), reading.qdot))
        driver.step(25)
        reading = driver.read()
        touched |= {TOUCH_SITE_NAMES[i][4:6] for i in np.flatnonzero(reading.touch_n > 0.1)} - {"pa"}
    if camera is not None:
        frames.append(camera.frame())
    return {"object": obj, "turned_deg": (yaw() - yaw0 + 90.0) % 180.0 - 90.0, "fingers": sorted(touched),
            "wrist_rad": float(np.max(np.abs(reading.q[:2] - q0[:2]))),
            "in_hand": bool(reading.obj_pos[2] > scenes.TABLE_HEIGHT_M + 0.2)}


def through_graph(args, out: str) -> None:
    import subprocess

    import numpy as np

    from adroit_learner_node.outputs import MetricsLog

    print(f"{args.iterations} iterations x 5 samples, through the graph and in process, in {out}")
    print("| variant | seed | iterations | first differing iteration | largest cost difference | "
          "returned policies equal |")
    print("|---|---|---|---|---|---|")
    for variant in args.variants:
        for seed in args.seeds:
            graph = Path(out) / f"graph-{run_name(variant, 'tube', seed)}"
            subprocess.run(["adroit", "learn", "rotation", "--variant", variant, "--iterations", str(args.iterations),
                            "--seed", str(seed), "--workers", "1", "--no-video", "--out", str(graph), "--resume"],
                           check=True, stdout=subprocess.DEVNULL)
            learn(variant, seed, args.iterations, out)
            process = Path(out) / run_name(variant, "tube", seed)
            costs = [[row["cost_mean"] for row in MetricsLog(d / "metrics.jsonl").read()] for d in (graph, process)]
            differ = [i for i, (a, b) in enumerate(zip(*costs)) if a != b]
            with np.load(graph / "policy.npz") as a, np.load(process / "policy.npz") as b:
                same = a.files == b.files and all(np.array_equal(a[k], b[k]) for k in a.files)
            print(f"| {variant} | {seed} | {len(costs[0])} | {differ[0] if differ else 'none'} | "
                  f"{max(abs(x - y) for x, y in zip(*costs)):.3g} | {'yes' if same else 'no'} |", flush=True)


def fingers() -> None:
    import numpy as np
    from PIL import Image

    from adroit_sim_node import scenes

    print("| object | posture | turned about the vertical (deg) | fingers touching | wrist travel (rad) | "
          "in the hand |")
    print("|---|---|---|---|---|---|")
    for obj in scenes.OBJECTS:
        for name, posture in (("anticlockwise", scenes.FINGERS_TURN_ANTICLOCKWISE),
                              ("clockwise", scenes.FINGERS_TURN_CLOCKWISE)):
            frames: list | None = [] if obj == "tube" and name == "anticlockwise" else None
            r = finger_turn(obj, posture, frames)
            print(f"| {obj} | {name} | {r['turned_deg']:+.1f} | {' '.join(r['fingers'])} | {r['wrist_rad']:.4f} | "
                  f"{'yes' if r['in_hand'] else 'no'} |", flush=True)
        if frames:
            path = Path(__file__).resolve().parents[1] / "docs" / "img" / "rotation_fingers.png"
            Image.fromarray(np.concatenate(frames, axis=1)).save(path)
            print(f"frames at 0, 1.25 and 2.5 s of the tube: {path.relative_to(path.parents[2])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=["cw", "ccw"])
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="default 0 1 2 3 4; with --table, 0")
    parser.add_argument("--iterations", type=int, default=15)
    parser.add_argument("--table", action="store_true", help="every variant on every object: the paper's table 2")
    parser.add_argument("--objects", nargs="+", default=None, help="--table: objects (default all)")
    parser.add_argument("--fingers", action="store_true", help="the fingers alone turn each object")
    parser.add_argument("--through-graph", action="store_true",
                        help="learn each variant through the ROS graph and in process; compare")
    parser.add_argument("--trials", type=int, default=5, help="--table: evaluation trials per returned policy")
    parser.add_argument("--out", default=None,
                        help="run directories (default: a temporary directory; runs already there are resumed)")
    args = parser.parse_args()
    if args.fingers:
        return fingers()
    out = args.out or tempfile.mkdtemp(prefix="bench_rotation_")
    if args.through_graph:
        if args.variants == parser.get_default("variants"):
            args.variants = ["cw", "ccw", "cw-no-wrist"]
        args.seeds = args.seeds or [0]
        return through_graph(args, out)
    if args.table:
        from adroit_sim_node.scenes import OBJECTS

        args.seeds = args.seeds or [0]
        args.objects = args.objects or list(OBJECTS)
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
    name = ("bench_rotation_table" if "--table" in sys.argv
            else "bench_rotation_fingers" if "--fingers" in sys.argv
            else "bench_rotation_graph" if "--through-graph" in sys.argv else "bench_rotation")
    with recorded(name):
        main()
