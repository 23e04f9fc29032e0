"""A run directory knows what it holds: a resume of another run is refused, naming each difference,
before anything in it is touched; the learner sees the controller's refusals and a vanished node at once."""

import hashlib
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.inprocess import InProcessSampleSource
from adroit_learner_node.learn import sim_node_parameters
from adroit_learner_node.run import LearningRun, RunMismatch, RunSettings
from adroit_learner_node.tasks.positioning import HORIZON, positioning
from adroit_learner_node.tasks.rotation import rotation
from adroit_msgs_py.payloads import LinearGaussianPolicy

from adroit_msgs_py import names


def snapshot(out: Path) -> dict[str, str]:
    """Every file of `out` by name, with its content's digest."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A one-iteration run of positioning (assisted, T = 8) with 3 samples, seed 1."""
    out = tmp_path_factory.mktemp("identity") / "run"
    task = positioning("assisted", horizon=8)
    source = InProcessSampleSource(task.sim, task.layout)
    LearningRun(task, source, RunSettings(1, 3, 1, out), LearnerConfig()).run()
    source.close()
    return out, task


@pytest.mark.parametrize("change, named", [
    ({"task": positioning("against", horizon=8)}, "variant: 'assisted' there, 'against' asked"),
    ({"task": positioning("assisted", target="point", horizon=8)}, "task cost"),
    ({"task": positioning("assisted", horizon=9)}, "horizon: 8 there, 9 asked"),
    ({"task": rotation("cw", horizon=8)}, "task: 'positioning' there, 'rotation' asked"),
    ({"seed": 2}, "seed: 1 there, 2 asked"),
    ({"samples": 4}, "samples: 3 there, 4 asked"),
    ({"heading_spread_deg": 5.0}, "heading spread (deg): 0.0 there, 5.0 asked"),
    ({"demo_init": "commands"}, "first controller from the demonstration (--init): 'teleop' there, 'commands' asked"),
    ({"config": replace(LearnerConfig(), min_valid_samples=3)},
     "learner configuration: min_valid_samples 2 there, 3 asked"),
])
def test_a_resume_of_another_run_is_refused_by_name_and_touches_nothing(finished_run, change, named):
    out, task = finished_run
    before = snapshot(out)
    settings = RunSettings(2, change.get("samples", 3), change.get("seed", 1), out, resume=True,
                           heading_spread_deg=change.get("heading_spread_deg", 0.0),
                           demo_init=change.get("demo_init", "teleop"))
    other = change.get("task", task)
    with pytest.raises(RunMismatch, match="--resume") as refused:
        LearningRun(other, InProcessSampleSource(other.sim, other.layout), settings,
                    change.get("config", LearnerConfig()))
    assert named in str(refused.value), refused.value
    assert snapshot(out) == before  # no metrics row, no policy, no run.json written


