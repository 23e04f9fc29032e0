"""Recording a running graph's demonstration topics into a rosbag2 MCAP file (`adroit demo record`).

The recorder is a plain rclpy node. Like ``ros2 bag record`` it waits for each
topic's publishers to appear, subscribes with a QoS their offers accept
(reliable unless a publisher is best-effort), and stores the offered QoS
profiles and type hash with the topic. Subscriptions are raw: the serialized
CDR bytes from DDS go into the file unchanged.

File format (see docs/demonstrations.md): MCAP, profile ``ros2``; one schema
per type, encoding ``ros2msg`` with the full concatenated ``.msg`` definition
(`msgdef`); one channel per topic, message encoding ``cdr``, channel metadata
``offered_qos_profiles`` and ``topic_type_hash``; per message
``log_time`` = DDS reception time (system clock, ns), ``publish_time`` = the
send time, the DDS source timestamp (the publisher's system clock, ns), on every
topic as rosbag2 writes it (the header stamp, sim time in lockstep, stays in
the message), ``sequence`` = the publisher's sequence number; chunked (zstd), written as chunks fill and
flushed every second; on close a ``rosbag2`` Metadata record
(`rosbag2_meta`), then the summary (schemas, channels, statistics, indexes)
and the footer. Ctrl-C (SIGINT), SIGTERM and ``--duration`` all end in that
close, so the file is always finished. `record_attached` is the attach mode of
`adroit demo record` (`demo.record`).
"""

from __future__ import annotations

import signal
import struct
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import mcap
import rclpy
from mcap.writer import CompressionType, Writer
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo

from adroit_learner_node.demo import rosbag2_meta as meta
from adroit_learner_node.demo.msgdef import SCHEMA_ENCODING, full_definition
from adroit_learner_node.demo.topics import DEMO_TOPICS, NAMESPACE_KEY, DemoTopic, resolve

CHUNK_SIZE = 768 * 1024
"""Bytes of messages per MCAP chunk (libmcap's and so rosbag2's default)."""

RECORD_DEPTH = 1000
"""Subscription queue depth: deep, so a busy recorder does not drop frames."""

RECORDER_NODE = "demo_recorder"
"""The recorder node's name."""
DISCOVERY_PERIOD_S = 0.1
SPIN_TIMEOUT_S = 0.05
"""Longest wait of one executor spin of the recording loop, s."""
FLUSH_PERIOD_S = 1.0
COUNTS_PERIOD_S = 2.0
"""Seconds between the lines of per-topic message counts while recording."""
LIBRARY = f"adroit_learner_node demo recorder; mcap-python/{mcap.__version__}"
_NS_PER_S = 1_000_000_000
_CDR_LE, _CDR_BE = b"\x00\x01", b"\x00\x00"
_UINT32 = 0xFFFFFFFF


def header_stamp_ns(data: bytes) -> int | None:
    """The ``std_msgs/Header`` stamp (ns) that leads a CDR payload, or None if unreadable.

    A stamped message's payload is a 4-byte encapsulation header (CDR big or
    little endian) followed by ``int32 sec, uint32 nanosec``.
    """
    if len(data) < 12 or data[:2] not in (_CDR_LE, _CDR_BE):
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[:2] == _CDR_LE else ">iI", data, 4)
    if sec < 0 or nanosec >= _NS_PER_S:
        return None
    return sec * _NS_PER_S + nanosec


@dataclass
class _Channel:
    """A topic being written: its MCAP channel id and what the bag metadata says about it."""

    channel_id: int
    type_name: str
    offered_qos: tuple[dict, ...]
    type_hash: str
    count: int = 0


