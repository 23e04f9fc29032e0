"""/diagnostics of the small nodes (teleop, scripted operator): their state once a second.

One DiagnosticStatus per node: the level and message of its `health.Health` (current
conditions and the events of the last few seconds, so a level returns to OK once the
problem clears) and its counters and state as values, never as the level.
"""

from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from adroit_msgs_py import names, qos
from adroit_policy_node.health import LEVEL_ERROR, LEVEL_OK, LEVEL_WARN, Health

DIAGNOSTICS_PERIOD_S = 1.0
LEVELS = {LEVEL_OK: DiagnosticStatus.OK, LEVEL_WARN: DiagnosticStatus.WARN, LEVEL_ERROR: DiagnosticStatus.ERROR}


class NodeDiagnostics:
    """Publishes `node`'s status every `DIAGNOSTICS_PERIOD_S` (wall time) on /diagnostics.

    Args:
        node: an `adroit_msgs_py.node_base.AdroitNode`.
        hardware_id: the status's hardware_id.
        values: the state and counters now, by name.
        update: called before each status to set or clear the node's current conditions.
    """

    def __init__(self, node, hardware_id: str, values: Callable[[], dict[str, object]],
                 update: Callable[[], None] | None = None):
        self.health = Health()
        self._node, self._hardware_id, self._values, self._update = node, hardware_id, values, update
        self._pub = node.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        node.create_steady_timer(DIAGNOSTICS_PERIOD_S, self.publish)

    def publish(self) -> None:
        if self._update is not None:
            self._update()
        level, message = self.health.current()
        values = {k: v if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else str(v)
                  for k, v in self._values().items()}
        array = DiagnosticArray(status=[DiagnosticStatus(
            level=LEVELS[level], name=self._node.get_fully_qualified_name(), hardware_id=self._hardware_id,
            message=message, values=[KeyValue(key=k, value=v) for k, v in values.items()])])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(array)