def test_the_run_directory_records_its_identity_and_a_true_resume_goes_on(finished_run, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(finished_run[0], out)
    info = json.loads((out / "run.json").read_text())
    for key, value in {"task": "positioning", "variant": "assisted", "layout": "hand", "horizon": 8, "seed": 1,
                       "samples": 3, "iterations": 1}.items():
        assert info[key] == value, key
    assert len(info["config_digest"]) == 16 and info["config"]["min_valid_samples"] == 2
    task = finished_run[1]
    source = InProcessSampleSource(task.sim, task.layout)
    rows = LearningRun(task, source, RunSettings(2, 3, 1, out, resume=True), LearnerConfig()).run()
    source.close()
    assert [r["iteration"] for r in rows] == [0, 1]
    assert json.loads((out / "run.json").read_text())["iterations"] == 2  # the run's length now
    # A directory without run.json is checked against the identity its checkpoint holds.
    (out / "run.json").unlink()
    with pytest.raises(RunMismatch, match="seed: 1 there, 5 asked"):
        LearningRun(task, source, RunSettings(3, 3, 5, out, resume=True), LearnerConfig())


@pytest.mark.parametrize("extra, named", [(["--variant", "against", "--resume"], "variant: 'assisted' there"),
                                          (["--resume"], f"horizon: 8 there, {HORIZON} asked"),
                                          ([], "already holds a run; pass --resume")])
def test_adroit_learn_refuses_a_used_out_before_any_node_starts(finished_run, monkeypatch, capsys, extra, named):
    from adroit_learner_node.cli import main

    from adroit_learner_node import learn

    out = finished_run[0]
    before = snapshot(out)

    def no_graph(*args, **kwargs):
        raise AssertionError("a node process was started")

    monkeypatch.setattr(learn, "Graph", no_graph)
    monkeypatch.setattr(learn, "watch_progress", no_graph)
    assert main(["learn", "positioning", "--samples", "3", "--seed", "1", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert named in err, err
    assert snapshot(out) == before


def test_the_command_refuses_a_resume_of_another_task_in_one_line_without_starting_a_node(finished_run, tmp_path):
    """Through the real `adroit` executable: exit 2, one line naming the differences."""
    import subprocess
    import sys

    out = finished_run[0]
    before = snapshot(out)
    done = subprocess.run([str(Path(sys.prefix) / "bin" / "adroit"), "learn", "rotation", "--resume", "--samples",
                           "3", "--seed", "1", "--out", str(out)], check=False, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "task: 'positioning' there, 'rotation' asked" in lines[0], done.stderr
    assert "layout: 'hand' there, 'hand_object' asked" in lines[0], lines[0]
    assert snapshot(out) == before and not (out / "logs").exists()  # no node was started (no log)


def lockstep_pair(launch, layout: str, horizon: int):
    """A lockstep sim and controller in /adroit: their processes."""
    sim = launch("adroit_sim_node", "sim", params=sim_node_parameters(positioning().sim))
    controller = launch("adroit_policy_node", "policy", params={names.PARAM_TIMING: names.TIMING_LOCKSTEP,
                                                                names.PARAM_STATE_LAYOUT: layout,
                                                                names.PARAM_EPISODE_TICKS: horizon})
    return sim, controller


def policy(T: int, dx: int, version: int) -> LinearGaussianPolicy:
    du = 40
    return LinearGaussianPolicy(K=np.zeros((T, du, dx)), k=np.zeros((T, du)), chol=np.tile(0.1 * np.eye(du), (T, 1, 1)),
                                dt=0.05, version=version)


@pytest.mark.graph
def test_the_learner_reads_the_controllers_refusal_and_sees_a_node_leave_the_graph(launch, ros_node):
    """One graph for both (each node process takes seconds to start on a small machine)."""
    from adroit_learner_node.sample_source import EpisodeError, RosWorker

    sim, _ = lockstep_pair(launch, "hand", 8)
    worker = RosWorker(ros_node.node, names.DEFAULT_NAMESPACE, timeout_s=60)
    worker.wait_ready()
    start = time.monotonic()
    with pytest.raises(EpisodeError, match="the controller refused policy version 3: ") as refused:
        worker.send_policy(policy(8, 100, version=3))  # a rotation policy (100 states) for the hand (88)
    assert time.monotonic() - start < 10, "waited for the version instead of reading the refusal"
    assert "100" in str(refused.value) and "88" in str(refused.value), refused.value
    with pytest.raises(EpisodeError, match="refused policy version 3"):  # the same policy again: at once
        worker.send_policy(policy(8, 100, version=3))
    worker.send_policy(policy(8, 88, version=4))  # a fitting one is taken as before
    assert worker._active_version() == 4

    sim.stop()  # its reset service will never answer: the worker fails when the graph says it is gone
    start = time.monotonic()
    with pytest.raises(EpisodeError, match="/adroit/sim left the ROS graph"):
        worker.reset()
    assert time.monotonic() - start < 15, "waited for the timeout instead of the graph"