class BagWriter:
    """A rosbag2 MCAP file being written from serialized CDR messages (no ROS context needed).

    Args:
        path: output file (created; an existing file is refused).
        chunk_size: bytes per chunk; a chunk goes to disk when it fills.
        compression: chunk compression.
        custom_data: rosbag2 ``custom_data`` strings stored in the bag metadata.
    """

    def __init__(self, path: Path, chunk_size: int = CHUNK_SIZE,
                 compression: CompressionType = CompressionType.ZSTD,
                 custom_data: Mapping[str, str] | None = None):
        self.path = Path(path)
        self._file = open(self.path, "xb")
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._mcap.start(profile=meta.PROFILE, library=LIBRARY)
        self._custom_data = dict(custom_data or {})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        self._first_ns: int | None = None
        self._last_ns = 0
        self.closed = False

    def add_topic(self, topic: str, type_name: str, offered_qos: Sequence[QoSProfile] = (),
                  type_hash: str = "") -> None:
        """Register `topic` (fully resolved) of `type_name`, with its publishers' offered QoS."""
        if topic in self._channels:
            return
        profiles = tuple(meta.qos_yaml(p) for p in offered_qos)
        channel_id = self._mcap.register_channel(
            topic=topic,
            message_encoding=meta.MESSAGE_ENCODING,
            schema_id=self._schema_id(type_name),
            metadata={meta.CHANNEL_QOS_KEY: meta.serialize_qos_profiles(offered_qos),
                      meta.CHANNEL_TYPE_HASH_KEY: type_hash},
        )
        self._channels[topic] = _Channel(channel_id, type_name, profiles, type_hash)

    def _schema_id(self, type_name: str) -> int:
        if type_name not in self._schemas:
            text = full_definition(type_name).encode()
            self._schemas[type_name] = self._mcap.register_schema(type_name, SCHEMA_ENCODING, text)
        return self._schemas[type_name]

    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
              sequence: int = 0) -> None:
        """Append one serialized message of a registered topic (times in ns)."""
        channel = self._channels[topic]
        self._mcap.add_message(channel_id=channel.channel_id, log_time=log_time_ns, data=data,
                               publish_time=publish_time_ns, sequence=sequence)
        channel.count += 1
        self._first_ns = log_time_ns if self._first_ns is None else min(self._first_ns, log_time_ns)
        self._last_ns = max(self._last_ns, log_time_ns)

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {topic: ch.count for topic, ch in self._channels.items()}

    def flush(self) -> None:
        """Push completed chunks to the operating system."""
        self._file.flush()

    def close(self) -> None:
        """Write the rosbag2 metadata record, the summary and the footer; close the file."""
        if self.closed:
            return
        self._mcap.add_metadata(meta.METADATA_NAME, {meta.METADATA_KEY: self._serialized_metadata()})
        self._mcap.finish()
        self._file.close()
        self.closed = True

    def _serialized_metadata(self) -> str:
        topics = [meta.TopicSummary(name, ch.type_name, ch.offered_qos, ch.type_hash, ch.count)
                  for name, ch in self._channels.items()]
        start = self._first_ns or 0
        return meta.dump_yaml(meta.bag_metadata(self.path.name, topics, start,
                                                max(start, self._last_ns), self._custom_data))


def request_qos(offers: Iterable[QoSProfile]) -> QoSProfile:
    """The subscription QoS that matches every offer: reliable and transient-local only if all are."""
    offers = list(offers)
    reliable = all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    latched = all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=RECORD_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class DemoRecorder:
    """Wires a node's raw subscriptions to a `BagWriter`.

    Each topic is subscribed once a publisher of the expected type appears
    (polled every `DISCOVERY_PERIOD_S`), as ``ros2 bag record`` does, so that
    the offered QoS can be recorded and matched.

    Args:
        node: the node that owns the subscriptions and timers.
        writer: the open bag.
        namespace: where the relative demonstration names resolve (e.g. ``/adroit``).
        topics: what to record.
    """

    def __init__(self, node: Node, writer: BagWriter, namespace: str,
                 topics: Sequence[DemoTopic] = DEMO_TOPICS):
        self._node = node
        self._writer = writer
        self._pending = {resolve(namespace, t.name): t for t in topics}
        self._subscriptions: dict[str, Subscription] = {}
        self._warned: set[str] = set()
        node.create_timer(DISCOVERY_PERIOD_S, self._discover)
        node.create_timer(FLUSH_PERIOD_S, writer.flush)
        self._discover()

    def _discover(self) -> None:
        for name, topic in list(self._pending.items()):
            publishers = self._node.get_publishers_info_by_topic(name)
            offers = [i for i in publishers if i.topic_type == topic.type_name]
            if offers:
                self._subscribe(name, topic, offers)
            elif publishers and name not in self._warned:
                self._warned.add(name)
                self._node.get_logger().warning(
                    f"{name} is published as {publishers[0].topic_type}, expected {topic.type_name}: not recorded")

    def _subscribe(self, name: str, topic: DemoTopic, offers: list[TopicEndpointInfo]) -> None:
        self._writer.add_topic(name, topic.type_name, [o.qos_profile for o in offers],
                               str(offers[0].topic_type_hash))
        callback = self._make_callback(name)
        self._subscriptions[name] = self._node.create_subscription(
            topic.msg_type, name, callback, request_qos(o.qos_profile for o in offers), raw=True)
        del self._pending[name]
        self._node.get_logger().info(f"recording {name} ({topic.type_name})")

    def _make_callback(self, name: str) -> Callable[[bytes, dict], None]:
        clock = self._node.get_clock()

        def on_message(data: bytes, info: dict) -> None:
            received = info.get("received_timestamp") or clock.now().nanoseconds
            # The send time on every topic, one clock across topics, as rosbag2 records it.
            published = info.get("source_timestamp") or received
            sequence = (info.get("publication_sequence_number") or 0) & _UINT32  # MCAP's field is 32-bit
            self._writer.write(name, data, received, published, sequence)

        return on_message

    def waiting_for(self) -> list[str]:
        """Topics that have no publisher yet."""
        return sorted(self._pending)

    def add_silent_topics(self) -> None:
        """List the topics that never had a publisher in the bag too, with 0 messages."""
        for name, topic in self._pending.items():
            self._writer.add_topic(name, topic.type_name)


