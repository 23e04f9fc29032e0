"""The tube pickup: scripted operator, success rule, learning from a demonstration, evaluation, recording."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_learner_node import pickup
from adroit_learner_node.demo.operator import demonstrate

LAY = HAND_OBJECT


@pytest.fixture(scope="module")
def demo0():
    """The scripted operator's demonstration at the default heading (in-process)."""
    return demonstrate(0.0)


def end_state(z: float = 0.10, tilt: float = 0.0, yaw: float = 0.0, speed: float = 0.0, frames: int = 6):
    """(frames, 100) states with the tube centre at height z, tilted about y and turned about z."""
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


def test_every_strategy_lifts_the_tube_at_the_heading_it_was_practised_at():
    """The operator's table is honest: each entry succeeds where it says it was found (the one
    at +81°, searched at +85° with offsets of ±4°, succeeds from 72° to 84° noise-free; its cell
    is tested below), and a heading gets the strategy practised nearest to it."""
    from adroit_learner_node.demo.operator import STRATEGIES, ScriptedOperator, heading_distance_deg, strategy_for

    assert len(STRATEGIES) >= 8 and min(h for h, _ in STRATEGIES) <= -60
    for heading, strategy in STRATEGIES:
        assert strategy_for(math.radians(heading)) is strategy
        yaw = math.radians(heading)
        outcome = pickup.evaluate(demonstrate(yaw, ScriptedOperator(yaw, strategy=strategy)).x, LAY)
        assert outcome.success, (heading, outcome)
    by_heading = dict(STRATEGIES)
    for heading in (75.0, 84.0):
        yaw = math.radians(heading)
        assert pickup.evaluate(demonstrate(yaw, ScriptedOperator(yaw, strategy=by_heading[81.0])).x, LAY).success
    assert strategy_for(math.radians(-50.0)) is by_heading[-45.0]
    assert strategy_for(math.radians(6.0)) is by_heading[9.0]
    # A tube has no front: near +-90 deg the nearest strategy may lie across the end of the range.
    for heading in (80.0, 89.0, -89.0):
        nearest = min(by_heading, key=lambda h: (heading_distance_deg(h, heading), h))
        assert strategy_for(math.radians(heading)) is by_heading[nearest]
    assert strategy_for(math.radians(89.0)) is by_heading[81.0]
    # 90 deg is 9 deg from both 81 and -81: a tie goes to the lower heading
    assert strategy_for(math.radians(-89.0)) is strategy_for(math.radians(90.0)) is by_heading[-81.0]
    assert pickup.evaluate(demonstrate(math.radians(90.0)).x, LAY).success  # the -81 deg strategy, at -90 deg
    assert heading_distance_deg(89.0, -89.0) == pytest.approx(2.0) and heading_distance_deg(-81.0, 9.0) == 90.0
    assert heading_distance_deg(45.0, 225.0) == 0.0 and heading_distance_deg(10.0, -20.0) == 30.0


def test_replayed_demonstration_reproduces_it(demo0):
    from adroit_learner_node.demo.operator import pickup_sim_params
    from adroit_learner_node.demo.replay import replay_policy
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.sample_source import EpisodeRequest

    source = InProcessSampleSource(pickup_sim_params(0.0), LAY)
    sample = source.run(replay_policy(demo0), EpisodeRequest(noise_seed=0, noise_scale=0.0))
    np.testing.assert_array_equal(sample.states, demo0.x)


def test_short_learning_from_the_demonstration_raises_the_lift(demo0, tmp_path):
    from adroit_learner_node.inprocess import InProcessSampleSource
    from adroit_learner_node.run import LearningRun, RunSettings
    from adroit_learner_node.tasks import make_task

    task = make_task("pickup", "demo", demo=demo0)
    config = pickup.learner_config()
    # From the open-loop commands (the paper's initialisation) the noisy samples start low and rise.
    # Five samples an iteration make one iteration's mean lift noisy (it can fall for an iteration):
    # the last two iterations' mean is compared with the first's.
    run = LearningRun(task, InProcessSampleSource(task.sim_params, task.layout), RunSettings(5, 5, 0, tmp_path),
                      config, initial=pickup.demo_learner(config, task, demo0, init="commands"))
    rows = run.run()
    assert np.mean([r["lift_height_m"] for r in rows[-2:]]) > rows[0]["lift_height_m"] + 0.01
    assert (tmp_path / "policy.npz").exists() and (tmp_path / "learning_curve.png").exists()
    # From the teleop law (the default) the first samples already lift the tube, and learning keeps it.
    run = LearningRun(task, InProcessSampleSource(task.sim_params, task.layout), RunSettings(3, 5, 0, tmp_path / "t"),
                      config, initial=pickup.demo_learner(config, task, demo0))
    rows = run.run()
    assert rows[0]["success_rate"] >= 0.6 and rows[-1]["lift_height_m"] > 0.08


