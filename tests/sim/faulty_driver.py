"""Test doubles for the sim node's fault handling, selected by import path (tests/sim on PYTHONPATH).

`FaultyMock`: the mock hand whose faults a test switches on and off through a control
file (its path in the environment variable `CONTROL_ENV`): one word per line of
``hang`` (read blocks until the word goes), ``raise``, ``nan``, ``short`` (wrong length),
``frozen`` (the last reading again) and ``slow_reset`` (reset takes `SLOW_RESET_S`).
Every write is recorded in ``<control>.writes`` (the last command's min and max), so a
test sees whether the valves were vented while no frame was published.

`HomingHand`: a mock that cannot reset itself or change its settings, measures no
optional sensor group, and stamps its readings with system time ending in
`STAMP_MARK_NS` ns, as a real hand's driver would.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from adroit_sim_node.driver import STAMPS_SYSTEM, HandDriver
from adroit_sim_node.mock_driver import MockDriver

CONTROL_ENV = "FAULTY_MOCK_CONTROL"
SLOW_RESET_S = 1.5
STAMP_MARK_NS = 123


def _faults() -> set[str]:
    path = os.environ.get(CONTROL_ENV)
    if not path:
        return set()
    try:
        return set(Path(path).read_text().split())
    except OSError:
        return set()


class FaultyMock(MockDriver):
    """The mock with switchable faults (see the module docstring)."""

    name = "faulty_mock"

    def on_read(self):
        faults = _faults()
        while "hang" in faults:
            time.sleep(0.01)
            faults = _faults()
        if "raise" in faults:
            raise ConnectionError("faulty_mock: injected link error")
        if "frozen" in faults and getattr(self, "_last", None) is not None:
            return self._last
        reading = super().on_read()
        self._last = reading
        if "nan" in faults:
            q = reading.q.copy()
            q[3] = np.nan
            return replace(reading, q=q)
        if "short" in faults:
            return replace(reading, pressure_kpa=reading.pressure_kpa[:39])
        return reading

    def on_write(self, u):
        super().on_write(u)
        path = os.environ.get(CONTROL_ENV)
        if path:
            Path(path + ".writes").write_text(f"{float(np.min(u))} {float(np.max(u))}\n")

    def on_reset(self, initial):
        if "slow_reset" in _faults():
            time.sleep(SLOW_RESET_S)
        super().on_reset(initial)


class HomingHand(MockDriver):
    """A mock that behaves as hardware: no reset, no run-time settings, no optional sensors."""

    name = "homing_hand"
    supports_reset = False
    measures = frozenset()
    stamps = STAMPS_SYSTEM

    def on_update(self, config):
        HandDriver.on_update(self, config)  # raises UnsupportedOperation, as hardware does

    def on_read(self):
        reading = super().on_read()
        stamp = time.time_ns() // 1000 * 1000 + STAMP_MARK_NS
        # As a hand without those sensors: only the groups every driver measures.
        return replace(reading, stamp_ns=stamp, joint_effort=None, pressure_rate_kpa_s=None, markers=None,
                       obj_pos=None, obj_quat_wxyz=None, obj_linvel=None, obj_angvel=None)
