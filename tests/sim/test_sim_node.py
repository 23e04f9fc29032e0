"""The sim node through a real ROS graph: contract, lockstep, realtime, bad input, determinism."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from adroit_msgs_py.layout import CYLINDER_NAMES, JOINT_NAMES, TOUCH_SITE_NAMES
from adroit_msgs_py.stamps import from_time_msg
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph import NodeProcess, TestNode, allocate_module_domain_id, wait_for
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from adroit_msgs_py import names, qos, sensors

pytestmark = pytest.mark.timeout(120)
NS = "/adroit"
PERIOD_NS = 50_000_000
TOPIC_TYPES = {
    names.JOINT_STATES: JointState, names.CYLINDER_STATES: JointState, names.TACTILE_STATES: JointState,
    names.MOCAP_MARKERS: PoseArray, names.MOCAP_OBJECT_POSE: PoseStamped,
    names.MOCAP_OBJECT_TWIST: TwistStamped,
}


class Graph:
    """Node processes and a test node sharing one domain for a test module."""

    def __init__(self):
        self.domain = allocate_module_domain_id()
        self.procs: list[NodeProcess] = []
        self.client = TestNode(self.domain)

    def sim(self, namespace=NS, **params) -> NodeProcess:
        proc = NodeProcess("adroit_sim_node", "sim", self.domain, namespace=namespace, params=params,
                           env={"PYTHONPATH": str(Path(__file__).parent)})
        self.procs.append(proc)
        return proc

    def close(self):
        for proc in self.procs:
            proc.stop()
            log = proc.log_path.read_text(errors="replace")
            print(f"----- {proc.name} log -----\n{log[-3000:]}")
        self.client.close()


class Sim:
    """Subscriptions to every stream of one sim namespace, and a valve-command publisher."""

    def __init__(self, client: TestNode, ns: str = NS, with_object: bool = True, with_touch: bool = True):
        self.client, self.ns = client, ns
        topics = {k: v for k, v in TOPIC_TYPES.items()
                  if (with_object or not k.startswith("mocap")) and (with_touch or k != names.TACTILE_STATES)}
        self.streams = {t: self._collect(typ, f"{ns}/{t}", qos.LOCKSTEP) for t, typ in topics.items()}
        self.clock = self._collect(Clock, names.CLOCK, qos.LOCKSTEP)
        self.diag = self._collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.pub = client.node.create_publisher(Float64MultiArray, f"{ns}/{names.VALVE_COMMANDS}", qos.LOCKSTEP)
        # Reliable volatile streams drop what is published before matching: wait for both ends
        # (/clock has a publisher only in lockstep).
        needed = [s for s in self._subs if s.topic_name != names.CLOCK]
        assert wait_for(lambda: self.pub.get_subscription_count() > 0
                        and all(s.get_publisher_count() > 0 for s in needed), 30), "sim did not come up"

    def _collect(self, msg_type, topic: str, profile) -> list:
        received: list = []
        self._subs = getattr(self, "_subs", [])
        self._subs.append(self.client.node.create_subscription(msg_type, topic, received.append, profile))
        return received

    def reset(self, attempts: int = 3) -> int:
        """Reset and wait for frame 0 on every stream; returns its stamp.

        Discovery can match our reader to the sim's writer before the writer has matched
        our reader (the counts the constructor waits for are the reader side's), and a
        reliable volatile writer drops what it publishes before that. A frame 0 missing a
        stream is then reset again, at most `attempts` times in all.
        """
        for attempt in range(attempts):
            response = self.client.call(Trigger, f"{self.ns}/{names.RESET}")
            assert response.success, response.message
            stamp = json.loads(response.message)["stamp_ns"]
            if self.wait_frame(stamp, timeout=5.0):
                return stamp
        missing = [t for t, msgs in self.streams.items()
                   if not any(from_time_msg(m.header.stamp) == stamp for m in list(msgs))]
        raise AssertionError(f"frame 0 incomplete after {attempts} resets: no {missing}")

    def frame(self, stamp: int) -> dict | None:
        """Every stream's message with `stamp`, or None while one is missing."""
        out = {}
        for topic, msgs in self.streams.items():
            match = [m for m in list(msgs) if from_time_msg(m.header.stamp) == stamp]
            if not match:
                return None
            out[topic] = match[-1]
        return out

    def wait_frame(self, stamp: int, timeout: float = 10.0) -> bool:
        return wait_for(lambda: self.frame(stamp) is not None, timeout)

    def send(self, data, label=True) -> None:
        msg = sensors.valves_to_msg(np.zeros(40))
        msg.data = list(map(float, data))
        if not label:
            msg.layout.dim = []
        self.pub.publish(msg)

    def counters(self) -> dict[str, str]:
        for msg in reversed(list(self.diag)):
            for status in msg.status:
                if status.name.startswith(f"{self.ns}/sim"):
                    return {kv.key: kv.value for kv in status.values}
        return {}

    def wait_counter(self, key: str, at_least: int, timeout: float = 10.0) -> bool:
        return wait_for(lambda: int(self.counters().get(key, -1)) >= at_least, timeout)


@pytest.fixture(scope="module")
def graph():
    g = Graph()
    yield g
    g.close()


@pytest.fixture(scope="module")
def lockstep(graph):
    graph.sim(timing="lockstep", scene="rotation", **{"initial_state.seed": 3})
    return Sim(graph.client)


def test_contract_topics_types_and_services_are_on_the_graph(graph, lockstep):
    node = graph.client.node
    expected = {f"{NS}/{t}": f"{typ.__module__.split('.')[0]}/msg/{typ.__name__}" for t, typ in TOPIC_TYPES.items()}
    expected.update({f"{NS}/{names.VALVE_COMMANDS}": "std_msgs/msg/Float64MultiArray",
                     names.CLOCK: "rosgraph_msgs/msg/Clock",
                     names.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray"})
    def seen():
        topics = dict(node.get_topic_names_and_types())
        return all(expected[t] in topics.get(t, []) for t in expected)
    assert wait_for(seen, 20), dict(node.get_topic_names_and_types())
    reset = f"{NS}/{names.RESET}"
    assert wait_for(lambda: "std_srvs/srv/Trigger" in dict(node.get_service_names_and_types()).get(reset, []), 20)


def test_reset_publishes_frame_zero_with_one_stamp_names_and_units(lockstep):
    stamp = lockstep.reset()
    frame = lockstep.frame(stamp)
    assert any(from_time_msg(c.clock) == stamp for c in lockstep.clock)
    joints = sensors.JOINTS.from_msg(frame[names.JOINT_STATES])
    cyl = sensors.CYLINDERS.from_msg(frame[names.CYLINDER_STATES])
    touch = sensors.TACTILE.from_msg(frame[names.TACTILE_STATES])
    assert tuple(frame[names.JOINT_STATES].name) == JOINT_NAMES
    assert tuple(frame[names.CYLINDER_STATES].name) == CYLINDER_NAMES
    assert tuple(frame[names.TACTILE_STATES].name) == TOUCH_SITE_NAMES
    assert np.all(np.abs(joints.position) < 2.0)  # rad
    assert 50.0 < np.median(cyl.position) < 300.0  # kPa gauge: pre-tension, 25 % of 500 kPa
    ratio = cyl.effort / cyl.position  # N per kPa = piston area * 1000
    np.testing.assert_allclose(ratio[4:], 42.0 / 500.0, rtol=1e-6)
    assert np.all(touch.effort >= 0.0)
    _, pos, quat = sensors.pose_from_msg(frame[names.MOCAP_OBJECT_POSE])
    _, markers = sensors.markers_from_msg(frame[names.MOCAP_MARKERS])
    np.testing.assert_allclose(pos, markers.mean(axis=0), atol=1e-9)
    assert np.linalg.norm(markers[0] - markers[1]) == pytest.approx(0.25, abs=0.01)  # m


def test_each_command_advances_exactly_one_control_period(lockstep):
    stamp = lockstep.reset()
    before = lockstep.counters()
    for k in range(1, 4):
        lockstep.send(np.zeros(40))
        assert lockstep.wait_frame(stamp + k * PERIOD_NS), f"no frame {k}"
    assert any(from_time_msg(c.clock) == stamp + 3 * PERIOD_NS for c in lockstep.clock)
    # The steps are counted, and the time the driver spent taking them (bench_tick's physics).
    steps, physics = int(before.get("steps", 0)) + 75, float(before.get("physics_s", 0))
    assert wait_for(lambda: int(lockstep.counters().get("steps", -1)) >= steps
                    and float(lockstep.counters()["physics_s"]) > physics, 10), lockstep.counters()


def test_bad_commands_are_rejected_without_advancing_time(lockstep):
    stamp = lockstep.reset()
    before = int(lockstep.counters().get("rejected_commands", 0))
    lockstep.send(np.zeros(39), label=False)
    lockstep.send([math.nan] + [0.0] * 39)
    lockstep.send([math.inf] * 40)
    assert lockstep.wait_counter("rejected_commands", before + 3)
    lockstep.send(np.zeros(40))  # the next valid command yields the very next frame
    assert lockstep.wait_frame(stamp + PERIOD_NS)
    assert lockstep.frame(stamp + 2 * PERIOD_NS) is None


def test_out_of_range_commands_are_clipped_and_counted(lockstep):
    stamp = lockstep.reset()
    lockstep.send([3.0] * 20 + [-3.0] * 20)
    assert lockstep.wait_frame(stamp + PERIOD_NS)
    assert lockstep.wait_counter("clipped_commands", 1)
    assert int(lockstep.counters()["clipped_values"]) >= 40


def _set(client: TestNode, name: str, value: ParameterValue, ns: str = NS):
    req = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    return client.call(SetParameters, f"{ns}/sim/set_parameters", req).results[0]


def test_invalid_parameters_are_refused_with_a_reason(graph, lockstep):
    client = graph.client
    too_high = _set(client, names.PARAM_SUPPLY_PRESSURE, ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=5000.0))
    assert not too_high.successful and too_high.reason
    ro = _set(client, names.PARAM_TIMING, ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="realtime"))
    assert not ro.successful and "read-only" in ro.reason.lower() or "read only" in ro.reason.lower()
    pose = _set(client, names.PARAM_INITIAL_POSE, ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="bogus"))
    assert not pose.successful and "unknown pose" in pose.reason
    ok = _set(client, names.PARAM_TIME_CONSTANT, ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.02))
    assert ok.successful
    law = _set(client, names.PARAM_PNEUMATICS_MODEL,
               ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="adiabatic"))
    assert not law.successful and names.PARAM_PNEUMATICS_MODEL in law.reason