def test_evaluation_is_deterministic_for_a_seed(demo0, tmp_path):
    from adroit_learner_node import evaluate
    from adroit_learner_node.demo.replay import replay_policy
    from adroit_policy_node.policy_files import save_policy

    path = save_policy(tmp_path / "replay.npz", replay_policy(demo0))
    trials = evaluate.make_trials(evaluate.random_angles(2, (-15.0, 15.0), seed=3), 2, seed=3)
    assert len({t.seed for t in trials}) == 4
    a = evaluate.run_trials(path, trials, None, 0.01, workers=2)
    b = evaluate.run_trials(path, trials, None, 0.01, workers=1)
    assert a == b
    summary = evaluate.summarize(a, path, "policy", "pickup_scratch", {})
    assert summary["trials"] == 4 and 0.0 <= summary["success_rate"] <= 1.0
    assert evaluate.parse_angles("-15:15:5") == [-15, -10, -5, 0, 5, 10, 15]


def test_scripted_recording_through_the_lockstep_graph_is_the_in_process_demonstration(domain_id, tmp_path, demo0):
    """`adroit demo record --operator scripted` (sim, teleop and operator processes, lockstep)
    records exactly `demonstrate(0)`: each frame is answered with the glove angles of its own
    step, the episode is draw 0 of the same seed (initial state and sensor noise), and the loader
    puts the j-th command on the j-th frame. Any frame answered with another frame's glove
    angles, or a command placed one frame off, would change u from there on."""
    from adroit_learner_node.demo.loader import TIMING_KEY, load_demonstration, load_recording
    from adroit_learner_node.demo.replay import load_demo

    out = tmp_path / "demo.mcap"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    done = subprocess.run([sys.executable, "-m", "adroit_learner_node.cli", "demo", "record", "--operator",
                           "scripted", "--angle", "0", "--out", str(out)], env=env, capture_output=True,
                          text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "picked the tube up" in done.stdout
    demo = load_demo(out)
    assert demo.T == demo0.T and demo.object_yaw_rad == 0.0 and demo.meta["adroit/operator"] == "scripted"
    assert demo.meta[TIMING_KEY] == "lockstep"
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


def test_practice_plays_a_strategy_as_the_demonstration_does_and_keeps_the_better_one():
    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT, ScriptedOperator

    rehearsal = practice.Rehearsal()
    for heading in (0.0, -30.0):
        yaw = math.radians(heading)
        outcome, _ = rehearsal.play(FRONT, heading)
        assert outcome == pickup.evaluate(demonstrate(yaw, ScriptedOperator(yaw, strategy=FRONT)).x, LAY)
    assert practice.rollout_score(rehearsal.play(FRONT, 0.0)) > 5.0 > practice.rollout_score(None)
    lines = []
    strategy, score = practice.practise(0.0, budget=3, report=lines.append)
    assert score >= practice.rollout_score(rehearsal.play(FRONT, 0.0)) and lines[0].startswith("start")
    assert all(lo <= getattr(strategy, k) <= hi for k, (lo, hi) in practice.BOUNDS.items())


def test_practice_cell_measures_a_strategy_at_a_study_condition_and_refuses_any_other_heading(tmp_path, capsys):
    import json

    from adroit_learner_node.demo import practice

    with pytest.raises(SystemExit, match=r"--heading 80: .*-81, -63, .* 81 deg"):
        practice.main(["--heading", "80", "--cell", str(tmp_path / "no")])
    assert not (tmp_path / "no").exists()
    assert practice.main(["--heading", "-9", "--cell", str(tmp_path / "cell"), "--trials", "3"]) == 0
    record = json.loads((tmp_path / "cell" / "cell.json").read_text())
    start = record["groups"]["fig12c_start"]
    assert record["condition"] == 4 and record["strategy"] is None and start["trials"] == 3
    assert sum(b for _, b in start["by_part"]) == 3 and sum(a for a, _ in start["by_part"]) == round(3 * start["success"])
    assert "condition c04 at -9 deg (cell -18 to 0 deg, study seed 0)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="already holds a measurement"):
        practice.main(["--heading", "-9", "--cell", str(tmp_path / "cell"), "--trials", "3"])


def test_coordinate_search_climbs_a_known_separable_score_one_parameter_at_a_time():
    """On score = -sum_k ((x_k - x*_k) / STEP_k)^2 over three parameters, with x* one and a half
    steps above the start in each, one pass with steps +-1, +-0.5 moves each parameter by one
    step toward x* (the best of its candidates) and a second pass by half a step more, reaching
    x*; the other parameters never move; a tie keeps the current strategy; unknown names are
    refused."""
    import dataclasses

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT

    names = ("lift", "curl_mcp", "turn2")
    target = {k: getattr(FRONT, k) + 1.5 * practice.STEP[k] for k in names}

    def score(s):
        return -sum(((getattr(s, k) - target[k]) / practice.STEP[k]) ** 2 for k in names)

    lines, kept = [], []
    one, one_score = practice.coordinate_search(score, FRONT, names, passes=1, report=lines.append,
                                                keep=lambda s, v: kept.append(v))
    for k in names:
        assert getattr(one, k) == pytest.approx(getattr(FRONT, k) + practice.STEP[k])
    assert one_score == pytest.approx(-3 * 0.25) and kept == sorted(kept) and len(kept) == 3
    assert lines[0].startswith("start") and len(lines) == 1 + 2 * len(names)
    two, two_score = practice.coordinate_search(score, FRONT, names, passes=2, report=lambda _: None)
    assert two_score == pytest.approx(0.0)
    untouched = set(practice.STEP) - set(names)
    assert all(getattr(two, k) == getattr(FRONT, k) for k in untouched)
    flat, flat_score = practice.coordinate_search(lambda s: 1.0, FRONT, names, report=lambda _: None)
    assert flat == FRONT and flat_score == 1.0
    with pytest.raises(ValueError, match="params"):
        practice.coordinate_search(score, FRONT, ("no_such",))
    assert dataclasses.asdict(two).keys() == dataclasses.asdict(FRONT).keys()


def test_coordinate_search_keeps_a_move_only_if_the_confirming_score_agrees():
    """With `confirm`, a move that wins on the search's score but not on the confirming one (a
    decoy: `lift` is rewarded by the score alone, as a candidate that was lucky on its trials) is
    refused and the search goes on from the current strategy, while a move both scores reward
    (`curl_mcp`) is kept; every confirmation is reported, and the confirming score is computed
    only for the start and for winning candidates."""
    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT

    names = ("lift", "curl_mcp")
    target = FRONT.curl_mcp + practice.STEP["curl_mcp"]

    def genuine(s):
        return -((s.curl_mcp - target) / practice.STEP["curl_mcp"]) ** 2

    def score(s):
        return genuine(s) + 5.0 * (s.lift - FRONT.lift) / practice.STEP["lift"]

    confirmed, lines = [], []

    def confirm(s):
        confirmed.append(s)
        return genuine(s) - abs(s.lift - FRONT.lift)

    best, value = practice.coordinate_search(score, FRONT, names, report=lines.append, confirm=confirm)
    assert best.lift == FRONT.lift and best.curl_mcp == pytest.approx(target) and value == pytest.approx(0.0)
    assert len(confirmed) == 3 and confirmed[0] == FRONT
    assert any(line.startswith("pass 1: lift") and line.endswith("refused") for line in lines)
    assert any(line.startswith("pass 1: curl_mcp") and line.endswith("kept") for line in lines)
    unconfirmed, _ = practice.coordinate_search(score, FRONT, names, report=lambda _: None)
    assert unconfirmed.lift > FRONT.lift  # without the confirmation the decoy is taken


def test_coordinate_search_does_not_score_a_candidate_that_plays_as_the_current_strategy():
    """A phase's timing does nothing while its amount is 0: from `FRONT` (no roll, no turn) the
    candidates moving `roll_start_s`, `roll_s` or `turn_s` give the operator the same glove angles at
    every frame (`plays_alike`), so they are not scored and the report says so, while `roll`'s
    are; once the roll is there its timing's candidates are scored. Without the check
    (`alike=None`) every candidate is scored, as before it."""
    import dataclasses

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT

    rolled = dataclasses.replace(FRONT, roll=-0.3)
    assert practice.plays_alike(FRONT, dataclasses.replace(FRONT, roll_start_s=4.0, roll_s=0.8, turn_s=0.5))
    assert not practice.plays_alike(rolled, dataclasses.replace(rolled, roll_start_s=4.0))
    assert not practice.plays_alike(FRONT, rolled)
    names = ("roll", "roll_start_s", "roll_s", "turn_s")
    for start, expected in ((FRONT, {"roll": 4}), (rolled, {"roll": 4, "roll_start_s": 4, "roll_s": 4})):
        scored, lines = [], []

        def score(s):
            scored.append(next((k for k in names if getattr(s, k) != getattr(start, k)), None))
            return 0.0

        best, _ = practice.coordinate_search(score, start, names, report=lines.append, start_score=0.0)
        assert best == start
        assert {k: scored.count(k) for k in set(scored)} == expected
        assert sum("4 playing as the current strategy, not scored" in line for line in lines) == 4 - len(expected)
    everything = []
    practice.coordinate_search(lambda s: everything.append(s) or 0.0, FRONT, names, report=lambda _: None,
                               start_score=0.0, alike=None)
    assert len(everything) == 4 * len(names)


def test_practice_cell_method_scores_candidates_by_the_cell_measure_and_writes_the_best(tmp_path, capsys):
    """``--method cell`` scores each candidate by `measure_cell` (two trials of study seed 3 here, one
    parameter, one step) and confirms a winner on study seed 4's: the start's scores are the cell
    measures of the start, and ``--out`` holds a strategy scoring more; a heading off the study's
    conditions, an unknown parameter, a bad ``--trials`` and a confirming seed equal to the
    search's are refused by name."""
    import json

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import STRATEGIES

    out = tmp_path / "best.json"
    assert practice.main(["--heading", "-9", "--method", "cell", "--params", "lift", "--steps", "0.5",
                          "--trials", "2", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    start = practice.cell_scorer(-9.0, 3, 2)(dict(STRATEGIES)[-9.0])
    confirming = practice.cell_scorer(-9.0, 4, 2)(dict(STRATEGIES)[-9.0])
    assert f"start: score {start:.3f}" in printed and "pass 1, lift from" in printed
    assert f"start: confirming score {confirming:.3f}" in printed
    assert "% of the cell's 2 trials (study seed 3)" in printed
    if out.exists():  # written only when a candidate beat the start
        assert json.loads(out.read_text())["score"] > start
        practice.load_strategy(out)
    with pytest.raises(SystemExit, match=r"--heading 80: .*-81, -63, .* 81 deg"):
        practice.main(["--heading", "80", "--method", "cell", "--trials", "2"])
    with pytest.raises(SystemExit, match="--params: unknown"):
        practice.main(["--heading", "-9", "--method", "cell", "--params", "elbow", "--trials", "2"])
    with pytest.raises(SystemExit, match="--method cell: .*--trials"):
        practice.main(["--heading", "-9", "--method", "cell", "--trials", "0"])
    with pytest.raises(SystemExit, match="--confirm-seed 3: must differ"):
        practice.main(["--heading", "-9", "--method", "cell", "--confirm-seed", "3", "--trials", "2"])


def test_cma_search_finds_the_optimum_of_a_known_quadratic_within_the_bounds():
    """CMA-ES in `STEP` units: on score = -|z - z*|^2 with z* an interior strategy it gets within
    0.05 STEP of z* from `FRONT`; the coordinates round-trip for in-bounds strategies; a repaired
    point stays within `BOUNDS`."""
    import dataclasses

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT, STRATEGIES

    for _, s in STRATEGIES:
        np.testing.assert_allclose(dataclasses.astuple(practice.from_vector(practice.to_vector(s))),
                                   dataclasses.astuple(s), rtol=1e-12, atol=1e-15)
    target = dict(STRATEGIES)[-45.0]
    z_star = practice.to_vector(target)
    lines = []
    best, score = practice.cma_search(lambda s: -float(np.sum((practice.to_vector(s) - z_star) ** 2)), FRONT,
                                      generations=150, popsize=12, sigma=1.0, seed=3, report=lines.append)
    assert np.max(np.abs(practice.to_vector(best) - z_star)) < 0.05 and score > -0.01
    assert lines[0].startswith("start") and len(lines) == 151
    far = practice.from_vector(np.full(len(practice.STEP), 100.0))
    assert all(lo - 1e-12 <= getattr(far, k) <= hi + 1e-12 for k, (lo, hi) in practice.BOUNDS.items())


def test_practice_writes_its_strategy_and_a_later_search_starts_from_it(tmp_path, capsys):
    """``--out`` writes the best strategy as JSON, ``--start`` reads it back (a CMA search of one
    generation keeps its start when no candidate beats it), and a bad file is refused by name."""
    import dataclasses
    import json

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT

    first = tmp_path / "first.json"
    first.write_text(json.dumps({"strategy": dataclasses.asdict(FRONT)}))
    assert practice.load_strategy(first) == FRONT
    out = tmp_path / "best.json"
    assert practice.main(["--heading", "0", "--method", "cma", "--budget", "1", "--popsize", "2",
                          "--start", str(first), "--out", str(out), "--seed", "1"]) == 0
    record = json.loads(out.read_text())
    best = practice.load_strategy(out)
    assert record["heading_deg"] == 0 and record["score"] >= practice.rollout_score(practice.Rehearsal().play(FRONT, 0.0))
    assert repr(best) in capsys.readouterr().out
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"strategy": {**dataclasses.asdict(FRONT), "lift": float("nan")}}))
    with pytest.raises(SystemExit, match="bad.json: not a strategy file .*finite"):
        practice.load_strategy(bad)
    bad.write_text(json.dumps({"strategy": {"lift": 1.0}}))
    with pytest.raises(SystemExit, match="expected the fields"):
        practice.load_strategy(bad)
    with pytest.raises(ValueError, match="method"):
        practice.practise(0.0, budget=1, method="anneal")


