"""`ros2 run adroit_learner_node learner`: Algorithm 1 driving sim + controller workers over ROS.

The node only wires ROS to the ROS-free run (`adroit_learner_node.run`):
parameters in, a `RosSampleSource` over the worker namespaces, progress out on
/diagnostics and the log. The run itself executes in the main thread while a
multi-threaded executor spins the node, so service calls and sample
subscriptions complete while the learner waits on them (no deadlock).
"""

from __future__ import annotations

import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from adroit_msgs_py import names, qos
from adroit_learner_node.algorithm.config import load_config
from adroit_learner_node.demo.replay import load_demo
from adroit_learner_node.run import LearningRun, RunSettings
from adroit_learner_node.sample_source import RosSampleSource
from adroit_learner_node.tasks import make_task, pickup, task_config

_S, _I, _B = ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_BOOL
_D = ParameterType.PARAMETER_DOUBLE
_SA = ParameterType.PARAMETER_STRING_ARRAY

PARAMETERS = (
    (names.PARAM_TASK, "positioning", _S, "task: positioning | rotation | pickup"),
    (names.PARAM_VARIANT, "", _S, "task variant ('' = the task's default)"),
    ("target", "", _S, "positioning target pose ('' = the default)"),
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
)


class LearnerNode(Node):
    """Parameters, the ROS sample source and progress diagnostics of a learning run."""

    def __init__(self, **kwargs) -> None:
        super().__init__(names.LEARNER_NODE, **kwargs)
        for name, default, kind, text in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(name=name, type=kind, description=text,
                                                                      read_only=True))
        self._diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._start = time.monotonic()

    def p(self, name: str):
        return self.get_parameter(name).value

    def build_run(self) -> LearningRun:
        """The run the parameters describe; a bad parameter raises ValueError naming it."""
        options = {"target": self.p("target")} if self.p("target") else {}
        demo = self._demo()
        variant = self.p(names.PARAM_VARIANT) or None
        if self.p(names.PARAM_TASK) == "pickup":
            options["demo"] = demo
            variant = variant or ("demo" if demo is not None else "scratch")
        task = make_task(self.p(names.PARAM_TASK), variant, **options)
        config = load_config(self.p("config")) if self.p("config") else task_config(task.name)
        if task.name == "pickup" and not self.p("config"):
            config = pickup.learner_config(config)
        settings = self.run_settings()
        source = RosSampleSource(self, list(self.p(names.PARAM_WORKERS)), float(self.p("episode_timeout_s")))
        self.get_logger().info(f"waiting for workers {list(self.p(names.PARAM_WORKERS))}")
        source.wait_ready()
        initial = pickup.demo_learner(config, task, demo) if demo is not None and task.variant == "demo" else None
        return LearningRun(task, source, settings, config, on_iteration=self.report, initial=initial)

    def run_settings(self) -> RunSettings:
        """The `RunSettings` of the parameters (ValueError names a bad one)."""
        return RunSettings(self.p(names.PARAM_ITERATIONS), self.p(names.PARAM_SAMPLES), self.p("seed"),
                           self.p(names.PARAM_OUTPUT_DIR), self.p("resume"),
                           heading_spread_deg=float(self.p("heading_spread_deg")))

    def _demo(self):
        """The `demo` parameter's demonstration, or None."""
        if not self.p("demo"):
            return None
        return load_demo(self.p("demo"))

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


def main(args=None) -> int:
    rclpy.init(args=args)
    node = LearnerNode()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
    spinner.start()
    code, run = 0, None
    try:
        run = node.build_run()
        run.run()
        node.get_logger().info(f"done: {node.p(names.PARAM_OUTPUT_DIR)}")
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    except Exception as exc:  # reported, then the process fails: the CLI shows the reason
        node.get_logger().error(f"learning failed: {type(exc).__name__}: {exc}")
        code = 1
    finally:
        if run is not None:
            run.source.close()
        executor.shutdown()
        spinner.join(5)
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def _spin(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    sys.exit(main())
