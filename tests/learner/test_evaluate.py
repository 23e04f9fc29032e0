"""`adroit evaluate` in every task: summary.json, trials.jsonl and rollouts.npz, and its refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from adroit_msgs_py.layout import ACTION_DIM, HAND, HAND_OBJECT, N_TOUCH
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_msgs_py.timing import CONTROL_PERIOD_S
from adroit_learner_node.tasks import make_task
from adroit_learner_node.tasks.pickup import teleop_controller
from adroit_learner_node.tasks.positioning import POSITIONING_TARGETS, SUCCESS_JOINT_ERROR_RAD
from adroit_policy_node.policy_files import save_policy


def hold_still(T: int, dx: int) -> LinearGaussianPolicy:
    """Every valve closed, T steps: the hand keeps its start."""
    return LinearGaussianPolicy(K=np.zeros((T, ACTION_DIM, dx)), k=np.zeros((T, ACTION_DIM)),
                                chol=np.broadcast_to(1e-3 * np.eye(ACTION_DIM), (T, ACTION_DIM, ACTION_DIM)).copy(),
                                dt=CONTROL_PERIOD_S)


def servo_to(target: np.ndarray, T: int) -> LinearGaussianPolicy:
    """The teleop law (paper eq. 2) holding the glove at `target`: it drives the hand there."""
    ctrl = teleop_controller(np.tile(target, (T, 1)), HAND, 1e-6)
    return LinearGaussianPolicy(K=ctrl.K, k=ctrl.k, chol=ctrl.chol, dt=CONTROL_PERIOD_S)


def evaluate(*argv: str) -> int:
    from adroit_learner_node.cli import main

    return main(["evaluate", *argv, "--workers", "1"])


def test_positioning_rollouts_hold_every_trial_and_the_success_rule_tells_reaching_from_holding(tmp_path):
    T, M = 50, 3
    reach = save_policy(tmp_path / "reach.npz", servo_to(POSITIONING_TARGETS["curl"], T))
    still = save_policy(tmp_path / "still.npz", hold_still(T, HAND.dim))
    for name, path in (("reach", reach), ("still", still)):
        assert evaluate(str(path), "--task", "positioning", "--variant", "assisted", "--trials", str(M),
                        "--out", str(tmp_path / name), "--rollouts") == 0
    summary = {n: json.loads((tmp_path / n / "summary.json").read_text()) for n in ("reach", "still")}
    assert (summary["reach"]["success_rate"], summary["still"]["success_rate"]) == (1.0, 0.0)
    assert summary["reach"]["trials"] == M and summary["reach"]["drop_rate"] == 0.0
    roll = np.load(tmp_path / "reach" / "rollouts.npz")
    assert roll["states"].shape == (M, T + 1, HAND.dim) and roll["actions"].shape == (M, T, ACTION_DIM)
    assert roll["touch"].shape == (M, T + 1, N_TOUCH)
    assert roll["success"].dtype == bool and roll["success"].all() and not roll["dropped"].any()
    # The rollouts are the trials: their final joint errors are those trials.jsonl reports.
    rows = [json.loads(line) for line in (tmp_path / "reach" / "trials.jsonl").read_text().splitlines()]
    q_err = np.abs(roll["states"][:, -1, HAND.slice("q")] - POSITIONING_TARGETS["curl"]).mean(axis=1)
    np.testing.assert_allclose(q_err, [r["final_joint_error_rad"] for r in rows], rtol=1e-12)
    assert np.all(q_err <= SUCCESS_JOINT_ERROR_RAD)
    # Each trial has its own initial state; the same seed gives the same trials.
    assert len({r["seed"] for r in rows}) == M and np.ptp(roll["states"][:, 0, 0]) > 0
    assert evaluate(str(reach), "--task", "positioning", "--trials", str(M), "--out", str(tmp_path / "again"),
                    "--rollouts") == 0
    np.testing.assert_array_equal(np.load(tmp_path / "again" / "rollouts.npz")["states"], roll["states"])


def test_rotation_evaluation_reports_the_tasks_figures_touch_and_no_drop_for_a_still_hand(tmp_path):
    T, M = 20, 2
    path = save_policy(tmp_path / "still.npz", hold_still(T, HAND_OBJECT.dim))
    assert evaluate(str(path), "--task", "rotation", "--variant", "ccw", "--trials", str(M),
                    "--out", str(tmp_path / "eval"), "--rollouts") == 0
    summary = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert summary["arguments"]["object"] is None  # the default object, the tube
    # A still hand leaves the tube where it lies: 45 deg from the target, held, not dropped.
    assert (summary["task"], summary["variant"], summary["trials"]) == ("rotation", "ccw", M)
    assert summary["success_rate"] == 0.0 and summary["drop_rate"] == 0.0
    assert summary["mean_final_object_angle_error_deg"] == pytest.approx(45.0, abs=5.0)
    roll = np.load(tmp_path / "eval" / "rollouts.npz")
    assert roll["states"].shape == (M, T + 1, HAND_OBJECT.dim) and roll["touch"].shape == (M, T + 1, N_TOUCH)
    assert np.all(np.isfinite(roll["touch"])) and roll["touch"].max() > 0  # the tube rests on the hand
    figures = make_task("rotation", "ccw", horizon=T).figures(roll["states"])
    assert figures["final_object_angle_error_deg"] == pytest.approx(summary["mean_final_object_angle_error_deg"])
    # Another object: the same figures of a still hand, and the object named in the summary.
    assert evaluate(str(path), "--task", "rotation", "--variant", "ccw", "--object", "rod", "--trials", "1",
                    "--out", str(tmp_path / "rod")) == 0
    rod = json.loads((tmp_path / "rod" / "summary.json").read_text())
    assert rod["arguments"]["object"] == "rod" and rod["drop_rate"] == 0.0
    assert rod["mean_final_object_angle_error_deg"] == pytest.approx(45.0, abs=8.0)


@pytest.mark.parametrize("argv, named", [
    (["--task", "rotation", "--headings", "0"], "--headings"),
    (["--task", "rotation", "--variant", "sideways"], "--variant"),
    (["--task", "rotation", "--target", "curl"], "--target"),
    (["--task", "positioning", "--object", "rod"], "--object"),
    (["--task", "pickup"], "pickup"),
    ([], "--task"),
    (["--task", "positioning", "--trials", "0"], "--trials"),
    (["--task", "positioning"], "state variables"),
])
def test_an_option_that_does_not_fit_the_task_is_refused_by_name(tmp_path, capsys, argv, named):
    path = save_policy(tmp_path / "p.npz", hold_still(5, HAND_OBJECT.dim))
    assert evaluate(str(path), *argv, "--out", str(tmp_path / "eval")) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "eval").exists()