def test_the_held_score_counts_alignment_only_for_a_tube_held_up():
    """A tube swept square to x and left on the table scores as one not turned with ``held``;
    a lifted one scores the same either way."""
    import dataclasses

    from adroit_learner_node.demo import practice

    lifted = pickup.PickupOutcome(True, (0.09, 0.1), 0.095, 5.0, 0.0, 0.0, True, True, True)
    dropped = dataclasses.replace(lifted, success=False, end_heights_m=(0.025, 0.026), lifted=False)
    unturned = dataclasses.replace(dropped, align_deg=90.0)
    assert practice.rollout_score((lifted, 0.1), held=True) == practice.rollout_score((lifted, 0.1))
    assert practice.rollout_score((dropped, 0.09)) > practice.rollout_score((unturned, 0.09)) + 4
    assert practice.rollout_score((dropped, 0.09), held=True) == pytest.approx(
        practice.rollout_score((unturned, 0.09), held=True), abs=0.15)


def test_the_teleop_controller_reproduces_the_demonstration_and_keeps_its_feedback(demo0):
    """K x_t + k_t is the teleop command at every demonstrated state (so at the demonstration it
    is the paper's initialisation), and it reacts to a state away from it."""
    from adroit_policy_node.teleop import TeleopMapping
    from adroit_sim_node.model import tendon_jacobian

    T = demo0.T
    ctrl = pickup.teleop_controller(demo0.glove[:T], LAY, 1e-5)
    mean = np.einsum("tij,tj->ti", ctrl.K, demo0.x[:T]) + ctrl.k
    np.testing.assert_allclose(np.clip(mean, -1, 1), demo0.u, atol=1e-12)
    mapping = TeleopMapping(tendon_jacobian())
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

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT, STRATEGIES, ScriptedOperator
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
    starts = practice.turned_starts([s for _, s in STRATEGIES], 0.69)
    assert all(s.wrist_dev == lo and lo <= s.wrist_dev + s.turn <= hi and s.turn > 0.6 for s in starts)
    rng = np.random.default_rng(0)
    for s in starts + practice.turned_starts([FRONT], -0.69):
        for _ in range(20):
            m = practice.mutate(s, rng, 2.0)
            assert lo - 1e-12 <= m.wrist_dev + m.turn <= hi + 1e-12
            assert m.turn_start_s + m.turn_s <= 5.0 + 1e-12 and m.turn_s >= practice.BOUNDS["turn_s"][0]


