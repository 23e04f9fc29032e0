"""`adroit learn positioning` end to end through real processes: it lowers the cost, survives kill -9, resumes."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rosgraph import ros_env, wait_for

ADROIT = Path(sys.prefix) / "bin" / "adroit"


# A shell starts background jobs with SIGINT ignored, and Python keeps an ignored SIGINT ignored:
# the command runs as from a terminal, with SIGINT's default action, wherever the suite runs.
AS_FROM_A_TERMINAL = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                      "os.execv(sys.argv[1], sys.argv[1:])")


def adroit(args: list[str], domain_id: int, log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", AS_FROM_A_TERMINAL, str(ADROIT), *args], env=ros_env(domain_id),
                            stdout=open(log, "w"), stderr=subprocess.STDOUT, start_new_session=True)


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

    # A used --out without --resume, and a resume of another variant, are refused (exit 2) before
    # any node starts and leave the directory as it was.
    refused = adroit([*args, "--no-video"], domain_id, tmp_path / "refused.log")
    assert refused.wait(timeout=120) == 2
    assert "already holds a run; pass --resume" in (tmp_path / "refused.log").read_text()
    other = adroit([*args, "--variant", "against", "--resume"], domain_id, tmp_path / "other.log")
    assert other.wait(timeout=120) == 2
    assert "variant: 'assisted' there, 'against' asked" in (tmp_path / "other.log").read_text()
    assert len(rows(out)) == done_before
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
    from adroit_learner_node.learn import sim_node_parameters
    from adroit_learner_node.tasks.positioning import positioning

    from adroit_msgs_py import names

    task = positioning()
    launch("adroit_sim_node", "sim", namespace="/lab/w0", params=sim_node_parameters(task.sim))
    launch("adroit_policy_node", "policy", namespace="/lab/w0",
           params={names.PARAM_TIMING: names.TIMING_LOCKSTEP, names.PARAM_STATE_LAYOUT: task.layout.name})
    out = tmp_path / "attached"
    proc = adroit(["learn", "positioning", "--attach", "--namespaces", "/lab/w0", "--iterations", "1",
                   "--samples", "2", "--out", str(out), "--no-video", "--heading-spread", "5"], domain_id,
                  tmp_path / "attach.log")
    assert proc.wait(timeout=300) == 0, (tmp_path / "attach.log").read_text()[-3000:]
    assert [r["iteration"] for r in rows(out)] == [0]
    # The fit's predicted state spread against the samples' is reported (docs/learner.md).
    assert 0.0 < rows(out)[0]["model_spread"] < float("inf")
    # --heading-spread reaches the learner node's parameter and its run settings.
    assert json.loads((out / "run.json").read_text())["heading_spread_deg"] == 5.0
    # Only the learner was started by the command: its logs directory holds the learner's log alone.
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["adroit_learner.log"]


@pytest.mark.parametrize("option, value", [("--iterations", "0"), ("--samples", "0"), ("--workers", "0"),
                                           ("--heading-spread", "-1"), ("--heading-spread", "nan"), ("--seed", "-1"),
                                           ("--object", "rod")])
def test_a_bad_learning_setting_is_refused_by_name_before_any_node_starts(tmp_path, capsys, option, value):
    from adroit_learner_node.cli import main

    out = tmp_path / "run"
    assert main(["learn", "positioning", "--out", str(out), option, value]) == 2
    err = capsys.readouterr().err
    assert option in err and value in err, err
    assert not out.exists()


def test_learn_rotation_object_reaches_the_sim_and_the_learner_nodes_parameters(tmp_path):
    """`--object` sets the task's sim settings (the sim node's read-only ``object``) and the learner
    node's ``object``, from which the node builds the same task."""
    import argparse

    from adroit_learner_node.learn import add_arguments, learner_params, resolve_task, sim_node_parameters

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["rotation", "--variant", "cw-no-wrist", "--object", "bar"])
    task = resolve_task(args)
    assert sim_node_parameters(task.sim)["object"] == "bar"
    assert learner_params(args, task, tmp_path, ["/adroit"])["object"] == "bar"
    assert task.sim.driver_config().scene.object.shape == "box"


@pytest.mark.parametrize("command", ["learn", "demo", "evaluate", "study", "generalize", "practice", "stats",
                                     "render"])
def test_every_tool_is_an_adroit_subcommand_with_its_own_help(command, capsys):
    from adroit_learner_node.cli import COMMANDS, main

    assert command in COMMANDS
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    assert f"adroit {command}" in capsys.readouterr().out


def test_a_value_that_begins_with_a_minus_is_a_value_not_an_option():
    from adroit_learner_node.cli import build_parser

    args = build_parser("evaluate").parse_args(["evaluate", "policy.npz", "--scene", "pickup", "--headings",
                                                "-15:15:5", "--out", "eval"])
    assert args.headings == "-15:15:5"
    args = build_parser("learn").parse_args(["learn", "positioning", "--heading-spread", "-.5"])
    assert args.heading_spread == -0.5


def test_the_placement_prompt_shows_each_wait_once_and_enter_confirms_only_during_one():
    import io

    from adroit_learner_node.learn import PlacementPrompt
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    said = []
    prompt = PlacementPrompt(say=said.append, terminal=True)
    service = "/adroit/learner/confirm_reset"

    def status(waiting: str, message: str) -> DiagnosticStatus:
        return DiagnosticStatus(name="learner: placement", message=message, values=[
            KeyValue(key="waiting", value=waiting), KeyValue(key="service", value=service)])

    prompt.read_enter(io.StringIO("\n"))  # Enter before any wait: nothing to confirm
    assert not prompt.wanted.is_set()
    for _ in range(3):  # republished every second while waiting: shown once
        prompt.on_status(status("/adroit", f"place the object, then call {service}"))
    assert prompt.service == service and len(said) == 1 and "press Enter" in said[0]
    prompt.read_enter(io.StringIO("\n"))
    assert prompt.wanted.is_set()
    prompt.on_status(status("", "object placed; episodes go on"))
    assert prompt.service is None and not prompt.wanted.is_set() and said[-1] == "object placed; episodes go on"


@pytest.mark.graph
def test_ctrl_c_ends_adroit_learn_and_every_node_without_a_kill(tmp_path, domain_id):
    """Every node stops on the one SIGINT: none reaches the launcher's SIGKILL, none outlives it."""
    out = tmp_path / "run"
    proc = adroit(["learn", "positioning", "--iterations", "30", "--no-video", "--out", str(out)], domain_id,
                  tmp_path / "cli.log")
    assert wait_for(lambda: rows(out), 120), (tmp_path / "cli.log").read_text()
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in its terminal sends
    assert proc.wait(30) == 130
    assert "did not stop" not in (tmp_path / "cli.log").read_text(), (tmp_path / "cli.log").read_text()
    assert wait_for(lambda: not processes_mentioning(str(out)), 2), "a node outlived adroit learn"
