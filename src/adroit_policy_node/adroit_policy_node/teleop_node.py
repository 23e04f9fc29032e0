"""Glove teleoperation node (`ros2 run adroit_policy_node teleop`), the paper's equation 2.

Subscribes to the glove's joint angles q^c (``glove/joint_states``, the hand's
joint names in any order, matched by name; position only) and the hand's
``joint_states``; it answers every
``joint_states`` frame with
u = clip(gain * J_tendon (q - q^c + damping_s * qdot), -1, 1) on
``valve_commands`` (`JointServo`; ``damping_s:=0.0`` is equation 2 exactly,
the default adds a velocity term, see `adroit_policy_node.teleop`). Answering each
hand frame makes the same node drive a realtime sim (at its publish rate) and a
lockstep sim (one control period per frame). Which glove reading answers a frame:

* realtime: the newest one; without a reading newer than ``max_glove_age_s``
  (wall time) it sends `SAFE_COMMAND` instead.
* lockstep: exactly the glove message whose header stamp equals the frame's stamp
  (the scripted operator stamps its glove angles with the frame they answer), so a
  lockstep run does not depend on which of the two messages arrives first. A frame
  waits for its glove message (`GloveForFrame`); a frame still waiting after
  ``max_glove_age_s`` is reported in the log. The wait cannot be replaced by a
  safe command without making a lockstep run depend on the machine's load.

J_tendon is read by tendon name from the sim's model (`adroit_sim_node.model.tendon_jacobian`).

/diagnostics (1 Hz, `node_diagnostics`): WARN while no glove reading is fresh (realtime: the
node sends the safe command) or a frame waits too long for its glove message (lockstep), and
for a few seconds after a rejected message; OK again once that clears. The counters (commands,
safe commands, glove messages, rejected input) and the glove's age are values.
"""

from __future__ import annotations

import time

import numpy as np
from adroit_msgs_py.node_base import AdroitNode
from adroit_msgs_py.node_main import ParameterRefused, run_node
from adroit_sim_node.joint_servo import DEFAULT_DAMPING_S, DEFAULT_GAIN, JointServo
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from adroit_msgs_py import names, qos, sensors
from adroit_policy_node.episode import SAFE_COMMAND
from adroit_policy_node.health import LEVEL_WARN
from adroit_policy_node.node_diagnostics import NodeDiagnostics
from adroit_policy_node.teleop import GloveForFrame

PARAM_MAX_GLOVE_AGE = "max_glove_age_s"
PARAM_DAMPING = "damping_s"
WAIT_CHECK_PERIOD_S = 1.0
"""Wall period of the lockstep check for a frame that waits too long for its glove message."""


def _descriptor(description: str, low: float, high: float, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, read_only=read_only, floating_point_range=[
        FloatingPointRange(from_value=low, to_value=high, step=0.0)])


def load_tendon_jacobian() -> np.ndarray:
    """(40, 24) tendon length coefficients (m/rad) from the sim package's model."""
    try:
        from adroit_sim_node.model import tendon_jacobian
    except ImportError as err:
        raise RuntimeError(f"teleop needs adroit_sim_node.model.tendon_jacobian for J_tendon: {err}") from err
    return tendon_jacobian()