def test_a_regrasp_reopens_and_closes_the_fingers_and_is_none_by_default(tmp_path):
    """`Strategy.regrasp_*`/`close_*`: the fingers go from the first curl to the reopened angles
    and then to the closed ones, the thumb to its second targets, `turn2` adds to WRJ1, and
    nothing else moves; by default there is none, so every strategy found before it plays as
    before (their gloves were checked bit for bit against the operator without it); a
    strategy file without those fields (as written before them) loads with none; practice
    keeps the second closing after the reopening."""
    import dataclasses
    import json

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import DEMO_DURATION_S, FRONT, STRATEGIES, ScriptedOperator
    from adroit_msgs_py.layout import JOINT_NAMES

    for heading, s in STRATEGIES:  # only those found with the regrasp have one (+45's reopening, at
        # 5.83 s, is cut short by the demonstration's end before any second closing); +45° and −63° have a second turn
        assert (s.regrasp_start_s == DEMO_DURATION_S) == (heading not in (45.0, 63.0, 81.0))
        assert (s.close_start_s == DEMO_DURATION_S) == (heading not in (63.0, 81.0))
        assert (s.turn2 == 0.0) == (heading not in (-63.0, 45.0, 63.0, 81.0))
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
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"strategy": {k: v for k, v in dataclasses.asdict(FRONT).items()
                                            if k in practice.REQUIRED_FIELDS}}))
    assert practice.load_strategy(old) == FRONT
    early = practice.repaired({**dataclasses.asdict(regrasp), "close_start_s": 2.0})
    assert early.close_start_s == pytest.approx(3.5)
    late = practice.repaired({**dataclasses.asdict(regrasp), "regrasp_start_s": 5.9})
    assert late.close_start_s == DEMO_DURATION_S


