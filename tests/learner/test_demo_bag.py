"""Demonstration recording and loading: a real recorder process, the MCAP file, the loader.

* A recorder process (`adroit demo record`: `demo.record`) records frames
  that this test publishes on every demonstration topic in an isolated ROS
  domain; the file round-trips through the loader (topics, counts, stamps,
  values, rosbag2 metadata), whether the recorder stops at ``--duration`` or
  at SIGINT.
* Truncated, corrupted and foreign files are refused with a ValueError naming
  the file.
* Resampling onto the 20 Hz grid is checked on hand-made streams: realtime
  (inputs by receive order) and lockstep (inputs by frame, whatever the
  receive order).
* The recording's heading, under its name and under the one older files use, and
  the script's length (`replay.load_demo`); the recorder's argument checks.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message

from rosgraph import ros_env, wait_for
from adroit_msgs_py import layout, qos, sensors
from adroit_msgs_py.geometry import quat_to_rotvec
from adroit_msgs_py.layout import HAND, HAND_OBJECT
from adroit_learner_node.demo import record as demo_record
from adroit_learner_node.demo import topics as demo_topics
from adroit_learner_node.demo.bag import BagWriter, header_stamp_ns
from adroit_learner_node.demo.loader import load_demonstration
from adroit_learner_node.demo.recording import load_recording
from adroit_learner_node.demo.replay import load_demo
from adroit_learner_node.demo.resample import Stream, hold_indices, resample_hold
from adroit_learner_node.demo.topics import (
    DEMO_TOPICS,
    HEADING_KEY,
    LEGACY_HEADING_KEY,
    STEPS_KEY,
    TIMING_KEY,
    resolve,
)
from adroit_learner_node.demo.trajectory import DemoTrajectory

NS = "/adroit"
FRAMES = 12
FRAME_NS = 50_000_000
T0_NS = 3_000_000_000
DURATION_S = 10.0
"""--duration of the recorder process in the round trip: start-up, discovery and 12 frames fit."""


# --- synthetic frames ------------------------------------------------------------------------


def frame(k: int, stamp: int | None = None) -> dict[str, tuple[object, dict[str, np.ndarray]]]:
    """Frame k of a synthetic demonstration: topic -> (message, the values it carries).

    Stamped at `stamp` ns (default: frames FRAME_NS apart from T0_NS).
    """
    rng = np.random.default_rng(k)
    stamp = T0_NS + k * FRAME_NS if stamp is None else stamp
    nj, nc = layout.N_JOINTS, layout.N_CYLINDERS
    joints = {"position": rng.uniform(0, 1, nj), "velocity": rng.normal(size=nj), "effort": rng.normal(size=nj)}
    cyl = {"position": rng.uniform(0, 400, nc), "velocity": rng.normal(size=nc), "effort": rng.uniform(0, 40, nc)}
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    pose = {"pos": rng.normal(size=3), "quat": quat}
    twist = {"linvel": rng.normal(size=3), "angvel": rng.normal(size=3)}
    markers = rng.normal(size=(layout.N_MARKERS, 3))
    glove = rng.uniform(0, 1, nj)
    valves = rng.uniform(-1, 1, nc)
    tactile = rng.uniform(0, 5, layout.N_TOUCH)
    return {
        demo_topics.GLOVE.name: (sensors.GLOVE.to_msg(stamp, position=glove), {"position": glove}),
        demo_topics.JOINTS.name: (sensors.JOINTS.to_msg(stamp, **joints), joints),
        demo_topics.CYLINDERS.name: (sensors.CYLINDERS.to_msg(stamp, **cyl), cyl),
        demo_topics.TACTILE.name: (sensors.TACTILE.to_msg(stamp, effort=tactile), {"effort": tactile}),
        demo_topics.MARKERS.name: (sensors.markers_to_msg(stamp, markers), {"markers": markers}),
        demo_topics.OBJECT_POSE.name: (sensors.pose_to_msg(stamp, pose["pos"], quat), pose),
        demo_topics.OBJECT_TWIST.name: (sensors.twist_to_msg(stamp, **{"linear": twist["linvel"],
                                                                       "angular": twist["angvel"]}), twist),
        demo_topics.VALVES.name: (sensors.valves_to_msg(valves), {"u": valves}),
    }


# --- the recorder process --------------------------------------------------------------------


class Recorder:
    """`adroit demo record` (attach mode) in the test's domain."""

    def __init__(self, out: Path, domain_id: int, duration: float | None = None):
        cmd = [sys.executable, "-m", "adroit_learner_node.cli", "demo", "record", "--out", str(out), "--namespace", NS]
        if duration is not None:
            cmd += ["--duration", str(duration)]
        self.proc = subprocess.Popen(cmd, env=ros_env(domain_id), stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, start_new_session=True)

    def interrupt(self) -> None:
        os.killpg(self.proc.pid, signal.SIGINT)

    def wait(self, timeout: float) -> tuple[int, str]:
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            out, _ = self.proc.communicate()
            pytest.fail(f"recorder did not exit in {timeout} s:\n{out}")
        return self.proc.returncode, out


