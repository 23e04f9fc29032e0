"""The sim node: publishes a `HandDriver` as ADROIT hardware (docs/sim.md, docs/architecture.md).

Only wiring: parameters (`node_params`, onto `settings.SimSettings`), the driver
(`settings.open_driver`), publishers of the sensor topics, /clock and /diagnostics,
the valve-command subscription, the reset service and, in realtime, the pacing timer.

* lockstep: ``reset`` publishes frame 0 (every sensor topic with one stamp, and
  /clock) before it answers. A reliable volatile writer drops what it publishes
  before it has matched a reader, so the reset first waits, at most
  ``reset_match_timeout_s``, until every subscriber the graph knows of each sensor
  topic (and at least one of joint_states) is matched and, if the subscribers changed
  since the last reset, have stayed the same for `RESET_SETTLE_S` (a participant's
  readers are discovered one after another); a controller started just
  before the first reset then gets that frame. The response names any topic still
  unmatched; each accepted valve command advances exactly
  `STEPS_PER_PERIOD` physics steps and publishes the next frame. Sim time
  never goes backwards: a reset takes one control period, so every stamp is unique;
  the reset response's message is JSON with frame 0's ``stamp_ns``.
* realtime: a timer at ``publish_rate`` steps the physics to the wall clock,
  holds the last command and publishes with the ROS clock's stamps. No valid
  command for ``command_timeout_s`` vents every valve (watchdog).

Bad input: a command of the wrong length or with NaN/inf is rejected (it never
reaches the driver; in lockstep time does not advance), counted, logged
(throttled) and reported; out-of-range values are clipped and counted; a
physics instability resets the driver to the initial state, is reported, and
the reset state is published instead of the diverged one.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, sensors
from adroit_msgs_py.layout import N_CYLINDERS
from adroit_msgs_py.node_main import run_node
from adroit_msgs_py.stamps import to_time_msg
from adroit_msgs_py.timing import STEPS_PER_PERIOD
from adroit_sim_node.driver import (
    ConfigurationError,
    HandDriver,
    HandReading,
    SimulationUnstable,
    UnsupportedOperation,
    resolve_driver,
)
from adroit_sim_node.node_params import SimParameters
from adroit_sim_node.settings import open_driver

NODE_NAME = names.SIM_NODE
MAX_CATCH_UP_S = 0.1
"""Realtime: most physics time stepped in one timer tick; beyond it the sim slips (counted)."""
DIAGNOSTICS_PERIOD_S = 1.0
EVENT_REPORT_MIN_INTERVAL_S = 0.2
RESET_SETTLE_S = 0.2
"""Lockstep reset: after the subscribers seen change, how long they must stay the same before
frame 0 goes out. A participant's readers are discovered one after another, so a reset that
finds the first matched may not yet see the rest."""


@dataclass
class Counters:
    """What /diagnostics reports (since start)."""

    steps: int = 0
    frames: int = 0
    resets: int = 0
    rejected_commands: int = 0
    clipped_commands: int = 0
    clipped_values: int = 0
    watchdog_trips: int = 0
    instability_resets: int = 0
    realtime_overruns: int = 0


class SimNode(Node):
    """Simulated (or real, with a hardware driver) ADROIT hand on the ROS graph."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.params = SimParameters(self)
        self.timing = self.params.value(names.PARAM_TIMING)
        self.lockstep = self.timing == names.TIMING_LOCKSTEP
        self.counters = Counters()
        self._lock = threading.Lock()
        self._draw = 0
        self._waited_out: dict[str, int] = {}  # topic -> subscriber count a reset waited out
        self._seen_at_reset: tuple[tuple[int, int], ...] = ()  # `_subscribers()` at the last reset
        self._last_event: str = ""
        self._last_level = DiagnosticStatus.OK
        self._last_report = 0.0
        self.driver = self._start_driver()
        self._vented = False
        self._last_command = time.monotonic()
        self._create_interfaces()
        self.get_logger().info(
            f"driver {self.driver.name!r}, scene {self.params.value(names.PARAM_SCENE)!r}, "
            f"timing {self.timing!r}")

    # -- set-up ----------------------------------------------------------------
    def _start_driver(self) -> HandDriver:
        settings = self.params.settings()
        kind = resolve_driver(settings.driver)
        if self.lockstep and not (kind.supports_step and kind.supports_reset):
            raise ConfigurationError(f"timing lockstep needs a driver that can step and reset; "
                                     f"{kind.name!r} cannot")
        driver = open_driver(settings)
        if driver.supports_reset:
            driver.reset(self._next_initial())
        return driver

    def _create_interfaces(self) -> None:
        sensor_qos = qos.LOCKSTEP if self.lockstep else qos.SENSOR_PUB
        self._pub_joints = self.create_publisher(JointState, names.JOINT_STATES, sensor_qos)
        self._pub_cylinders = self.create_publisher(JointState, names.CYLINDER_STATES, sensor_qos)
        self._pub_tactile = self.create_publisher(JointState, names.TACTILE_STATES, sensor_qos)
        self._has_object = self.params.settings().driver_config().scene.has_object
        if self._has_object:
            self._pub_markers = self.create_publisher(PoseArray, names.MOCAP_MARKERS, sensor_qos)
            self._pub_pose = self.create_publisher(PoseStamped, names.MOCAP_OBJECT_POSE, sensor_qos)
            self._pub_twist = self.create_publisher(TwistStamped, names.MOCAP_OBJECT_TWIST, sensor_qos)
        self._pub_clock = self.create_publisher(Clock, names.CLOCK, qos.CLOCK) if self.lockstep else None
        self._pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        hw = MutuallyExclusiveCallbackGroup()  # everything that touches the driver
        self.create_subscription(Float64MultiArray, names.VALVE_COMMANDS, self._on_command,
                                 qos.LOCKSTEP if self.lockstep else qos.COMMAND, callback_group=hw)
        self.create_service(Trigger, names.RESET, self._on_reset, callback_group=hw)
        if not self.lockstep:
            self._t0 = time.monotonic()
            self._stepped = 0
            period = 1.0 / self.params.value(names.PARAM_PUBLISH_RATE)
            self.create_timer(period, self._on_realtime_tick, callback_group=hw)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self.add_post_set_parameters_callback(self._on_parameters_set)

    def _next_initial(self):
        initial = self.params.settings().initial_state(self._draw)
        self._draw += 1
        return initial

    def _on_parameters_set(self, params) -> None:
        """Apply accepted run-time changes (pneumatics, noise now; initial state at the next reset)."""
        if self.params.initial_changed:
            self._draw = 0
            self.params.initial_changed = False
        with self._lock:
            try:
                self.driver.update(self.params.settings().driver_config())
            except UnsupportedOperation as exc:
                self.get_logger().warning(f"parameter change not applied: {exc}")

    # -- commands --------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            u = sensors.valves_from_msg(msg)
        except ValueError as exc:
            self.counters.rejected_commands += 1
            self.get_logger().warning(f"rejected valve command: {exc}", throttle_duration_sec=1.0)
            self._report_event(f"rejected command: {exc}")
            return
        with self._lock:
            clipped = self.driver.write(u)
            if clipped:
                self.counters.clipped_commands += 1
                self.counters.clipped_values += clipped
                self.get_logger().warning(f"clipped {clipped} valve commands to [-1, 1]",
                                          throttle_duration_sec=1.0)
            if self.lockstep:
                self._advance(STEPS_PER_PERIOD)
                self._publish_frame(self.driver.read())
            else:
                self._last_command = time.monotonic()
                if self._vented:
                    self._vented = False
                    self.get_logger().info("valve commands resumed; watchdog cleared")

    def _advance(self, n: int) -> None:
        """Step the driver; on instability reset it to the initial state and report."""
        try:
            self.driver.step(n)
            self.counters.steps += n
        except SimulationUnstable as exc:
            self.counters.instability_resets += 1
            self.get_logger().error(f"{exc}; resetting to the initial state")
            self.driver.reset(self._next_initial())
            self._report_event(f"instability reset: {exc}", level=DiagnosticStatus.ERROR)

    # -- reset -----------------------------------------------------------------
    def _sensor_publishers(self) -> list:
        pubs = [self._pub_joints, self._pub_cylinders, self._pub_tactile]
        if self._has_object:
            pubs += [self._pub_markers, self._pub_pose, self._pub_twist]
        return pubs

    def _unmatched(self) -> dict[str, int]:
        """Sensor topics with fewer matched subscribers than the graph shows (joint_states: than one).

        Maps each to the count it waits for. A topic already waited out at that count
        (a reader with incompatible QoS never matches) is not waited for again.
        """
        out = {}
        for pub in self._sensor_publishers():
            wanted = max(self.count_subscribers(pub.topic_name), int(pub is self._pub_joints))
            if pub.get_subscription_count() < wanted and self._waited_out.get(pub.topic_name) != wanted:
                out[pub.topic_name] = wanted
        return out

    def _subscribers(self) -> tuple[tuple[int, int], ...]:
        """(subscribers the graph shows, matched subscribers) of each sensor topic."""
        return tuple((self.count_subscribers(pub.topic_name), pub.get_subscription_count())
                     for pub in self._sensor_publishers())

    def _wait_matched(self) -> list[str]:
        """Lockstep: wait, at most reset_match_timeout_s, for `_unmatched` to empty and, if the
        subscribers changed since the last reset, for them to stay the same for `RESET_SETTLE_S`;
        returns what is left unmatched."""
        deadline = time.monotonic() + self.params.value(names.PARAM_RESET_MATCH_TIMEOUT)
        seen, since = self._subscribers(), time.monotonic()
        settling = seen != self._seen_at_reset
        unmatched = self._unmatched()
        while time.monotonic() < deadline and (
                unmatched or (settling and time.monotonic() - since < RESET_SETTLE_S)):
            time.sleep(0.01)
            now = self._subscribers()
            if now != seen:
                seen, since, settling = now, time.monotonic(), True
            unmatched = self._unmatched()
        self._seen_at_reset = seen
        if unmatched:
            self._waited_out.update(unmatched)
            self.get_logger().warning(f"reset: publishing frame 0 unmatched on {sorted(unmatched)}; "
                                      "not waiting for them again until their subscribers change")
        return sorted(unmatched)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        unmatched = self._wait_matched() if self.lockstep else []
        with self._lock:
            try:
                initial = self._next_initial()
                self.driver.reset(initial)
            except UnsupportedOperation as exc:
                response.success, response.message = False, str(exc)
                return response
            self.counters.resets += 1
            reading = self.driver.read()
            stamp = self._publish_frame(reading)
        response.success = True
        response.message = json.dumps({"stamp_ns": stamp, "seed": initial.seed, "draw": initial.draw,
                                       "hand_pose": initial.hand_pose, "timing": self.timing,
                                       "unmatched": unmatched})
        return response

    # -- realtime --------------------------------------------------------------
    def _on_realtime_tick(self) -> None:
        with self._lock:
            now = time.monotonic()
            if self.driver.supports_step:
                self._pace(now)
            self._watchdog(now)
            self._publish_frame(self.driver.read())

    def _pace(self, now: float) -> None:
        dt = self.driver.physics_dt_s
        due = int((now - self._t0) / dt) - self._stepped
        limit = int(MAX_CATCH_UP_S / dt)
        if due > limit:
            self.counters.realtime_overruns += 1
            self._t0 += (due - limit) * dt  # let the sim slip rather than spiral
            due = limit
        if due > 0:
            self._advance(due)
            self._stepped += due

    def _watchdog(self, now: float) -> None:
        timeout = self.params.value(names.PARAM_COMMAND_TIMEOUT)
        if not self._vented and now - self._last_command > timeout:
            self._vented = True
            self.driver.write(-np.ones(N_CYLINDERS))
            self.counters.watchdog_trips += 1
            self.get_logger().warning(f"no valve command for {timeout} s: venting all valves")
            self._report_event("watchdog: no valve command, all valves vented", level=DiagnosticStatus.WARN)

    # -- publishing ------------------------------------------------------------
    def _publish_frame(self, r: HandReading) -> int:
        """Publish every sensor topic with one stamp (and /clock in lockstep); returns the stamp."""
        stamp = r.stamp_ns if self.lockstep else self.get_clock().now().nanoseconds
        if self._pub_clock is not None:
            self._pub_clock.publish(Clock(clock=to_time_msg(stamp)))
        self._pub_joints.publish(sensors.JOINTS.to_msg(
            stamp, position=r.q, velocity=r.qdot, effort=r.joint_effort))
        self._pub_cylinders.publish(sensors.CYLINDERS.to_msg(
            stamp, position=r.pressure_kpa, velocity=r.pressure_rate_kpa_s, effort=r.tendon_force_n))
        self._pub_tactile.publish(sensors.TACTILE.to_msg(stamp, effort=r.touch_n))
        if self._has_object:
            self._pub_markers.publish(sensors.markers_to_msg(stamp, r.markers))
            self._pub_pose.publish(sensors.pose_to_msg(stamp, r.obj_pos, r.obj_quat_wxyz))
            self._pub_twist.publish(sensors.twist_to_msg(stamp, r.obj_linvel, r.obj_angvel))
        self.counters.frames += 1
        return stamp

    def _report_event(self, message: str, level: int = DiagnosticStatus.WARN) -> None:
        self._last_event = message
        self._last_level = level
        now = time.monotonic()
        if now - self._last_report >= EVENT_REPORT_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        self._last_report = time.monotonic()
        status = DiagnosticStatus(name=f"{self.get_fully_qualified_name()}: hand driver",
                                  hardware_id=self.driver.name)
        status.level = self._last_level if self._last_event else DiagnosticStatus.OK
        if self._vented:
            status.level = max(status.level, DiagnosticStatus.WARN)
        status.message = self._last_event or "ok"
        values = {k: str(v) for k, v in vars(self.counters).items()}
        values.update(timing=self.timing, vented=str(self._vented).lower(),
                      scene=self.params.value(names.PARAM_SCENE))
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def destroy_node(self) -> None:
        """Vent the hand (driver deactivate) before leaving the graph."""
        with self._lock:
            self.driver.deactivate()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """`ros2 run` entry point (see adroit_msgs_py.node_main for the executor choice)."""
    return run_node(SimNode, args, refusals=(ConfigurationError, ValueError))