def test_a_finger_gait_curls_the_fingers_one_after_another_and_is_none_by_default():
    """`Strategy.gait_tilt` changes each finger's curl and closing targets by its `GAIT_RANK`
    (index -1 ... little +1) and `gait_stagger_s` their starts, and nothing else moves; every
    strategy found before it has none (their gloves were checked bit for bit against the
    operator without it); those at -63°, +45° and +81° have one."""
    import dataclasses

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT, GAIT_RANK, STRATEGIES, ScriptedOperator
    from adroit_msgs_py.layout import JOINT_NAMES

    assert all((s.gait_tilt == s.gait_stagger_s == 0.0) == (h not in (-63.0, 45.0, 81.0)) for h, s in STRATEGIES)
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
        m = practice.mutate(gait, rng, 4.0)
        assert all(lo <= getattr(m, k) <= hi for k in ("gait_tilt", "gait_stagger_s")
                   for lo, hi in [practice.BOUNDS[k]])


def test_a_roll_turns_the_fingers_targets_against_each_other_after_the_grasp_and_is_none_by_default():
    """`Strategy.roll` adds `roll` times each finger's `GAIT_RANK` to its J2 and J1 targets, ramped
    from `roll_start_s` over `roll_s`, and moves nothing else; it is 0 by default; the search keeps
    the roll's end within `ROLL_END_S`."""
    import dataclasses

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT, GAIT_RANK, ScriptedOperator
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
    late = practice.repaired({**dataclasses.asdict(rolled), "roll_start_s": 5.5, "roll_s": 1.0})
    assert late.roll_start_s + late.roll_s == pytest.approx(practice.ROLL_END_S)
    rng = np.random.default_rng(1)
    for _ in range(50):
        m = practice.mutate(rolled, rng, 4.0)
        assert practice.BOUNDS["roll"][0] <= m.roll <= practice.BOUNDS["roll"][1]
        assert m.roll_start_s + m.roll_s <= practice.ROLL_END_S + 1e-9


