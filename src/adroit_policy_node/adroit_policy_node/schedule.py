"""Realtime tick schedule phase-locked to the sensor frames (ROS-free).

A free-running 20 Hz timer reads sensor frames that are, on average, half a
sensor period old (5 ms at the sim's 100 Hz, up to 10 ms): the command is late
by the phase between two unsynchronised clocks. This schedule removes that
phase. It keeps deadlines D_k spaced by the control period T and ticks on the
first complete frame that arrives at or after D_k - w, with w half the measured
frame interval (at most T/4), so each tick computes on a frame that has just
arrived. The deadline then moves towards the frame that triggered it,

    D_{k+1} = D_k + T + g (t_k - D_k),        0 < g <= 1,

a first-order phase lock: with frames every T/n the ticks settle on every n-th
frame at exactly T, and with any other frame rate the error t_k - D_k stays
within one frame interval, so the average rate is still 1/T.

When no frame comes (a dead driver), a fallback check ticks once the deadline
is w late and advances it by exactly T, so the node keeps its rate and sends
the safe command through the usual staleness rule. A deadline more than T away
from a tick (after a stall) is re-anchored at that tick.
"""

from __future__ import annotations

import statistics
from collections import deque

INTERVALS_KEPT = 32
"""Recent frame intervals used to estimate the sensor period."""


class FrameSyncedSchedule:
    """Decides when a realtime tick happens; times are monotonic seconds."""

    def __init__(self, period_s: float, gain: float = 0.5):
        if not period_s > 0.0:
            raise ValueError(f"period_s must be positive, got {period_s}")
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {gain}")
        self.period_s = period_s
        self.gain = gain
        self.deadline_s: float | None = None
        self.synced_ticks = 0
        """Ticks triggered by a frame."""
        self.fallback_ticks = 0
        """Ticks triggered by the fallback check because no frame came in time."""
        self._last_frame_s: float | None = None
        self._intervals: deque[float] = deque(maxlen=INTERVALS_KEPT)

    @property
    def window_s(self) -> float:
        """w: half the median frame interval, at most T/4 (T/4 before any estimate)."""
        limit = 0.25 * self.period_s
        if not self._intervals:
            return limit
        return min(0.5 * statistics.median(self._intervals), limit)

    def on_frame(self, now_s: float) -> bool:
        """A complete frame arrived at `now_s`; True if the node should tick on it now."""
        if self._last_frame_s is not None:
            self._intervals.append(now_s - self._last_frame_s)
        self._last_frame_s = now_s
        if self.deadline_s is not None and now_s < self.deadline_s - self.window_s:
            return False
        self._advance(now_s, correct_phase=True)
        self.synced_ticks += 1
        return True

    def on_check(self, now_s: float) -> bool:
        """The fallback check ran at `now_s`; True if the deadline passed without a frame."""
        if self.deadline_s is not None and now_s < self.deadline_s + self.window_s:
            return False
        self._advance(now_s, correct_phase=False)
        self.fallback_ticks += 1
        return True

    def _advance(self, now_s: float, correct_phase: bool) -> None:
        if self.deadline_s is None or abs(now_s - self.deadline_s) > self.period_s:
            self.deadline_s = now_s + self.period_s
            return
        error = now_s - self.deadline_s if correct_phase else 0.0
        self.deadline_s += self.period_s + self.gain * error
