"""The realtime settings (`adroit_msgs_py.realtime`): every thread of a node gets them, a refusal says so."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import rosgraph
from adroit_msgs_py import names, qos, realtime
from graph_helpers import latest_status, module_domain_id
from rosgraph import NodeProcess, wait_for

CAN_RAISE_PRIORITY = os.geteuid() == 0
"""Root may use SCHED_FIFO (CAP_SYS_NICE); anyone else is refused, which the node reports."""

# Applied in a child, so that this test process never runs at a realtime priority.
PROBE = """
import gc, json, os, threading
from adroit_msgs_py.realtime import RealtimeSettings
before = threading.Thread(target=threading.Event().wait, daemon=True)
before.start()
line = RealtimeSettings(priority=3, cpus=(0,), gc_mode="between_ticks").apply()
after = threading.Thread(target=threading.Event().wait, daemon=True)
after.start()
tids = [int(t) for t in os.listdir("/proc/self/task")]
print(json.dumps({"line": line, "threads": len(tids),
                  "fifo": [os.sched_getscheduler(t) == os.SCHED_FIFO for t in tids],
                  "cores": [sorted(os.sched_getaffinity(t)) for t in tids],
                  "gc_enabled": gc.isenabled(), "frozen": gc.get_freeze_count()}))
"""


def test_the_settings_reach_every_thread_those_before_and_those_after():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=60, check=True)
    probe = json.loads(out.stdout)
    assert probe["threads"] >= 3
    assert probe["cores"] == [[0]] * probe["threads"]
    assert not probe["gc_enabled"] and probe["frozen"] > 0
    if CAN_RAISE_PRIORITY:
        assert all(probe["fifo"]) and probe["line"] == "cores 0; SCHED_FIFO 3; gc between ticks"
    else:
        assert not any(probe["fifo"]) and "SCHED_FIFO 3 not permitted" in probe["line"]


@pytest.mark.parametrize("kwargs, words", [({"priority": 100}, "realtime.priority: expected 0 (normal) .. 99"),
                                           ({"priority": -1}, "realtime.priority"),
                                           ({"cpus": (0, 4096)}, "realtime.cpus: no core [4096]"),
                                           ({"gc_mode": "off"}, "realtime.gc: expected one of python, between_ticks")])
def test_a_setting_out_of_range_is_refused_naming_it(kwargs, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        realtime.RealtimeSettings(**kwargs)


def test_between_ticks_collects_the_youngest_generation_after_a_tick_and_python_mode_leaves_gc_alone():
    import gc

    leave = realtime.RealtimeSettings()
    counts = gc.get_stats()[0]["collections"]
    leave.after_tick()
    assert gc.get_stats()[0]["collections"] == counts and leave.describe().startswith("as started")
    ticks = realtime.RealtimeSettings(gc_mode=realtime.GC_BETWEEN_TICKS)  # not applied: gc stays on here
    ticks.after_tick()
    assert gc.get_stats()[0]["collections"] == counts + 1


def _threads_of(pid: int) -> list[int]:
    return [int(t) for t in os.listdir(f"/proc/{pid}/task")]


def test_a_node_started_with_them_runs_every_thread_so_and_reports_it():
    from diagnostic_msgs.msg import DiagnosticArray

    domain = module_domain_id()
    proc = NodeProcess("adroit_policy_node", "policy", domain, params={
        names.PARAM_TIMING: names.TIMING_REALTIME, names.PARAM_STATE_LAYOUT: "hand", "diagnostics_period_s": 0.2,
        realtime.PARAM_PRIORITY: 5, realtime.PARAM_CPUS: [0], realtime.PARAM_GC: realtime.GC_BETWEEN_TICKS})
    ros = rosgraph.TestNode(domain)
    try:
        diagnostics = ros.collect(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        assert wait_for(lambda: latest_status(diagnostics, "/adroit/policy") is not None, 60), proc.log()
        reported = latest_status(diagnostics, "/adroit/policy")["realtime"]
        threads = _threads_of(proc.proc.pid)
        assert len(threads) > 3  # rclpy's and DDS's threads besides the main one
        assert all(os.sched_getaffinity(t) == {0} for t in threads)
        if CAN_RAISE_PRIORITY:
            assert reported == "cores 0; SCHED_FIFO 5; gc between ticks", reported
            assert all(os.sched_getscheduler(t) == os.SCHED_FIFO for t in threads)
        else:
            assert "not permitted" in reported and Path(f"/proc/{proc.proc.pid}").exists()
    finally:
        ros.close()
        proc.stop()
