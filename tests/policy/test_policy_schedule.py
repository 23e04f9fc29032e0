"""The realtime tick schedule phase-locked to sensor frames, on synthetic clocks."""

from __future__ import annotations

import numpy as np
import pytest

from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_policy_node.schedule import FrameSyncedSchedule

T = CONTROL_PERIOD_S


def simulate(frame_times, until_s: float, checks_per_period: int = 4):
    """Feed frame arrivals and fallback checks in time order; returns (tick times, ticked-on-frame flags)."""
    schedule = FrameSyncedSchedule(T)
    checks = np.arange(0.0, until_s, T / checks_per_period) + 1e-4
    events = sorted([(t, "frame") for t in frame_times] + [(t, "check") for t in checks])
    ticks, on_frame = [], []
    for t, kind in events:
        fired = schedule.on_frame(t) if kind == "frame" else schedule.on_check(t)
        if fired:
            ticks.append(t)
            on_frame.append(kind == "frame")
    return schedule, np.array(ticks), np.array(on_frame)


@pytest.mark.parametrize("phase", [0.0013, 0.0041, 0.0077])
def test_ticks_lock_onto_every_fifth_frame_of_a_100_hz_stream(phase):
    rng = np.random.default_rng(0)
    frames = phase + 0.01 * np.arange(1000) + rng.uniform(-0.001, 0.001, 1000)  # 10 s at 100 Hz, ±1 ms jitter
    schedule, ticks, on_frame = simulate(frames, 10.0)
    # Before the first frame the check ticks (the node starts before its driver); from then on frames do.
    assert on_frame[ticks > frames[0] + T].all() and schedule.fallback_ticks <= 1
    settled = ticks[5:]
    index = np.searchsorted(frames, settled)
    assert np.all(np.diff(index) == 5)  # every fifth frame, none skipped or repeated
    assert np.abs(np.diff(settled) - T).max() < 0.0021  # the stream's own jitter, no more
    assert abs(len(ticks) - 200) <= 1


def test_frames_at_a_rate_that_does_not_divide_the_period_keep_the_average_rate():
    frames = 0.002 + np.arange(300) / 30.0  # 30 Hz for 10 s
    schedule, ticks, on_frame = simulate(frames, 10.0)
    assert on_frame[ticks > 1.0].all()  # once the phase settled
    assert abs((len(ticks) - 1) / (ticks[-1] - ticks[0]) - 20.0) < 0.2
    assert np.diff(ticks).max() < T + 1.0 / 30.0 + 1e-9  # never more than a frame interval late


def test_without_frames_the_fallback_check_keeps_the_rate():
    schedule, ticks, on_frame = simulate([], 10.0)
    assert not on_frame.any() and schedule.synced_ticks == 0
    assert abs(len(ticks) - 200) <= 2
    assert np.diff(ticks).max() <= T + T / 4 + 1e-9


def test_a_dead_stream_hands_over_to_the_fallback_and_back():
    frames = np.concatenate([0.003 + 0.01 * np.arange(300), 6.003 + 0.01 * np.arange(400)])  # gap 3 s .. 6 s
    schedule, ticks, on_frame = simulate(frames, 10.0)
    in_gap = (ticks > 3.05) & (ticks < 6.0)
    assert not on_frame[in_gap].any() and in_gap.sum() >= 55  # ~60 ticks of the safe command in 3 s
    assert on_frame[ticks > 6.1].all()
    after = ticks[ticks > 6.2]
    assert np.all(np.isin(np.round((after - 0.003) / 0.01), np.round((frames - 0.003) / 0.01)))
    assert np.abs(np.diff(after) - T).max() < 1e-6


@pytest.mark.parametrize("kwargs", [{"period_s": 0.0}, {"period_s": T, "gain": 0.0}, {"period_s": T, "gain": 1.5}])
def test_bad_parameters_are_refused(kwargs):
    with pytest.raises(ValueError, match="period_s|gain"):
        FrameSyncedSchedule(**kwargs)