def test_the_pneumatics_law_is_chosen_at_start_and_read_back(graph, lockstep):
    from adroit_sim_node.pneumatics import DEFAULT_PNEUMATICS_MODEL
    from rcl_interfaces.srv import GetParameters

    def law(ns: str) -> str:
        return graph.client.call(GetParameters, f"{ns}/sim/get_parameters",
                                 GetParameters.Request(names=[names.PARAM_PNEUMATICS_MODEL])).values[0].string_value

    assert law(NS) == DEFAULT_PNEUMATICS_MODEL
    chamber = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="chamber")
    refused = _set(graph.client, names.PARAM_PNEUMATICS_MODEL, chamber)
    assert not refused.successful and "read" in refused.reason.lower()  # read-only: fixed at start
    ns = f"{NS}/chamber"
    graph.sim(namespace=ns, timing="lockstep", scene="positioning", pneumatics_model="chamber")
    sim = Sim(graph.client, ns, with_object=False)
    assert law(ns) == "chamber"
    stamp = sim.reset()
    sim.send(np.ones(40))  # every valve to supply: under either law the pressures rise
    assert sim.wait_frame(stamp + PERIOD_NS)
    before = sensors.CYLINDERS.from_msg(sim.frame(stamp)[names.CYLINDER_STATES]).position
    after = sensors.CYLINDERS.from_msg(sim.frame(stamp + PERIOD_NS)[names.CYLINDER_STATES]).position
    assert np.all(after > before)


