"""`adroit learn TASK`: learn a task through the ROS graph.

It brings up the whole graph as real processes in lockstep (a sim and a
controller per worker, each pair in its own namespace, and the learner), shows
the progress with the current cost, and shuts everything down on success,
failure or Ctrl-C. With ``--attach`` it starts only the learner and uses the
sims and controllers already running (realtime or hardware).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

from adroit_msgs_py import names, qos
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.launcher import Graph, GraphError, worker_namespaces
from adroit_learner_node.outputs import MetricsLog
from adroit_learner_node.progress import Progress
from adroit_learner_node.run import RunSettings
from adroit_learner_node.sample_source import EpisodeRequest
from adroit_learner_node.tasks import TASKS, TaskSpec, make_task
from adroit_policy_node.policy_files import load_policy
from adroit_sim_node.render import render_states
from adroit_sim_node.settings import SimSettings

PROGRESS_FIGURES = ("cost_mean", "kl", "success_rate", "final_joint_error_rad", "final_object_angle_error_deg",
                    "lift_height_m")
"""The learner's /diagnostics values shown beside the progress bar."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``adroit learn``."""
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
    parser.add_argument("--heading-spread", type=float, default=0.0, metavar="DEG",
                        help="each episode's tube heading uniform within +- this of the task's, deg "
                             "(default 0: every episode at the task's heading)")


def learner_params(args: argparse.Namespace, task: TaskSpec, out: Path, namespaces: list[str]) -> dict:
    """The learner node's ROS parameters for this command line."""
    return {
        names.PARAM_TASK: task.name, names.PARAM_VARIANT: task.variant, "target": args.target or "",
        names.PARAM_ITERATIONS: args.iterations, names.PARAM_SAMPLES: args.samples,
        names.PARAM_OUTPUT_DIR: str(out.resolve()), names.PARAM_WORKERS: namespaces, "seed": args.seed,
        "resume": bool(args.resume), "config": str(args.config.resolve()) if args.config else "",
        "demo": str(args.demo.resolve()) if args.demo else "",
        "heading_spread_deg": float(args.heading_spread),
    }


def sim_node_parameters(sim: SimSettings) -> dict[str, object]:
    """The ROS parameters of a lockstep sim node with the settings `sim`."""
    return replace(sim, timing=names.TIMING_LOCKSTEP).ros_parameters(changed_only=True)


def start_workers(graph: Graph, task: TaskSpec, namespaces: list[str]) -> None:
    """A lockstep sim and controller per namespace."""
    for ns in namespaces:
        graph.start("adroit_sim_node", "sim", ns, sim_node_parameters(task.sim))
        graph.start("adroit_policy_node", "policy", ns, {
            names.PARAM_TIMING: names.TIMING_LOCKSTEP, names.PARAM_STATE_LAYOUT: task.layout.name,
            names.PARAM_EPISODE_TICKS: task.horizon,
        })


def watch_progress(progress: Progress, stop: threading.Event) -> None:
    """Subscribe to /diagnostics and feed the learner's progress into the bar until `stop`."""
    import rclpy  # the ROS client library, loaded only by the commands that join the graph
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("adroit_cli_progress", context=context)

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name.startswith(f"{names.LEARNER_NODE}: progress"):
                values = {kv.key: kv.value for kv in status.values}
                progress.set(int(float(values.get("iteration", -1))) + 1)
                progress.note(**{k: float(values[k]) for k in PROGRESS_FIGURES if k in values})

    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.2)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def resolve_task(args: argparse.Namespace) -> TaskSpec:
    """The task the arguments name, with their defaults filled in (ValueError names a bad one)."""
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
    return make_task(args.task, args.variant, **options)


def run(args: argparse.Namespace) -> int:
    """``adroit learn``: the exit status (0 done, 1 failed, 130 interrupted)."""
    task = resolve_task(args)
    out = args.out or Path("runs") / f"{task.name}-{task.variant}"
    try:  # the learner node's own check of these values, before any node starts
        RunSettings(args.iterations, args.samples, args.seed, out, heading_spread_deg=args.heading_spread)
    except ValueError as exc:
        field, _, rest = str(exc).partition(":")
        raise ValueError(f"--{field.removesuffix('_deg').replace('_', '-')}:{rest}") from exc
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


def summarize(out: Path, task: TaskSpec) -> None:
    """Print the first and last iteration's cost and task figure."""
    rows = MetricsLog(out / "metrics.jsonl").read()
    first, last = rows[0], rows[-1]
    key = task.figure_key
    print(f"{task.title}: cost {first['cost_mean']:.4g} -> {last['cost_mean']:.4g}, "
          f"{key} {first[key]:.4g} -> {last[key]:.4g} over {len(rows)} iterations; outputs in {out}")


def render_final(out: Path, task: TaskSpec) -> Path:
    """An MP4 of the final policy's mean behavior (no exploration noise)."""
    source = InProcessSampleSource(task.sim, task.layout)
    sample = source.run(load_policy(out / "policy.npz"), EpisodeRequest(noise_seed=0, noise_scale=0.0))
    source.close()
    path = render_states(sample.states, task.layout, task.sim.scene, out / "final_policy.mp4",
                         gravity=task.sim.gravity)
    print(f"video of the final policy: {path}")
    return path
