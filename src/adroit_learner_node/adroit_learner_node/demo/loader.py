"""Loading rosbag2 MCAP recordings, and turning a recorded demonstration into trajectories.

`load_recording(path)` reads any rosbag2 MCAP file into per-topic receive
times, publish times and messages (typed rclpy messages when the type is
installed, mcap_ros2 dynamic messages otherwise). It refuses, with a
ValueError naming the file, anything that is not a finished rosbag2 MCAP file:
not MCAP, a profile other than ``ros2``, no footer or summary (a recording cut
short, e.g. by a crash or a partial copy), a CRC or record error, or message
counts that disagree with the summary.

`load_demonstration(path)` validates every message of the demonstration
topics with the contract decoders (`adroit_msgs_py.sensors`) and resamples
them onto the controller's grid ``t_k = t_0 + k*dt``:

* Time base: the hand driver's frame time. Sensor streams (joint, cylinder,
  tactile, mocap) are placed at their header stamps. Inputs (valve commands,
  glove) are placed on the frames by one of two rules:

  - lockstep (the recording's ``custom_data`` says ``adroit/timing: lockstep``,
    `TIMING_KEY`, as `adroit demo record --operator` writes it): the recording
    starts at the episode's first frame and the sim sends one frame per command,
    so the j-th valve command (in the order of its topic) answers the j-th frame.
    A glove message belongs to the frame whose stamp it carries (the operator
    node stamps it so, and the lockstep teleop answers a frame only with that
    message); glove messages stamped at no frame are dropped, a resent duplicate
    counts once. Neither depends on the order in which the recorder received the
    topics, which is not defined across topics.
  - otherwise (realtime, or a recording that does not say): each input is placed
    at the stamp of the newest ``joint_states`` frame received before it, the
    frame a controller ticking on the latest messages had seen. Inputs received
    before the first frame are dropped.
* Zero-order hold: the value of a stream at ``t_k`` is its latest sample
  placed at or before ``t_k`` -- what a 20 Hz controller sampling the latest
  message of each stream sees (DESIGN.md section 4). Nothing is interpolated.
* Grid: ``t_0`` is the first time at which every required stream (state
  streams and valve commands) has a sample; the grid ends at the last time
  every state stream still has fresh samples, and at most one period after the
  last valve command. States x_t are on ``t_0 .. t_T`` (T + 1 points),
  controls u_t on ``t_0 .. t_{T-1}`` (u_t is held over [t_k, t_k + dt)).
"""

from __future__ import annotations

import importlib
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message

from adroit_msgs_py import names
from adroit_msgs_py.layout import HAND_OBJECT, StateLayout
from adroit_msgs_py.state import assemble_state
from adroit_learner_node.demo import rosbag2_meta as meta
from adroit_learner_node.demo import topics as demo_topics
from adroit_learner_node.demo.topics import NAMESPACE_KEY, DemoTopic, resolve

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_OPCODE = 0x02
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4
"""Footer record: opcode, record length, summary start, summary offset start, summary CRC."""

_NS_PER_S = 1_000_000_000

TIMING_KEY = "adroit/timing"
"""rosbag2 ``custom_data`` key: the recorded graph's timing, ``lockstep`` or ``realtime``.

With ``lockstep`` the inputs are placed by frame correspondence, otherwise by receive
order (module docstring)."""


class RecordingError(ValueError):
    """A file refused by the loader; the message names the file and what is wrong."""


_CORRUPT = (McapError, ValueError, KeyError, IndexError, struct.error, EOFError,
            zstandard.ZstdError)


@dataclass(frozen=True)
class TopicRecord:
    """One recorded topic.

    Attributes:
        name: fully resolved topic name.
        type_name: ROS type, e.g. ``sensor_msgs/msg/JointState``.
        log_ns: (N,) int64 receive times, ns, in receive order.
        publish_ns: (N,) int64 publish times, ns (the header stamp for our recorder).
        messages: the N decoded messages.
        channel_metadata: the MCAP channel metadata (``offered_qos_profiles``, ...).
    """

    name: str
    type_name: str
    log_ns: np.ndarray
    publish_ns: np.ndarray
    messages: tuple
    channel_metadata: Mapping[str, str]

    def __len__(self) -> int:
        return len(self.messages)


