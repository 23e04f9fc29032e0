"""The scripted operator as a ROS node: glove joint angles on ``glove/joint_states``.

    ros2 run adroit_learner_node operator --ros-args -r __ns:=/adroit \\
        -p heading_rad:=0.0 -p timing:=lockstep

It plays `ScriptedOperator` (sensor_msgs/JointState, the hand's joint names,
position only), to be turned into valve commands by the teleop node. The script
starts on the ``glove/start`` service (std_srvs/Trigger) or, with
``autostart:=true``, at the first hand frame. In lockstep the service refuses
(success false) until the node's ``joint_states`` subscription and its glove
publisher have matched their peers, since a lost frame 0 would stall the graph.

* lockstep: script time is frame time. The node answers every ``joint_states``
  frame with one glove message stamped with that frame's stamp, which is the one
  message the lockstep teleop node answers that frame with. Once started, the
  next frame is step 0 and the frame stamped t_k is step
  k = round((t_k - t_0) / CONTROL_PERIOD_S), played as `ScriptedOperator.glove_at_step`
  (k), exactly as the in-process `demonstrate`; before the start every frame
  gets the glove of step 0. If no frame follows for `RESEND_PERIOD_S` (wall),
  the last glove message is sent again, unchanged (stamp included), so a teleop
  node whose subscription matched late still gets the message its frame waits
  for; the teleop node and the loader ignore the duplicate.
* realtime: a ``rate_hz`` timer publishes the glove of the wall time since the
  start (of t = 0 before it), stamped with the ROS clock.

After the script's end it keeps holding the final pose.

/diagnostics (1 Hz, `adroit_policy_node.node_diagnostics`): whether the script runs, its step or
time, and the counts of glove messages, resends, frames and rejected frames as values; WARN
for a few seconds after a rejected (malformed) hand frame, OK otherwise.
"""

from __future__ import annotations

import time

from adroit_policy_node.health import LEVEL_WARN
from adroit_policy_node.node_diagnostics import NodeDiagnostics
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, sensors
from adroit_msgs_py.node_base import AdroitNode
from adroit_msgs_py.node_main import ParameterRefused, run_node
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_learner_node.demo.operator import ScriptedOperator

START_SERVICE = "glove/start"
"""std_srvs/Trigger: start (or restart) the script."""
OPERATOR_NODE = "scripted_operator"
PARAM_HEADING = "heading_rad"
"""The node's parameter: the tube's initial heading as the operator sees it, rad."""
RESEND_PERIOD_S = 0.5
"""Lockstep: wall time without a new frame after which the last glove message is sent again."""
PERIOD_NS = round(CONTROL_PERIOD_S * 1e9)
"""The lockstep sim's frame period (one control period per command), ns."""


