"""Drivers for the driver kit's tests, selected by import path (``broken_driver:Name``).

`BROKEN` pairs each check of the kit with drivers that have one fault that check must find;
`BrokenDriver` has two faults (a wrong-length q and frozen stamps). `WallClockMock` keeps
the contract the way hardware does (no reset, no step, no optional sensors, system stamps),
so the kit's realtime branches run without hardware.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np
from adroit_msgs_py.timing import PHYSICS_STEP_S
from adroit_sim_node.driver import (
    SENSOR_JOINT_EFFORT,
    STAMPS_SYSTEM,
    ConfigurationError,
    HandDriver,
    HandReading,
)
from adroit_sim_node.mock_driver import MockDriver

_DT_NS = round(PHYSICS_STEP_S * 1e9)
_UNMEASURED = dict(joint_effort=None, pressure_rate_kpa_s=None, touch_n=None, markers=None, obj_pos=None,
                   obj_quat_wxyz=None, obj_linvel=None, obj_angvel=None)


class WallClockMock(MockDriver):
    """A hardware-like mock: its physics runs to the wall clock at each read, stamped with system time."""

    name = "wall_clock_mock"
    supports_reset = False
    supports_step = False
    measures = frozenset()
    stamps = STAMPS_SYSTEM

    def on_activate(self) -> None:
        super().on_activate()
        self._clock_ns = time.time_ns()

    def on_read(self) -> HandReading:
        now = time.time_ns()
        steps = (now - self._clock_ns) // _DT_NS
        if steps:
            MockDriver.on_step(self, min(int(steps), 50))
            self._clock_ns += steps * _DT_NS
        return replace(super().on_read(), stamp_ns=now, **_UNMEASURED)


class BadDeclaration(MockDriver):
    name = "bad_declaration"
    measures = frozenset({"smell"})


class Unguarded(MockDriver):
    """Reads in any state: no life-cycle guard."""

    name = "unguarded"

    def read(self) -> HandReading:
        return self.on_read()


class ShortQ(MockDriver):
    name = "short_q"

    def on_read(self) -> HandReading:
        reading = super().on_read()
        return replace(reading, q=reading.q[:-1])


class SharedBuffer(MockDriver):
    """Returns its own buffer as q, which the next read overwrites."""

    name = "shared_buffer"

    def on_read(self) -> HandReading:
        reading = super().on_read()
        if not hasattr(self, "_buffer"):
            self._buffer = np.empty_like(reading.q)
        self._buffer[:] = reading.q
        return replace(reading, q=self._buffer)


class LeakyGroups(MockDriver):
    """Declares no joint effort but reports one."""

    name = "leaky_groups"
    measures = MockDriver.measures - {SENSOR_JOINT_EFFORT}


class FrozenStamps(MockDriver):
    name = "frozen_stamps"

    def on_read(self) -> HandReading:
        return replace(super().on_read(), stamp_ns=1_000_000)


class SlowRead(MockDriver):
    name = "slow_read"

    def on_read(self) -> HandReading:
        time.sleep(0.12)
        return super().on_read()


class Unchecked(MockDriver):
    """Writes whatever it is given."""

    name = "unchecked"

    def write(self, u: np.ndarray) -> int:
        self.on_write(np.asarray(u))
        return 0


class HiddenStep(WallClockMock):
    """Declares no step, yet step does nothing instead of refusing."""

    name = "hidden_step"

    def step(self, n: int) -> None:
        pass


class PoseBlindReset(MockDriver):
    """Resets to the scene's default pose whatever it is asked for."""

    name = "pose_blind_reset"

    def on_reset(self, initial) -> None:
        super().on_reset(type(initial)())


class DoubleStep(MockDriver):
    """Its stamps advance twice the physics step."""

    name = "double_step"

    def on_step(self, n: int) -> None:
        super().on_step(2 * n)


class StrictDeactivate(MockDriver):
    """A second deactivate raises."""

    name = "strict_deactivate"

    def deactivate(self) -> None:
        if not self.active:
            raise RuntimeError("strict_deactivate: not active")
        super().deactivate()


class HangingRead(MockDriver):
    """Its read blocks until `RELEASE` is set."""

    name = "hanging_read"
    RELEASE = threading.Event()

    def on_read(self) -> HandReading:
        self.RELEASE.wait()
        return super().on_read()


class Unconfigurable(MockDriver):
    name = "unconfigurable"

    def on_configure(self, config) -> None:
        raise ConfigurationError("unconfigurable: no hand on this port")


class BrokenDriver(ShortQ, FrozenStamps):
    """A wrong-length q and frozen stamps."""

    name = "broken"


BROKEN: tuple[tuple[str, type[HandDriver]], ...] = (
    ("declaration", BadDeclaration),
    ("life_cycle", Unguarded),
    ("reading_contract", ShortQ),
    ("reading_contract", SharedBuffer),
    ("undeclared_groups", LeakyGroups),
    ("stamps_advance", FrozenStamps),
    ("read_timing", SlowRead),
    ("bad_commands", Unchecked),
    ("unsupported_operations", HiddenStep),
    ("reset", PoseBlindReset),
    ("step", DoubleStep),
    ("deactivate_idempotent", StrictDeactivate),
)
"""(check name, a driver whose one fault that check finds), at least one per check."""