class TeleopNode(AdroitNode):
    """u = clip(k J_tendon (q - q^c), -1, 1) on every hand frame (see the module docstring)."""

    def __init__(self, jacobian: np.ndarray | None = None, **kwargs):
        super().__init__(names.TELEOP_NODE, **kwargs)
        self.declare_parameter(names.PARAM_TELEOP_GAIN, DEFAULT_GAIN, _descriptor(
            "k of u = k J_tendon (q - q^c + d qdot), 1/m (same for every cylinder)", 1e-6, 1e6))
        self.declare_parameter(PARAM_DAMPING, DEFAULT_DAMPING_S, _descriptor(
            "d of u = k J_tendon (q - q^c + d qdot), s; 0 = the paper's equation 2", 0.0, 10.0))
        self.declare_parameter(PARAM_MAX_GLOVE_AGE, 0.5, _descriptor(
            "realtime: glove readings older than this (s, wall time) are ignored: safe command; "
            "lockstep: a frame waiting this long for its glove message is reported", 0.001, 3600.0))
        self.declare_parameter(names.PARAM_TIMING, names.TIMING_REALTIME, ParameterDescriptor(
            description="lockstep: reliable hand frames, each answered with the glove message stamped "
                        "for it; realtime: best-effort, the newest glove reading", read_only=True))
        timing = self.get_parameter(names.PARAM_TIMING).value
        if timing not in names.TIMINGS:
            raise ParameterRefused(names.PARAM_TIMING, f"expected one of {names.TIMINGS}, got {timing!r}")
        self.lockstep = timing == names.TIMING_LOCKSTEP
        self._jacobian = load_tendon_jacobian() if jacobian is None else jacobian
        self._glove: tuple[np.ndarray, float] | None = None
        self.pairing = GloveForFrame()
        self._waiting_since = 0.0
        self.dropped = 0
        self.counts = {"commands": 0, "safe_commands": 0, "glove_messages": 0, "frames": 0}
        self._last_rejected = ""
        sub_qos = qos.LOCKSTEP if self.lockstep else qos.SENSOR_SUB
        self._commands = self.create_publisher(Float64MultiArray, names.VALVE_COMMANDS, qos.COMMAND)
        self.create_subscription(JointState, names.GLOVE_JOINT_STATES, self._on_glove, sub_qos)
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joints, sub_qos)
        if self.lockstep:
            self.create_steady_timer(WAIT_CHECK_PERIOD_S, self._report_waiting)
        self.diagnostics = NodeDiagnostics(self, "adroit_teleop", self._status_values, self._update_conditions)
        self.get_logger().info(f"teleop ready: gain {self._gain()} 1/m, damping "
                               f"{self.get_parameter(PARAM_DAMPING).value} s, timing {timing}")

    def _gain(self) -> float:
        return float(self.get_parameter(names.PARAM_TELEOP_GAIN).value)

    def _on_glove(self, msg: JointState) -> None:
        try:
            reading = sensors.GLOVE.from_msg(msg)
        except ValueError as err:
            self._drop(names.GLOVE_JOINT_STATES, err)
            return
        self.counts["glove_messages"] += 1
        if self.lockstep:
            self._answer(self.pairing.add_glove(reading.stamp_ns, reading.position))
        else:
            self._glove = (reading.position, time.monotonic())

    def _on_joints(self, msg: JointState) -> None:
        try:
            reading = sensors.JOINTS.from_msg(msg)
        except ValueError as err:
            self._drop(names.JOINT_STATES, err)
            return
        self.counts["frames"] += 1
        if self.lockstep:
            self._waiting_since = time.monotonic()
            self._answer(self.pairing.add_frame(reading.stamp_ns, reading))
        else:
            self._send(self._realtime_command(reading))

    def _send(self, u: np.ndarray) -> None:
        self._commands.publish(sensors.valves_to_msg(u))
        self.counts["commands"] += 1
        if u is SAFE_COMMAND:
            self.counts["safe_commands"] += 1

    def _answer(self, matched: tuple[sensors.JointReading, np.ndarray] | None) -> None:
        """Lockstep: publish the command of a frame paired with its glove angles."""
        if matched is not None:
            frame, q_glove = matched
            self._send(self._mapping().command(frame.position, q_glove, frame.velocity))

    def _realtime_command(self, reading: sensors.JointReading) -> np.ndarray:
        max_age = self.get_parameter(PARAM_MAX_GLOVE_AGE).value
        if self._glove is None or time.monotonic() - self._glove[1] > max_age:
            return SAFE_COMMAND
        return self._mapping().command(reading.position, self._glove[0], reading.velocity)

    def _mapping(self) -> JointServo:
        """Built per command so changed parameters apply at once; the cost is a 40x24 matvec."""
        return JointServo(self._jacobian, self._gain(), self.get_parameter(PARAM_DAMPING).value)

    def _report_waiting(self) -> None:
        """Lockstep: log a frame that has waited longer than max_glove_age_s for its glove message."""
        stamp = self.pairing.waiting_ns
        if stamp is None or time.monotonic() - self._waiting_since <= self.get_parameter(PARAM_MAX_GLOVE_AGE).value:
            return
        self.get_logger().warning(
            f"frame {stamp} ns waits for the glove message stamped {stamp} ns "
            f"(newest glove message kept: {self.pairing.newest_glove_ns}); is the operator running?",
            throttle_duration_sec=5.0)

    def _glove_age_s(self) -> float | None:
        return None if self._glove is None else time.monotonic() - self._glove[1]

    def _update_conditions(self) -> None:
        """The level of now: a stale glove (realtime) or a frame waiting for its glove (lockstep)."""
        max_age = self.get_parameter(PARAM_MAX_GLOVE_AGE).value
        stale = None
        if not self.lockstep and ((age := self._glove_age_s()) is None or age > max_age):
            stale = (f"no glove reading on {names.GLOVE_JOINT_STATES} in the last {max_age:g} s: "
                     "hand frames are answered with the safe command")
        elif self.lockstep and self.pairing.waiting_ns is not None and (
                time.monotonic() - self._waiting_since > max_age):
            stale = f"frame {self.pairing.waiting_ns} ns waits for its glove message (is the operator running?)"
        self.diagnostics.health.condition("glove", LEVEL_WARN, stale)

    def _status_values(self) -> dict[str, object]:
        age = self._glove_age_s()
        waiting = self.pairing.waiting_ns
        return {**self.counts, "rejected_messages": self.dropped, "last_rejected": self._last_rejected,
                "glove_age_s": "" if age is None else f"{age:.3f}", "timing": names.TIMING_LOCKSTEP
                if self.lockstep else names.TIMING_REALTIME, "waiting_frame_ns": "" if waiting is None else waiting}

    def _drop(self, topic: str, err: ValueError) -> None:
        self.dropped += 1
        self._last_rejected = f"{topic}: {err}"
        self.diagnostics.health.event("rejected", LEVEL_WARN, f"rejected a {topic} message: {err}")
        self.get_logger().warning(f"dropped malformed {topic} message: {err}", throttle_duration_sec=1.0)


def main(args: list[str] | None = None) -> int:
    """`ros2 run` entry point (see adroit_msgs_py.node_main for the executor choice)."""
    return run_node(TeleopNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
