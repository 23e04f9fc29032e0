"""Reading and validating rosbag2 MCAP recordings.

`load_recording(path)` reads any rosbag2 MCAP file, or a rosbag2 directory
(``metadata.yaml`` and its ``*.mcap`` files, as ``ros2 bag record -s mcap``
writes it), into per-topic receive times, publish times and messages (typed
rclpy messages when the type is installed, mcap_ros2 dynamic messages
otherwise). Given `topics`, it decodes only those and lists the others, unread,
whatever their schema encoding (rosbag2 writes ``unknown`` when it lacks a
definition). It refuses, with a `RecordingError` (a ValueError) naming the file,
anything that is not a finished rosbag2 MCAP file: not MCAP, a profile other than
``ros2``, no footer or summary (a recording cut short, e.g. by a crash or a partial
copy), a record declaring more bytes than the file holds or than
`MAX_RECORD_BYTES` (checked on the record headers before anything is read into
memory), a CRC or record error, or message counts that disagree with the summary;
a topic it decodes that cannot be decoded is named.
"""

from __future__ import annotations

import importlib
import struct
import zlib
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
import yaml
import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message

from adroit_learner_node.demo import rosbag2_meta as meta

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_OPCODE = 0x02
_CHUNK_OPCODE = 0x06
MAX_RECORD_BYTES = 256 * 2**20
"""Largest MCAP record (and largest chunk once decompressed) a recording may declare, bytes
(256 MiB; rosbag2 writes chunks of 768 KiB): the reader allocates what a record declares."""
BAG_METADATA_FILE = "metadata.yaml"
"""The rosbag2 directory's description of its files."""
_MAX_METADATA_FILE_BYTES = 16 * 2**20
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
        publish_ns: (N,) int64 publish times, ns (the send time, as rosbag2 and our recorder write it).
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
        metadata: the parsed rosbag2 ``serialized_metadata`` ({} if the file has none); of a
            directory, its ``metadata.yaml``.
        ignored: topics recorded but not read (not asked for): name -> type ("" if no schema).
    """

    path: Path
    library: str
    topics: Mapping[str, TopicRecord]
    metadata: Mapping
    ignored: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))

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


TopicSelection = Callable[[Mapping[str, str]], Collection[str]]
"""Which topics to decode, given the recording's rosbag2 ``custom_data``: resolved names."""


def load_recording(path: str | Path, topics: TopicSelection | None = None) -> Recording:
    """Read and validate a rosbag2 MCAP file or directory (see the module docstring for what is
    refused); only the topics `topics` selects are decoded (default: all)."""
    path = Path(path)
    if path.is_dir():
        return _load_directory(path, topics)
    return _load_file(path, topics, None)


def _load_file(path: Path, topics: TopicSelection | None, custom_data: Mapping | None) -> Recording:
    _check_envelope(path)
    with open(path, "rb") as stream:
        try:
            return _read(path, SeekingReader(stream, validate_crcs=True), topics, custom_data)
        except RecordingError:
            raise
        except _CORRUPT as err:
            raise RecordingError(f"{path}: corrupt MCAP file ({type(err).__name__}: {err})") from None


def _load_directory(path: Path, topics: TopicSelection | None) -> Recording:
    """A rosbag2 directory: its metadata.yaml names the files (split bags: several), read in order."""
    info = _directory_metadata(path)
    custom = info.get("custom_data") or {}
    files = [path / name for name in info.get("relative_file_paths") or []]
    if not files:
        raise RecordingError(f"{path}: rosbag2 directory whose {BAG_METADATA_FILE} lists no file")
    parts = [_load_file(f, topics, custom) for f in files]
    merged: dict[str, TopicRecord] = {}
    for part in parts:
        for name, record in part.topics.items():
            merged[name] = record if name not in merged else _concatenated(merged[name], record)
    ignored = {name: kind for part in parts for name, kind in part.ignored.items() if name not in merged}
    return Recording(path, parts[0].library, MappingProxyType(merged), MappingProxyType(info),
                     MappingProxyType(ignored))


def _directory_metadata(path: Path) -> dict:
    meta_file = path / BAG_METADATA_FILE
    if not meta_file.is_file():
        raise RecordingError(f"{path}: a directory without {BAG_METADATA_FILE}: not a rosbag2 recording")
    if meta_file.stat().st_size > _MAX_METADATA_FILE_BYTES:
        raise RecordingError(f"{meta_file}: over {_MAX_METADATA_FILE_BYTES} bytes: not a rosbag2 metadata file")
    try:
        info = (yaml.safe_load(meta_file.read_text()) or {}).get("rosbag2_bagfile_information")
    except (yaml.YAMLError, AttributeError, UnicodeDecodeError) as err:
        raise RecordingError(f"{meta_file}: not a rosbag2 metadata file: {err}") from None
    if not isinstance(info, dict):
        raise RecordingError(f"{meta_file}: not a rosbag2 metadata file (no rosbag2_bagfile_information)")
    storage = info.get("storage_identifier")
    if storage != meta.STORAGE_IDENTIFIER:
        raise RecordingError(f"{path}: rosbag2 storage {storage!r}, expected 'mcap' "
                             "(record with ros2 bag record -s mcap)")
    return info


