"""The tube pickup: scripted operator and its strategy library, practice, success rule, learning from a
demonstration, evaluation, recording."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from adroit_learner_node.demo.library import load_library
from adroit_learner_node.demo.operator import demonstrate
from adroit_learner_node.tasks import pickup
from adroit_msgs_py.layout import HAND_OBJECT

LAY = HAND_OBJECT


@pytest.fixture(scope="module")
def demo0():
    """The scripted operator's demonstration at the default heading (in-process)."""
    return demonstrate(0.0)


def end_state(z: float = 0.10, tilt: float = 0.0, yaw: float = 0.0, speed: float = 0.0, frames: int = 6):
    """(frames, 100) states with the tube center at height z, tilted about y and turned about z."""
    x = np.zeros((frames, LAY.dim))
    x[:, LAY.slice("obj_pos")] = [0.01, 0.11, z]
    from scipy.spatial.transform import Rotation

    x[:, LAY.slice("obj_rot")] = Rotation.from_euler("zy", [yaw, tilt]).as_rotvec()
    x[:, LAY.slice("obj_linvel")] = [speed, 0.0, 0.0]
    return x


def test_success_rule_accepts_and_rejects_hand_built_end_states():
    assert pickup.evaluate(end_state(), LAY).success
    resting = pickup.evaluate(end_state(z=0.025), LAY)
    assert not resting.success and not resting.lifted
    # Lifted by one end: the other end's axis point on the table (z = radius).
    tilt = math.asin((0.09 - 0.025) / 0.125)
    one_end = pickup.evaluate(end_state(z=0.09, tilt=tilt), LAY)
    assert not one_end.success and not one_end.lifted and min(one_end.end_heights_m) == pytest.approx(0.025)
    turned = pickup.evaluate(end_state(yaw=math.radians(35)), LAY)
    assert turned.lifted and not turned.aligned and not turned.success
    assert pickup.evaluate(end_state(yaw=math.radians(170)), LAY).success  # a tube has no front
    sliding = pickup.evaluate(end_state(speed=0.2), LAY)
    assert sliding.lifted and not sliding.stationary and not sliding.success
    figures = pickup.pickup_figures(LAY)(np.stack([end_state(), end_state(z=0.025)]))
    assert figures["success_rate"] == 0.5 and figures["lift_height_m"] == pytest.approx(0.0625)


def test_scripted_operator_lifts_the_tube_at_its_own_angle(demo0):
    for d in (demo0, demonstrate(math.radians(-15))):
        outcome = pickup.evaluate(d.x, LAY)
        assert outcome.success, outcome
        assert min(outcome.end_heights_m) > 0.07 and d.T == 120 and d.u.shape == (120, 40)  # rule: 0.06


@pytest.fixture(scope="module")
def rehearsal():
    """One in-process driver that plays strategies at headings (`practice.rehearse`)."""
    from adroit_learner_node.demo.practice.rehearse import Rehearsal

    return Rehearsal()


@pytest.mark.parametrize("entry", load_library(), ids=lambda e: f"{e.heading_deg:g}deg")
def test_each_library_strategy_picks_the_tube_up_at_its_heading_and_meets_its_floor(entry, rehearsal):
    """The operator's strategy library is honest: each entry's strategy, played at the heading it
    was practiced at (its demonstration through the in-process driver, no noise), lifts the tube
    square to x, and it is the strategy the operator chooses there; where the entry's floor is a
    rate over rollouts (under the teleop over its cell, with initial-state noise), at least that
    share of them succeed (a rollout whose physics diverged fails). Contact makes a rollout's outcome
    depend on the last digits of the arithmetic, which differ between machines: a floor leaves a
    rollout's margin below what the strategy achieved where it was found."""
    from adroit_learner_node.demo.operator import ScriptedOperator, strategy_for

    yaw = math.radians(entry.heading_deg)
    assert strategy_for(yaw) == entry.strategy
    outcome = pickup.evaluate(demonstrate(yaw, ScriptedOperator(yaw, strategy=entry.strategy)).x, LAY)
    assert outcome.success, (entry.heading_deg, outcome)
    if not entry.floor.is_demonstration:
        successes = rehearsal.successes(entry.strategy, entry.heading_deg, entry.floor)
        assert successes >= entry.floor.least(), (entry.heading_deg, successes, entry.floor)


def test_a_heading_gets_the_strategy_practiced_nearest_to_it_a_tube_having_no_front():
    """Between two practiced headings the nearer one's strategy is chosen; a tube has no front, so
    past the end of the range the nearest lies across it (89 deg is 2 deg from -89), and at the
    heading as far from both ends (+-90 deg, the same tube) the tie goes to the lower heading."""
    from adroit_learner_node.demo.operator import STRATEGIES, strategy_for
    from adroit_msgs_py.geometry import heading_distance_deg

    headings = [h for h, _ in STRATEGIES]
    by_heading = dict(STRATEGIES)

    def chosen(deg):
        return strategy_for(math.radians(deg))

    for a, b in list(zip(headings, headings[1:])) + [(headings[-1], headings[0] + 180.0)]:
        assert chosen(a + 0.4 * (b - a)) is by_heading[a], (a, b)
        assert chosen(a + 0.6 * (b - a)) is by_heading[b if b in by_heading else b - 180.0], (a, b)
    first, last = headings[0], headings[-1]
    nearest = min((first, last), key=lambda h: (heading_distance_deg(h, 90.0), h))
    assert chosen(90.0) is chosen(-90.0) is by_heading[nearest]
    assert heading_distance_deg(89.0, -89.0) == pytest.approx(2.0) and heading_distance_deg(-81.0, 9.0) == 90.0
    assert heading_distance_deg(45.0, 225.0) == 0.0 and heading_distance_deg(10.0, -20.0) == 30.0