def test_a_stopped_search_keeps_its_best_so_far(tmp_path):
    """``--out`` is written at every new best: a search called back with each improvement leaves
    the last one on disk, whole, and ``--start`` reads it back."""
    import dataclasses
    import json

    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import FRONT, STRATEGIES

    seen = []
    target = practice.to_vector(dict(STRATEGIES)[-45.0])
    best, score = practice.cma_search(lambda s: -float(np.sum((practice.to_vector(s) - target) ** 2)), FRONT,
                                      generations=20, popsize=8, sigma=1.0, seed=1, report=lambda _: None,
                                      keep=lambda s, v: seen.append((s, v)))
    assert len(seen) >= 2 and seen[-1] == (best, score)
    assert all(b > a for (_, a), (_, b) in zip(seen, seen[1:]))
    start, out = tmp_path / "start.json", tmp_path / "best.json"
    start.write_text(json.dumps({"strategy": dataclasses.asdict(FRONT)}))
    assert practice.main(["--heading", "0", "--budget", "2", "--start", str(start),
                          "--out", str(out), "--seed", "4"]) == 0
    record = json.loads(out.read_text())
    assert not (tmp_path / "best.json.tmp").exists()
    assert record["score"] == pytest.approx(practice.Rehearsal().score(practice.load_strategy(out), 0.0))


def _kept_strategy(name):
    """A strategy that a later practice round replaced, as kept in docs/strategies/NAME.json."""
    from adroit_learner_node.demo import practice

    return practice.load_strategy(Path(__file__).resolve().parents[2] / "docs" / "strategies" / f"{name}.json")


def _teleop_successes(rehearsal, strategy, headings, seeds=(1, 2)):
    """Rollouts of `strategy` under the teleop, at each heading from each initial-state noise seed
    (1 %), that lift the tube square to x; a rollout whose physics diverged counts as a failure."""
    results = [rehearsal.play(strategy, h, seed, 0.01) for h in headings for seed in seeds]
    return sum(r is not None and r[0].success for r in results)


@pytest.mark.parametrize("heading, least", [(-45.0, 9), (-27.0, 9), (27.0, 9), (45.0, 7), (63.0, 5), (81.0, 6)])
def test_the_strategies_searched_over_their_cell_succeed_across_it(heading, least):
    """The fifth, seventh, eighth, ninth and twelfth practice rounds' claims (docs/pickup.md): played
    under the teleop at five headings over the ±9° cell, from two initial-state noise seeds (1 %),
    the strategy lifts the tube square to x in at least 9 (at +45°: 7; the regrasp at +63°: 5; the
    eighteenth round's at +81°: 6, it succeeds in 7: at 73°, 77° and 81° and once at 85°) of these
    10 rollouts, the ones it was searched on (the twelfth round searched +45° on these and five
    more, from noise seed 3; the seventeenth +81° at 81°, 85° and 89° from noise seed 1, the
    eighteenth at 85°, 87° and 89°). Contact makes a rollout's
    outcome depend on the last digits of the arithmetic, which differ between machines: the
    seventh round's +63° strategy succeeded in 6 on the machine the rounds ran on and in 5 on
    another, where its refinement (fourteenth round) also succeeds in 5 (+45°: in 8 on both, at
    37°–49°); the thresholds leave that margin."""
    from adroit_learner_node.demo import practice
    from adroit_learner_node.demo.operator import STRATEGIES

    successes = _teleop_successes(practice.Rehearsal(), dict(STRATEGIES)[heading],
                                  [heading + offset for offset in (-8.0, -4.0, 0.0, 4.0, 8.0)])
    assert successes >= least, (heading, successes)


def test_the_81_deg_strategy_grasps_from_81_to_85_deg_where_the_ninth_rounds_never_did():
    """The seventeenth round's +81° strategy (docs/strategies/plus81_round17.json, which the
    eighteenth round's in `PRACTISED` refines, tested below) against the ninth round's it replaced
    (docs/strategies/plus81_round9.json; docs/pickup.md): under the teleop at 81°, 82°, ..., 85°
    from initial-state noise seeds 1 and 2 it succeeds in 8 of the 10 rollouts on the machine it
    was found on (the eighteenth round's in 9), the ninth round's in none; the thresholds leave a
    margin for machines whose arithmetic differs."""
    from adroit_learner_node.demo import practice

    new, before = _kept_strategy("plus81_round17"), _kept_strategy("plus81_round9")
    assert new != before and new.roll < 0.0 == before.roll
    rehearsal, upper = practice.Rehearsal(), [81.0, 82.0, 83.0, 84.0, 85.0]
    later, earlier = _teleop_successes(rehearsal, new, upper), _teleop_successes(rehearsal, before, upper)
    assert later >= 6 and earlier <= 1, (later, earlier)