def test_lockstep_is_bit_for_bit_deterministic(graph):
    params = dict(timing="lockstep", scene="pickup", **{"initial_state.seed": 11,
                  "initial_state.noise_fraction": 0.05})
    runs = []
    for ns in (f"{NS}/a", f"{NS}/b"):
        graph.sim(namespace=ns, **params)
        sim = Sim(graph.client, ns)
        stamp = sim.reset()
        rng = np.random.default_rng(5)
        for k in range(1, 9):
            sim.send(rng.uniform(-1, 1, 40))
            assert sim.wait_frame(stamp + k * PERIOD_NS)
        frames = [sim.frame(stamp + k * PERIOD_NS) for k in range(9)]
        runs.append([[bytes(np.asarray(getattr(m, f), dtype=np.float64)) for f in ("position", "velocity", "effort")]
                     for fr in frames for m in (fr[names.JOINT_STATES], fr[names.CYLINDER_STATES])]
                    + [[(p.position.x, p.position.y, p.position.z) for p in fr[names.MOCAP_MARKERS].poses]
                       for fr in frames])
    assert runs[0] == runs[1]


def test_instability_resets_and_is_reported(graph):
    graph.sim(namespace=f"{NS}/u", timing="lockstep", driver="unstable_driver:UnstableMock")
    sim = Sim(graph.client, f"{NS}/u", with_object=False, with_touch=False)
    stamp = sim.reset()
    for k in range(1, 4):  # the third step diverges: the frame still comes, from the reset state
        sim.send(np.zeros(40))
        assert sim.wait_frame(stamp + min(k, 2) * PERIOD_NS)
    assert sim.wait_counter("instability_resets", 1)
    status = [s for m in sim.diag for s in m.status if s.name.startswith(f"{NS}/u/sim")]
    assert any(s.level == s.ERROR and "instability" in s.message for s in status)


