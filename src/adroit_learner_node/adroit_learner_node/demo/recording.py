"""Reading and validating rosbag2 MCAP recordings.

`load_recording(path)` reads any rosbag2 MCAP file into per-topic receive
times, publish times and messages (typed rclpy messages when the type is
installed, mcap_ros2 dynamic messages otherwise). It refuses, with a
`RecordingError` (a ValueError) naming the file, anything that is not a finished
rosbag2 MCAP file: not MCAP, a profile other than ``ros2``, no footer or summary
(a recording cut short, e.g. by a crash or a partial copy), a CRC or record
error, or message counts that disagree with the summary.
"""

from __future__ import annotations

import importlib
import struct
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message

from adroit_learner_node.demo import rosbag2_meta as meta

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_OPCODE = 0x02
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4
"""Footer record: opcode, record length, summary start, summary offset start, summary CRC."""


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
    return TopicRecord(channel.topic, type_name, read_only(np.asarray(log, dtype=np.int64)),
                       read_only(np.asarray(pub, dtype=np.int64)), tuple(msgs),
                       MappingProxyType(dict(channel.metadata)))


class _Decoders:
    """Typed rclpy deserialization when the message type is installed, mcap_ros2 otherwise."""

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
        except Exception as err:  # the CDR deserializers raise assorted types on malformed bytes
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


def read_only(arr: np.ndarray) -> np.ndarray:
    """`arr`, made read-only."""
    arr.setflags(write=False)
    return arr


__all__ = [
    "MCAP_MAGIC",
    "Recording",
    "RecordingError",
    "TopicRecord",
    "load_recording",
    "read_only",
]