def test_the_81_deg_strategy_succeeds_on_more_of_its_cells_trials_than_the_seventeenth_rounds(tmp_path):
    """`PRACTISED`'s +81° strategy is the seventeenth round's (docs/strategies/plus81_round17.json)
    searched on at 85°, 87° and 89° (docs/pickup.md, eighteenth round): its fingers close harder
    (`close_mcp` 1.2) and later, and its wrist turns back further and more slowly before the grasp.
    Over the 100 trials of its cell with study seed 0 it succeeds in 75, the seventeenth round's in
    62; they differ in 15 (14 where only the new one succeeds, 1 where only the old one does).
    Measured on 7 of those 14 and that 1, as the study measures its cell (`measure_cell` with
    `only`), the new one succeeds in 7 and the old one in 1 on the machine it was found on; the
    thresholds leave a rollout's margin each way."""
    from adroit_learner_node.demo.operator import STRATEGIES

    new, before = dict(STRATEGIES)[81.0], _kept_strategy("plus81_round17")
    assert new != before and new.close_mcp > before.close_mcp and new.turn > before.turn > 0.0
    chosen = [15, 28, 41, 63, 79, 85, 95, 70]
    later, earlier = (_cell_successes(tmp_path / name, strategy, 81.0, chosen)
                      for name, strategy in (("new", new), ("before", before)))
    assert later >= 5 and later >= earlier + 3, (later, earlier)


def test_the_refined_63_deg_strategy_succeeds_on_more_of_its_cells_trials_than_the_seventh_rounds(tmp_path):
    """The fourteenth round's +63° strategy (docs/strategies/plus63_round14.json, which `PRACTISED`'s
    adds a roll to, tested below) is the seventh round's (docs/strategies/plus63_round7.json) refined by
    ``practice --method cell`` (docs/pickup.md, fourteenth round): its second wrist turn pushes further
    into WRJ1's limit. Over the 100 trials of its cell with study seed 0 it succeeds in 58, the
    seventh round's in 49, on the machine of the nineteenth round (56 and 43 on the one it was found
    on, where 10 rollouts under the teleop at 63°-71° told them apart by 8 to 4 and on the later
    machine only by 7 to 5); they differ in 29 trials, 19 won and 10 lost. Measured on 8 of those
    won and 4 of those lost, as the study measures its cell (`measure_cell` with `only`), the
    refined one succeeds in 8 and the seventh round's in 4; the thresholds leave a rollout's margin
    each way."""
    refined = _kept_strategy("plus63_round14")
    before = _kept_strategy("plus63_round7")
    assert refined != before and refined.turn2 < before.turn2 and refined.roll == before.roll == 0.0
    chosen = [7, 17, 21, 24, 27, 29, 30, 32, 19, 34, 35, 46]
    later, earlier = (_cell_successes(tmp_path / name, strategy, 63.0, chosen)
                      for name, strategy in (("refined", refined), ("before", before)))
    assert later >= 7 and later >= earlier + 2, (later, earlier)


def test_the_minus_63_deg_strategy_succeeds_on_more_of_its_cells_trials_than_the_fifth_rounds(tmp_path):
    """`PRACTISED`'s −63° strategy is the nineteenth round's (docs/strategies/minus63_round19.json;
    docs/pickup.md): the fifth round's (docs/strategies/minus63_round5.json) searched on over its
    cell with initial-state noise. It curls the fingers less at the PIP, tilts their curl
    (`gait_tilt`), turns the wrist later and a little further (`turn2`) and rolls the held tube
    (`roll` +0.44). Over the 100 trials of its cell with study seed 0 it succeeds in 94, the fifth
    round's in 88; in 6 only it succeeds and in none only the fifth round's. Measured on those 6, as
    the study measures its cell (`measure_cell` with `only`), it succeeds in all 6 and the fifth
    round's in none on the machine it was found on; the thresholds leave a rollout's margin each way."""
    from adroit_learner_node.demo.operator import STRATEGIES

    practised, before = dict(STRATEGIES)[-63.0], _kept_strategy("minus63_round5")
    assert practised == _kept_strategy("minus63_round19")
    assert practised != before and before.roll == before.gait_tilt == 0.0 and practised.roll > 0.0
    chosen = [5, 25, 30, 56, 76, 97]
    later, earlier = (_cell_successes(tmp_path / name, strategy, -63.0, chosen)
                      for name, strategy in (("practised", practised), ("before", before)))
    assert later >= 5 and later >= earlier + 4, (later, earlier)


def _cell_successes(out, strategy, heading, trials):
    """Successes of `strategy`'s teleop law on the chosen `trials` of the default study's cell at
    `heading`, study seed 0, measured as the study measures its cell (`measure_cell` with `only`)."""
    from adroit_learner_node.generalize import study as st

    settings = st.StudySettings(out=out, seed=0, trials=100, workers=1)
    condition = [round(a) for a in st.Study(settings).angles].index(round(heading))
    cell = st.measure_cell(settings, condition, strategy, only=trials)
    assert cell.heading_deg == heading and len(cell.rows["fig12c_start"]) == len(trials)
    return sum(bool(r["success"]) for r in cell.rows["fig12c_start"])