@dataclass(frozen=True)
class Recording:
    """A validated rosbag2 MCAP file.

    Attributes:
        path: the file.
        library: the writer's library string from the MCAP header.
        topics: recorded topics by resolved name.
        metadata: the parsed rosbag2 ``serialized_metadata`` ({} if the file has none).
    """

    path: Path
    library: str
    topics: Mapping[str, TopicRecord]
    metadata: Mapping

    def topic(self, name: str) -> TopicRecord:
        """The topic `name` (resolved); ValueError naming the file and the topics it has."""
        try:
            return self.topics[name]
        except KeyError:
            raise RecordingError(
                f"{self.path}: no topic {name!r}; the recording has {sorted(self.topics)}"
            ) from None

    def counts(self) -> dict[str, int]:
        """Messages per topic."""
        return {name: len(t) for name, t in self.topics.items()}

    @property
    def custom_data(self) -> Mapping[str, str]:
        """The rosbag2 metadata's ``custom_data`` ({} if none)."""
        return self.metadata.get("custom_data") or {}


def load_recording(path: str | Path) -> Recording:
    """Read and validate a rosbag2 MCAP file (see the module docstring for what is refused)."""
    path = Path(path)
    _check_envelope(path)
    with open(path, "rb") as stream:
        try:
            return _read(path, SeekingReader(stream, validate_crcs=True))
        except RecordingError:
            raise
        except _CORRUPT as err:
            raise RecordingError(f"{path}: corrupt MCAP file ({type(err).__name__}: {err})") from None


def _check_envelope(path: Path) -> None:
    """Magic at both ends: not MCAP at the start, or cut short before the footer."""
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    size = path.stat().st_size
    with open(path, "rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        stream.seek(max(0, size - len(MCAP_MAGIC)))
        tail = stream.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise RecordingError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")
    if size < 2 * len(MCAP_MAGIC) + _FOOTER_SIZE or tail != MCAP_MAGIC:
        raise RecordingError(
            f"{path}: truncated MCAP file (no footer: the recording was not finished, "
            "or the file was cut short)"
        )
    _check_summary_crc(path, size)


def _check_summary_crc(path: Path, size: int) -> None:
    """The footer's CRC over the summary section and the footer's own offsets (0: not written)."""
    with open(path, "rb") as stream:
        stream.seek(size - len(MCAP_MAGIC) - _FOOTER_SIZE)
        footer = stream.read(_FOOTER_SIZE)
        opcode, _, summary_start, _, crc = struct.unpack("<BQQQI", footer)
        if opcode != _FOOTER_OPCODE or crc == 0 or summary_start == 0:
            return
        stream.seek(summary_start)
        covered = stream.read(size - len(MCAP_MAGIC) - summary_start - 4)
    if zlib.crc32(covered) != crc:
        raise RecordingError(f"{path}: corrupt MCAP file (the summary does not match its CRC)")


def _read(path: Path, reader: SeekingReader) -> Recording:
    header = reader.get_header()
    if header.profile != meta.PROFILE:
        raise RecordingError(f"{path}: not a rosbag2 file (MCAP profile {header.profile!r}, expected 'ros2')")
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path}: MCAP file without summary statistics; cannot check it is complete")
    topics = _read_topics(path, reader)
    _check_counts(path, summary.statistics.channel_message_counts, summary.channels, topics)
    for channel in summary.channels.values():
        if channel.topic not in topics:
            topics[channel.topic] = _topic_record(channel, summary.schemas.get(channel.schema_id),
                                                  [], [], [])
    return Recording(path, header.library, MappingProxyType(topics), _rosbag2_metadata(path, reader))


def _read_topics(path: Path, reader: SeekingReader) -> dict[str, TopicRecord]:
    """All messages, decoded, grouped by topic, in receive (log time) order."""
    rows: dict[int, tuple[Channel, Schema | None, list, list, list]] = {}
    decoders = _Decoders()
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        if channel.id not in rows:
            rows[channel.id] = (channel, schema, [], [], [])
        _, _, log, pub, msgs = rows[channel.id]
        log.append(message.log_time)
        pub.append(message.publish_time)
        msgs.append(decoders.decode(path, channel, schema, message.data, len(msgs)))
    return {ch.topic: _topic_record(ch, schema, log, pub, msgs) for ch, schema, log, pub, msgs in rows.values()}


