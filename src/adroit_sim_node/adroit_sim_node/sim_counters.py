"""What the sim node counts since its start, reported as /diagnostics values (never as its level)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Counters:
    """What /diagnostics reports (since start)."""

    steps: int = 0
    frames: int = 0
    resets: int = 0
    homings: int = 0
    rejected_commands: int = 0
    ignored_commands: int = 0
    clipped_commands: int = 0
    clipped_values: int = 0
    watchdog_trips: int = 0
    instability_resets: int = 0
    realtime_overruns: int = 0
    vent_failures: int = 0
    repeated_readings: int = 0
    physics_s: float = 0.0
    """Wall time spent in the driver's `step`, s: a tick's physics, beside the node's other work."""
