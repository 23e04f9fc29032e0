"""`adroit learn TASK`: learn a task through the ROS graph.

It brings up the whole graph as real processes in lockstep (a sim and a
controller per worker, each pair in its own namespace, and the learner), shows
the progress with the current cost, and shuts everything down on success,
failure or Ctrl-C. With ``--attach`` it starts only the learner and uses the
sims and controllers already running (realtime or hardware). A ``--out`` that
holds a run without ``--resume``, or a ``--resume`` of another run there
(`adroit_learner_node.run.check_run_dir`), is refused before any node starts.

When the learner waits for a person to put the object in place (a hand that
cannot reset itself was brought back by homing; its ``learner: placement``
status on /diagnostics), the command shows what to do and, when stdin is a
terminal, confirms on Enter by calling the learner's ``~/confirm_reset``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

from adroit_policy_node.policy_files import load_policy
from adroit_sim_node.render import render_states
from adroit_sim_node.scenes import OBJECTS
from adroit_sim_node.settings import SimSettings

from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.launcher import Graph, GraphError, worker_namespaces
from adroit_learner_node.outputs import MetricsLog
from adroit_learner_node.progress import Progress
from adroit_learner_node.run import RunSettings, check_run_dir, learner_config, run_identity
from adroit_learner_node.sample_source import EpisodeRequest
from adroit_learner_node.tasks import TASKS, TaskSpec, make_task, pickup
from adroit_msgs_py import names, qos

PLACEMENT_STATUS = f"{names.LEARNER_NODE}: placement"
"""The learner's status while an episode waits for the object to be placed."""
PROGRESS_FIGURES = ("cost_mean", "kl", "success_rate", "final_joint_error_rad", "final_object_angle_error_deg",
                    "lift_height_m")
"""The learner's /diagnostics values shown beside the progress bar."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``adroit learn``."""
    parser.add_argument("task", choices=sorted(TASKS))
    parser.add_argument("--variant", default=None, help="task variant (default: the task's first)")
    parser.add_argument("--target", default=None, help="positioning target pose (curl | point)")
    parser.add_argument("--object", default=None, choices=list(OBJECTS),
                        help="rotation: the object in the hand (default tube)")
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
    parser.add_argument("--no-video", action="store_true", help="skip the MP4 of the returned policy")
    parser.add_argument("--demo", type=Path, default=None,
                        help="pickup: start from this demonstration (.mcap); without it, from scratch")
    parser.add_argument("--init", choices=pickup.DEMO_INITS, default="teleop",
                        help="with --demo: the first controller, the teleop law that made the demonstration "
                             "(default) or its commands with small noise (the paper's initialization)")
    parser.add_argument("--heading-spread", type=float, default=0.0, metavar="DEG",
                        help="each episode's tube heading uniform within +- this of the task's, deg "
                             "(default 0: every episode at the task's heading)")