def _topic_record(channel: Channel, schema: Schema | None, log: list, pub: list, msgs: list) -> TopicRecord:
    type_name = schema.name if schema is not None else ""
    return TopicRecord(channel.topic, type_name, _frozen(np.asarray(log, dtype=np.int64)),
                       _frozen(np.asarray(pub, dtype=np.int64)), tuple(msgs),
                       MappingProxyType(dict(channel.metadata)))


class _Decoders:
    """Typed rclpy deserialisation when the message type is installed, mcap_ros2 otherwise."""

    def __init__(self) -> None:
        self._typed: dict[str, type | None] = {}
        self._dynamic = DecoderFactory()

    def decode(self, path: Path, channel: Channel, schema: Schema | None, data: bytes, index: int):
        if channel.message_encoding != meta.MESSAGE_ENCODING or schema is None:
            raise RecordingError(f"{path}: topic {channel.topic!r} is not CDR with a schema")
        msg_type = self._typed_class(schema.name)
        try:
            if msg_type is not None:
                return deserialize_message(data, msg_type)
            return self._dynamic.decoder_for(channel.message_encoding, schema)(data)
        except Exception as err:  # the CDR deserialisers raise assorted types on malformed bytes
            raise RecordingError(f"{path}: {channel.topic} message {index} does not deserialize "
                             f"as {schema.name}: {err}") from None

    def _typed_class(self, type_name: str) -> type | None:
        if type_name not in self._typed:
            self._typed[type_name] = _import_message(type_name)
        return self._typed[type_name]


