"""The sim node: publishes a `HandDriver` as ADROIT hardware (docs/sim.md, docs/drivers.md).

Only wiring: parameters (`node_params`), the driver (`settings.open_driver`, then every call
through `driver_runner.DriverRunner` with a deadline), the sensor topics (`frame_publisher`),
hand_info and /diagnostics, the valve commands, the reset service and the realtime timer.

* lockstep: ``reset`` publishes frame 0 (every sensor topic with one stamp, and /clock)
  before it answers, once the readers are matched (`reader_match`). Each accepted valve
  command advances exactly `STEPS_PER_PERIOD` physics steps and publishes the next frame.
  Sim time never goes backwards: a reset takes one control period, so every stamp is unique.
* realtime: a timer at ``publish_rate`` steps a simulation to the wall clock, reads the
  driver, holds the last command and publishes frames stamped with the driver's time of
  measurement (a simulation's time is offset onto the ROS clock at each reset). No valid
  command for ``command_timeout_s`` vents every valve (watchdog); a reset counts as a command.

What the driver does not measure is not published. The reset answer is JSON: frame 0's
``stamp_ns``, the initial state, ``unmatched`` topics and ``method``: ``driver`` or
``homing`` (a hand that cannot reset is servoed to the initial posture, `homing`).

Faults: a driver call past its deadline or that raises, a reading that breaks the contract
(`driver.check_reading`) or stays stale, is dropped and counted; `driver_fault_limit` in a
row vent the valves and report ERROR (or STALE) naming the driver and the cause, and no frame
goes out until a good reading returns. Bad commands never reach the driver (see docs/sim.md).
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
from adroit_msgs_py.layout import N_CYLINDERS
from adroit_msgs_py.dds import valve_publishers_warning
from adroit_msgs_py.node_base import AdroitNode
from adroit_msgs_py.node_main import run_node
from adroit_msgs_py.timing import STEPS_PER_PERIOD
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.task import Future
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, realtime, sensors
from adroit_sim_node import scenes
from adroit_sim_node.driver import (
    ConfigurationError,
    HandReading,
    ReadingError,
    SimulationUnstable,
    check_reading,
    resolve_driver,
)
from adroit_sim_node.driver_runner import (
    FAILURE_STALE,
    DriverBusy,
    DriverHealth,
    DriverRunner,
    DriverTimeout,
)
from adroit_sim_node.frame_publisher import FramePublisher
from adroit_sim_node.homing import Homing
from adroit_sim_node.joint_servo import JointServo
from adroit_sim_node.model import tendon_jacobian
from adroit_sim_node.node_params import SimParameters
from adroit_sim_node.reader_match import ReaderMatch
from adroit_sim_node.settings import SimSettings, open_driver
from adroit_sim_node.sim_counters import Counters

NODE_NAME = names.SIM_NODE
MAX_CATCH_UP_S = 0.1
"""Realtime: most physics time stepped in one timer tick; beyond it the sim slips (counted)."""
DIAGNOSTICS_PERIOD_S = 1.0
EVENT_REPORT_MIN_INTERVAL_S = 0.2
EVENT_HOLD_S = 5.0
"""How long an event (a rejected command, an instability) keeps the status at its level."""
RESET_POLL_S = 0.005
"""How often an awaited driver reset is checked for completion."""
VENT = -np.ones(N_CYLINDERS)


class SimNode(AdroitNode):
    """Simulated (or real, with a hardware driver) ADROIT hand on the ROS graph."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.driver = None
        self.params = SimParameters(self, apply=self._apply_settings)
        self.timing = self.params.value(names.PARAM_TIMING)
        self.lockstep = self.timing == names.TIMING_LOCKSTEP
        self.counters = Counters()
        self._lock = threading.RLock()
        self._draw = 0
        self._event, self._event_level, self._event_at = "", DiagnosticStatus.OK, -float("inf")
        self._last_report = 0.0
        self._unstable: list[str] = []  # instabilities met on the driver thread, reported here
        self._vented = False
        self._resetting = False
        self._homing: Homing | None = None
        self._last_raw_stamp: int | None = None
        self._fresh_at = time.monotonic()  # when the stamp last advanced
        self._start_driver()
        self._last_command = time.monotonic()
        self._create_interfaces()
        # Last: DDS's threads and the driver's worker exist now, and the settings reach them too.
        self._realtime = realtime.declare(self)
        self.get_logger().info(
            f"driver {self.driver.name!r} (measures {sorted(self.caps.measures)}, reset "
            f"{'by driver' if self.caps.can_reset else 'by homing'}), scene "
            f"{self.params.value(names.PARAM_SCENE)!r}, timing {self.timing!r}")

    # -- set-up ----------------------------------------------------------------
    def _start_driver(self) -> None:
        settings = self.params.settings()
        kind = resolve_driver(settings.driver)
        self.caps = kind.capabilities()
        if self.lockstep and not (kind.supports_step and kind.supports_reset):
            raise ConfigurationError(f"timing lockstep needs a driver that can step and reset; "
                                     f"{kind.name!r} cannot")
        self.runner = DriverRunner(kind.name)
        self.health = DriverHealth(kind.name, settings.driver_fault_limit)
        self._settings = settings
        try:
            self.driver = self.runner.call(open_driver, settings, timeout=settings.driver_reset_timeout_s,
                                           what="configure and activate")
            if self.caps.can_reset:
                self.runner.call(self.driver.reset, self._next_initial(),
                                 timeout=settings.driver_reset_timeout_s, what="reset")
        except DriverTimeout as exc:
            raise ConfigurationError(str(exc)) from None
        self._servo = None if self.caps.can_reset else JointServo(tendon_jacobian())

    def _create_interfaces(self) -> None:
        self._has_object = self._settings.driver_config().scene.has_object
        self._frames = FramePublisher(self, self.caps, self._has_object, self.lockstep)
        self._pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self._pub_info = self.create_publisher(String, names.HAND_INFO, qos.LATCHED)
        self._pub_info.publish(String(data=self.caps.to_json()))
        ro = ParameterDescriptor(read_only=True, description="what the driver offers (docs/drivers.md)")
        # A comma-separated string: an empty string array cannot be declared with its type.
        self.declare_parameter(names.PARAM_DRIVER_MEASURES, ",".join(sorted(self.caps.measures)), ro)
        self.declare_parameter(names.PARAM_DRIVER_CAN_RESET, self.caps.can_reset, ro)
        self.declare_parameter(names.PARAM_DRIVER_CAN_STEP, self.caps.can_step, ro)
        self._matcher = ReaderMatch(self, self._frames.sensor_publishers, self._frames.joints)
        hw = MutuallyExclusiveCallbackGroup()
        self._reentrant = ReentrantCallbackGroup()
        self.create_subscription(Float64MultiArray, names.VALVE_COMMANDS, self._on_command,
                                 qos.LOCKSTEP if self.lockstep else qos.COMMAND, callback_group=hw,
                                 event_callbacks=qos.FRAME_PATH_SUB_EVENTS)
        # Reentrant: a reset awaits the driver (or the homing) while frames and diagnostics go on.
        self.create_service(Trigger, names.RESET, self._on_reset, callback_group=self._reentrant)
        if not self.lockstep:
            self._t0 = time.monotonic()
            self._stepped = 0
            period = 1.0 / self.params.value(names.PARAM_PUBLISH_RATE)
            self.create_steady_timer(period, self._on_realtime_tick, callback_group=hw)
        self.create_steady_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.add_post_set_parameters_callback(self._on_parameters_set)

    def _next_initial(self) -> scenes.InitialState:
        initial = self._settings.initial_state(self._draw)
        self._draw += 1
        return initial

    def _apply_settings(self, settings: SimSettings) -> None:
        """Before a parameter change is accepted, give the driver its new configuration; what
        this raises (UnsupportedOperation, a missed deadline) refuses the change."""
        if self.driver is None:
            return
        if settings.driver_config() != self._settings.driver_config():
            self.runner.call(self.driver.update, settings.driver_config(), timeout=settings.driver_reset_timeout_s,
                             what="update")

    def _on_parameters_set(self, params) -> None:
        self._settings = self.params.settings()
        self.health.fault_limit = self._settings.driver_fault_limit
        if self.params.initial_changed:  # the next reset draws the first initial state again
            self._draw = 0
            self.params.initial_changed = False

    # -- driver calls (on the runner's thread) ---------------------------------
    def _advance(self, n: int) -> None:
        """Step the driver; on instability reset it to the initial state (reported by the caller)."""
        try:
            started = time.perf_counter()
            self.driver.step(n)
            self.counters.physics_s += time.perf_counter() - started
            self.counters.steps += n
        except SimulationUnstable as exc:
            self.counters.instability_resets += 1
            self.driver.reset(self._next_initial())
            self._unstable.append(str(exc))

    def _io_lockstep(self, u: np.ndarray) -> tuple[int, HandReading]:
        clipped = self.driver.write(u)
        self._advance(STEPS_PER_PERIOD)
        return clipped, self.driver.read()

    def _io_realtime(self, now: float) -> HandReading | None:
        """Step a simulation to `now` and read; None when a simulation has nothing new."""
        if self.driver.supports_step:
            dt = self.driver.physics_dt_s
            due = int((now - self._t0) / dt) - self._stepped
            limit = int(MAX_CATCH_UP_S / dt)
            if due > limit:
                self.counters.realtime_overruns += 1
                self._t0 += (due - limit) * dt  # let the sim slip rather than spiral
                due = limit
            if due <= 0:
                return None
            self._advance(due)
            self._stepped += due
        return self.driver.read()

    def _io_reset(self, initial: scenes.InitialState) -> HandReading:
        self.driver.reset(initial)
        return self.driver.read()

    def _call(self, fn, *args, what: str):
        return self.runner.call(fn, *args, timeout=self._settings.driver_timeout_s, what=what)

    def _vent(self) -> bool:
        """Open every valve to exhaust, with its own deadline; True if the driver confirmed it."""
        timeout = self._settings.driver_timeout_s
        try:
            self.runner.call(self.driver.write, VENT, timeout=timeout, what="vent")
            ok = True
        except DriverBusy:  # a call is stuck: try the vent beside it
            ok = self.runner.vent_aside(lambda: self.driver.write(VENT), timeout)
        except Exception:
            ok = False
        self._vented = True
        if not ok:
            self.counters.vent_failures += 1
            self.get_logger().error(f"driver {self.driver.name!r}: the vent did not complete within {timeout:g} s")
        return ok

    # -- readings --------------------------------------------------------------
    def _failure(self, kind: str, message: str) -> None:
        if self.health.failure(kind, message):
            self._vent()
            self.get_logger().error(self.health.describe())
            self._publish_diagnostics()

    def _take(self, what: str, call) -> object | None:
        """Run a driver call; a failure is counted (and may trip a fault) and gives None."""
        try:
            return call()
        except DriverBusy as exc:
            self._failure("busy", str(exc))
        except DriverTimeout as exc:
            self._failure("timeout", str(exc))
        except Exception as exc:  # whatever a driver raises is its failure, never the node's end
            self._failure("error", f"{what} raised {type(exc).__name__}: {exc}")
        return None

    def _accept(self, reading: HandReading) -> bool:
        """True if `reading` may be published: it meets the contract and its stamp advanced."""
        try:
            check_reading(reading, self.caps, self._has_object)
        except ReadingError as exc:
            self._failure("bad_reading", f"bad reading: {exc}")
            return False
        raw, now = int(reading.stamp_ns), time.monotonic()
        if self._last_raw_stamp is not None and raw <= self._last_raw_stamp:
            # A hand sampled at the node's own rate repeats a reading now and then: that is no
            # news, not a failure, until nothing new has come for a deadline.
            self.counters.repeated_readings += 1
            if now - self._fresh_at > self._settings.driver_timeout_s:
                self._failure(FAILURE_STALE, f"stale reading: its stamp {raw} ns has not advanced for "
                                             f"{now - self._fresh_at:.2f} s")
            return False
        self._last_raw_stamp, self._fresh_at = raw, now
        if self.health.good():
            self.get_logger().info(f"driver {self.driver.name!r} recovered: good readings again")
            self._report_event("driver recovered from a fault", DiagnosticStatus.OK)
        return True

    def _report_unstable(self) -> None:
        while self._unstable:
            message = self._unstable.pop(0)
            self.get_logger().error(f"{message}; reset to the initial state")
            self._report_event(f"instability reset: {message}", level=DiagnosticStatus.ERROR)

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
            if self._resetting or self.health.faulted:
                self.counters.ignored_commands += 1  # the reset or the fault owns the valves
                return
            if self.lockstep:
                out = self._take("write, step and read", lambda: self._call(self._io_lockstep, u, what="step"))
                self._report_unstable()
                if out is None:
                    return
                clipped, reading = out
                self._count_clipped(clipped)
                self._vented = False  # a command the driver took: the valves follow it again
                if self._accept(reading):
                    self._publish_frame(reading)
                return
            clipped = self._take("write", lambda: self._call(self.driver.write, u, what="write"))
            if clipped is None:
                return
            self._count_clipped(clipped)
            self._last_command = time.monotonic()
            if self._vented:
                self._vented = False
                self.get_logger().info("valve commands resumed; watchdog cleared")

    def _count_clipped(self, clipped: int) -> None:
        if clipped:
            self.counters.clipped_commands += 1
            self.counters.clipped_values += clipped
            self.get_logger().warning(f"clipped {clipped} valve commands to [-1, 1]", throttle_duration_sec=1.0)

    # -- reset -----------------------------------------------------------------
    async def _wait_for(self, done, timeout_s: float) -> bool:
        """Await `done()` (polled on this node's executor); False if `timeout_s` passed first."""
        waiter, deadline = Future(), time.monotonic() + timeout_s

        def check() -> None:
            if not waiter.done() and (done() or time.monotonic() > deadline):
                waiter.set_result(None)

        timer = self.create_steady_timer(RESET_POLL_S, check, callback_group=self._reentrant)
        try:
            await waiter
        finally:
            self.destroy_timer(timer)
        return done()

    async def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._resetting:
            response.success, response.message = False, "a reset is already running"
            return response
        unmatched = self._matcher.wait(self._settings.reset_match_timeout_s) if self.lockstep else []
        initial = self._next_initial()
        self._resetting = True
        try:
            answer = await (self._driver_reset(initial) if self.caps.can_reset else self._home(initial))
        finally:
            self._resetting = False
            self._last_command = time.monotonic()  # a reset counts as activity for the watchdog
        if "error" in answer:
            response.success, response.message = False, answer["error"]
            return response
        self.counters.resets += 1
        answer.update(seed=initial.seed, draw=initial.draw, hand_pose=initial.hand_pose, timing=self.timing,
                      unmatched=unmatched)
        response.success, response.message = True, json.dumps(answer)
        return response

    async def _driver_reset(self, initial: scenes.InitialState) -> dict:
        timeout = self._settings.driver_reset_timeout_s
        try:
            future = self.runner.submit(self._io_reset, initial, what="reset")
        except DriverBusy as exc:
            return {"error": f"reset refused: {exc}"}
        if not await self._wait_for(future.done, timeout):
            self._failure("timeout", f"reset did not return within {timeout:g} s")
            return {"error": f"reset failed: the driver did not return within {timeout:g} s"}
        try:
            reading = future.result()
            check_reading(reading, self.caps, self._has_object)
        except Exception as exc:  # the driver's own failure, reported to the caller
            return {"error": f"reset failed: {type(exc).__name__}: {exc}"}
        with self._lock:
            self._last_raw_stamp = None
            self._frames.reanchor()
            self.health.good()
            stamp = self._publish_frame(reading)
        return {"stamp_ns": stamp, "method": "driver"}

    async def _home(self, initial: scenes.InitialState) -> dict:
        target = scenes.initial_joints(initial, self._settings.driver_config().scene, initial.rng())
        timeout = self._settings.homing_timeout_s
        self._homing = Homing(target, self._servo, timeout, time.monotonic())
        self.counters.homings += 1
        self.get_logger().info("reset: homing the hand to the initial posture through the valves")
        try:
            await self._wait_for(lambda: self._homing.result is not None, timeout + 1.0)
        finally:
            homing, self._homing = self._homing, None
        result = homing.result
        if result is None or not result.settled:
            message = result.describe() if result else f"homing did not finish within {timeout:g} s"
            return {"error": f"reset failed: {message}"}
        self.get_logger().info(f"reset: {result.describe()}")
        return {"stamp_ns": self._frames.last_stamp, "method": "homing", "settled": result.settled,
                "max_joint_error_rad": result.max_joint_error_rad, "worst_joint": result.worst_joint,
                "homing_s": result.duration_s}

    # -- realtime --------------------------------------------------------------
    def _on_realtime_tick(self) -> None:
        with self._lock:
            if self._resetting and self._homing is None:
                return  # the driver is resetting itself: nothing to read
            now = time.monotonic()
            reading = self._take("read", lambda: self._call(self._io_realtime, now, what="read"))
            self._report_unstable()
            if reading is not None and self._accept(reading):
                self._publish_frame(reading)
                if self._homing is not None:
                    self._homing_step(reading, now)
            if not self.health.faulted and self._homing is None:
                self._watchdog(now)

    def _homing_step(self, reading: HandReading, now: float) -> None:
        u = self._homing.update(reading.q, reading.qdot, now)
        if u is None:
            u = np.zeros(N_CYLINDERS)  # home: close the valves and hold
        self._take("write", lambda: self._call(self.driver.write, u, what="write"))
        self._last_command = now

    def _watchdog(self, now: float) -> None:
        timeout = self._settings.command_timeout_s
        if not self._vented and now - self._last_command > timeout:
            self._vent()
            self.counters.watchdog_trips += 1
            self.get_logger().warning(f"no valve command for {timeout} s: venting all valves")
            self._publish_diagnostics()

    # -- publishing ------------------------------------------------------------
    def _publish_frame(self, r: HandReading) -> int:
        """Publish every measured sensor topic with one stamp (and /clock in lockstep); returns the stamp."""
        self.counters.frames += 1
        stamp = self._frames.publish(r)
        self._realtime.after_tick()
        return stamp

    def _report_event(self, message: str, level: int = DiagnosticStatus.WARN) -> None:
        self._event, self._event_level, self._event_at = message, level, time.monotonic()
        if self._event_at - self._last_report >= EVENT_REPORT_MIN_INTERVAL_S:
            self._publish_diagnostics()

    def status(self) -> tuple[int, str]:
        """The level and message of now: a fault, a vent, a recent event, else OK; a second
        publisher of valve commands is added to whichever holds (at least WARN)."""
        level, message = self._condition()
        crowded = valve_publishers_warning(self, names.VALVE_COMMANDS)
        if crowded:
            level = max(level, DiagnosticStatus.WARN)
            message = crowded if message == "ok" else f"{message}; {crowded}"
        return level, message

    def _condition(self) -> tuple[int, str]:
        if self.health.faulted:
            stale = self.health.kind == FAILURE_STALE
            return (DiagnosticStatus.STALE if stale else DiagnosticStatus.ERROR), self.health.describe()
        if self._vented:
            return DiagnosticStatus.WARN, (f"valves vented: no valve command for "
                                           f"{self._settings.command_timeout_s:g} s (watchdog) or a driver "
                                           "fault; the next valid command resumes control")
        if self._homing is not None:
            return DiagnosticStatus.OK, "homing to the initial posture"
        if self._event and time.monotonic() - self._event_at < EVENT_HOLD_S:
            return self._event_level, self._event
        return DiagnosticStatus.OK, "ok"

    def _publish_diagnostics(self) -> None:
        self._last_report = time.monotonic()
        level, message = self.status()
        status = DiagnosticStatus(name=f"{self.get_fully_qualified_name()}: hand driver",
                                  hardware_id=self.driver.name, level=level, message=message)
        values = {k: str(v) for k, v in vars(self.counters).items()}
        values.update({f"driver_failures.{k}": str(v) for k, v in self.health.failures.items()})
        values.update(driver_faults=str(self.health.faults), driver_fault=str(self.health.faulted).lower(),
                      last_event=self._event, timing=self.timing, vented=str(self._vented).lower(),
                      resetting=str(self._resetting).lower(), scene=self.params.value(names.PARAM_SCENE),
                      measures=",".join(sorted(self.caps.measures)), can_reset=str(self.caps.can_reset).lower(),
                      realtime=self._realtime.describe())
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(msg)

    def destroy_node(self) -> None:
        """Vent the hand (driver deactivate, with a deadline) before leaving the graph."""
        if self.driver is not None:
            try:
                self.runner.call(self.driver.deactivate, timeout=self._settings.driver_timeout_s, what="deactivate")
            except Exception:  # a stuck or failing deactivate: vent beside it
                self._vent()
            self.runner.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """`ros2 run` entry point (see adroit_msgs_py.node_main for the executor choice)."""
    return run_node(SimNode, args, refusals=(ConfigurationError, ValueError))
