"""QoS profiles of the ADROIT graph (docs/architecture.md, The message contract).

Publishers are reliable so that every kind of subscriber can match. Sensor
subscribers in realtime use best-effort (`SENSOR_SUB`), where a lost frame is
replaced by the next one; lockstep, samples and policies need every message
(`LOCKSTEP`, `SAMPLES`, `POLICY`).
"""

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)

FRAME_PATH_PUB_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
FRAME_PATH_SUB_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)
"""Event callbacks of the publishers and subscriptions every frame crosses (the sim's sensor
streams, /clock and its command subscription; the controller's sensor subscriptions and its
command publisher): none. rclpy gives each publisher and subscription default handlers of
incompatible-QoS and incompatible-type events, and the executor adds each handler to its wait
set again, in Python, at every wake-up: on the frame path they made a lockstep tick about a
fifth longer (interleaved episodes with and without them). A stream the controller cannot
receive for its QoS is reported on its /diagnostics instead (`incompatible_publishers`)."""


def incompatible_publishers(node, topic: str, requested: QoSProfile) -> list[str]:
    """One line per publisher of `topic` whose QoS cannot reach a subscription with `requested`:
    its node and rclpy's reason."""
    found = []
    for info in node.get_publishers_info_by_topic(topic):
        check = qos_check_compatible(info.qos_profile, requested)
        if check[0] == QoSCompatibility.ERROR:
            reason = check[1].strip().removeprefix("ERROR:").strip().rstrip(";")  # rcl's "ERROR: ...;"
            found.append(f"{topic} from {info.node_namespace.rstrip('/')}/{info.node_name}: {reason}")
    return found

SENSOR_PUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Sensor streams as published by a hand driver."""

SENSOR_SUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""Sensor streams where a lost frame is acceptable (realtime)."""

LOCKSTEP = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=50,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Sensor and command streams in lockstep, where every frame is answered."""

COMMAND = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Valve commands."""

POLICY = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Policy updates: a late-joining controller still gets the latest one."""

SAMPLES = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=20,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
"""Recorded episodes."""

DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

CLOCK = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
"""Descriptions published once (hand_info): a late-joining reader still gets them."""