def print_topic_counts(elapsed_s: float, counts: Mapping[str, int], waiting: Sequence[str],
                       namespace: str) -> None:
    """One status line of an open-ended recording: ``[  t s] topic count | ...``, topic names
    relative to `namespace`, ``-`` for topics without a publisher yet."""
    prefix = resolve(namespace, "")
    parts = [f"{t.removeprefix(prefix)} {n}" for t, n in counts.items()]
    parts += [f"{t.removeprefix(prefix)} -" for t in waiting]
    print(f"[{elapsed_s:6.1f} s] " + " | ".join(parts), flush=True)


def record_attached(out: Path, namespace: str, duration: float | None = None) -> int:
    """Record the graph in `namespace` into `out` until Ctrl-C / SIGTERM or `duration` s;
    0 if messages were recorded, 1 if none, 2 if `out` cannot be created.

    The file is finished (metadata, summary, footer) however the recording ends. This owns
    the rclpy default context (init and shutdown): call it with none active. ROS arguments
    (``--ros-args ...``) come from ``sys.argv``.
    """
    try:
        writer = BagWriter(out, custom_data={NAMESPACE_KEY: namespace})
    except OSError as err:
        print(f"cannot create {out}: {err.strerror}", file=sys.stderr)
        return 2
    try:
        _spin_recorder(writer, namespace, duration)
    except KeyboardInterrupt:
        pass
    finally:
        close_shielded(writer)
    return report_counts(out, namespace, writer.counts())


def _spin_recorder(writer: BagWriter, namespace: str, duration: float | None) -> None:
    """Spin a recorder node until Ctrl-C, SIGTERM (rclpy shuts the context down) or `duration` s;
    a line of counts (`print_topic_counts`) every `COUNTS_PERIOD_S`."""
    rclpy.init()
    node = rclpy.create_node(RECORDER_NODE, namespace=namespace)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = DemoRecorder(node, writer, namespace)
    start = next_line = time.monotonic()
    deadline = None if duration is None else start + duration
    try:
        while rclpy.ok() and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
            now = time.monotonic()
            if now >= next_line:
                next_line = now + COUNTS_PERIOD_S
                print_topic_counts(now - start, writer.counts(), recorder.waiting_for(), namespace)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        recorder.add_silent_topics()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def close_shielded(writer: BagWriter) -> None:
    """Finish the file with SIGINT/SIGTERM held back, so a second Ctrl-C cannot cut the footer."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        writer.close()
    finally:
        try:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        except KeyboardInterrupt:
            pass


def report_counts(out: Path, namespace: str, counts: Mapping[str, int]) -> int:
    """Print what was written; 1 if nothing was."""
    total = sum(counts.values())
    print(f"wrote {out}: {total} messages on {sum(1 for n in counts.values() if n)} topics")
    for topic, n in counts.items():
        print(f"  {topic}: {n}")
    if total == 0:
        print(f"no message was recorded: is the graph running in this ROS_DOMAIN_ID and namespace "
              f"({namespace})?", file=sys.stderr)
        return 1
    return 0