def make_publishers(ros_node) -> dict:
    """One publisher per demonstration topic, with the contract's publisher QoS."""
    return {t.name: ros_node.node.create_publisher(
        t.msg_type, t.name, qos.COMMAND if t is demo_topics.VALVES else qos.SENSOR_PUB) for t in DEMO_TOPICS}


PUBLISH_ORDER = tuple(t for t in DEMO_TOPICS if t.sensor_time) + (demo_topics.GLOVE, demo_topics.VALVES)
"""Lockstep order: the sensor streams of a frame, then the operator's glove angles, then the command."""


def publish_frames(pubs: dict, frames: list) -> None:
    """Publish frames in `PUBLISH_ORDER`, 10 ms apart."""
    for fr in frames:
        for t in PUBLISH_ORDER:
            pubs[t.name].publish(fr[t.name][0])
        time.sleep(0.01)


def record(ros_node, domain_id, out: Path, stop: str) -> tuple[list, str]:
    """Record FRAMES frames; the recorder stops at its --duration or at SIGINT (`stop`)."""
    pubs = make_publishers(ros_node)
    recorder = Recorder(out, domain_id, duration=DURATION_S if stop == "duration" else None)
    subscribed = wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
                          timeout=DURATION_S - 3)
    if not subscribed:
        recorder.interrupt()
        pytest.fail(f"recorder did not subscribe to every topic:\n{recorder.wait(20)[1]}")
    frames = [frame(k) for k in range(FRAMES)]
    publish_frames(pubs, frames)
    if stop == "sigint":
        time.sleep(1.0)  # let reliable delivery finish before Ctrl-C
        recorder.interrupt()
    code, output = recorder.wait(timeout=DURATION_S + 20)
    assert code == 0, output
    return frames, output


# --- round trip ------------------------------------------------------------------------------


@pytest.mark.graph
@pytest.mark.timeout(90)
@pytest.mark.parametrize("stop", ["duration", "sigint"])
def test_recording_round_trips_through_mcap_and_loader(ros_node, domain_id, tmp_path, stop):
    out = tmp_path / "demo.mcap"
    frames, output = record(ros_node, domain_id, out, stop)
    assert "wrote" in output and "Traceback" not in output

    rec = load_recording(out)
    assert set(rec.topics) == {resolve(NS, t.name) for t in DEMO_TOPICS}
    assert rec.counts() == {resolve(NS, t.name): FRAMES for t in DEMO_TOPICS}
    for t in DEMO_TOPICS:
        check_topic(rec.topic(resolve(NS, t.name)), t, frames)
    check_rosbag2_metadata(out, rec)

    demo = load_demonstration(out)
    check_demonstration(demo, frames)


def check_topic(record, topic, frames) -> None:
    """Type, stamps (publish time = the send time, on the wall clock, on every topic) and values
    of one recorded topic."""
    assert record.type_name == topic.type_name
    assert np.all(np.diff(record.log_ns) >= 0)
    sent_to_received = record.log_ns - record.publish_ns
    assert np.all((sent_to_received >= 0) & (sent_to_received < 5 * 10**9)), record.name
    for k, msg in enumerate(record.messages):
        assert type(msg) is topic.msg_type
        stamp, values = decoded(topic, msg)
        if stamp is not None:
            assert stamp == T0_NS + k * FRAME_NS
        for key, expected in frames[k][topic.name][1].items():
            np.testing.assert_allclose(values[key], expected, rtol=0, atol=1e-15, err_msg=topic.name)


def decoded(topic, msg) -> tuple[int | None, dict]:
    value = topic.decode(msg)
    if topic is demo_topics.VALVES:
        return None, {"u": value}
    if topic is demo_topics.OBJECT_POSE:
        return value[0], {"pos": value[1], "quat": value[2]}
    if topic is demo_topics.OBJECT_TWIST:
        return value[0], {"linvel": value[1], "angvel": value[2]}
    if topic is demo_topics.MARKERS:
        return value[0], {"markers": value[1]}
    return value.stamp_ns, {f: getattr(value, f) for f in ("position", "velocity", "effort")}


