"""Lockstep: wait until the sensor topics' readers are matched before frame 0 goes out.

A reliable volatile writer drops what it publishes before it has matched a reader, so a
lockstep reset first waits, at most ``reset_match_timeout_s``, until every subscriber the
graph knows of each sensor topic (and at least one of joint_states) is matched and, if
the subscribers changed since the last reset, have stayed the same for `RESET_SETTLE_S`
(a participant's readers are discovered one after another); a controller started just
before the first reset then gets that frame. A topic waited out at some subscriber count
(a reader with incompatible QoS never matches) is not waited for again at that count.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

RESET_SETTLE_S = 0.2
"""After the subscribers seen change, how long they must stay the same before frame 0 goes out."""


class ReaderMatch:
    """The wait of a lockstep reset for its readers (see the module docstring)."""

    def __init__(self, node, publishers: Callable[[], Sequence], first):
        """`publishers()` gives the sensor publishers; `first` is the one that needs a reader."""
        self._node, self._publishers, self._first = node, publishers, first
        self._waited_out: dict[str, int] = {}  # topic -> subscriber count a reset waited out
        self._seen_at_reset: tuple[tuple[int, int], ...] = ()

    def _unmatched(self) -> dict[str, int]:
        out = {}
        for pub in self._publishers():
            wanted = max(self._node.count_subscribers(pub.topic_name), int(pub is self._first))
            if pub.get_subscription_count() < wanted and self._waited_out.get(pub.topic_name) != wanted:
                out[pub.topic_name] = wanted
        return out

    def _subscribers(self) -> tuple[tuple[int, int], ...]:
        return tuple((self._node.count_subscribers(pub.topic_name), pub.get_subscription_count())
                     for pub in self._publishers())

    def wait(self, timeout_s: float) -> list[str]:
        """Wait at most `timeout_s`; returns the topics left unmatched (sorted)."""
        deadline = time.monotonic() + timeout_s
        seen, since = self._subscribers(), time.monotonic()
        settling = seen != self._seen_at_reset
        unmatched = self._unmatched()
        while time.monotonic() < deadline and (
                unmatched or (settling and time.monotonic() - since < RESET_SETTLE_S)):
            time.sleep(0.01)
            now = self._subscribers()
            if now != seen:
                seen, since, settling = now, time.monotonic(), True
            unmatched = self._unmatched()
        self._seen_at_reset = seen
        if unmatched:
            self._waited_out.update(unmatched)
            self._node.get_logger().warning(
                f"reset: publishing frame 0 unmatched on {sorted(unmatched)}; "
                "not waiting for them again until their subscribers change")
        return sorted(unmatched)
