"""`ros2 run adroit_learner_node learner`: Algorithm 1 driving sim + controller workers over ROS.

The node only wires ROS to the ROS-free run (`adroit_learner_node.run`):
parameters in, a `RosSampleSource` over the worker namespaces, progress out on
/diagnostics and the log. The run itself executes in the main thread while a
multi-threaded executor spins the node, so service calls and sample
subscriptions complete while the learner waits on them (no deadlock).

Object placement: when a sim answers ``reset`` with ``"method": "homing"`` (its
hand cannot reset itself) in a task with an object, a person must put the
object in place. The worker waits; the node publishes the status
``learner: placement`` (WARN, saying what to do and which service to call) on
/diagnostics every second, and goes on when someone calls its
``~/confirm_reset`` service (std_srvs/Trigger; ``adroit learn`` calls it when
Enter is pressed).
"""

from __future__ import annotations

import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from adroit_learner_node.demo.replay import load_demo
from adroit_learner_node.run import LearningRun, RunSettings, check_run_dir, learner_config, run_identity
from adroit_learner_node.sample_source import PlacementGate, RosSampleSource
from adroit_learner_node.tasks import make_task, pickup
from adroit_sim_node.scenes import DEFAULT_OBJECT
from adroit_msgs_py import names, qos
from adroit_msgs_py.node_main import (
    BackgroundSpinner,
    StopSignals,
    dump_stacks_on_sigusr1,
    stopped_by_signal_is_success,
)

_S, _I, _B = ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_BOOL
_D = ParameterType.PARAMETER_DOUBLE
_SA = ParameterType.PARAMETER_STRING_ARRAY

PARAMETERS = (
    (names.PARAM_TASK, "positioning", _S, "task: positioning | rotation | pickup"),
    (names.PARAM_VARIANT, "", _S, "task variant ('' = the task's default)"),
    ("target", "", _S, "positioning target pose ('' = the default)"),
    ("object", "", _S, "rotation: the object in the hand ('' = the default, tube)"),
    (names.PARAM_ITERATIONS, 15, _I, "iterations K of Algorithm 1"),
    (names.PARAM_SAMPLES, 5, _I, "samples N per iteration"),
    (names.PARAM_OUTPUT_DIR, "runs/learn", _S, "run directory (metrics, checkpoint, policy, plots)"),
    (names.PARAM_WORKERS, [names.DEFAULT_NAMESPACE], _SA, "worker namespaces, each a sim + controller pair"),
    ("seed", 0, _I, "run seed (episode seeds derive from it)"),
    ("resume", False, _B, "continue from the run directory's checkpoint"),
    ("config", "", _S, "learner configuration YAML ('' = defaults)"),
    ("episode_timeout_s", 120, _I, "how long to wait for one episode, s"),
    ("demo", "", _S, "pickup: demonstration recording (.mcap) to start from ('' = from scratch)"),
    ("heading_spread_deg", 0.0, _D, "each episode's tube heading uniform within +- this of the task's, deg "
                                    "(0 = every episode at the task's heading)"),
    ("demo_init", "teleop", _S, "pickup with a demonstration: the first controller, teleop (the teleop law "
                                "that made it) | commands (its commands with small noise, the paper's)"),
)
PLACEMENT_PERIOD_S = 1.0
"""How often the placement status is published while an episode waits for the object."""


