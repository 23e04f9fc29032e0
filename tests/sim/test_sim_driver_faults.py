"""Driver faults through a real sim process: contained, reported, vented, and recovered from.

The faults are injected by the test doubles of `faulty_driver` (hang, exception, NaN, wrong
length, frozen stamps, slow reset); a hand that cannot reset is homed through its valves.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from adroit_sim_node.driver import Capabilities
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rosgraph import NodeProcess, TestNode, allocate_module_domain_id, wait_for
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, sensors
from adroit_sim_node import scenes

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))  # the test doubles, which the sim processes import by path too
from faulty_driver import CONTROL_ENV, STAMP_MARK_NS  # noqa: E402

pytestmark = pytest.mark.timeout(120)
REPORT_WITHIN_S = 1.0
"""The fault must be on /diagnostics this soon after it starts."""


class Hand:
    """One realtime sim process with a test-double driver, and the test's view of it."""

    def __init__(self, client: TestNode, domain: int, ns: str, driver: str, control: Path | None = None,
                 **params):
        env = {"PYTHONPATH": str(HERE)}
        if control is not None:
            env[CONTROL_ENV] = str(control)
        self.client, self.ns, self.control = client, ns, control
        self.proc = NodeProcess("adroit_sim_node", "sim", domain, namespace=ns,
                                params={"timing": "realtime", "driver": driver, **params}, env=env)
        self.frames: list[tuple[float, JointState]] = []
        node = client.node
        node.create_subscription(JointState, f"{ns}/{names.JOINT_STATES}",
                                 lambda m: self.frames.append((time.monotonic(), m)), qos.SENSOR_SUB)
        self.diag: list[tuple[float, DiagnosticStatus]] = []
        node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, qos.DIAGNOSTICS)
        self.pub = node.create_publisher(Float64MultiArray, f"{ns}/{names.VALVE_COMMANDS}", qos.COMMAND)
        assert wait_for(lambda: len(self.frames) > 10, 30), f"sim did not come up:\n{self.proc.log()}"

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.startswith(f"{self.ns}/{names.SIM_NODE}"):
                self.diag.append((time.monotonic(), s))

    def fault(self, word: str) -> float:
        self.control.write_text(word)
        return time.monotonic()

    def status_after(self, t: float, levels: tuple[int, ...]):
        return next((s for at, s in self.diag if at >= t and s.level in levels), None)

    def writes(self) -> tuple[float, float]:
        """The min and max of the last command the driver was given (NaN before the first)."""
        try:
            lo, hi = Path(str(self.control) + ".writes").read_text().split()
        except (OSError, ValueError):
            return math.nan, math.nan
        return float(lo), float(hi)

    def hold(self, value: float) -> bool:
        """Send `value` to every valve until the driver has it."""
        return wait_for(lambda: self.command(value) or self.writes() == (value, value), 5, period=0.05)

    def command(self, value: float = 0.0) -> None:
        self.pub.publish(sensors.valves_to_msg(np.full(40, value)))

    def value(self, key: str, after: float = 0.0) -> str | None:
        values = [dict((kv.key, kv.value) for kv in s.values) for at, s in self.diag if at >= after]
        return values[-1].get(key) if values else None


@pytest.fixture(scope="module")
def client():
    domain = allocate_module_domain_id()
    node = TestNode(domain)
    yield domain, node
    node.close()


@pytest.fixture(scope="module")
def faulty(client, tmp_path_factory):
    domain, node = client
    control = tmp_path_factory.mktemp("faults") / "control"
    control.write_text("")
    hand = Hand(node, domain, "/adroit/f", "faulty_driver:FaultyMock", control, command_timeout_s=5.0)
    yield hand
    hand.proc.stop()
    print(hand.proc.log()[-3000:])


