"""`adroit learn positioning` end to end through real processes: it lowers the cost, survives kill -9, resumes."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rosgraph import ros_env, wait_for

ADROIT = Path(sys.prefix) / "bin" / "adroit"


def adroit(args: list[str], domain_id: int, log: Path) -> subprocess.Popen:
    return subprocess.Popen([str(ADROIT), *args], env=ros_env(domain_id), stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def rows(out: Path) -> list[dict]:
    path = out / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def processes_mentioning(text: str) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if text in (entry / "cmdline").read_bytes().decode(errors="replace"):
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


@pytest.mark.graph
@pytest.mark.slow
def test_learn_lowers_the_cost_survives_kill_9_and_resumes(tmp_path, domain_id):
    out = tmp_path / "run"
    args = ["learn", "positioning", "--iterations", "4", "--samples", "3", "--out", str(out)]
    first = adroit([*args, "--no-video"], domain_id, tmp_path / "first.log")
    assert wait_for(lambda: len(rows(out)) >= 1 or first.poll() is not None, timeout=240), \
        (tmp_path / "first.log").read_text()
    assert first.poll() is None, (tmp_path / "first.log").read_text()
    os.kill(first.pid, signal.SIGKILL)
    first.wait(10)
    # No node outlives the killed command (the learner's parameters name the run directory).
    assert wait_for(lambda: not processes_mentioning(str(out)), timeout=20), processes_mentioning(str(out))
    done_before = len(rows(out))
    assert 1 <= done_before < 4
    assert (out / "checkpoint.npz").is_file()

    refused = adroit([*args, "--no-video"], domain_id, tmp_path / "refused.log")
    assert refused.wait(timeout=120) == 1
    assert "already holds a run; pass --resume" in (tmp_path / "refused.log").read_text()
    again = adroit([*args, "--resume"], domain_id, tmp_path / "again.log")
    assert again.wait(timeout=400) == 0, (tmp_path / "again.log").read_text()[-3000:]
    final = rows(out)
    assert [r["iteration"] for r in final] == [0, 1, 2, 3]
    assert final[-1]["cost_mean"] < final[0]["cost_mean"]
    for name in ("learning_curve.png", "policy.npz", "final_policy.mp4"):
        assert (out / name).stat().st_size > 0, name
    log = (tmp_path / "again.log").read_text()
    assert "positioning (assisted): cost" in log


@pytest.mark.graph
def test_learn_attaches_to_a_running_graph(tmp_path, domain_id, launch):
    """--attach: the learner uses a sim and controller someone else started, in their namespace."""
    from adroit_msgs_py import names
    from adroit_learner_node.tasks import positioning

    task = positioning()
    launch("adroit_sim_node", "sim", namespace="/lab/w0", params={names.PARAM_TIMING: names.TIMING_LOCKSTEP,
                                                                    **task.sim_params})
    launch("adroit_policy_node", "policy", namespace="/lab/w0",
           params={names.PARAM_TIMING: names.TIMING_LOCKSTEP, names.PARAM_STATE_LAYOUT: task.layout.name})
    out = tmp_path / "attached"
    proc = adroit(["learn", "positioning", "--attach", "--namespaces", "/lab/w0", "--iterations", "1",
                   "--samples", "2", "--out", str(out), "--no-video", "--yaw-spread-deg", "5"], domain_id,
                  tmp_path / "attach.log")
    assert proc.wait(timeout=300) == 0, (tmp_path / "attach.log").read_text()[-3000:]
    assert [r["iteration"] for r in rows(out)] == [0]
    # The fit's predicted state spread against the samples' is reported (docs/learner_algorithm.md).
    assert 0.0 < rows(out)[0]["model_spread"] < float("inf")
    # --yaw-spread-deg reaches the learner node's parameter and its run settings.
    assert json.loads((out / "run.json").read_text())["yaw_spread_deg"] == 5.0
    # Only the learner was started by the command: its logs directory holds the learner's log alone.
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["adroit_learner.log"]


@pytest.mark.parametrize("option, value", [("--iterations", "0"), ("--samples", "0"), ("--workers", "0"),
                                           ("--yaw-spread-deg", "-1"), ("--yaw-spread-deg", "nan"), ("--seed", "-1")])
def test_a_bad_learning_setting_is_refused_by_name_before_any_node_starts(tmp_path, capsys, option, value):
    from adroit_learner_node.cli import main

    out = tmp_path / "run"
    assert main(["learn", "positioning", "--out", str(out), option, value]) == 2
    err = capsys.readouterr().err
    assert option in err and value in err, err
    assert not out.exists()
