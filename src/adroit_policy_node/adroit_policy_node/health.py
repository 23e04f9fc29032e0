"""What is wrong with the controller now, for its /diagnostics status (ROS-free).

The level follows current problems only: a condition that holds now (stale
sensors, a hand that cannot serve the state layout) or an event of the last
`RECENT_S` seconds (an episode fault, a refused or deactivated policy, a dropped
message, a blocked command). What happened since the start is counted and
reported as values, never as the level. A WARN or ERROR message always says what
is wrong; only OK says "ok".
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2
"""The levels, as diagnostic_msgs/DiagnosticStatus numbers them."""
RECENT_S = 5.0
"""How long an event keeps the level up after it happened (s)."""


@dataclass(frozen=True)
class Status:
    """A diagnostic status: the `level` of the current problems, a `message` saying what they
    are ("ok" without any), and the counters and settings as `values` (all strings)."""

    level: int
    message: str
    values: dict[str, str]

    @property
    def warn(self) -> bool:
        """Something is wrong now."""
        return self.level >= LEVEL_WARN


class Health:
    """Current conditions and recent events, each of one kind, with a level and a message.

    Args:
        clock: monotonic seconds.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self._conditions: dict[str, tuple[int, str]] = {}
        self._events: dict[str, tuple[float, int, str]] = {}

    def condition(self, kind: str, level: int, message: str | None) -> None:
        """Set the condition `kind` (it holds until cleared), or clear it with message None."""
        if message is None:
            self._conditions.pop(kind, None)
        else:
            self._conditions[kind] = (level, message)

    def event(self, kind: str, level: int, message: str) -> None:
        """Something went wrong now; it counts for `RECENT_S` s (a newer event of its kind replaces it)."""
        self._events.pop(kind, None)
        self._events[kind] = (self._clock(), level, message)

    def current(self) -> tuple[int, str]:
        """The level of the worst current problem and every current problem's message, worst first."""
        now = self._clock()
        problems = list(self._conditions.values())
        problems += [(level, message) for t, level, message in self._events.values() if now - t <= RECENT_S]
        if not problems:
            return LEVEL_OK, "ok"
        problems.sort(key=lambda p: -p[0])  # stable: same level keeps conditions first, then by time
        return problems[0][0], "; ".join(message for _, message in problems)
