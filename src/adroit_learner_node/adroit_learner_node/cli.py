"""The `adroit` command line.

    adroit learn TASK [--variant V] [--target P] [--iterations K] [--samples N] [--workers W]
                      [--seed S] [--out DIR] [--resume] [--config YAML] [--attach] [--no-video]
                      [--demo FILE.mcap] [--yaw-spread-deg D]
    adroit demo record --out FILE.mcap [--operator scripted --angle DEG [--timing T]]
    adroit evaluate POLICY_OR_DEMO --scene pickup (--angles A0:A1:STEP | --random N) [--trials M] --out DIR

`adroit learn` brings up the whole graph as real processes in lockstep (a sim
and a controller per worker, each pair in its own namespace, and the learner),
shows the progress with the current cost, and shuts everything down on
success, failure or Ctrl-C. With ``--attach`` it starts only the learner and
uses the sims and controllers already running (realtime or hardware).
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

from adroit_msgs_py import names
from adroit_learner_node.launcher import Graph, GraphError, worker_namespaces
from adroit_learner_node.run import RunSettings
from adroit_learner_node.studies import add_study_arguments, run_study
from adroit_learner_node.generalize.study import add_generalize_arguments, run_generalize
from adroit_learner_node.tasks import TASKS, make_task


def add_learn_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", choices=sorted(TASKS))
    parser.add_argument("--variant", default=None, help="task variant (default: the task's first)")
    parser.add_argument("--target", default=None, help="positioning target pose (curl | point)")
    parser.add_argument("--iterations", type=int, default=None, help="default 15 (pickup: 10)")
    parser.add_argument("--samples", type=int, default=5, help="samples per iteration")
    parser.add_argument("--workers", type=int, default=1, help="sim + controller pairs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="run directory (default runs/TASK-VARIANT)")
    parser.add_argument("--resume", action="store_true", help="continue from the run directory's checkpoint")
    parser.add_argument("--config", type=Path, default=None, help="learner configuration YAML")
    parser.add_argument("--attach", action="store_true", help="use an already running graph")
    parser.add_argument("--namespaces", nargs="*", default=None,
                        help="with --attach: the worker namespaces (default /adroit)")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4 of the final policy")
    parser.add_argument("--demo", type=Path, default=None,
                        help="pickup: start from this demonstration (.mcap); without it, from scratch")
    parser.add_argument("--yaw-spread-deg", type=float, default=0.0,
                        help="each episode's tube heading uniform within +- this of the task's, deg "
                             "(default 0: every episode at the task's heading)")


def learner_params(args, task, out: Path, namespaces: list[str]) -> dict:
    return {
        names.PARAM_TASK: task.name, names.PARAM_VARIANT: task.variant, "target": args.target or "",
        names.PARAM_ITERATIONS: args.iterations, names.PARAM_SAMPLES: args.samples,
        names.PARAM_OUTPUT_DIR: str(out.resolve()), names.PARAM_WORKERS: namespaces, "seed": args.seed,
        "resume": bool(args.resume), "config": str(args.config.resolve()) if args.config else "",
        "demo": str(args.demo.resolve()) if args.demo else "",
        "yaw_spread_deg": float(args.yaw_spread_deg),
    }


def start_workers(graph: Graph, task, namespaces: list[str]) -> None:
    """A lockstep sim and controller per namespace."""
    for ns in namespaces:
        graph.start("adroit_sim_node", "sim", ns, {names.PARAM_TIMING: names.TIMING_LOCKSTEP, **task.sim_params})
        graph.start("adroit_policy_node", "policy", ns, {
            names.PARAM_TIMING: names.TIMING_LOCKSTEP, names.PARAM_STATE_LAYOUT: task.layout.name,
            names.PARAM_EPISODE_TICKS: task.horizon,
        })


class Progress:
    """A progress bar fed by the learner's /diagnostics (iteration, cost, time left)."""

    def __init__(self, total: int, title: str):
        from tqdm import tqdm

        self.bar = tqdm(total=total, desc=title, unit="it", dynamic_ncols=True)
        self._done = 0

    def update(self, values: dict[str, str]) -> None:
        done = int(float(values.get("iteration", -1))) + 1
        if done > self._done:
            self.bar.update(done - self._done)
            self._done = done
        post = {k: f"{float(values[k]):.4g}" for k in ("cost_mean", "kl", "success_rate",
                                                        "final_joint_error_rad",
                                                        "final_object_angle_error_deg",
                                                        "lift_height_m") if k in values}
        self.bar.set_postfix(post)

    def close(self) -> None:
        self.bar.close()