class OperatorNode(AdroitNode):
    """Publishes the scripted operator's glove angles; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(OPERATOR_NODE, **kwargs)
        self.declare_parameter(PARAM_HEADING, 0.0, ParameterDescriptor(
            description="the tube's initial heading as the operator sees it, rad", read_only=True))
        self.declare_parameter(names.PARAM_TIMING, names.TIMING_LOCKSTEP, ParameterDescriptor(
            description="lockstep: one glove message per sim frame, stamped with it; realtime: on wall time",
            read_only=True))
        self.declare_parameter("rate_hz", 100.0, ParameterDescriptor(
            description="realtime glove publishing rate, Hz", read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=1000.0, step=0.0)]))
        self.declare_parameter("autostart", False, ParameterDescriptor(
            description="start at the first hand frame instead of on glove/start", read_only=True))
        self.operator = ScriptedOperator(float(self.get_parameter(PARAM_HEADING).value))
        timing = self.get_parameter(names.PARAM_TIMING).value
        if timing not in names.TIMINGS:
            raise ParameterRefused(names.PARAM_TIMING, f"expected one of {names.TIMINGS}, got {timing!r}")
        self.lockstep = timing == names.TIMING_LOCKSTEP
        self._armed = bool(self.get_parameter("autostart").value)
        self._t0: float | None = None  # realtime: monotonic time of the start
        self._frame0_ns: int | None = None  # lockstep: stamp of the script's step 0
        self._last: JointState | None = None
        self._quiet = False
        self.counts = {"glove_messages": 0, "resends": 0, "frames": 0, "rejected_frames": 0}
        self._step = 0
        self._glove = self.create_publisher(JointState, names.GLOVE_JOINT_STATES, qos.COMMAND)
        hand_qos = qos.LOCKSTEP if self.lockstep else qos.SENSOR_SUB
        self._frames = self.create_subscription(JointState, names.JOINT_STATES, self._on_frame, hand_qos)
        self.create_service(Trigger, START_SERVICE, self._on_start)
        if self.lockstep:
            self.create_steady_timer(RESEND_PERIOD_S, self._resend)
        else:
            self.create_steady_timer(1.0 / float(self.get_parameter("rate_hz").value), self._on_timer)
        self.diagnostics = NodeDiagnostics(self, "adroit_scripted_operator", self._status_values)

    def connected(self) -> bool:
        """Whether a hand publisher and a glove subscriber are matched (lockstep needs both for frame 0)."""
        return self._frames.get_publisher_count() > 0 and self._glove.get_subscription_count() > 0

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.lockstep and not self.connected():
            response.success = False
            response.message = ("not started: no hand frame publisher or no glove subscriber matched yet; "
                                "frame 0 would be lost (call again)")
            return response
        self._armed, self._t0, self._frame0_ns = True, None, None
        if not self.lockstep:
            self._t0 = time.monotonic()
        response.success = True
        response.message = f"scripted pickup of {self.operator.duration_s} s started"
        return response

    def _on_frame(self, msg: JointState) -> None:
        if not self.lockstep:
            if self._armed and self._t0 is None:
                self._t0 = time.monotonic()
            return
        try:
            stamp = sensors.JOINTS.from_msg(msg).stamp_ns
        except ValueError as err:  # a malformed frame is not answered; it never ends the node
            self.counts["rejected_frames"] += 1
            self.diagnostics.health.event("rejected", LEVEL_WARN, f"rejected a {names.JOINT_STATES} frame: {err}")
            self.get_logger().warning(f"rejected a {names.JOINT_STATES} frame: {err}", throttle_duration_sec=1.0)
            return
        self.counts["frames"] += 1
        if self._armed and self._frame0_ns is None:
            self._frame0_ns = stamp
        self._step = self.step_of(stamp)
        self._last = sensors.GLOVE.to_msg(stamp, position=self.operator.glove_at_step(self._step))
        self._quiet = False
        self._publish(self._last)

    def _publish(self, msg: JointState) -> None:
        self._glove.publish(msg)
        self.counts["glove_messages"] += 1

    def _status_values(self) -> dict[str, object]:
        if self.lockstep:
            t_s = self._step * CONTROL_PERIOD_S if self._frame0_ns is not None else 0.0
        else:
            t_s = 0.0 if self._t0 is None else time.monotonic() - self._t0
        started = self._frame0_ns is not None if self.lockstep else self._t0 is not None
        return {**self.counts, "armed": self._armed, "started": started, "script_time_s": f"{t_s:.3f}",
                "finished": started and t_s >= self.operator.duration_s,
                "timing": names.TIMING_LOCKSTEP if self.lockstep else names.TIMING_REALTIME}

    def step_of(self, stamp_ns: int) -> int:
        """Lockstep: the script step of the frame stamped `stamp_ns` (0 until the script starts)."""
        if self._frame0_ns is None:
            return 0
        return max(0, round((stamp_ns - self._frame0_ns) / PERIOD_NS))

    def _resend(self) -> None:
        """Lockstep: send the last glove message again if no frame came for a whole period."""
        if self._quiet and self._last is not None:
            self._publish(self._last)
            self.counts["resends"] += 1
        self._quiet = True

    def _on_timer(self) -> None:
        """Realtime: the glove of the wall time since the start (t = 0 before it)."""
        t_s = 0.0 if self._t0 is None else time.monotonic() - self._t0
        self._publish(sensors.GLOVE.to_msg(self.get_clock().now().nanoseconds, position=self.operator.glove(t_s)))


def main(args=None) -> int:
    """`ros2 run adroit_learner_node operator` (see adroit_msgs_py.node_main)."""
    return run_node(OperatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