def test_the_63_deg_strategy_with_its_roll_succeeds_on_more_of_its_cells_trials_than_without(tmp_path):
    """`PRACTISED`'s +63° strategy is the fourteenth round's (docs/strategies/plus63_round14.json) with
    a roll after the lift (`Strategy.roll`, docs/pickup.md, sixteenth round), which turns the tube,
    left 18°–23° off x by the wrist at its limit, further toward x. Over the 100 trials of its cell with study seed 0 it succeeds in
    86, the fourteenth round's in 56, and in none of the 100 does only the old one succeed. Measured on
    7 of the 30 where only the new one succeeds, as the study measures its cell (`measure_cell` with
    `only`), the new one succeeds in all 7 and the old one in none on the machine it was found on;
    the thresholds leave a margin each way."""
    import dataclasses

    from adroit_learner_node.demo.operator import STRATEGIES

    rolled = dict(STRATEGIES)[63.0]
    before = _kept_strategy("plus63_round14")
    assert dataclasses.replace(rolled, roll=0.0, roll_start_s=before.roll_start_s, roll_s=before.roll_s) == before
    assert rolled.roll < 0.0
    chosen = [12, 32, 46, 58, 63, 80, 97]
    later, earlier = (_cell_successes(tmp_path / name, strategy, 63.0, chosen)
                      for name, strategy in (("rolled", rolled), ("before", before)))
    assert later >= 5 and later >= earlier + 4, (later, earlier)


def test_the_refined_45_deg_strategy_succeeds_on_more_of_its_cells_trials_than_the_twelfth_rounds(tmp_path):
    """`PRACTISED`'s +45° strategy is the twelfth round's (docs/strategies/plus45_round12.json) with a
    shorter, slower first wrist turn, found by ``practice --method cell`` on study seed 3 (docs/pickup.md,
    fifteenth round). Over the 100 trials of its cell with study seed 0 the two differ in 7: trials
    53, 54, 64, 70, 71 and 72, where only the refined one succeeds, and 91, where only the twelfth
    round's does (68 against 63 %). Measured on those 7 as the study measures its cell (`measure_cell`
    with `only`), it succeeds in 6 and the old one in 1 on the machine it was found on; the
    thresholds leave a rollout's margin each way."""
    import dataclasses

    from adroit_learner_node.demo.operator import STRATEGIES
    from adroit_learner_node.generalize import study as st

    refined = dict(STRATEGIES)[45.0]
    before = _kept_strategy("plus45_round12")
    changed = {f.name for f in dataclasses.fields(refined) if getattr(refined, f.name) != getattr(before, f.name)}
    assert changed == {"turn", "turn_s"} and before.turn < refined.turn < 0.0 and refined.turn_s > before.turn_s
    differing, c07 = [53, 54, 64, 70, 71, 72, 91], 7
    later, earlier = (_cell_successes(tmp_path / name, strategy, 45.0, differing)
                      for name, strategy in (("refined", refined), ("before", before)))
    assert later >= 5 and later >= earlier + 3, (later, earlier)
    with pytest.raises(ValueError, match="only: trial indices must be in 0..99"):
        st.measure_cell(st.StudySettings(out=tmp_path / "bad", seed=0, trials=100, workers=1), c07, refined,
                        only=[3, 100])


@pytest.mark.parametrize("better, worse, heading", [("plus45_round11", "plus45_round8", 49.0),
                                                    ("plus45_round12", "plus45_round11", 37.0)])
def test_each_later_45_deg_strategy_grasps_where_the_one_before_it_fails(better, worse, heading):
    """The +45° strategies (docs/pickup.md): `PRACTISED`'s is the twelfth round's refined (fifteenth
    round, docs/strategies/plus45_round12.json the twelfth's, tested above), which replaced the
    eleventh round's (docs/strategies/plus45_round11.json), which had replaced the eighth round's
    (docs/strategies/plus45_round8.json). Under the teleop, from initial-state
    noise seeds 1 and 2, each pair succeeds at 45°, and the later one also at `heading`, where the
    one before it fails (the eleventh round's grasps higher in the cell, 49°; the twelfth round's
    lower as well, 37°)."""
    from adroit_learner_node.demo import practice

    later, before, rehearsal = _kept_strategy(better), _kept_strategy(worse), practice.Rehearsal()
    assert later != before

    def successes(s, at):
        return _teleop_successes(rehearsal, s, [at])

    assert successes(later, 45.0) == successes(before, 45.0) == 2
    assert successes(later, heading) == 2 and successes(before, heading) == 0


@pytest.mark.parametrize("angle", ["400", "-181", "nan"])
def test_a_scripted_recording_at_an_impossible_heading_is_refused_before_any_node_starts(tmp_path, capsys, angle):
    from adroit_learner_node.cli import main

    out = tmp_path / "demo.mcap"
    assert main(["demo", "record", "--operator", "scripted", "--angle", angle, "--out", str(out)]) == 2
    assert f"--angle: expected a tube heading in [-180, 180] deg, got {float(angle)}" in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "demo_logs").exists()