def learner_params(args: argparse.Namespace, task: TaskSpec, out: Path, namespaces: list[str]) -> dict:
    """The learner node's ROS parameters for this command line."""
    return {
        names.PARAM_TASK: task.name, names.PARAM_VARIANT: task.variant, "target": args.target or "",
        "object": args.object or "", names.PARAM_ITERATIONS: args.iterations, names.PARAM_SAMPLES: args.samples,
        names.PARAM_OUTPUT_DIR: str(out.resolve()), names.PARAM_WORKERS: namespaces, "seed": args.seed,
        "resume": bool(args.resume), "config": str(args.config.resolve()) if args.config else "",
        "demo": str(args.demo.resolve()) if args.demo else "",
        "heading_spread_deg": float(args.heading_spread), "demo_init": args.init,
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


class PlacementPrompt:
    """The learner's request to place the object, shown once per wait; Enter confirms it.

    Messages go out through `say`; `on_status` follows the learner's placement status;
    `wanted` is set when Enter is pressed during a wait (`read_enter`, a terminal only).
    """

    def __init__(self, say=print, terminal: bool = False):
        self.say = say
        self.terminal = terminal
        self.service: str | None = None
        """The confirmation service while the learner waits, else None."""
        self.wanted = threading.Event()

    def on_status(self, status) -> None:
        """A ``learner: placement`` DiagnosticStatus (WARN: waiting, OK: placed)."""
        values = {kv.key: kv.value for kv in status.values}
        waiting = bool(values.get("waiting"))
        if waiting and self.service is None:
            self.service = values.get("service") or f"{names.DEFAULT_NAMESPACE}/{names.LEARNER_NODE}/confirm_reset"
            self.say(status.message + ("\n  press Enter once the object is in place" if self.terminal else ""))
        elif not waiting and self.service is not None:
            self.service = None
            self.wanted.clear()
            self.say(status.message)

    def read_enter(self, stdin) -> None:
        """Until stdin closes: each Enter during a wait asks for the confirmation."""
        for _ in iter(stdin.readline, ""):
            if self.service is not None:
                self.wanted.set()


def watch_progress(progress: Progress, stop: threading.Event) -> None:
    """Subscribe to /diagnostics and feed the learner's progress into the bar until `stop`; show
    placement requests and confirm them on Enter when stdin is a terminal."""
    import rclpy  # the ROS client library, loaded only by the commands that join the graph
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("adroit_cli_progress", context=context)
    prompt = PlacementPrompt(say=progress.bar.write, terminal=sys.stdin is not None and sys.stdin.isatty())
    if prompt.terminal:
        threading.Thread(target=prompt.read_enter, args=(sys.stdin,), daemon=True).start()
    clients: dict[str, object] = {}

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name.startswith(f"{names.LEARNER_NODE}: progress"):
                values = {kv.key: kv.value for kv in status.values}
                progress.set(int(float(values.get("iteration", -1))) + 1)
                progress.note(**{k: float(values[k]) for k in PROGRESS_FIGURES if k in values})
            elif status.name == PLACEMENT_STATUS:
                prompt.on_status(status)

    def confirm(service: str) -> None:
        future = clients[service].call_async(Trigger.Request())
        future.add_done_callback(lambda f: prompt.say(f"{service}: {f.result().message}" if f.result() else
                                                      f"{service}: no answer"))

    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diagnostics, qos.DIAGNOSTICS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)  # short: Ctrl-C waits for this loop to notice
        service = prompt.service
        if service is not None and service not in clients:  # made early: discovery is done by the Enter
            clients[service] = node.create_client(Trigger, service)
        if prompt.wanted.is_set() and service is not None:
            prompt.wanted.clear()
            confirm(service)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def resolve_task(args: argparse.Namespace) -> TaskSpec:
    """The task the arguments name, with their defaults filled in (ValueError names a bad one)."""
    options = {"target": args.target} if args.target else {}
    if args.object is not None:
        if args.task != "rotation":
            raise ValueError(f"--object {args.object}: only the rotation task takes another object")
        options["object"] = args.object
    if args.task == "pickup":
        options["demo"] = args.demo
        args.variant = args.variant or ("demo" if args.demo else "scratch")
    elif args.demo:
        raise ValueError("--demo: only the pickup task learns from a demonstration")
    if args.init != "teleop" and not args.demo:
        raise ValueError("--init: only a run from a demonstration (--demo FILE) has a first controller to choose")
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
        settings = RunSettings(args.iterations, args.samples, args.seed, out, resume=bool(args.resume),
                               heading_spread_deg=args.heading_spread, demo_init=args.init)
    except ValueError as exc:
        field, _, rest = str(exc).partition(":")
        raise ValueError(f"--{field.removesuffix('_deg').replace('_', '-')}:{rest}") from exc
    # The learner node's check of the run directory, made here too so that a used --out or a resume
    # of another run is refused before any node starts (FileExistsError, RunMismatch: exit 2).
    config = learner_config(task, args.config)
    check_run_dir(out, run_identity(task, settings, config), settings.resume, config)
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
    """An MP4 of the returned policy's mean behavior (no exploration noise)."""
    source = InProcessSampleSource(task.sim, task.layout)
    sample = source.run(load_policy(out / "policy.npz"), EpisodeRequest(noise_seed=0, noise_scale=0.0))
    source.close()
    path = render_states(sample.states, task.layout, task.sim.scene, out / "final_policy.mp4",
                         gravity=task.sim.gravity)
    print(f"video of the returned policy: {path}")
    return path