def watch_progress(progress: Progress, stop: threading.Event) -> None:
    """Subscribe to /diagnostics and feed the learner's progress into the bar until `stop`."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from adroit_msgs_py import qos

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("adroit_cli_progress", context=context)

    def on_diag(msg) -> None:
        for status in msg.status:
            if status.name.startswith(f"{names.LEARNER_NODE}: progress"):
                progress.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diag, qos.DIAGNOSTICS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.2)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def run_learn(args) -> int:
    options = {"target": args.target} if args.target else {}
    if args.task == "pickup":
        options["demo"] = args.demo
        args.variant = args.variant or ("demo" if args.demo else "scratch")
    elif args.demo:
        raise ValueError("--demo: only the pickup task learns from a demonstration")
    if args.iterations is None:
        args.iterations = 10 if args.task == "pickup" else 15
    if args.workers < 1:
        raise ValueError(f"--workers: expected >= 1, got {args.workers}")
    task = make_task(args.task, args.variant, **options)
    out = args.out or Path("runs") / f"{task.name}-{task.variant}"
    try:  # the learner node's own check of these values, before any node starts
        RunSettings(args.iterations, args.samples, args.seed, out, yaw_spread_deg=args.yaw_spread_deg)
    except ValueError as exc:
        field, _, rest = str(exc).partition(":")
        raise ValueError(f"--{field.replace('_', '-')}:{rest}") from exc
    out.mkdir(parents=True, exist_ok=True)
    namespaces = (args.namespaces or [names.DEFAULT_NAMESPACE]) if args.attach else worker_namespaces(args.workers)
    progress = Progress(args.iterations, task.title)
    stop = threading.Event()
    watcher = threading.Thread(target=watch_progress, args=(progress, stop), daemon=True)
    watcher.start()
    code = 1
    try:
        with Graph(out / "logs") as graph:
            if not args.attach:
                start_workers(graph, task, namespaces)
            learner = graph.start("adroit_learner_node", "learner", names.DEFAULT_NAMESPACE,
                                  learner_params(args, task, out, namespaces))
            while learner.alive():
                for proc in graph.processes:
                    if proc is not learner and not proc.alive():
                        graph.check()
                time.sleep(0.2)
            code = 0 if learner.proc.returncode == 0 else 1
            if code != 0:
                print(f"\nlearner failed (exit {learner.proc.returncode}); log {learner.log_path}:\n{learner.tail()}",
                      file=sys.stderr)
    except GraphError as exc:
        print(f"\n{exc}", file=sys.stderr)
    except KeyboardInterrupt:
        print("\ninterrupted: every node stopped; `--resume` continues from the last checkpoint",
              file=sys.stderr)
        code = 130
    finally:
        stop.set()
        watcher.join(5)
        progress.close()
    if code == 0:
        summarize(out, task)
        if not args.no_video:
            render_final(out, task)
    return code


def summarize(out: Path, task) -> None:
    from adroit_learner_node.outputs import MetricsLog

    rows = MetricsLog(out / "metrics.jsonl").read()
    first, last = rows[0], rows[-1]
    key = task.figure_key
    print(f"{task.title}: cost {first['cost_mean']:.4g} -> {last['cost_mean']:.4g}, "
          f"{key} {first[key]:.4g} -> {last[key]:.4g} over {len(rows)} iterations; outputs in {out}")


def render_final(out: Path, task) -> Path:
    """An MP4 of the final policy's mean behaviour (no exploration noise)."""
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.sample_source import EpisodeRequest
    from adroit_policy_node.policy_files import load_policy
    from adroit_sim_node.render import render_states

    source = InProcessSampleSource(task.sim_params, task.layout)
    sample = source.run(load_policy(out / "policy.npz"), EpisodeRequest(noise_seed=0, noise_scale=0.0))
    source.close()
    path = render_states(sample.states, task.layout, task.sim_params[names.PARAM_SCENE],
                         out / "final_policy.mp4", gravity=task.sim_params.get(names.PARAM_GRAVITY, "against"))
    print(f"video of the final policy: {path}")
    return path


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    from adroit_learner_node.demo.bag import add_record_arguments
    from adroit_learner_node.demo.record_scripted import add_scripted_arguments

    record = parser.add_subparsers(dest="demo_command", required=True).add_parser(
        "record", help="record a demonstration (attach to a graph, or bring one up with --operator)")
    add_record_arguments(record)
    add_scripted_arguments(record)


def run_demo(args) -> int:
    """`adroit demo record`: attach mode (the recorder's), or the scripted operator's own graph."""
    if args.operator:
        from adroit_learner_node.demo.record_scripted import run_scripted_record

        return run_scripted_record(args)
    from adroit_learner_node.demo.bag import run_record

    return run_record(args)


def run_evaluate(args) -> int:
    from adroit_learner_node.evaluate import run_evaluate as evaluate

    return evaluate(args)


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    from adroit_learner_node.evaluate import add_evaluate_arguments as add

    add(parser)


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = argparse.ArgumentParser(prog="adroit", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    add_learn_arguments(sub.add_parser("learn", help="learn a task through the ROS graph"))
    add_demo_arguments(sub.add_parser("demo", help="record demonstrations"))
    add_evaluate_arguments(sub.add_parser("evaluate", help="success of a policy or demonstration (pickup)"))
    add_study_arguments(sub.add_parser("study", help="the paper's studies of section 6 (figures 6 and 7)"))
    add_generalize_arguments(sub.add_parser("generalize", help="the paper's section 8: generalisation over tube headings"))
    args = parser.parse_args(argv)
    try:
        return {"learn": run_learn, "demo": run_demo, "evaluate": run_evaluate,
                "study": run_study, "generalize": run_generalize}[args.command](args)
    except (ValueError, FileExistsError, NotADirectoryError) as exc:
        print(f"adroit {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