def test_the_strategy_library_reads_back_what_it_writes_and_refuses_a_bad_entry_by_name(tmp_path):
    """The operator plays the package's library (demo/data/strategies.yaml); an entry lists the
    `Strategy` fields that differ from the defaults, at full precision, so a library written and
    read back is the same, bit for bit; `with_entry` adds an entry or replaces the one at its
    heading (a tube has no front); an unknown or missing field, a value that is not a finite
    number or a heading given twice is refused by a ValueError naming the entry and the field."""
    import copy
    import re

    import yaml
    from adroit_learner_node.demo.library import (
        LIBRARY_PATH,
        Floor,
        LibraryEntry,
        dump_library,
        load_library,
        parse_library,
        with_entry,
    )
    from adroit_learner_node.demo.operator import FRONT, STRATEGIES

    entries = load_library()
    assert load_library(LIBRARY_PATH) == entries and tuple((e.heading_deg, e.strategy) for e in entries) == STRATEGIES
    assert next(e for e in entries if e.heading_deg == 0.0).strategy == FRONT
    path = tmp_path / "library.yaml"
    path.write_text(dump_library(entries))
    again = load_library(path)
    assert again == entries
    for a, b in zip(again, entries):
        assert [v.hex() for v in a.strategy.__dict__.values()] == [v.hex() for v in b.strategy.__dict__.values()]
    added = with_entry(entries, LibraryEntry(30.0, FRONT, None, Floor()))
    assert len(added) == len(entries) + 1 and [e.heading_deg for e in added] == sorted(e.heading_deg for e in added)
    replaced = with_entry(entries, LibraryEntry(entries[0].heading_deg + 180.0, FRONT, "adroit practice", Floor(0.5)))
    assert len(replaced) == len(entries) and replaced[-1].strategy == FRONT and replaced[:-1] == entries[1:]

    data = yaml.safe_load(dump_library(entries[:2]))
    where = f"lib.yaml: entry 0 (heading_deg {entries[0].heading_deg})"

    def refused(change, message):
        bad = copy.deepcopy(data)
        change(bad["strategies"][0])
        with pytest.raises(ValueError, match=re.escape(message)):
            parse_library(bad, "lib.yaml")

    refused(lambda e: e.update(color="red"), f"{where}: unknown field 'color'")
    refused(lambda e: e.pop("floor"), f"{where}: missing field 'floor'")
    refused(lambda e: e["parameters"].update(elbow=0.1), f"{where}: unknown field 'parameters.elbow'")
    refused(lambda e: e["parameters"].update(lift=float("nan")), f"{where}: field 'parameters.lift' must be a finite")
    refused(lambda e: e["parameters"].update(lift="-0.6"), f"{where}: field 'parameters.lift' must be a finite")
    refused(lambda e: e["floor"].pop("seeds"), f"{where}: missing field 'floor.seeds'")
    refused(lambda e: e["floor"].update(rate=1.5), f"{where}: field 'floor.rate' must be in [0, 1]")
    refused(lambda e: e["floor"].update(noise=float("inf")), f"{where}: field 'floor.noise' must be a finite")
    refused(lambda e: e.update(heading_deg=entries[1].heading_deg + 180.0), "are the same heading")
    with pytest.raises(ValueError, match="expected a mapping with the one field 'strategies'"):
        parse_library([], "lib.yaml")


def test_replayed_demonstration_reproduces_it(demo0):
    from adroit_learner_node.demo.operator import pickup_settings
    from adroit_learner_node.demo.replay import replay_policy
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.sample_source import EpisodeRequest

    source = InProcessSampleSource(pickup_settings(0.0), LAY)
    sample = source.run(replay_policy(demo0), EpisodeRequest(noise_seed=0, noise_scale=0.0))
    np.testing.assert_array_equal(sample.states, demo0.x)


def test_short_learning_from_the_demonstration_lifts_the_tube_and_keeps_it(demo0, tmp_path):
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.run import LearningRun, RunSettings
    from adroit_learner_node.tasks import make_task

    task = make_task("pickup", "demo", demo=demo0)
    config = pickup.learner_config()
    # From the open-loop commands (the paper's initialization): the air spring of closed valves
    # holds the grasp, so the commands alone lift the tube, and learning keeps it up. Five samples
    # an iteration make one iteration noisy (one can drop the tube): the last two are averaged.
    run = LearningRun(task, InProcessSampleSource(task.sim, task.layout), RunSettings(5, 5, 0, tmp_path),
                      config, initial=pickup.demo_learner(config, task, demo0, init="commands"))
    rows = run.run()
    assert rows[0]["success_rate"] >= 0.6 and rows[-1]["success_rate"] >= 0.8, rows
    assert np.mean([r["lift_height_m"] for r in rows[-2:]]) > 0.08, rows
    assert (tmp_path / "policy.npz").exists() and (tmp_path / "learning_curve.png").exists()
    # From the teleop law (the default) the first samples already lift the tube, and learning keeps it.
    run = LearningRun(task, InProcessSampleSource(task.sim, task.layout), RunSettings(3, 5, 0, tmp_path / "t"),
                      config, initial=pickup.demo_learner(config, task, demo0))
    rows = run.run()
    assert rows[0]["success_rate"] >= 0.6 and rows[-1]["lift_height_m"] > 0.08


def test_init_commands_starts_from_the_demonstrations_commands_and_teleop_from_its_law(demo0, tmp_path):
    """`adroit learn pickup --demo F --init commands`: the first controller's mean is the
    demonstration's commands (the paper's initialization); `teleop`, the default, is its teleop law."""
    import rclpy
    from rclpy.parameter import Parameter

    from adroit_learner_node.cli import build_parser
    from adroit_learner_node.learn import learner_params
    from adroit_learner_node.learner_node import LearnerNode
    from adroit_learner_node.tasks import make_task

    task = make_task("pickup", "demo", demo=demo0)
    config = pickup.learner_config()
    firsts = {}
    for argv in (["--init", "commands"], []):
        args = build_parser("learn").parse_args(["learn", "pickup", "--demo", "demo.mcap", "--iterations", "10", *argv])
        params = learner_params(args, task, tmp_path, ["/adroit"])
        context = rclpy.Context()
        rclpy.init(context=context)
        try:  # the learner node reads the command line's choice as its parameter
            node = LearnerNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
            init = node.run_settings().demo_init
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        firsts[init] = pickup.demo_learner(config, task, demo0, init).policy()
    commands = np.asarray(demo0.u)[:task.horizon]
    assert np.max(np.abs(firsts["commands"].k - commands)) <= 1e-12 and not np.any(firsts["commands"].K)
    teleop = firsts["teleop"]
    assert np.any(teleop.K)  # feedback on the joints: not the open-loop commands
    mean_along_demo = np.einsum("tij,tj->ti", teleop.K, np.asarray(demo0.x)[:task.horizon]) + teleop.k
    assert np.max(np.abs(np.clip(mean_along_demo, -1, 1) - commands)) < 1e-6  # along the demonstration
    with pytest.raises(ValueError, match="--init: only a run from a demonstration"):
        from adroit_learner_node.learn import resolve_task
        resolve_task(build_parser("learn").parse_args(["learn", "pickup", "--init", "commands"]))
    with pytest.raises(ValueError, match="demo_init: expected one of teleop, commands"):
        from adroit_learner_node.run import RunSettings
        RunSettings(1, 1, 0, tmp_path, demo_init="replay")