def _concatenated(first: TopicRecord, then: TopicRecord) -> TopicRecord:
    """One topic over two files of a split bag, in receive order (stable across files)."""
    log = np.concatenate([first.log_ns, then.log_ns])
    order = np.argsort(log, kind="stable")
    messages = first.messages + then.messages
    return TopicRecord(first.name, first.type_name, read_only(log[order]),
                       read_only(np.concatenate([first.publish_ns, then.publish_ns])[order]),
                       tuple(messages[i] for i in order), first.channel_metadata)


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
    _check_record_lengths(path, size)
    _check_summary_crc(path, size)


def _check_record_lengths(path: Path, size: int) -> None:
    """Every top-level record's declared length, and every chunk's declared decompressed size,
    against the file and `MAX_RECORD_BYTES`: read from the record headers alone, before the
    MCAP reader allocates what they declare."""
    end = size - len(MCAP_MAGIC)
    with open(path, "rb") as stream:
        position = len(MCAP_MAGIC)
        while position < end:
            stream.seek(position)
            head = stream.read(9 + 24)
            if len(head) < 9:
                raise RecordingError(f"{path}: corrupt MCAP file (a record header at byte {position} is cut short)")
            opcode, length = struct.unpack_from("<BQ", head)
            if length > end - position - 9:
                raise RecordingError(f"{path}: corrupt MCAP file (record 0x{opcode:02x} at byte {position} "
                                     f"declares {length} bytes, past the end of the file)")
            if length > MAX_RECORD_BYTES:
                raise RecordingError(f"{path}: record 0x{opcode:02x} at byte {position} declares {length} "
                                     f"bytes, over the {MAX_RECORD_BYTES} byte cap on one record")
            if opcode == _CHUNK_OPCODE and len(head) == 9 + 24:
                uncompressed = struct.unpack_from("<Q", head, 9 + 16)[0]
                if uncompressed > MAX_RECORD_BYTES:
                    raise RecordingError(f"{path}: chunk at byte {position} declares {uncompressed} bytes "
                                         f"decompressed, over the {MAX_RECORD_BYTES} byte cap on one record")
            if opcode == _FOOTER_OPCODE:
                return
            position += 9 + length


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


def _read(path: Path, reader: SeekingReader, select: TopicSelection | None,
          custom_data: Mapping | None) -> Recording:
    header = reader.get_header()
    if header.profile != meta.PROFILE:
        raise RecordingError(f"{path}: not a rosbag2 file (MCAP profile {header.profile!r}, expected 'ros2')")
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path}: MCAP file without summary statistics; cannot check it is complete")
    metadata = _rosbag2_metadata(path, reader)
    if custom_data is None:
        custom_data = metadata.get("custom_data") or {}
    wanted = None if select is None else set(select(custom_data))
    channels = {cid: ch for cid, ch in summary.channels.items() if wanted is None or ch.topic in wanted}
    topics = _read_topics(path, reader, None if wanted is None else sorted(wanted))
    _check_counts(path, {cid: n for cid, n in summary.statistics.channel_message_counts.items()
                         if cid in channels}, summary.channels, topics)
    for channel in channels.values():
        if channel.topic not in topics:
            topics[channel.topic] = _topic_record(channel, summary.schemas.get(channel.schema_id),
                                                  [], [], [])
    ignored = {ch.topic: _schema_name(summary.schemas.get(ch.schema_id))
               for ch in summary.channels.values() if ch.topic not in topics}
    return Recording(path, header.library, MappingProxyType(topics), metadata, MappingProxyType(ignored))


def _schema_name(schema: Schema | None) -> str:
    return schema.name if schema is not None else ""


def _read_topics(path: Path, reader: SeekingReader, wanted: list[str] | None) -> dict[str, TopicRecord]:
    """The messages of the `wanted` topics (all if None), decoded, grouped by topic, in receive
    (log time) order."""
    rows: dict[int, tuple[Channel, Schema | None, list, list, list]] = {}
    decoders = _Decoders()
    for schema, channel, message in reader.iter_messages(topics=wanted, log_time_order=True):
        if channel.id not in rows:
            rows[channel.id] = (channel, schema, [], [], [])
        _, _, log, pub, msgs = rows[channel.id]
        log.append(message.log_time)
        pub.append(message.publish_time)
        msgs.append(decoders.decode(path, channel, schema, message.data, len(msgs)))
    return {ch.topic: _topic_record(ch, schema, log, pub, msgs) for ch, schema, log, pub, msgs in rows.values()}


def _topic_record(channel: Channel, schema: Schema | None, log: list, pub: list, msgs: list) -> TopicRecord:
    type_name = _schema_name(schema)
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
            decoder = self._dynamic.decoder_for(channel.message_encoding, schema)
        except Exception as err:  # the CDR deserializers raise assorted types on malformed bytes
            raise RecordingError(f"{path}: {channel.topic} message {index} does not deserialize "
                             f"as {schema.name}: {err}") from None
        if decoder is None:
            raise RecordingError(
                f"{path}: topic {channel.topic!r} cannot be decoded: {schema.name!r} is not installed "
                f"and its recorded schema (encoding {schema.encoding!r}) carries no definition")
        try:
            return decoder(data)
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
    "BAG_METADATA_FILE",
    "MAX_RECORD_BYTES",
    "MCAP_MAGIC",
    "Recording",
    "RecordingError",
    "TopicRecord",
    "TopicSelection",
    "load_recording",
    "read_only",
]