def test_realtime_publishes_and_the_watchdog_vents(graph):
    graph.sim(namespace=f"{NS}/rt", timing="realtime", driver="mock", command_timeout_s=0.3)
    sim = Sim(graph.client, f"{NS}/rt", with_object=False, with_touch=False)
    joints = sim.streams[names.JOINT_STATES]
    assert wait_for(lambda: len(joints) > 20, 10)
    assert sim.wait_counter("watchdog_trips", 1)
    cyl = sim.streams[names.CYLINDER_STATES]
    assert wait_for(lambda: max(cyl[-1].position) < 5.0, 10)  # vented: pressures fall to 0 kPa gauge
    def filling() -> bool:  # valid commands resume control: open to supply
        sim.send(np.ones(40))
        return min(cyl[-1].position) > 100.0
    assert wait_for(filling, 10, period=0.05)


def test_invalid_start_parameter_is_refused_with_a_reason(graph):
    proc = graph.sim(namespace=f"{NS}/bad", timing="bogus")
    assert wait_for(lambda: not proc.alive(), 30)
    assert proc.proc.returncode != 0 and "timing" in proc.log()


def test_a_reset_waits_for_readers_that_just_joined_and_names_one_that_never_matches(graph):
    ns = f"{NS}/join"
    graph.sim(namespace=ns, timing="lockstep", scene="rotation", reset_match_timeout_s=20.0)
    client = graph.client
    reset = client.node.create_client(Trigger, f"{ns}/{names.RESET}")
    assert reset.wait_for_service(timeout_sec=60)
    # Readers in a participant that joins now (as a controller started a moment before the
    # learner's first reset), and the reset at once from another one.
    readers = TestNode(graph.domain)
    try:
        streams = {t: [] for t in TOPIC_TYPES}
        for topic, typ in TOPIC_TYPES.items():
            readers.node.create_subscription(typ, f"{ns}/{topic}", streams[topic].append, qos.LOCKSTEP)
        future = reset.call_async(Trigger.Request())
        assert wait_for(future.done, 30)
        answer = json.loads(future.result().message)
        assert answer["unmatched"] == []

        def frame_zero_everywhere() -> bool:
            return all(any(from_time_msg(m.header.stamp) == answer["stamp_ns"] for m in list(msgs))
                       for msgs in streams.values())
        assert wait_for(frame_zero_everywhere, 10), {t: len(m) for t, m in streams.items()}
        # A reader that can never match (it asks for durability the sim does not offer) is named once.
        never = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
        tactile = f"{ns}/{names.TACTILE_STATES}"
        assert _set(client, names.PARAM_RESET_MATCH_TIMEOUT,
                    ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0), ns).successful
        readers.node.create_subscription(JointState, tactile, lambda _: None, never)
        assert wait_for(lambda: client.node.count_subscribers(tactile) == 2, 10)
        first = json.loads(client.call(Trigger, f"{ns}/{names.RESET}").message)
        assert first["unmatched"] == [tactile]
        again = json.loads(client.call(Trigger, f"{ns}/{names.RESET}").message)
        assert again["unmatched"] == [] and again["stamp_ns"] > first["stamp_ns"]
    finally:
        readers.close()