def test_evaluation_is_deterministic_for_a_seed(demo0, tmp_path):
    from adroit_learner_node.demo.replay import replay_policy
    from adroit_policy_node.policy_files import save_policy

    from adroit_learner_node import evaluate

    path = save_policy(tmp_path / "replay.npz", replay_policy(demo0))
    trials = evaluate.make_trials(evaluate.random_angles(2, (-15.0, 15.0), seed=3), 2, seed=3)
    assert len({t.seed for t in trials}) == 4
    a = evaluate.run_trials(path, trials, None, 0.01, workers=2)
    b = evaluate.run_trials(path, trials, None, 0.01, workers=1)
    assert a == b
    summary = evaluate.summarize(a, path, "policy", "pickup_scratch", {})
    assert summary["trials"] == 4 and 0.0 <= summary["success_rate"] <= 1.0
    assert evaluate.parse_headings("-15:15:5") == [-15, -10, -5, 0, 5, 10, 15]


def test_a_drop_is_a_tube_lifted_and_then_below_the_lift_height():
    from adroit_msgs_py.layout import HAND_OBJECT as lay

    def trial(heights_m):
        states = np.zeros((len(heights_m), lay.dim))
        states[:, lay.slice("obj_pos")] = [[0.0, 0.0, z] for z in heights_m]  # lying along x
        return states

    high, low = pickup.SuccessRule().lift_height_m + 0.02, 0.015
    assert pickup.dropped(trial([low, high, high, low]), lay)
    assert not pickup.dropped(trial([low, high, high, high]), lay)  # still held
    assert not pickup.dropped(trial([low, low, low]), lay)  # never lifted
    figures = pickup.pickup_figures(lay)(np.stack([trial([low, high, low]), trial([low, high, high])]))
    assert figures["dropped"] == 1