class LearnerNode(Node):
    """Parameters, the ROS sample source and progress diagnostics of a learning run."""

    def __init__(self, **kwargs) -> None:
        super().__init__(names.LEARNER_NODE, **kwargs)
        for name, default, kind, text in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(name=name, type=kind, description=text,
                                                                      read_only=True))
        self._diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._start = time.monotonic()
        self.placement = PlacementGate(self._publish_placement, alive=lambda: rclpy.ok(context=self.context))
        self.confirm_service = self.resolve_service_name(names.CONFIRM_RESET)
        self.create_service(Trigger, names.CONFIRM_RESET, self._on_confirm_reset)
        self.create_timer(PLACEMENT_PERIOD_S, self._placement_tick)

    def p(self, name: str):
        return self.get_parameter(name).value

    def build_run(self) -> LearningRun:
        """The run the parameters describe; a bad parameter raises ValueError naming it."""
        options = {"target": self.p("target")} if self.p("target") else {}
        if self.p(names.PARAM_TASK) == "rotation" and self.p("object"):
            options["object"] = self.p("object")
        elif self.p("object") not in ("", DEFAULT_OBJECT):
            raise ValueError(f"object: only the rotation task takes another object, got {self.p('object')!r}")
        demo = self._demo()
        variant = self.p(names.PARAM_VARIANT) or None
        if self.p(names.PARAM_TASK) == "pickup":
            options["demo"] = demo
            variant = variant or ("demo" if demo is not None else "scratch")
        task = make_task(self.p(names.PARAM_TASK), variant, **options)
        config = learner_config(task, self.p("config"))
        settings = self.run_settings()
        # Before waiting for the workers: a run directory that holds another run is refused at once.
        check_run_dir(settings.out_dir, run_identity(task, settings, config), settings.resume, config)
        source = RosSampleSource(self, list(self.p(names.PARAM_WORKERS)), float(self.p("episode_timeout_s")),
                                 placement=self.placement if task.layout.has_object else None)
        self.get_logger().info(f"waiting for workers {list(self.p(names.PARAM_WORKERS))}")
        source.wait_ready()
        initial = (pickup.demo_learner(config, task, demo, settings.demo_init)
                   if demo is not None and task.variant == "demo" else None)
        return LearningRun(task, source, settings, config, on_iteration=self.report, initial=initial)

    def run_settings(self) -> RunSettings:
        """The `RunSettings` of the parameters (ValueError names a bad one)."""
        return RunSettings(self.p(names.PARAM_ITERATIONS), self.p(names.PARAM_SAMPLES), self.p("seed"),
                           self.p(names.PARAM_OUTPUT_DIR), self.p("resume"),
                           heading_spread_deg=float(self.p("heading_spread_deg")), demo_init=self.p("demo_init"))

    def _demo(self):
        """The `demo` parameter's demonstration, or None."""
        if not self.p("demo"):
            return None
        return load_demo(self.p("demo"))

    # ------------------------------------------------------------ placement
    def _on_confirm_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        released = self.placement.confirm()
        response.success = bool(released)
        response.message = (f"object placed: episodes go on in {released}" if released
                            else "nothing waits for the object now")
        self.get_logger().info(f"{self.confirm_service}: {response.message}")
        return response

    def _placement_tick(self) -> None:
        waiting = self.placement.waiting
        if waiting:
            self._publish_placement(waiting)

    def _publish_placement(self, waiting: list[str]) -> None:
        """The placement status: WARN while episodes wait for the object, OK once it is placed."""
        if waiting:
            message = (f"place the object for the next episode of {', '.join(waiting)}, then call "
                       f"{self.confirm_service} (`ros2 service call {self.confirm_service} std_srvs/srv/Trigger`, "
                       f"or press Enter in `adroit learn`)")
            self.get_logger().warning(message, throttle_duration_sec=10.0)
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if waiting else DiagnosticStatus.OK,
                                  name=f"{self.get_name()}: placement", hardware_id="learner",
                                  message=message if waiting else "object placed; episodes go on",
                                  values=[KeyValue(key="waiting", value=",".join(waiting)),
                                          KeyValue(key="service", value=self.confirm_service)])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)

    def report(self, row: dict) -> None:
        """Log and publish one iteration's progress."""
        total = self.p(names.PARAM_ITERATIONS)
        done = row["iteration"] + 1
        elapsed = time.monotonic() - self._start
        left = elapsed / max(done, 1) * (total - done)
        keys = ("iteration", "cost_mean", "cost_std", "kl", "eta", "step_mult", "model_spread", "success_rate",
                "final_joint_error_rad", "final_object_angle_error_deg", "lift_height_m")
        values = {k: row[k] for k in keys if k in row}
        self.get_logger().info(
            f"iteration {done}/{total}: cost {row['cost_mean']:.4g} +/- {row['cost_std']:.3g}, "
            f"kl {row['kl']:.3g}, eta {row['eta']:.3g}, step_mult {row['step_mult']:.3g}, "
            f"{left:.0f} s left")
        kept = bool(row.get("kept_previous"))
        if kept:
            self.get_logger().warning(
                f"iteration {done}: the previous controller is kept (no admissible eta for the fitted "
                f"dynamics, or the KL search ended over its budget; model_spread {row.get('model_spread')})")
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if kept else DiagnosticStatus.OK,
                                  name=f"{self.get_name()}: progress",
                                  message=f"iteration {done}/{total}" + (" (previous controller kept)" if kept else ""),
                                  hardware_id="learner")
        status.values = [KeyValue(key=k, value=repr(v)) for k, v in values.items()]
        status.values += [KeyValue(key="iterations", value=str(total)),
                          KeyValue(key="time_left_s", value=f"{left:.1f}")]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(msg)


@stopped_by_signal_is_success
def main(args=None) -> int:
    dump_stacks_on_sigusr1()
    stops = StopSignals()
    rclpy.init(args=args)
    node = LearnerNode()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    spinner = BackgroundSpinner(executor).start()
    code, run = 0, None
    try:
        run = node.build_run()
        run.run()
        node.get_logger().info(f"done: {node.p(names.PARAM_OUTPUT_DIR)}")
    except (KeyboardInterrupt, Exception) as exc:  # a failure is reported; the CLI shows the reason
        stops.cleaning_up()
        if isinstance(exc, (KeyboardInterrupt, ExternalShutdownException)) or not rclpy.ok():
            # SIGINT or SIGTERM (whatever call it interrupted): an orderly stop, not a failure;
            # the checkpoint of the last finished iteration is on disk.
            print("learner stopped; --resume continues from the last checkpoint", file=sys.stderr)
        else:
            node.get_logger().error(f"learning failed: {type(exc).__name__}: {exc}")
            code = 1
    finally:
        stops.cleaning_up()
        if run is not None:
            run.source.close()
        spinner.stop()
        node.destroy_node()
        rclpy.try_shutdown()
        stops.finished()
    return code


if __name__ == "__main__":
    sys.exit(main())