def check_rosbag2_metadata(path: Path, rec) -> None:
    """What `ros2 bag info` reads: profile, schemas, channel QoS, statistics, the rosbag2 record."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == FRAMES * len(DEMO_TOPICS)
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert (channel.message_encoding, schema.encoding) == ("cdr", "ros2msg")
            offered = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert offered[0]["reliability"] == "reliable"
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        joint_schema = next(s for s in summary.schemas.values() if s.name == "sensor_msgs/msg/JointState")
        text = joint_schema.data.decode()
        assert text.index("MSG: std_msgs/Header") < text.index("MSG: builtin_interfaces/Time")
        dyn = [m for _, ch, _, m in reader.iter_decoded_messages(topics=[resolve(NS, "joint_states")])]
        assert list(dyn[0].name) == list(layout.JOINT_NAMES)
    bag = rec.metadata
    assert (bag["version"], bag["storage_identifier"], bag["ros_distro"]) == (9, "mcap", "jazzy")
    assert bag["message_count"] == FRAMES * len(DEMO_TOPICS)
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in bag["topics_with_message_count"]} \
        == rec.counts()
    assert bag["custom_data"]["adroit/namespace"] == NS


def check_demonstration(demo, frames) -> None:
    """Frames are 50 ms apart, each command answers its frame: the grid is the frames."""
    assert demo.T == FRAMES - 1
    assert list(demo.t_ns) == [T0_NS + k * FRAME_NS for k in range(FRAMES)]
    for k in range(FRAMES):
        fr = frames[k]
        x = demo.x[k]
        np.testing.assert_array_equal(x[HAND_OBJECT.slice("q")], fr["joint_states"][1]["position"])
        np.testing.assert_array_equal(x[HAND_OBJECT.slice("qdot")], fr["joint_states"][1]["velocity"])
        np.testing.assert_allclose(x[HAND_OBJECT.slice("pressure")],
                                   fr["cylinder_states"][1]["position"] / layout.PRESSURE_STATE_UNIT_KPA)
        np.testing.assert_allclose(x[HAND_OBJECT.slice("obj_rot")],
                                   quat_to_rotvec(fr["mocap/object_pose"][1]["quat"]), atol=1e-12)
        np.testing.assert_array_equal(demo.glove[k], fr["glove/joint_states"][1]["position"])
        np.testing.assert_array_equal(demo.observations["tactile"][k], fr["tactile_states"][1]["effort"])
    np.testing.assert_array_equal(demo.u, np.stack([frames[k]["valve_commands"][1]["u"] for k in range(FRAMES - 1)]))
    np.testing.assert_array_equal(demo.q_hat, demo.x[:, HAND_OBJECT.slice("q")])


# --- refusals --------------------------------------------------------------------------------


def write_bag(path: Path, frames: list, log_ns: list[dict[str, int]], skip: tuple[str, ...] = (),
              custom_data: dict[str, str] | None = None, extra: tuple = ()) -> Path:
    """A bag written in-process with `BagWriter`: frame k's messages at the receive times log_ns[k].

    `extra`: further (receive time, topic name, message) to write; every message goes in receive order.
    """
    writer = BagWriter(path, custom_data=custom_data)
    for t in DEMO_TOPICS:
        if t.name not in skip:
            writer.add_topic(resolve(NS, t.name), t.type_name)
    events = [(logs[t.name], t.name, fr[t.name][0]) for fr, logs in zip(frames, log_ns)
              for t in DEMO_TOPICS if t.name not in skip]
    for log, name, msg in sorted([*events, *extra], key=lambda e: e[0]):
        data = serialize_message(msg)
        stamp = header_stamp_ns(data)
        writer.write(resolve(NS, name), data, log, log if stamp is None else stamp)
    writer.close()
    return path


def lockstep_logs(n: int, wall0: int = 1_700_000_000 * 10**9) -> list[dict[str, int]]:
    """Receive times of n lockstep frames 10 ms apart, within a frame in `PUBLISH_ORDER`, 1 ms apart."""
    return [{t.name: wall0 + k * 10_000_000 + i * 1_000_000 for i, t in enumerate(PUBLISH_ORDER)}
            for k in range(n)]


def late_input_logs(n: int, wall0: int = 1_700_000_000 * 10**9) -> list[dict[str, int]]:
    """Receive times of n lockstep frames 10 ms apart where frame k's glove message and command
    reach the recorder only after frame k+1's sensor streams (each subscription is served in
    turn, so a busy recorder takes them in any order across topics)."""
    logs = []
    for k in range(n):
        row = {t.name: wall0 + k * 10_000_000 + i * 1_000_000 for i, t in enumerate(PUBLISH_ORDER)}
        row[demo_topics.GLOVE.name] = wall0 + (k + 1) * 10_000_000 + 8_000_000
        row[demo_topics.VALVES.name] = wall0 + (k + 1) * 10_000_000 + 9_000_000
        logs.append(row)
    return logs


@pytest.fixture
def good_bag(tmp_path) -> Path:
    n = 6
    return write_bag(tmp_path / "good.mcap", [frame(k) for k in range(n)], lockstep_logs(n))


def test_in_process_bag_loads(good_bag):
    demo = load_demonstration(good_bag)
    assert demo.T == 5 and demo.x.shape == (6, HAND_OBJECT.dim) and demo.u.shape == (5, 40)
    hand = load_demonstration(good_bag, layout=HAND)
    assert hand.x.shape == (6, HAND.dim)
    np.testing.assert_array_equal(hand.q_hat, demo.q_hat)


def refusal(load, path: Path, **kwargs) -> str:
    """What `load(path)` says is wrong: its ValueError's message must start with the file's path."""
    with pytest.raises(ValueError) as err:
        load(path, **kwargs)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message
    return message[len(f"{path}: "):]


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.999])
def test_truncated_file_is_refused(good_bag, tmp_path, fraction):
    data = good_bag.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    assert refusal(load_recording, cut).startswith("truncated MCAP file (no footer")
    assert refusal(load_demonstration, cut).startswith("truncated MCAP file")


@pytest.mark.parametrize("where", ["chunk", "summary"])
def test_corrupted_file_is_refused(good_bag, tmp_path, where):
    data = bytearray(good_bag.read_bytes())
    data[len(data) // 3 if where == "chunk" else len(data) - 100] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    assert refusal(load_recording, bad).startswith("corrupt MCAP file")


def test_foreign_files_are_refused(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("rosbag2_bagfile_information:\n  version: 9\n")
    assert refusal(load_recording, text).startswith("not an MCAP file")
    other = tmp_path / "protobuf.mcap"
    with open(other, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="test")
        writer.finish()
    assert refusal(load_recording, other) == "not a rosbag2 file (MCAP profile '', expected 'ros2')"
    assert refusal(load_recording, tmp_path / "missing.mcap") == "no such file"


def test_bag_without_required_topics_is_refused(tmp_path):
    n = 4
    path = write_bag(tmp_path / "no_mocap.mcap", [frame(k) for k in range(n)], lockstep_logs(n),
                     skip=(demo_topics.OBJECT_POSE.name, demo_topics.VALVES.name))
    assert len(load_recording(path).topic(resolve(NS, "joint_states"))) == n
    assert refusal(load_demonstration, path).startswith(
        "not a demonstration: required topics missing or empty: "
        "['/adroit/mocap/object_pose', '/adroit/valve_commands']")
    without_valves = write_bag(tmp_path / "no_valves.mcap", [frame(k) for k in range(n)], lockstep_logs(n),
                               skip=(demo_topics.VALVES.name,))
    assert "['/adroit/valve_commands']" in refusal(load_demonstration, without_valves, layout=HAND)


def test_message_breaking_the_contract_is_refused(tmp_path):
    frames = [frame(k) for k in range(3)]
    bad = sensors.JOINTS.to_msg(T0_NS + FRAME_NS, **frames[1]["joint_states"][1])
    bad.name = ["WRJ0"] + list(bad.name[1:])  # WRJ1 missing, WRJ0 twice
    frames[1]["joint_states"] = (bad, {})
    path = write_bag(tmp_path / "bad_names.mcap", frames, lockstep_logs(3))
    message = refusal(load_demonstration, path)
    assert message.startswith("/adroit/joint_states message 1: joint_states.name") and "WRJ1" in message


# --- resampling ------------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 1000), min_size=1, max_size=30), st.lists(st.integers(-10, 1100), max_size=30))
def test_hold_picks_the_latest_sample_at_or_before_each_grid_time(stamps, grid):
    stamps = np.sort(np.array(stamps, dtype=np.int64))
    grid = np.array(grid, dtype=np.int64)
    expected = [max((i for i, s in enumerate(stamps) if s <= g), default=-1) for g in grid]
    assert list(hold_indices(stamps, grid)) == expected


def test_resample_hold_refuses_a_grid_before_the_first_sample():
    stream = Stream(np.array([10, 20]), {"v": np.array([[1.0], [2.0]])})
    assert resample_hold(stream, np.array([10, 15, 25]), "v")["v"].ravel().tolist() == [1.0, 1.0, 2.0]
    with pytest.raises(ValueError, match="no sample at or before"):
        resample_hold(stream, np.array([5, 15]), "v")


def test_realtime_stream_is_held_on_the_20hz_grid(tmp_path):
    """Sensors at 100 Hz, a controller ticking every 50 ms with jitter: zero-order hold per grid time."""
    n_frames, period = 60, 10_000_000
    frames = [frame(j, T0_NS + j * period) for j in range(n_frames)]
    # Receive times: frame j at wall0 + j*10 ms; the controller's command i is received 3 ms after
    # frame answered[i] (ticks at 0, 50, 110 (late), 150, ... ms).
    wall0 = 1_700_000_000 * 10**9
    answered = [0, 5, 11, 15, 20, 25, 30, 36, 40, 45, 50]
    sensor_topics = ("joint_states", "cylinder_states", "mocap/object_pose", "mocap/object_twist")
    path = tmp_path / "realtime.mcap"
    writer = BagWriter(path)
    for t in DEMO_TOPICS:
        writer.add_topic(resolve(NS, t.name), t.type_name)
    events = [(wall0 + j * period + i, name, frames[j][name][0]) for j in range(n_frames)
              for i, name in enumerate(sensor_topics)]
    events += [(wall0 + j * period + 3_000_000, "valve_commands", frames[i]["valve_commands"][0])
               for i, j in enumerate(answered)]
    for log, name, msg in sorted(events, key=lambda e: e[0]):
        data = serialize_message(msg)
        stamp = header_stamp_ns(data)
        writer.write(resolve(NS, name), data, log, log if stamp is None else stamp)
    writer.close()

    demo = load_demonstration(path, dt=0.05)
    # Grid from the first command's frame (0) to the last frame (59) but at most one period after
    # the last command (frame 50 + 5): t_k = k * 50 ms, k = 0..11.
    assert list(demo.t_ns) == [T0_NS + k * 50_000_000 for k in range(12)]
    for k, t in enumerate(demo.t_ns):
        j = (t - T0_NS) // period
        np.testing.assert_array_equal(demo.x[k, HAND_OBJECT.slice("q")], frames[j]["joint_states"][1]["position"])
    # The command in force at t_k: the latest one whose answered frame is at or before t_k.
    for k in range(demo.T):
        i = max(i for i, j in enumerate(answered) if j * period <= k * 50_000_000)
        np.testing.assert_array_equal(demo.u[k], frames[i]["valve_commands"][1]["u"])
    assert demo.u[2].tolist() == frames[1]["valve_commands"][1]["u"].tolist()  # tick 2 was late
    assert demo.glove is None  # glove messages were not recorded in this bag
    assert demo.max_hold_s["valve_commands"] == pytest.approx(0.05)  # the late tick's command


def test_lockstep_inputs_are_placed_by_frame_not_by_receive_order(tmp_path):
    """Lockstep: command k answers frame k and glove message k carries frame k's stamp, whatever
    the order the recorder received them in; a resent glove message counts once and a glove
    message stamped at no frame is dropped."""
    n = 6
    frames = [frame(k) for k in range(n)]
    logs = late_input_logs(n)
    wall_end = logs[-1][demo_topics.VALVES.name]
    resent = (wall_end + 1, demo_topics.GLOVE.name, frames[2][demo_topics.GLOVE.name][0])
    stray = (wall_end + 2, demo_topics.GLOVE.name, sensors.GLOVE.to_msg(wall_end, position=np.zeros(layout.N_JOINTS)))
    path = write_bag(tmp_path / "lockstep.mcap", frames, logs, custom_data={TIMING_KEY: "lockstep"},
                     extra=(resent, stray))
    demo = load_demonstration(path)
    assert list(demo.t_ns) == [T0_NS + k * FRAME_NS for k in range(n)]
    for k in range(n):
        np.testing.assert_array_equal(demo.x[k, HAND_OBJECT.slice("q")], frames[k]["joint_states"][1]["position"])
        np.testing.assert_array_equal(demo.glove[k], frames[k]["glove/joint_states"][1]["position"])
    np.testing.assert_array_equal(demo.u, np.stack([frames[k]["valve_commands"][1]["u"] for k in range(n - 1)]))
    assert demo.max_hold_s["glove/joint_states"] == 0.0 and demo.max_hold_s["valve_commands"] == 0.0

    # The same messages without the timing: the realtime rule (newest frame received before
    # each input) puts command k and glove k on frame k + 1.
    realtime = load_demonstration(write_bag(tmp_path / "realtime.mcap", frames, logs))
    assert realtime.t_ns[0] == T0_NS + FRAME_NS
    np.testing.assert_array_equal(realtime.u[0], frames[0]["valve_commands"][1]["u"])
    np.testing.assert_array_equal(realtime.glove[0], frames[0]["glove/joint_states"][1]["position"])


def test_lockstep_recording_with_more_commands_than_frames_is_refused(tmp_path):
    """One command per frame: a command without its frame means the recording missed the start."""
    n = 4
    frames = [frame(k) for k in range(n)]
    extra = (1, demo_topics.VALVES.name, frames[0][demo_topics.VALVES.name][0])  # before every frame
    path = write_bag(tmp_path / "missed_start.mcap", frames, lockstep_logs(n), custom_data={TIMING_KEY: "lockstep"},
                     extra=(extra,))
    assert refusal(load_demonstration, path) == (
        "/adroit/valve_commands: 5 commands for 4 frames, but in lockstep each command answers one frame: "
        "the recording must start at the episode's first frame")


def test_states_going_backwards_are_refused(tmp_path):
    frames = [frame(k) for k in range(4)]
    frames[2], frames[3] = frames[3], frames[2]
    path = write_bag(tmp_path / "reset.mcap", frames, lockstep_logs(4))
    assert refusal(load_demonstration, path).startswith(
        "/adroit/joint_states: header stamps go backwards at message 3")


# --- heading, length, arguments --------------------------------------------------------------


@pytest.mark.parametrize("key", [HEADING_KEY, LEGACY_HEADING_KEY])
def test_the_recorded_heading_is_read_under_its_name_and_the_older_one(tmp_path, key):
    n = 6
    heading = math.radians(-27.0)
    path = write_bag(tmp_path / "heading.mcap", [frame(k) for k in range(n)], lockstep_logs(n),
                     custom_data={key: repr(heading), TIMING_KEY: "lockstep"})
    demo = load_demonstration(path)
    assert isinstance(demo, DemoTrajectory) and demo.heading == heading
    assert demo.source == str(path) and demo.metadata[key] == repr(heading)
    assert load_demo(path).heading == heading


def test_without_a_recorded_heading_it_is_the_tubes_in_the_first_frame(good_bag):
    from adroit_msgs_py.geometry import heading_of_rotvec

    demo = load_demonstration(good_bag)
    assert demo.heading == heading_of_rotvec(demo.x[0, HAND_OBJECT.slice("obj_rot")])
    assert load_demonstration(good_bag, layout=HAND).heading is None


def test_load_demo_is_cut_to_the_recorded_script_length(tmp_path):
    n = 6
    frames = [frame(k) for k in range(n)]
    path = write_bag(tmp_path / "steps.mcap", frames, lockstep_logs(n), custom_data={STEPS_KEY: "3"})
    full, demo = load_demonstration(path), load_demo(path)
    assert (full.T, demo.T) == (5, 3)
    np.testing.assert_array_equal(demo.x, full.x[:4])
    np.testing.assert_array_equal(demo.u, full.u[:3])
    np.testing.assert_array_equal(demo.glove, full.glove[:4])
    assert list(demo.t_ns) == list(full.t_ns[:4]) and demo.observations["tactile"].shape[0] == 4
    too_long = write_bag(tmp_path / "too_long.mcap", frames, lockstep_logs(n), custom_data={STEPS_KEY: "9"})
    assert refusal(load_demo, too_long) == "holds 5 control steps, its metadata says 9"


def record_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    demo_record.add_arguments(parser)
    return parser.parse_args(["record", *argv])


def test_the_recorder_refuses_bad_arguments_before_anything_starts(tmp_path):
    out = tmp_path / "demo.mcap"
    args = record_args("--out", str(out), "--operator", "scripted", "--heading", "45")
    assert (args.heading, args.operator, args.duration) == (45.0, "scripted", None)
    with pytest.raises(ValueError, match="^--duration: must be positive, got 0.0$"):
        demo_record.run(record_args("--out", str(out), "--duration", "0"))
    with pytest.raises(ValueError, match="^--duration: the scripted operator records its own length"):
        demo_record.run(record_args("--out", str(out), "--operator", "scripted", "--duration", "5"))
    assert not out.exists()


@pytest.mark.parametrize("heading", ["400", "-181", "nan"])
def test_a_scripted_recording_refuses_an_impossible_heading_or_an_existing_file(tmp_path, heading):
    out = tmp_path / "demo.mcap"
    with pytest.raises(ValueError, match=r"^--heading: expected a tube heading in \[-180, 180\] deg"):
        demo_record.run(record_args("--out", str(out), "--operator", "scripted", "--heading", heading))
    out.write_bytes(b"")
    with pytest.raises(ValueError, match="exists; choose another --out$"):
        demo_record.run(record_args("--out", str(out), "--operator", "scripted"))
    assert not (tmp_path / "demo_logs").exists()


# --- rosbag2 directories, topics not needed, declared sizes -----------------------------------


def as_rosbag2_directory(files: list[Path], directory: Path, storage: str = "mcap") -> Path:
    """`files` moved into `directory` with the metadata.yaml ``ros2 bag record`` writes beside them."""
    directory.mkdir()
    info = dict(load_recording(files[0]).metadata)
    for f in files:
        f.rename(directory / f.name)
    info.update(storage_identifier=storage, relative_file_paths=[f.name for f in files])
    (directory / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))
    return directory


def test_a_rosbag2_directory_loads_as_its_file_does_split_or_not(tmp_path, good_bag):
    n = 6
    frames, logs = [frame(k) for k in range(n)], lockstep_logs(n)
    one = as_rosbag2_directory([write_bag(tmp_path / "one_0.mcap", frames, logs)], tmp_path / "one")
    split = as_rosbag2_directory([write_bag(tmp_path / "split_0.mcap", frames[:3], logs[:3]),
                                  write_bag(tmp_path / "split_1.mcap", frames[3:], logs[3:])], tmp_path / "split")
    reference = load_demonstration(good_bag)
    for directory in (one, split):
        demo = load_demonstration(directory)
        assert demo.source == str(directory) and demo.counts == reference.counts
        np.testing.assert_array_equal(demo.x, reference.x)
        np.testing.assert_array_equal(demo.u, reference.u)
    assert np.all(np.diff(load_recording(split).topic(resolve(NS, "joint_states")).log_ns) > 0)


def test_a_directory_that_is_not_a_rosbag2_mcap_bag_is_refused(tmp_path):
    bare = tmp_path / "bare"
    bare.mkdir()
    assert refusal(load_demonstration, bare) == "a directory without metadata.yaml: not a rosbag2 recording"
    n = 3
    sqlite = as_rosbag2_directory([write_bag(tmp_path / "s_0.mcap", [frame(k) for k in range(n)],
                                             lockstep_logs(n))], tmp_path / "sqlite", storage="sqlite3")
    assert refusal(load_demonstration, sqlite) == (
        "rosbag2 storage 'sqlite3', expected 'mcap' (record with ros2 bag record -s mcap)")


def write_bag_with_foreign_topics(path: Path, foreign: list[tuple[str, str, str, str]]) -> Path:
    """A good lockstep bag plus, per (topic, type, schema encoding, message encoding), a channel
    whose messages are 3 bytes no decoder reads; schema encoding "" registers no schema."""
    n = 6
    writer = BagWriter(path)
    for t in DEMO_TOPICS:
        writer.add_topic(resolve(NS, t.name), t.type_name)
    raw = writer._mcap  # the foreign channels are what `ros2 bag record -a` adds, not what BagWriter writes
    channels = []
    for topic, type_name, schema_encoding, message_encoding in foreign:
        schema_id = raw.register_schema(type_name, schema_encoding, b"") if schema_encoding else 0
        channels.append(raw.register_channel(topic, message_encoding, schema_id))
    for k, (fr, logs) in enumerate(zip([frame(k) for k in range(n)], lockstep_logs(n))):
        for t in PUBLISH_ORDER:
            writer.write(resolve(NS, t.name), serialize_message(fr[t.name][0]), logs[t.name], logs[t.name])
        for channel_id in channels:
            raw.add_message(channel_id=channel_id, log_time=logs[DEMO_TOPICS[0].name], data=b"\x00\x01\x02",
                            publish_time=logs[DEMO_TOPICS[0].name], sequence=k)
    writer.close()
    return path


def test_topics_the_loader_does_not_need_are_ignored_whatever_their_encoding(tmp_path, good_bag):
    foreign = [("/rosout", "vendor_msgs/msg/Log", "unknown", "cdr"),
               ("/vendor/status", "", "", "json"),
               ("/adroit/camera", "vendor_msgs/msg/Frame", "ros2idl", "cdr")]
    path = write_bag_with_foreign_topics(tmp_path / "all.mcap", foreign)
    demo = load_demonstration(path)
    np.testing.assert_array_equal(demo.x, load_demonstration(good_bag).x)
    rec = load_recording(path, topics=lambda custom: {resolve(NS, t.name) for t in DEMO_TOPICS})
    assert dict(rec.ignored) == {"/rosout": "vendor_msgs/msg/Log", "/vendor/status": "",
                                 "/adroit/camera": "vendor_msgs/msg/Frame"}
    assert set(rec.topics) == {resolve(NS, t.name) for t in DEMO_TOPICS}
    # Read whole, the file's unreadable topics are named.
    assert refusal(load_recording, path) in (
        "topic '/rosout' cannot be decoded: 'vendor_msgs/msg/Log' is not installed and its recorded "
        "schema (encoding 'unknown') carries no definition",
        "topic '/vendor/status' is not CDR with a schema")


def test_a_needed_topic_that_cannot_be_read_is_named(tmp_path):
    glove = resolve(NS, demo_topics.GLOVE.name)
    n = 3
    for name, foreign, expected in [
        ("unknown", (glove, "vendor_msgs/msg/Glove", "unknown", "cdr"),
         f"topic {glove!r} cannot be decoded: 'vendor_msgs/msg/Glove' is not installed and its recorded "
         "schema (encoding 'unknown') carries no definition"),
        ("json", (glove, "", "", "json"), f"topic {glove!r} is not CDR with a schema"),
    ]:
        path = tmp_path / f"{name}.mcap"
        write_bag(path, [frame(k) for k in range(n)], lockstep_logs(n), skip=(demo_topics.GLOVE.name,))
        raw = tmp_path / f"{name}_raw.mcap"
        _with_extra_channel(path, raw, foreign)
        assert refusal(load_demonstration, raw) == expected


def _with_extra_channel(src: Path, dst: Path, foreign: tuple[str, str, str, str]) -> None:
    """`src` rewritten record by record with one more channel holding one undecodable message."""
    topic, type_name, schema_encoding, message_encoding = foreign
    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        writer = Writer(out)
        writer.start(profile=reader.get_header().profile, library="test")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.id not in channels:
                schemas.setdefault(schema.id, writer.register_schema(schema.name, schema.encoding, schema.data))
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        schema_id = writer.register_schema(type_name, schema_encoding, b"") if schema_encoding else 0
        extra = writer.register_channel(topic, message_encoding, schema_id)
        writer.add_message(extra, message.log_time, b"\x00\x01\x02", message.log_time)
        writer.finish()


def _records(data: bytes):
    """(offset, opcode, length) of the top-level MCAP records of `data`."""
    import struct
    position = 8
    while position < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, position)
        yield position, opcode, length
        if opcode == 0x02:
            return
        position += 9 + length


def test_records_declaring_more_than_the_file_or_the_cap_are_refused_before_reading(good_bag, tmp_path,
                                                                                   monkeypatch):
    import struct
    import tracemalloc

    from adroit_learner_node.demo import recording
    data = good_bag.read_bytes()
    chunk = next(offset for offset, opcode, _ in _records(data) if opcode == 0x06)
    huge = bytearray(data)
    struct.pack_into("<Q", huge, chunk + 9 + 16, 1 << 40)  # the chunk's declared decompressed size
    bomb = tmp_path / "bomb.mcap"
    bomb.write_bytes(bytes(huge))
    tracemalloc.start()
    try:
        message = refusal(load_demonstration, bomb)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert message == (f"chunk at byte {chunk} declares {1 << 40} bytes decompressed, over the "
                       f"{recording.MAX_RECORD_BYTES} byte cap on one record")
    assert peak < 16 * 2**20
    long = bytearray(data)
    struct.pack_into("<Q", long, chunk + 1, 1 << 40)  # the chunk record's own length
    past = tmp_path / "past.mcap"
    past.write_bytes(bytes(long))
    assert refusal(load_recording, past) == (
        f"corrupt MCAP file (record 0x06 at byte {chunk} declares {1 << 40} bytes, past the end of the file)")
    monkeypatch.setattr(recording, "MAX_RECORD_BYTES", 100)
    assert refusal(load_recording, good_bag).endswith("bytes, over the 100 byte cap on one record")
