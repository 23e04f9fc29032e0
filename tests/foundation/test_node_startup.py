"""Node start-up and state: a bad configuration is refused in one line naming the parameter, with
exit status 2; an integer for a double parameter is taken; the teleop and operator nodes report
their current state on /diagnostics.

Real processes, started as `ros2 run` starts them. All of them start at once (module fixture),
so the whole file takes about as long as the slowest start.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from adroit_msgs_py.layout import ACTION_DIM, HAND_OBJECT
from adroit_msgs_py.node_main import EXIT_REFUSED
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph import NodeProcess, TestNode, allocate_module_domain_id, wait_for

from adroit_msgs_py import names, qos, sensors
from adroit_policy_node.health import RECENT_S
from adroit_policy_node.policy_files import save_policy

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
SIM, POLICY = ("adroit_sim_node", "sim"), ("adroit_policy_node", "policy")
TELEOP, OPERATOR = ("adroit_policy_node", "teleop"), ("adroit_learner_node", "operator")
TELEOP_NS, OPERATOR_NS = "/adroit/tel", "/adroit/op"


def _policy_files(tmp: Path) -> dict[str, str]:
    """Bad policy files by case name."""
    complete = tmp / "complete.npz"
    rng = np.random.default_rng(0)
    T, dx = 100, HAND_OBJECT.dim  # a hand_object policy for a controller of layout hand
    save_policy(complete, LinearGaussianPolicy(
        K=rng.normal(0, 1e-3, (T, ACTION_DIM, dx)), k=np.zeros((T, ACTION_DIM)),
        chol=np.broadcast_to(0.05 * np.eye(ACTION_DIM), (T, ACTION_DIM, ACTION_DIM)).copy(),
        dt=CONTROL_PERIOD_S, version=1))
    truncated = tmp / "truncated.npz"
    truncated.write_bytes(complete.read_bytes()[: complete.stat().st_size // 2])
    pickled = tmp / "pickled.pt"
    pickled.write_bytes(b"\x80\x04\x95\x05\x00\x00\x00\x00\x00\x00\x00}\x94.")  # pickle.dumps({})
    directory = tmp / "directory.npz"
    directory.mkdir()
    return {"truncated": str(truncated), "pickle": str(pickled), "missing": str(tmp / "missing.npz"),
            "directory": str(directory), "wrong_layout": str(complete)}


def _cases(files: dict[str, str]) -> dict[str, tuple[tuple[str, str], dict, str]]:
    """Case -> (node, parameters, the parameter its refusal names)."""
    cases = {f"policy_file_{k}": (POLICY, {"policy_file": v, "state_layout": "hand"}, "policy_file")
             for k, v in files.items()}
    cases.update({
        "policy_state_layout": (POLICY, {"state_layout": "bogus"}, "state_layout"),
        "policy_timing": (POLICY, {"timing": "bogus"}, "timing"),
        "policy_rate_string": (POLICY, {"rate_hz": "fast"}, "rate_hz"),
        "sim_timing": (SIM, {"timing": "bogus", "driver": "mock"}, "timing"),
        "sim_state_range": (SIM, {"supply_pressure_kpa": 5000, "driver": "mock"}, "supply_pressure_kpa"),
        "sim_pneumatics_model": (SIM, {"pneumatics_model": "adiabatic", "driver": "mock"}, "pneumatics_model"),
        "sim_use_sim_time_realtime": (SIM, {"use_sim_time": True, "driver": "mock"}, "use_sim_time"),
        "policy_realtime_priority": (POLICY, {"realtime.priority": 100}, "realtime.priority"),
        "sim_realtime_cpus": (SIM, {"realtime.cpus": [0, 64], "driver": "mock"}, "realtime.cpus"),
        "policy_realtime_gc": (POLICY, {"realtime.gc": "never"}, "realtime.gc"),
        "teleop_timing": (TELEOP, {"timing": "bogus"}, "timing"),
        "operator_timing": (OPERATOR, {"timing": "bogus"}, "timing"),
        "operator_rate": (OPERATOR, {"rate_hz": 0}, "rate_hz"),
    })
    return cases


@pytest.fixture(scope="module")
def started(tmp_path_factory):
    domain = allocate_module_domain_id()
    cases = _cases(_policy_files(tmp_path_factory.mktemp("policies")))
    procs = {name: (NodeProcess(*node, domain, params=params), parameter)
             for name, (node, params, parameter) in cases.items()}
    # Integers for double parameters are taken as floats: these nodes start.
    good = {"sim": NodeProcess(*SIM, domain, namespace="/adroit/int", params={
                "supply_pressure_kpa": 500, "command_timeout_s": 1, "driver": "mock"}),
            "policy": NodeProcess(*POLICY, domain, namespace="/adroit/int", params={"rate_hz": 20}),
            "teleop": NodeProcess(*TELEOP, domain, namespace=TELEOP_NS, params={"damping_s": 0}),
            "operator": NodeProcess(*OPERATOR, domain, namespace=OPERATOR_NS, params={
                "heading_rad": 1, "rate_hz": 50, "timing": "lockstep"})}
    ros = TestNode(domain)
    yield procs, good, ros
    ros.close()
    for proc, _ in procs.values():
        proc.stop()
    for proc in good.values():
        proc.stop()


CASES = list(_cases({k: "" for k in ("truncated", "pickle", "missing", "directory", "wrong_layout")}))


@pytest.mark.parametrize("case", CASES)
def test_a_bad_start_up_configuration_is_one_line_and_exit_status_2(started, case):
    proc, parameter = started[0][case]
    assert wait_for(lambda: not proc.alive(), 60), f"{case}: still running:\n{proc.log()}"
    lines = proc.log().strip().splitlines()
    assert proc.proc.returncode == EXIT_REFUSED, proc.log()
    assert len(lines) == 1 and "Traceback" not in proc.log(), proc.log()
    assert "refused to start" in lines[0] and f"parameter {parameter!r}" in lines[0], lines[0]


def test_the_reasons_say_what_is_wrong(started):
    procs = started[0]
    for case, words in {"policy_file_missing": "no such file", "policy_file_wrong_layout": "88",
                        "policy_state_layout": "unknown state layout", "sim_state_range": "out of range",
                        "policy_rate_string": "expected a double", "sim_use_sim_time_realtime": "realtime",
                        "policy_realtime_priority": "0 (normal) .. 99", "sim_realtime_cpus": "no core [64]",
                        "policy_realtime_gc": "python, between_ticks"}.items():
        proc = procs[case][0]
        assert wait_for(lambda proc=proc: not proc.alive(), 60)
        assert words in proc.log(), (case, proc.log())


def test_integers_for_double_parameters_are_taken_as_floats(started):
    good = started[1]
    ready = {"sim": "driver 'mock'", "policy": "controller ready", "teleop": "teleop ready"}
    for name, marker in ready.items():
        proc = good[name]
        assert wait_for(lambda proc=proc, marker=marker: marker in proc.log() or not proc.alive(), 60), \
            f"{name}: {proc.log()}"
        assert proc.alive(), f"{name} did not start:\n{proc.log()}"
    assert good["operator"].alive() and "refused" not in good["operator"].log(), good["operator"].log()


def _latest(diagnostics: list, node: str) -> DiagnosticStatus | None:
    for msg in reversed(list(diagnostics)):
        for status in msg.status:
            if status.name == node:
                return status
    return None


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_teleop_reports_a_stale_glove_and_rejected_input_and_clears(started):
    ros, node = started[2], f"{TELEOP_NS}/teleop"
    diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
    glove = ros.node.create_publisher(type(sensors.GLOVE.to_msg(0, position=np.zeros(24))),
                                      f"{TELEOP_NS}/{names.GLOVE_JOINT_STATES}", qos.SENSOR_PUB)
    assert wait_for(lambda: _latest(diagnostics, node) is not None, 60)
    stale = _latest(diagnostics, node)
    assert stale.level == DiagnosticStatus.WARN and "no glove reading" in stale.message

    def fresh(bad: bool = False) -> bool:
        msg = sensors.GLOVE.to_msg(ros.node.get_clock().now().nanoseconds, position=np.zeros(24))
        if bad:
            msg.name = msg.name[:3]
        glove.publish(msg)
        s = _latest(diagnostics, node)
        return s is not None and s.level == DiagnosticStatus.OK and int(_values(s)["glove_messages"]) > 0
    assert wait_for(fresh, 20, period=0.05), _latest(diagnostics, node)
    assert wait_for(lambda: fresh(bad=True) is False and (s := _latest(diagnostics, node)).level
                    == DiagnosticStatus.WARN and "rejected" in s.message, 10, period=0.05)
    assert int(_values(_latest(diagnostics, node))["rejected_messages"]) >= 1
    assert wait_for(fresh, RECENT_S + 5, period=0.05)  # the event passed: OK, the count stays a value
    assert int(_values(_latest(diagnostics, node))["rejected_messages"]) >= 1


def test_the_operator_reports_rejected_frames_and_clears(started):
    ros, node = started[2], f"{OPERATOR_NS}/scripted_operator"
    diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
    frames = ros.node.create_publisher(type(sensors.GLOVE.to_msg(0, position=np.zeros(24))),
                                       f"{OPERATOR_NS}/{names.JOINT_STATES}", qos.LOCKSTEP)
    assert wait_for(lambda: frames.get_subscription_count() > 0 and _latest(diagnostics, node) is not None, 60)
    assert _latest(diagnostics, node).level == DiagnosticStatus.OK
    bad = sensors.GLOVE.to_msg(0, position=np.zeros(24))
    bad.name = bad.name[:3]
    frames.publish(bad)
    assert wait_for(lambda: (s := _latest(diagnostics, node)).level == DiagnosticStatus.WARN
                    and int(_values(s)["rejected_frames"]) == 1, 10)
    assert started[1]["operator"].alive()  # a malformed frame never ends the node
    assert wait_for(lambda: _latest(diagnostics, node).level == DiagnosticStatus.OK, RECENT_S + 5)
    assert int(_values(_latest(diagnostics, node))["rejected_frames"]) == 1