@pytest.mark.parametrize("fault, level, words", [
    ("hang", DiagnosticStatus.ERROR, "did not return"),
    ("raise", DiagnosticStatus.ERROR, "ConnectionError"),
    ("nan", DiagnosticStatus.ERROR, "q: non-finite"),
    ("short", DiagnosticStatus.ERROR, "pressure_kpa: expected shape (40,)"),
    ("frozen", DiagnosticStatus.STALE, "stale reading"),
], ids=["hang", "raise", "nan", "short", "frozen"])
def test_a_driver_fault_is_contained_reported_vented_and_recovered(faulty, fault, level, words):
    assert faulty.hold(0.3)  # fill the cylinders, so that a vent shows
    started = faulty.fault(fault)
    assert wait_for(lambda: faulty.status_after(started, (level,)) is not None, REPORT_WITHIN_S), \
        f"no {fault} fault on /diagnostics within {REPORT_WITHIN_S} s: {faulty.diag[-1:]}"
    status = faulty.status_after(started, (level,))
    assert "'faulty_mock'" in status.message and words in status.message, status.message
    assert status.hardware_id == "faulty_mock"
    assert wait_for(lambda: faulty.writes() == (-1.0, -1.0), 2), "valves not vented"
    reported = time.monotonic()
    time.sleep(0.5)
    faulty.command(0.3)  # ignored while the fault lasts
    time.sleep(0.1)
    assert faulty.writes() == (-1.0, -1.0)
    assert not [m for at, m in faulty.frames if at > reported + 0.05], "a frame went out during the fault"
    assert faulty.proc.alive()
    cleared = faulty.fault("")
    assert wait_for(lambda: any(at > cleared for at, _ in faulty.frames), 5), "frames did not resume"
    assert wait_for(lambda: faulty.value("driver_fault", cleared) == "false", 3)
    assert faulty.hold(0.0)
    resumed = time.monotonic()
    assert wait_for(lambda: faulty.status_after(resumed, (DiagnosticStatus.OK,)) is not None, 3), \
        "not OK again once commands resumed"
    stamps = [sensors.JOINTS.from_msg(m).stamp_ns for _, m in faulty.frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "a stale or repeated stamp was published"


def test_a_slow_reset_keeps_the_node_alive_and_counts_as_activity(client, tmp_path):
    domain, node = client
    control = tmp_path / "control"
    control.write_text("slow_reset")
    hand = Hand(node, domain, "/adroit/s", "faulty_driver:FaultyMock", control, command_timeout_s=0.5)
    try:
        hand.command(0.0)
        asked = time.monotonic()
        answer = hand.client.call(Trigger, f"{hand.ns}/{names.RESET}", timeout=20)
        answered = time.monotonic()
        assert answer.success and json.loads(answer.message)["method"] == "driver", answer.message
        assert answered - asked >= 1.0
        during = [s for at, s in hand.diag if asked < at < answered]
        assert during, "no /diagnostics while the driver was resetting"
        assert any(dict((kv.key, kv.value) for kv in s.values)["resetting"] == "true" for s in during)
        hand.command(0.0)
        trips_then = int(hand.value("watchdog_trips") or 0)
        time.sleep(0.3)
        assert wait_for(lambda: hand.value("watchdog_trips", time.monotonic() - 1.0) is not None, 2)
        assert int(hand.value("watchdog_trips")) == trips_then, "the watchdog vented after the reset"
    finally:
        hand.proc.stop()


@pytest.fixture(scope="module")
def homing(client):
    domain, node = client
    hand = Hand(node, domain, "/adroit/h", "faulty_driver:HomingHand")
    yield hand
    hand.proc.stop()
    print(hand.proc.log()[-3000:])


def test_a_hand_that_cannot_reset_is_homed_through_its_valves(homing):
    client = homing.client
    result = client.call(SetParameters, f"{homing.ns}/{names.SIM_NODE}/set_parameters", SetParameters.Request(
        parameters=[Parameter(name=names.PARAM_INITIAL_POSE, value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value="flexed"))]))
    assert result.results[0].successful
    answer = client.call(Trigger, f"{homing.ns}/{names.RESET}", timeout=30)
    assert answer.success, answer.message
    info = json.loads(answer.message)
    assert info["method"] == "homing" and info["settled"] and info["max_joint_error_rad"] < 0.05
    target = scenes.pose_vector("flexed")
    assert wait_for(lambda: np.max(np.abs(sensors.JOINTS.from_msg(homing.frames[-1][1]).position - target)) < 0.1, 2)
    assert "not applied" not in homing.proc.log()


def test_a_hand_publishes_only_what_it_measures_with_its_own_stamps(homing):
    node = homing.client.node
    joints = sensors.JOINTS.from_msg(homing.frames[-1][1])
    assert joints.effort is None and joints.stamp_ns % 1000 == STAMP_MARK_NS
    assert node.count_publishers(f"{homing.ns}/{names.TACTILE_STATES}") == 0
    info: list = []
    node.create_subscription(String, f"{homing.ns}/{names.HAND_INFO}", info.append, qos.LATCHED)
    assert wait_for(lambda: info, 10), "no hand_info"
    caps = Capabilities.from_json(info[0].data)
    assert (caps.driver, caps.can_reset, caps.measures) == ("homing_hand", False, frozenset())
    got = homing.client.call(GetParameters, f"{homing.ns}/{names.SIM_NODE}/get_parameters", GetParameters.Request(
        names=[names.PARAM_DRIVER_MEASURES, names.PARAM_DRIVER_CAN_RESET]))
    assert got.values[0].string_value == "" and got.values[1].bool_value is False
    assert homing.value("measures") == ""


def test_a_parameter_the_driver_cannot_apply_is_refused_and_keeps_its_value(homing):
    service = f"{homing.ns}/{names.SIM_NODE}"
    result = homing.client.call(SetParameters, f"{service}/set_parameters", SetParameters.Request(parameters=[
        Parameter(name=names.PARAM_SUPPLY_PRESSURE, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=400.0))]))
    assert not result.results[0].successful and "homing_hand" in result.results[0].reason
    got = homing.client.call(GetParameters, f"{service}/get_parameters",
                             GetParameters.Request(names=[names.PARAM_SUPPLY_PRESSURE]))
    assert got.values[0].double_value == 500.0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_realtime_sim_stops_with_exit_status_0(client, sig):
    domain, node = client
    codes = []
    for k in range(2):
        proc = NodeProcess("adroit_sim_node", "sim", domain, namespace=f"/adroit/q{sig}{k}",
                           params={"timing": "realtime", "driver": "mock", "publish_rate": 1000.0})
        assert wait_for(lambda: "timing 'realtime'" in proc.log(), 30), proc.log()
        time.sleep(0.3)
        os.killpg(proc.proc.pid, sig)
        codes.append(proc.proc.wait(10))
        proc.stop()
    assert codes == [0, 0], proc.log()


def test_a_second_commander_on_valve_commands_is_reported(homing):
    node = homing.client.node
    second = node.create_publisher(Float64MultiArray, f"{homing.ns}/{names.VALVE_COMMANDS}", qos.COMMAND)
    try:
        since = time.monotonic()
        assert wait_for(lambda: any(at > since and s.level == DiagnosticStatus.WARN and "2 publishers on "
                                    f"{homing.ns}/{names.VALVE_COMMANDS}" in s.message
                                    for at, s in homing.diag), 5), homing.diag[-1:]
    finally:
        node.destroy_publisher(second)
    cleared = time.monotonic() + 0.5
    assert wait_for(lambda: any(at > cleared and "publishers on" not in s.message for at, s in homing.diag), 5)