@pytest.fixture(scope="module")
def realtime_mock(graph):
    graph.sim(namespace=f"{NS}/clk", timing="realtime", driver="mock", command_timeout_s=0.3)
    return Sim(graph.client, f"{NS}/clk", with_object=False, with_touch=False)


def _status(sim: Sim):
    for msg in reversed(list(sim.diag)):
        for status in msg.status:
            if status.name.startswith(f"{sim.ns}/sim"):
                return status
    return None


def test_diagnostics_clear_when_the_watchdog_vent_clears(realtime_mock):
    sim = realtime_mock
    assert sim.wait_counter("watchdog_trips", 1)
    status = _status(sim)
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == status.WARN and "vented" in status.message and values["vented"] == "true"

    def ok_again() -> bool:  # valid commands resume control: the level returns to OK
        sim.send(np.zeros(40))
        s = _status(sim)
        return s is not None and s.level == s.OK and {kv.key: kv.value for kv in s.values}["vented"] == "false"
    assert wait_for(ok_again, 10, period=0.05)
    assert int(sim.counters()["watchdog_trips"]) >= 1  # what happened since the start is a value
    assert _status(sim).message == "ok"


def test_use_sim_time_on_a_realtime_sim_is_refused_and_the_clock_keeps_running(graph, realtime_mock):
    sim = realtime_mock
    refused = _set(graph.client, "use_sim_time", ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True),
                   sim.ns)
    assert not refused.successful and "realtime" in refused.reason
    joints = sim.streams[names.JOINT_STATES]
    n, trips = len(joints), int(sim.counters()["watchdog_trips"])
    assert wait_for(lambda: len(joints) > n + 20, 10)  # the sensor topics go on
    sim.send(np.zeros(40))  # the watchdog still runs: it vents again without commands
    assert sim.wait_counter("watchdog_trips", trips + 1)


def test_an_integer_for_a_double_parameter_is_taken_as_a_float(graph, realtime_mock):
    from rcl_interfaces.srv import GetParameters

    integer = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=450)
    assert _set(graph.client, names.PARAM_SUPPLY_PRESSURE, integer, realtime_mock.ns).successful
    got = graph.client.call(GetParameters, f"{realtime_mock.ns}/sim/get_parameters",
                            GetParameters.Request(names=[names.PARAM_SUPPLY_PRESSURE])).values[0]
    assert got.type == ParameterType.PARAMETER_DOUBLE and got.double_value == 450.0


def test_realtime_frames_of_a_simulated_clock_are_never_stamped_after_they_arrive(graph, realtime_mock):
    """A simulation's time is offset onto the ROS clock; no frame may carry a stamp in the future."""
    import time

    arrivals: list[tuple[int, int]] = []
    topic = f"{realtime_mock.ns}/{names.JOINT_STATES}"
    sub = graph.client.node.create_subscription(
        JointState, topic, lambda m: arrivals.append((from_time_msg(m.header.stamp), time.time_ns())), qos.SENSOR_SUB)
    try:
        assert wait_for(lambda: len(arrivals) > 100, 20)
    finally:
        graph.client.node.destroy_subscription(sub)
    future = [(stamp, arrived) for stamp, arrived in arrivals if stamp > arrived]
    assert not future, f"{len(future)} of {len(arrivals)} frames stamped after arrival, e.g. {future[0]}"
    assert all(b[0] > a[0] for a, b in zip(arrivals, arrivals[1:]))