def _import_message(type_name: str) -> type | None:
    """The rclpy class of ``pkg/msg/Type``, or None if that package is not installed."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        return None
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2], None)
    except ImportError:
        return None


def _check_counts(path: Path, expected: Mapping[int, int], channels: Mapping[int, Channel],
                  topics: Mapping[str, TopicRecord]) -> None:
    for channel_id, count in expected.items():
        topic = channels[channel_id].topic
        got = len(topics[topic]) if topic in topics else 0
        if got != count:
            raise RecordingError(f"{path}: summary lists {count} messages on {topic}, the file holds {got}")


def _rosbag2_metadata(path: Path, reader: SeekingReader) -> Mapping:
    for record in reader.iter_metadata():
        if record.name == meta.METADATA_NAME and meta.METADATA_KEY in record.metadata:
            try:
                return MappingProxyType(meta.parse_metadata(record.metadata[meta.METADATA_KEY]))
            except ValueError as err:
                raise RecordingError(f"{path}: {err}") from None
    return MappingProxyType({})


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


# --- demonstrations -----------------------------------------------------------------------


@dataclass(frozen=True)
class Stream:
    """One decoded stream placed on the sensor time base.

    Attributes:
        stamps_ns: (N,) int64 non-decreasing placement times, ns.
        values: named (N, d) arrays.
    """

    stamps_ns: np.ndarray
    values: Mapping[str, np.ndarray]


@dataclass(frozen=True)
class Demonstration:
    """A demonstration on the controller's grid (see the module docstring for the resampling).

    Attributes:
        path: the recording.
        layout: the state layout of `x`.
        dt: grid period, s.
        t_ns: (T+1,) int64 grid times in the hand driver's time base, ns.
        x: (T+1, layout.dim) states.
        u: (T, 40) valve commands in [-1, 1], `CYLINDER_NAMES` order.
        q_hat: (T+1, 24) the hand's joint positions, rad: the shaping cost's target pose.
        glove: (T+1, 24) glove joint angles, rad, or None if the recording has no glove.
        observations: other resampled streams that were recorded: ``tactile`` (T+1, 21) N,
            ``markers`` (T+1, 2, 3) m.
        namespace: where the topics were read.
        counts: messages per recorded topic.
        max_hold_s: per stream, the age of the oldest sample held on the grid, s.
        metadata: the rosbag2 metadata of the file.
    """

    path: Path
    layout: StateLayout
    dt: float
    t_ns: np.ndarray
    x: np.ndarray
    u: np.ndarray
    q_hat: np.ndarray
    glove: np.ndarray | None
    observations: Mapping[str, np.ndarray]
    namespace: str
    counts: Mapping[str, int]
    max_hold_s: Mapping[str, float]
    metadata: Mapping = field(repr=False)

    @property
    def T(self) -> int:
        """Number of control steps."""
        return len(self.u)


def hold_indices(stamps_ns: np.ndarray, grid_ns: np.ndarray) -> np.ndarray:
    """Zero-order hold: index of the latest sample at or before each grid time, -1 if none.

    Args:
        stamps_ns: (N,) non-decreasing sample times.
        grid_ns: (M,) grid times.

    Returns:
        (M,) int indices into the samples.
    """
    return np.searchsorted(np.asarray(stamps_ns), np.asarray(grid_ns), side="right") - 1


def resample_hold(stream: Stream, grid_ns: np.ndarray, what: str) -> dict[str, np.ndarray]:
    """Every array of `stream` held on `grid_ns` (M,): named (M, d) arrays."""
    idx = hold_indices(stream.stamps_ns, grid_ns)
    if len(idx) and idx[0] < 0:
        raise ValueError(f"{what}: no sample at or before t = {grid_ns[0]} ns")
    return {key: value[idx] for key, value in stream.values.items()}


def load_demonstration(path: str | Path, layout: StateLayout = HAND_OBJECT, dt: float = 0.05,
                       namespace: str | None = None) -> Demonstration:
    """A recorded demonstration resampled to the controller's grid.

    Args:
        path: a recording by `adroit demo record` (or ``ros2 bag record -s mcap``).
        layout: state layout of x (HAND_OBJECT needs the mocap pose and twist).
        dt: grid period, s (the controller's 1 / 20 Hz).
        namespace: the graph's namespace; default: the one stored by the recorder, else ``/adroit``.

    Raises:
        ValueError: naming the file: not a finished rosbag2 MCAP, a required topic missing or
            empty, a message breaking the contract, time running backwards, too short, or
            (lockstep) more valve commands than frames.
    """
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    rec = load_recording(path)
    ns = namespace or rec.custom_data.get(NAMESPACE_KEY) or names.DEFAULT_NAMESPACE
    try:
        return _demonstration(rec, layout, int(round(dt * _NS_PER_S)), ns)
    except ValueError as err:
        raise RecordingError(f"{rec.path}: {err}") from None


def required_topics(layout: StateLayout) -> tuple[DemoTopic, ...]:
    """Topics a demonstration of `layout` cannot do without."""
    base = (demo_topics.JOINTS, demo_topics.CYLINDERS, demo_topics.VALVES)
    if layout.has_object:
        return base + (demo_topics.OBJECT_POSE, demo_topics.OBJECT_TWIST)
    return base


def _demonstration(rec: Recording, layout: StateLayout, dt_ns: int, ns: str) -> Demonstration:
    required = required_topics(layout)
    _check_present(rec, ns, required)
    streams = _decode_all(rec, ns)
    state_streams = [t.name for t in required if t.sensor_time]
    grid = _grid(streams, state_streams, dt_ns)
    held = _hold_all(streams, grid, [*state_streams, demo_topics.VALVES.name])
    x = _states(layout, held, len(grid))
    glove = held.get(demo_topics.GLOVE.name, {}).get("position")
    obs = {key: held[t.name][field_] for key, t, field_ in _OBSERVATIONS if t.name in held}
    return Demonstration(
        path=rec.path, layout=layout, dt=dt_ns / _NS_PER_S, t_ns=_frozen(grid), x=_frozen(x),
        u=_frozen(np.ascontiguousarray(held[demo_topics.VALVES.name]["u"][:-1])),
        q_hat=_frozen(x[:, layout.slice("q")].copy()),
        glove=None if glove is None else _frozen(glove), observations=MappingProxyType(obs),
        namespace=ns, counts=MappingProxyType(rec.counts()),
        max_hold_s=MappingProxyType({name: _max_hold(streams[name], grid) for name in held}),
        metadata=rec.metadata,
    )


def _hold_all(streams: Mapping[str, Stream], grid: np.ndarray, required: Sequence[str]) -> dict:
    """Every required stream held on `grid`, and each optional one that has a sample by `grid[0]`."""
    return {name: resample_hold(stream, grid, name) for name, stream in streams.items()
            if name in required or _covers(stream, grid)}


_OBSERVATIONS = (("tactile", demo_topics.TACTILE, "effort"), ("markers", demo_topics.MARKERS, "markers"))
"""(observation name, topic, decoded array) of the optional sensor streams a Demonstration carries."""


def _check_present(rec: Recording, ns: str, required: Sequence[DemoTopic]) -> None:
    missing = sorted(resolve(ns, t.name) for t in required if not len(rec.topics.get(resolve(ns, t.name), ())))
    if missing:
        raise ValueError(
            f"not a demonstration: required topics missing or empty: {missing} "
            f"(recorded: {sorted(n for n, t in rec.topics.items() if len(t))}; namespace {ns!r})"
        )


def _decode_all(rec: Recording, ns: str) -> dict[str, Stream]:
    """Every recorded demonstration topic, validated and placed on the sensor time base."""
    joints = rec.topic(resolve(ns, demo_topics.JOINTS.name))
    frames = _decode(joints, demo_topics.JOINTS)
    lockstep = rec.custom_data.get(TIMING_KEY) == names.TIMING_LOCKSTEP
    streams = {}
    for topic in demo_topics.DEMO_TOPICS:
        record = rec.topics.get(resolve(ns, topic.name))
        if record is None or not len(record):
            continue
        if record.type_name != topic.type_name:
            raise ValueError(f"{record.name} has type {record.type_name}, expected {topic.type_name}")
        decoded = frames if topic is demo_topics.JOINTS else _decode(record, topic)
        if topic.sensor_time:
            streams[topic.name] = decoded
        elif not lockstep:
            streams[topic.name] = _place_by_receive_order(record, decoded, joints, frames)
        elif topic is demo_topics.VALVES:
            streams[topic.name] = _place_commands_in_order(record, decoded, frames)
        else:
            streams[topic.name] = _place_at_frame_stamps(decoded, frames)
    return streams


def _decode(record: TopicRecord, topic: DemoTopic) -> Stream:
    """Decode with the contract decoder; stamps from the messages (or receive times for inputs)."""
    stamps, rows = [], []
    for i, msg in enumerate(record.messages):
        try:
            stamp, values = _split(topic, topic.decode(msg))
        except ValueError as err:
            raise ValueError(f"{record.name} message {i}: {err}") from None
        stamps.append(record.log_ns[i] if stamp is None else stamp)
        rows.append(values)
    stamps_ns = np.asarray(stamps, dtype=np.int64)
    if topic.sensor_time:
        _check_monotonic(record.name, stamps_ns)
    return Stream(stamps_ns, {k: np.stack([r[k] for r in rows]) for k in rows[0]})


def _split(topic: DemoTopic, decoded) -> tuple[int | None, dict[str, np.ndarray]]:
    """(stamp or None, named arrays) of one decoded message of `topic`."""
    if topic is demo_topics.VALVES:
        return None, {"u": decoded}
    if topic in (demo_topics.OBJECT_POSE, demo_topics.OBJECT_TWIST):
        keys = ("pos", "quat") if topic is demo_topics.OBJECT_POSE else ("linvel", "angvel")
        return decoded[0], dict(zip(keys, decoded[1:]))
    if topic is demo_topics.MARKERS:
        return decoded[0], {"markers": decoded[1]}
    values = {f: getattr(decoded, f) for f in ("position", "velocity", "effort")
              if getattr(decoded, f) is not None}
    return decoded.stamp_ns, values


def _check_monotonic(name: str, stamps_ns: np.ndarray) -> None:
    back = np.flatnonzero(np.diff(stamps_ns) < 0)
    if len(back):
        i = int(back[0]) + 1
        raise ValueError(
            f"{name}: header stamps go backwards at message {i} ({stamps_ns[i - 1]} -> {stamps_ns[i]} ns): "
            "a reset or a second publisher during the recording? Record one episode per file"
        )


def _place_by_receive_order(record: TopicRecord, decoded: Stream, joints: TopicRecord, frames: Stream) -> Stream:
    """Realtime: place input messages at the stamp of the newest joint frame received before each."""
    k = np.searchsorted(joints.log_ns, record.log_ns, side="right") - 1
    keep = k >= 0
    return Stream(frames.stamps_ns[k[keep]], {key: v[keep] for key, v in decoded.values.items()})


def _place_commands_in_order(record: TopicRecord, decoded: Stream, frames: Stream) -> Stream:
    """Lockstep: the j-th command answers the j-th frame (one frame per command, from frame 0)."""
    n = len(record)
    if n > len(frames.stamps_ns):
        raise ValueError(
            f"{record.name}: {n} commands for {len(frames.stamps_ns)} frames, but in lockstep each command "
            "answers one frame: the recording must start at the episode's first frame")
    return Stream(frames.stamps_ns[:n], dict(decoded.values))


def _place_at_frame_stamps(decoded: Stream, frames: Stream) -> Stream:
    """Lockstep: each stamped input at its own stamp if a frame has it, once per stamp; others dropped."""
    stamps, first = np.unique(decoded.stamps_ns, return_index=True)
    keep = first[np.isin(stamps, frames.stamps_ns)]
    return Stream(decoded.stamps_ns[keep], {key: v[keep] for key, v in decoded.values.items()})


def _grid(streams: Mapping[str, Stream], state_streams: Sequence[str], dt_ns: int) -> np.ndarray:
    """(T+1,) grid times: from when every required stream has a sample to the end of the states."""
    valves = streams[demo_topics.VALVES.name].stamps_ns
    if not len(valves):
        raise ValueError(f"no {demo_topics.VALVES.name} message was received after the first "
                         f"{demo_topics.JOINTS.name} frame")
    t0 = max([int(streams[n].stamps_ns[0]) for n in state_streams] + [int(valves[0])])
    t_end = min([int(streams[n].stamps_ns[-1]) for n in state_streams] + [int(valves[-1]) + dt_ns])
    steps = (t_end - t0) // dt_ns
    if steps < 1:
        raise ValueError(f"the demonstration covers {max(0, t_end - t0) / _NS_PER_S:.3f} s of "
                         f"commanded motion, less than one control period ({dt_ns / _NS_PER_S} s)")
    return t0 + dt_ns * np.arange(steps + 1, dtype=np.int64)


def _covers(stream: Stream, grid: np.ndarray) -> bool:
    return len(stream.stamps_ns) > 0 and stream.stamps_ns[0] <= grid[0]


def _max_hold(stream: Stream, grid: np.ndarray) -> float:
    idx = hold_indices(stream.stamps_ns, grid)
    return float(np.max(grid - stream.stamps_ns[idx])) / _NS_PER_S


def _states(layout: StateLayout, held: Mapping[str, Mapping[str, np.ndarray]], n: int) -> np.ndarray:
    """(n, layout.dim) states assembled from the held streams."""
    joints, cylinders = held[demo_topics.JOINTS.name], held[demo_topics.CYLINDERS.name]
    pose = held.get(demo_topics.OBJECT_POSE.name, {})
    twist = held.get(demo_topics.OBJECT_TWIST.name, {})

    def obj(part: Mapping[str, np.ndarray], key: str, k: int) -> np.ndarray | None:
        return part[key][k] if key in part else None

    return np.stack([
        assemble_state(layout, joints["position"][k], joints["velocity"][k], cylinders["position"][k],
                       obj(pose, "pos", k), obj(pose, "quat", k), obj(twist, "linvel", k),
                       obj(twist, "angvel", k))
        for k in range(n)
    ])


__all__ = [
    "Demonstration",
    "Recording",
    "RecordingError",
    "Stream",
    "TIMING_KEY",
    "TopicRecord",
    "hold_indices",
    "load_demonstration",
    "load_recording",
    "required_topics",
    "resample_hold",
]