def test_evaluate_task_pickup_writes_rollouts_of_the_replayed_demonstration(demo0, tmp_path):
    import json

    from adroit_learner_node.cli import main
    from adroit_learner_node.demo.replay import replay_policy
    from adroit_policy_node.policy_files import save_policy

    path = save_policy(tmp_path / "replay.npz", replay_policy(demo0))
    out = tmp_path / "eval"
    assert main(["evaluate", str(path), "--task", "pickup", "--headings", "0", "--trials", "2", "--init-noise", "0",
                 "--out", str(out), "--rollouts", "--workers", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    roll = np.load(out / "rollouts.npz")
    # Noise-free at its own heading the replay is the demonstration: it lifts the tube, twice.
    assert summary["success_rate"] == 1.0 and summary["drop_rate"] == 0.0 and summary["per_angle"][0]["trials"] == 2
    assert roll["success"].tolist() == [True, True] and (out / "success_map.png").exists()
    np.testing.assert_allclose(roll["actions"][0], np.clip(demo0.u, -1, 1), atol=1e-12)
    assert roll["touch"].shape == (2, len(demo0.u) + 1, 21) and roll["touch"].max() > 0


def test_scripted_recording_through_the_lockstep_graph_is_the_in_process_demonstration(domain_id, tmp_path, demo0):
    """`adroit demo record --operator scripted` (sim, teleop and operator processes, lockstep)
    records exactly `demonstrate(0)`: each frame is answered with the glove angles of its own
    step, the episode is draw 0 of the same seed (initial state and sensor noise), and the loader
    puts the j-th command on the j-th frame. Any frame answered with another frame's glove
    angles, or a command placed one frame off, would change u from there on."""
    from adroit_learner_node.demo.loader import load_demonstration
    from adroit_learner_node.demo.recording import load_recording
    from adroit_learner_node.demo.replay import load_demo
    from adroit_learner_node.demo.topics import TIMING_KEY

    out = tmp_path / "demo.mcap"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    done = subprocess.run([sys.executable, "-m", "adroit_learner_node.cli", "demo", "record", "--operator",
                           "scripted", "--heading", "0", "--out", str(out)], env=env, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "picked the tube up" in done.stdout
    demo = load_demo(out)
    assert demo.T == demo0.T and demo.heading == 0.0 and demo.metadata["adroit/operator"] == "scripted"
    assert demo.metadata[TIMING_KEY] == "lockstep"
    np.testing.assert_array_equal(demo.u, demo0.u)
    np.testing.assert_array_equal(demo.glove, demo0.glove)
    np.testing.assert_array_equal(demo.x, demo0.x)
    # The grid is the recorded frames themselves: 20 Hz from the reset's frame 0.
    from adroit_msgs_py import sensors

    resampled = load_demonstration(out)
    frames = [sensors.JOINTS.from_msg(m) for m in load_recording(out).topics["/adroit/joint_states"].messages]
    assert resampled.t_ns[0] == frames[0].stamp_ns
    assert [f.stamp_ns for f in frames[:len(resampled.t_ns)]] == list(resampled.t_ns)
    assert np.all(np.diff(resampled.t_ns) == 50_000_000)


def practice_cli(*argv: str) -> int:
    """``adroit practice ARGV`` (the exit status; an error is printed to stderr)."""
    from adroit_learner_node.cli import main

    return main(["practice", *argv])


def test_practice_plays_a_strategy_as_the_demonstration_does_and_keeps_the_better_one():
    from adroit_learner_node.demo.operator import FRONT, ScriptedOperator
    from adroit_learner_node.demo.practice import rehearse, search

    rehearsal = rehearse.Rehearsal()
    for heading in (0.0, -30.0):
        yaw = math.radians(heading)
        outcome, _ = rehearsal.play(FRONT, heading)
        assert outcome == pickup.evaluate(demonstrate(yaw, ScriptedOperator(yaw, strategy=FRONT)).x, LAY)
    assert rehearse.rollout_score(rehearsal.play(FRONT, 0.0)) > 5.0 > rehearse.rollout_score(None)
    lines = []
    strategy, score = search.practice_heading(0.0, budget=3, report=lines.append)
    assert score >= rehearse.rollout_score(rehearsal.play(FRONT, 0.0)) and lines[0].startswith("start")
    assert all(lo <= getattr(strategy, k) <= hi for k, (lo, hi) in search.BOUNDS.items())


def test_practice_cell_measures_a_strategy_at_a_study_condition_and_refuses_any_other_heading(tmp_path, capsys):
    import json
    import re

    assert practice_cli("--heading", "80", "--cell", str(tmp_path / "no")) == 2
    assert re.search(r"adroit practice: --heading 80: .*-81, -63, .* 81 deg", capsys.readouterr().err)
    assert not (tmp_path / "no").exists()
    assert practice_cli("--heading", "-9", "--cell", str(tmp_path / "cell"), "--trials", "3") == 0
    record = json.loads((tmp_path / "cell" / "cell.json").read_text())
    start = record["groups"]["fig12c_start"]
    assert record["condition"] == 4 and record["strategy"] is None and start["trials"] == 3
    assert sum(b for _, b in start["by_part"]) == 3 and sum(a for a, _ in start["by_part"]) == round(3 * start["success"])
    assert "condition c04 at -9 deg (cell -18 to 0 deg, study seed 0)" in capsys.readouterr().out
    assert practice_cli("--heading", "-9", "--cell", str(tmp_path / "cell"), "--trials", "3") == 2
    assert "already holds a measurement" in capsys.readouterr().err


def test_coordinate_search_climbs_a_known_separable_score_one_parameter_at_a_time():
    """On score = -sum_k ((x_k - x*_k) / STEP_k)^2 over three parameters, with x* one and a half
    steps above the start in each, one pass with steps +-1, +-0.5 moves each parameter by one
    step toward x* (the best of its candidates) and a second pass by half a step more, reaching
    x*; the other parameters never move; a tie keeps the current strategy; unknown names are
    refused."""
    import dataclasses

    from adroit_learner_node.demo.operator import FRONT
    from adroit_learner_node.demo.practice import search

    names = ("lift", "curl_mcp", "turn2")
    target = {k: getattr(FRONT, k) + 1.5 * search.STEP[k] for k in names}

    def score(s):
        return -sum(((getattr(s, k) - target[k]) / search.STEP[k]) ** 2 for k in names)

    lines, kept = [], []
    one, one_score = search.coordinate_search(score, FRONT, names, passes=1, report=lines.append,
                                                keep=lambda s, v: kept.append(v))
    for k in names:
        assert getattr(one, k) == pytest.approx(getattr(FRONT, k) + search.STEP[k])
    assert one_score == pytest.approx(-3 * 0.25) and kept == sorted(kept) and len(kept) == 3
    assert lines[0].startswith("start") and len(lines) == 1 + 2 * len(names)
    two, two_score = search.coordinate_search(score, FRONT, names, passes=2, report=lambda _: None)
    assert two_score == pytest.approx(0.0)
    untouched = set(search.STEP) - set(names)
    assert all(getattr(two, k) == getattr(FRONT, k) for k in untouched)
    flat, flat_score = search.coordinate_search(lambda s: 1.0, FRONT, names, report=lambda _: None)
    assert flat == FRONT and flat_score == 1.0
    with pytest.raises(ValueError, match="params"):
        search.coordinate_search(score, FRONT, ("no_such",))
    assert dataclasses.asdict(two).keys() == dataclasses.asdict(FRONT).keys()


def test_coordinate_search_keeps_a_move_only_if_the_confirming_score_agrees():
    """With `confirm`, a move that wins on the search's score but not on the confirming one (a
    decoy: `lift` is rewarded by the score alone, as a candidate that was lucky on its trials) is
    refused and the search goes on from the current strategy, while a move both scores reward
    (`curl_mcp`) is kept; every confirmation is reported, and the confirming score is computed
    only for the start and for winning candidates."""
    from adroit_learner_node.demo.operator import FRONT
    from adroit_learner_node.demo.practice import search

    names = ("lift", "curl_mcp")
    target = FRONT.curl_mcp + search.STEP["curl_mcp"]

    def genuine(s):
        return -((s.curl_mcp - target) / search.STEP["curl_mcp"]) ** 2

    def score(s):
        return genuine(s) + 5.0 * (s.lift - FRONT.lift) / search.STEP["lift"]

    confirmed, lines = [], []

    def confirm(s):
        confirmed.append(s)
        return genuine(s) - abs(s.lift - FRONT.lift)

    best, value = search.coordinate_search(score, FRONT, names, report=lines.append, confirm=confirm)
    assert best.lift == FRONT.lift and best.curl_mcp == pytest.approx(target) and value == pytest.approx(0.0)
    assert len(confirmed) == 3 and confirmed[0] == FRONT
    assert any(line.startswith("pass 1: lift") and line.endswith("refused") for line in lines)
    assert any(line.startswith("pass 1: curl_mcp") and line.endswith("kept") for line in lines)
    unconfirmed, _ = search.coordinate_search(score, FRONT, names, report=lambda _: None)
    assert unconfirmed.lift > FRONT.lift  # without the confirmation the decoy is taken


def test_coordinate_search_does_not_score_a_candidate_that_plays_as_the_current_strategy():
    """A phase's timing does nothing while its amount is 0: from `FRONT` (no roll, no turn) the
    candidates moving `roll_start_s`, `roll_s` or `turn_s` give the operator the same glove angles at
    every frame (`plays_alike`), so they are not scored and the report says so, while `roll`'s
    are; once the roll is there its timing's candidates are scored. Without the check
    (`alike=None`) every candidate is scored, as before it."""
    import dataclasses

    from adroit_learner_node.demo.operator import FRONT
    from adroit_learner_node.demo.practice import search

    rolled = dataclasses.replace(FRONT, roll=-0.3)
    assert search.plays_alike(FRONT, dataclasses.replace(FRONT, roll_start_s=4.0, roll_s=0.8, turn_s=0.5))
    assert not search.plays_alike(rolled, dataclasses.replace(rolled, roll_start_s=4.0))
    assert not search.plays_alike(FRONT, rolled)
    names = ("roll", "roll_start_s", "roll_s", "turn_s")
    for start, expected in ((FRONT, {"roll": 4}), (rolled, {"roll": 4, "roll_start_s": 4, "roll_s": 4})):
        scored, lines = [], []

        def score(s):
            scored.append(next((k for k in names if getattr(s, k) != getattr(start, k)), None))
            return 0.0

        best, _ = search.coordinate_search(score, start, names, report=lines.append, start_score=0.0)
        assert best == start
        assert {k: scored.count(k) for k in set(scored)} == expected
        assert sum("4 playing as the current strategy, not scored" in line for line in lines) == 4 - len(expected)
    everything = []
    search.coordinate_search(lambda s: everything.append(s) or 0.0, FRONT, names, report=lambda _: None,
                               start_score=0.0, alike=None)
    assert len(everything) == 4 * len(names)


def test_practice_cell_method_scores_candidates_by_the_cell_measure_and_writes_the_best(tmp_path, capsys):
    """``--method cell`` scores each candidate by `measure_cell` (two trials of study seed 3 here, one
    parameter, one step) and confirms a winner on study seed 4's: the start's scores are the cell
    measures of the library's strategy at the heading, and ``--out`` holds the library entry of a
    strategy scoring at least as much, with the command that found it; a heading off the study's
    conditions, an unknown parameter, a bad ``--trials`` and a confirming seed equal to the
    search's are refused by name."""
    import re

    from adroit_learner_node.demo.library import load_library
    from adroit_learner_node.demo.operator import STRATEGIES
    from adroit_learner_node.demo.practice import cell

    out = tmp_path / "library.yaml"
    assert practice_cli("--heading", "-9", "--method", "cell", "--params", "lift", "--steps", "0.5",
                        "--trials", "2", "--out", str(out)) == 0
    printed = capsys.readouterr().out
    practiced = dict(STRATEGIES)[-9.0]
    start = cell.cell_scorer(-9.0, 3, 2)(practiced)
    confirming = cell.cell_scorer(-9.0, 4, 2)(practiced)
    assert f"start: score {start:.3f}" in printed and "pass 1, lift from" in printed
    assert f"start: confirming score {confirming:.3f}" in printed
    assert "% of the cell's 2 trials (study seed 3)" in printed
    (entry,) = load_library(out)
    assert entry.heading_deg == -9.0 and entry.floor.is_demonstration
    # The command that found it, without where it was written (a path of this machine).
    assert entry.command == "adroit practice --heading -9 --method cell --params lift --steps 0.5 --trials 2"
    if entry.strategy != practiced:  # a candidate beat the start
        assert cell.cell_scorer(-9.0, 3, 2)(entry.strategy) > start
    for argv, message in ((["--heading", "80", "--method", "cell", "--trials", "2"],
                           r"--heading 80: .*-81, -63, .* 81 deg"),
                          (["--heading", "-9", "--method", "cell", "--params", "elbow", "--trials", "2"],
                           "--params: unknown"),
                          (["--heading", "-9", "--method", "cell", "--trials", "0"], "--method cell: .*trials"),
                          (["--heading", "-9", "--method", "cell", "--confirm-seed", "3", "--trials", "2"],
                           "--confirm-seed 3: must differ")):
        assert practice_cli(*argv) == 2
        assert re.search(message, capsys.readouterr().err), argv


def test_cma_search_finds_the_optimum_of_a_known_quadratic_within_the_bounds():
    """CMA-ES in `STEP` units: on score = -|z - z*|^2 with z* an interior strategy it gets within
    0.05 STEP of z* from `FRONT`; the coordinates round-trip for in-bounds strategies; a repaired
    point stays within `BOUNDS`."""
    import dataclasses

    from adroit_learner_node.demo.operator import FRONT, STRATEGIES
    from adroit_learner_node.demo.practice import search

    for _, s in STRATEGIES:
        np.testing.assert_allclose(dataclasses.astuple(search.from_vector(search.to_vector(s))),
                                   dataclasses.astuple(s), rtol=1e-12, atol=1e-15)
    target = dict(STRATEGIES)[-45.0]
    z_star = search.to_vector(target)
    lines = []
    best, score = search.cma_search(lambda s: -float(np.sum((search.to_vector(s) - z_star) ** 2)), FRONT,
                                      generations=150, popsize=12, sigma=1.0, seed=3, report=lines.append)
    assert np.max(np.abs(search.to_vector(best) - z_star)) < 0.05 and score > -0.01
    assert lines[0].startswith("start") and len(lines) == 151
    far = search.from_vector(np.full(len(search.STEP), 100.0))
    assert all(lo - 1e-12 <= getattr(far, k) <= hi + 1e-12 for k, (lo, hi) in search.BOUNDS.items())


def test_practice_writes_its_strategy_and_a_later_search_starts_from_it(tmp_path, capsys):
    """``--out`` writes the best strategy as a library entry (its parameters, the command and the
    floor: here its demonstration), ``--start`` reads a library's entry back (a CMA search of one
    generation keeps its start when no candidate beats it), an entry written into a library
    replaces only the one at its heading, and a bad file is refused by name."""
    import re

    from adroit_learner_node.demo.library import (
        LIBRARY_PATH,
        Floor,
        LibraryEntry,
        dump_library,
        load_library,
    )
    from adroit_learner_node.demo.operator import FRONT, STRATEGIES
    from adroit_learner_node.demo.practice import cli, rehearse, search

    first = tmp_path / "first.yaml"
    first.write_text(dump_library([LibraryEntry(0.0, FRONT, None, Floor())]))
    assert cli.load_start(first, 30.0) == FRONT  # a library of one entry: that one
    out = tmp_path / "best.yaml"
    assert practice_cli("--heading", "0", "--method", "cma", "--budget", "1", "--popsize", "2",
                        "--start", str(first), "--out", str(out), "--seed", "1") == 0
    (entry,) = load_library(out)
    rehearsal = rehearse.Rehearsal()
    assert entry.heading_deg == 0.0 and entry.command.startswith(
        "adroit practice --heading 0 --method cma --budget 1 --seed 1 --popsize 2 --start ")
    assert rehearsal.score(entry.strategy, 0.0) >= rehearse.rollout_score(rehearsal.play(FRONT, 0.0))
    assert entry.floor == Floor(float(rehearsal.play(entry.strategy, 0.0)[0].success))
    assert f"{out}: the entry at 0 deg" in capsys.readouterr().out

    library = tmp_path / "library.yaml"
    library.write_text(LIBRARY_PATH.read_text())
    assert practice_cli("--heading", "-45", "--budget", "0", "--start", str(library), "--out", str(library),
                        "--floor", "0.5", "--note", "kept as it was") == 0
    before, after = load_library(LIBRARY_PATH), load_library(library)
    changed = [(a, b) for a, b in zip(before, after) if a != b]
    assert len(after) == len(before) and [b.heading_deg for _, b in changed] == [-45.0]
    (_, written), = changed
    assert written.strategy == dict(STRATEGIES)[-45.0] and written.floor == Floor(0.5)
    assert written.note == "kept as it was"
    assert written.command.startswith("adroit practice --heading -45 --budget 0 --start ")

    bad = tmp_path / "bad.yaml"
    bad.write_text(first.read_text().replace("rate: 1.0", "rate: .nan"))
    assert practice_cli("--heading", "0", "--start", str(bad)) == 2
    assert re.search(r"--start .*bad.yaml: not a strategy library .*floor.rate' must be a finite number",
                     capsys.readouterr().err)
    assert practice_cli("--heading", "30", "--start", str(LIBRARY_PATH)) == 2
    assert "no entry at 30 deg" in capsys.readouterr().err
    assert practice_cli("--heading", "0", "--out", str(bad)) == 2 and "floor.rate" in capsys.readouterr().err
    with pytest.raises(ValueError, match="method"):
        search.practice_heading(0.0, budget=1, method="anneal")


def test_the_held_score_counts_alignment_only_for_a_tube_held_up():
    """A tube swept square to x and left on the table scores as one not turned with ``held``;
    a lifted one scores the same either way."""
    import dataclasses

    from adroit_learner_node.demo.practice import rehearse

    lifted = pickup.PickupOutcome(True, (0.09, 0.1), 0.095, 5.0, 0.0, 0.0, True, True, True)
    dropped = dataclasses.replace(lifted, success=False, end_heights_m=(0.025, 0.026), lifted=False)
    unturned = dataclasses.replace(dropped, align_deg=90.0)
    assert rehearse.rollout_score((lifted, 0.1), held=True) == rehearse.rollout_score((lifted, 0.1))
    assert rehearse.rollout_score((dropped, 0.09)) > rehearse.rollout_score((unturned, 0.09)) + 4
    assert rehearse.rollout_score((dropped, 0.09), held=True) == pytest.approx(
        rehearse.rollout_score((unturned, 0.09), held=True), abs=0.15)


def test_the_teleop_controller_reproduces_the_demonstration_and_keeps_its_feedback(demo0):
    """K x_t + k_t is the teleop command at every demonstrated state (so at the demonstration it
    is the paper's initialization), and it reacts to a state away from it."""
    from adroit_sim_node.joint_servo import JointServo
    from adroit_sim_node.model import tendon_jacobian

    T = demo0.T
    ctrl = pickup.teleop_controller(demo0.glove[:T], LAY, 1e-5)
    mean = np.einsum("tij,tj->ti", ctrl.K, demo0.x[:T]) + ctrl.k
    np.testing.assert_allclose(np.clip(mean, -1, 1), demo0.u, atol=1e-12)
    mapping = JointServo(tendon_jacobian())
    moved = demo0.x[40].copy()
    moved[LAY.slice("q")] += 0.05
    q, qdot = moved[LAY.slice("q")], moved[LAY.slice("qdot")]
    np.testing.assert_allclose(np.clip(ctrl.K[40] @ moved + ctrl.k[40], -1, 1),
                               mapping.command(q, demo0.glove[40], qdot), atol=1e-12)
    assert not np.allclose(ctrl.K[40] @ moved + ctrl.k[40], demo0.u[40])
    np.testing.assert_allclose(ctrl.cov[0], 1e-5 * np.eye(40))
    with pytest.raises(ValueError, match="glove"):
        pickup.teleop_controller(np.full((T, 24), np.nan), LAY, 1e-5)


def test_a_turn_moves_the_wrist_after_the_grasp_and_practice_keeps_it_within_the_joint():
    """`Strategy.turn` adds a WRJ1 change over [turn_start_s, turn_start_s + turn_s] and nothing
    else, `lf_cup` moves LFJ4 alone with the thumb; mutations and turned starts keep the
    wrist's final target within WRJ1's limits."""
    import dataclasses

    from adroit_learner_node.demo.operator import FRONT, STRATEGIES, ScriptedOperator
    from adroit_learner_node.demo.practice import search
    from adroit_msgs_py.layout import JOINT_LIMITS, JOINT_NAMES

    wr = JOINT_NAMES.index("WRJ1")
    base = dataclasses.replace(FRONT, wrist_dev=-0.5)
    turned = dataclasses.replace(base, turn=0.6, turn_start_s=3.0, turn_s=1.0)
    a, b = ScriptedOperator(0.0, strategy=base), ScriptedOperator(0.0, strategy=turned)
    for t, expected in ((0.5, -0.25), (2.9, -0.5), (3.5, -0.2), (4.0, 0.1), (5.5, 0.1)):
        assert b.glove(t)[wr] == pytest.approx(expected)
        other = np.delete(np.arange(24), wr)
        assert np.array_equal(a.glove(t)[other], b.glove(t)[other])
    lf = JOINT_NAMES.index("LFJ4")
    cupped = ScriptedOperator(0.0, strategy=dataclasses.replace(base, lf_cup=0.6))
    assert cupped.glove(base.thumb_s / 2)[lf] == pytest.approx(0.3) and cupped.glove(5.0)[lf] == pytest.approx(0.6)
    assert np.array_equal(np.delete(cupped.glove(2.0), lf), np.delete(a.glove(2.0), lf)) and a.glove(5.0)[lf] == 0
    lo, hi = JOINT_LIMITS["WRJ1"]
    starts = search.turned_starts([s for _, s in STRATEGIES], 0.69)
    assert all(s.wrist_dev == lo and lo <= s.wrist_dev + s.turn <= hi and s.turn > 0.6 for s in starts)
    rng = np.random.default_rng(0)
    for s in starts + search.turned_starts([FRONT], -0.69):
        for _ in range(20):
            m = search.mutate(s, rng, 2.0)
            assert lo - 1e-12 <= m.wrist_dev + m.turn <= hi + 1e-12
            assert m.turn_start_s + m.turn_s <= 5.0 + 1e-12 and m.turn_s >= search.BOUNDS["turn_s"][0]


def test_a_regrasp_reopens_and_closes_the_fingers_and_is_none_by_default():
    """`Strategy.regrasp_*`/`close_*`: the fingers go from the first curl to the reopened angles
    and then to the closed ones, the thumb to its second targets, `turn2` adds to WRJ1, and
    nothing else moves; by default there is none (the regrasp and the closing start at the
    demonstration's end, the second turn is 0), so a library entry that does not list them has
    none; practice keeps the second closing after the reopening."""
    import dataclasses

    from adroit_learner_node.demo.operator import (
        DEMO_DURATION_S,
        FRONT,
        ScriptedOperator,
    )
    from adroit_learner_node.demo.practice import search
    from adroit_msgs_py.layout import JOINT_NAMES

    assert FRONT.regrasp_start_s == FRONT.close_start_s == DEMO_DURATION_S and FRONT.turn2 == 0.0
    regrasp = dataclasses.replace(FRONT, regrasp_start_s=3.0, regrasp_s=0.5, open_mcp=0.2, open_pip=0.4,
                                  thumb2_opp=0.3, thumb2_flex=0.6, close_start_s=4.0, close_s=0.5,
                                  close_mcp=1.5, close_pip=1.1, turn2=-0.2, turn2_start_s=4.0, turn2_s=1.0)
    a, b = ScriptedOperator(0.0, strategy=FRONT), ScriptedOperator(0.0, strategy=regrasp)
    j = {name: JOINT_NAMES.index(name) for name in ("FFJ2", "LFJ1", "THJ4", "THJ3", "WRJ1")}
    assert np.array_equal(a.glove(2.9), b.glove(2.9))
    expected = {3.25: {"FFJ2": (1.2 + 0.2) / 2, "LFJ1": (1.2 + 0.4) / 2, "THJ4": 0.65, "THJ3": 0.9},
                3.75: {"FFJ2": 0.2, "LFJ1": 0.4, "THJ4": 0.3, "THJ3": 0.6, "WRJ1": 0.0},
                4.25: {"FFJ2": (0.2 + 1.5) / 2, "LFJ1": (0.4 + 1.1) / 2, "WRJ1": -0.05},
                5.5: {"FFJ2": 1.5, "LFJ1": 1.1, "THJ4": 0.3, "THJ3": 0.6, "WRJ1": -0.2}}
    moved = [j[n] for n in ("FFJ2", "LFJ1", "THJ4", "THJ3", "WRJ1")]
    for t, angles in expected.items():
        for name, value in angles.items():
            assert b.glove(t)[j[name]] == pytest.approx(value), (t, name)
        still = [k for k in range(24) if k not in moved
                 and not (JOINT_NAMES[k][:2] in ("FF", "MF", "RF", "LF") and JOINT_NAMES[k][2:] in ("J2", "J1", "J0"))]
        assert np.array_equal(a.glove(t)[still], b.glove(t)[still])
    early = search.repaired({**dataclasses.asdict(regrasp), "close_start_s": 2.0})
    assert early.close_start_s == pytest.approx(3.5)
    late = search.repaired({**dataclasses.asdict(regrasp), "regrasp_start_s": 5.9})
    assert late.close_start_s == DEMO_DURATION_S


def test_a_finger_gait_curls_the_fingers_one_after_another_and_is_none_by_default():
    """`Strategy.gait_tilt` changes each finger's curl and closing targets by its `GAIT_RANK`
    (index -1 ... little +1) and `gait_stagger_s` their starts, and nothing else moves; by default
    there is none (all four fingers together)."""
    import dataclasses

    from adroit_learner_node.demo.operator import FRONT, GAIT_RANK, ScriptedOperator
    from adroit_learner_node.demo.practice import search
    from adroit_msgs_py.layout import JOINT_NAMES

    assert FRONT.gait_tilt == FRONT.gait_stagger_s == 0.0
    gait = dataclasses.replace(FRONT, gait_tilt=0.3, gait_stagger_s=0.6, regrasp_start_s=3.0, regrasp_s=0.5,
                               close_start_s=4.0, close_s=0.5, close_mcp=1.0, close_pip=0.8)
    plain = dataclasses.replace(gait, gait_tilt=0.0, gait_stagger_s=0.0)
    a, b = ScriptedOperator(0.0, strategy=plain), ScriptedOperator(0.0, strategy=gait)
    assert GAIT_RANK["FF"] == -1.0 and GAIT_RANK["LF"] == 1.0
    # FRONT curls from 1 s over 1.5 s to 1.2: the index finger from 0.4 s to 0.9, the middle from
    # 0.8 s to 1.1, the ring from 1.2 s to 1.3, the little finger from 1.6 s to 1.5; the closing
    # (from 4 s over 0.5 s to 1.0 / 0.8) likewise, the index finger's from 3.4 s
    expected = {1.0: {"FFJ2": 0.9 * 0.6 / 1.5, "LFJ2": 0.0, "MFJ1": 1.1 * 0.2 / 1.5},
                2.5: {"FFJ2": 0.9, "FFJ1": 0.9, "LFJ2": 1.5 * 0.9 / 1.5, "RFJ2": 1.3 * 1.3 / 1.5},
                3.95: {"FFJ2": 0.7, "LFJ1": 0.3},
                4.2: {"FFJ2": 0.7, "MFJ2": 0.3 * 0.2 + 0.9 * 0.8, "LFJ2": 0.3},
                5.5: {"FFJ2": 0.7, "LFJ2": 1.3, "FFJ1": 0.5, "LFJ1": 1.1}}
    for t, angles in expected.items():
        for name, value in angles.items():
            assert b.glove(t)[JOINT_NAMES.index(name)] == pytest.approx(value), (t, name)
    fingers = [k for k, n in enumerate(JOINT_NAMES)
               if n[:2] in ("FF", "MF", "RF", "LF") and n[2:] in ("J2", "J1", "J0")]
    for t in np.arange(0.0, 6.0, 0.25):
        assert np.array_equal(np.delete(a.glove(t), fingers), np.delete(b.glove(t), fingers))
    assert not np.array_equal(a.glove(1.0), b.glove(1.0))
    rng = np.random.default_rng(0)
    for _ in range(50):
        m = search.mutate(gait, rng, 4.0)
        assert all(lo <= getattr(m, k) <= hi for k in ("gait_tilt", "gait_stagger_s")
                   for lo, hi in [search.BOUNDS[k]])


def test_a_roll_turns_the_fingers_targets_against_each_other_after_the_grasp_and_is_none_by_default():
    """`Strategy.roll` adds `roll` times each finger's `GAIT_RANK` to its J2 and J1 targets, ramped
    from `roll_start_s` over `roll_s`, and moves nothing else; it is 0 by default; the search keeps
    the roll's end within `ROLL_END_S`."""
    import dataclasses

    from adroit_learner_node.demo.operator import FRONT, GAIT_RANK, ScriptedOperator
    from adroit_learner_node.demo.practice import search
    from adroit_msgs_py.layout import JOINT_NAMES

    assert FRONT.roll == 0.0
    # a curl of 0.9 keeps every rolled target within the joints' limits (no clipping)
    plain = dataclasses.replace(FRONT, curl_mcp=0.9, curl_pip=0.9)
    rolled = dataclasses.replace(plain, roll=-0.4, roll_start_s=4.5, roll_s=0.5)
    a, b = ScriptedOperator(0.0, strategy=plain), ScriptedOperator(0.0, strategy=rolled)
    driven = [k for k, n in enumerate(JOINT_NAMES) if n[:2] in ("FF", "MF", "RF", "LF") and n[2:] in ("J2", "J1")]
    coupled = [k for k, n in enumerate(JOINT_NAMES) if n[:2] in ("FF", "MF", "RF", "LF") and n[2:] == "J0"]
    for t, ramp in ((0.0, 0.0), (4.5, 0.0), (4.75, 0.5), (5.0, 1.0), (6.0, 1.0)):
        moved = b.glove(t) - a.glove(t)
        assert np.array_equal(np.delete(moved, driven + coupled), np.zeros(len(moved) - len(driven + coupled))), t
        for k in driven:
            assert moved[k] == pytest.approx(-0.4 * GAIT_RANK[JOINT_NAMES[k][:2]] * ramp), (t, JOINT_NAMES[k])
    # index finger curls further, little finger opens, for a negative roll
    assert b.glove(5.0)[JOINT_NAMES.index("FFJ2")] > a.glove(5.0)[JOINT_NAMES.index("FFJ2")]
    assert b.glove(5.0)[JOINT_NAMES.index("LFJ2")] < a.glove(5.0)[JOINT_NAMES.index("LFJ2")]
    late = search.repaired({**dataclasses.asdict(rolled), "roll_start_s": 5.5, "roll_s": 1.0})
    assert late.roll_start_s + late.roll_s == pytest.approx(search.ROLL_END_S)
    rng = np.random.default_rng(1)
    for _ in range(50):
        m = search.mutate(rolled, rng, 4.0)
        assert search.BOUNDS["roll"][0] <= m.roll <= search.BOUNDS["roll"][1]
        assert m.roll_start_s + m.roll_s <= search.ROLL_END_S + 1e-9


def test_a_stopped_search_keeps_its_best_so_far(tmp_path):
    """``--out`` is written at every new best: a search called back with each improvement leaves
    the last one on disk, whole, and the library entry ``--out`` holds is the search's best."""
    from adroit_learner_node.demo.library import (
        Floor,
        LibraryEntry,
        dump_library,
        load_library,
    )
    from adroit_learner_node.demo.operator import FRONT, STRATEGIES
    from adroit_learner_node.demo.practice import rehearse, search

    seen = []
    target = search.to_vector(dict(STRATEGIES)[-45.0])
    best, score = search.cma_search(lambda s: -float(np.sum((search.to_vector(s) - target) ** 2)), FRONT,
                                    generations=20, popsize=8, sigma=1.0, seed=1, report=lambda _: None,
                                    keep=lambda s, v: seen.append((s, v)))
    assert len(seen) >= 2 and seen[-1] == (best, score)
    assert all(b > a for (_, a), (_, b) in zip(seen, seen[1:]))
    start, out = tmp_path / "start.yaml", tmp_path / "best.yaml"
    start.write_text(dump_library([LibraryEntry(0.0, FRONT, None, Floor())]))
    assert practice_cli("--heading", "0", "--budget", "2", "--start", str(start), "--out", str(out),
                        "--seed", "4") == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["best.yaml", "start.yaml"]  # no temporary file left
    (entry,) = load_library(out)
    rehearsal = rehearse.Rehearsal()
    assert rehearsal.score(entry.strategy, 0.0) >= rehearsal.score(FRONT, 0.0)


def test_a_cell_measure_refuses_trial_indices_outside_the_cell(tmp_path):
    from adroit_learner_node.demo.operator import FRONT
    from adroit_learner_node.generalize import study as st

    with pytest.raises(ValueError, match="only: trial indices must be in 0..99"):
        st.measure_cell(st.StudySettings(out=tmp_path / "bad", seed=0, trials=100, workers=1), 7, FRONT,
                        only=[3, 100])


@pytest.mark.parametrize("angle", ["400", "-181", "nan"])
def test_a_scripted_recording_at_an_impossible_heading_is_refused_before_any_node_starts(tmp_path, capsys, angle):
    from adroit_learner_node.cli import main

    out = tmp_path / "demo.mcap"
    assert main(["demo", "record", "--operator", "scripted", "--heading", angle, "--out", str(out)]) == 2
    assert f"--heading: expected a tube heading in [-180, 180] deg, got {float(angle)}" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "demo_logs").exists()
