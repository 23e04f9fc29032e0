"""The section 6 studies run end to end on small sizes and write their figures and tables."""

import json

import numpy as np

from adroit_learner_node.algorithm.config import LearnerConfig
from adroit_learner_node.studies import robustness_study, smoothing_study


def test_smoothing_study_learns_once_per_sigma_and_plots(tmp_path):
    summary = smoothing_study("positioning", None, [0.0, 2.0], iterations=2, samples=2, seed=0,
                              out=tmp_path, config=LearnerConfig(), options={"horizon": 8})
    curves = summary["cost_mean_by_sigma"]
    assert set(curves) == {"0", "2"} and all(len(c) == 2 for c in curves.values())
    # The kernel changes the exploration, hence the samples and their costs.
    assert not np.allclose(curves["0"], curves["2"])
    assert (tmp_path / "noise_smoothing.png").stat().st_size > 0
    assert json.loads((tmp_path / "summary.json").read_text())["cost_mean_by_sigma"] == curves


def test_robustness_study_tests_both_controllers_at_every_level(tmp_path):
    from adroit_learner_node.studies import WITH, WITHOUT

    summary = robustness_study("rotation", "cw", [0.05, 0.2], trials=2, iterations=2, samples=2, seed=0,
                               out=tmp_path, config=LearnerConfig(), train_noise=0.025, robustify_from=1,
                               options={"horizon": 6}, training_seeds=[0, 1])
    assert set(summary["drops"]) == {WITH, WITHOUT} and summary["trials_per_level"] == 4
    trials = json.loads((tmp_path / "trials.json").read_text())
    assert len(trials) == 8 and all(len(t["yaw_deg"]) == 2 for t in trials)
    for key, label in (("drops_with", WITH), ("drops_without", WITHOUT)):
        assert set(summary[key]) == {"0.05", "0.2"}
        for level, pooled in summary[key].items():  # pooled over the training seeds
            assert pooled == sum(t["dropped"] for t in trials if t["label"] == label and f"{t['level']:g}" == level)
    for level, test in summary["paired_tests"].items():
        assert test["pairs"] == 4 and test["only_with"] + test["only_without"] <= 4
        assert test["only_with"] - test["only_without"] == summary["drops_with"][level] - summary["drops_without"][level]
    # Both controllers meet the same initial states; each training seed has its own.
    start = {(t["label"], t["seed"], t["level"]): t["yaw_deg"][0][0] for t in trials}
    assert start[(WITH, 0, 0.2)] == start[(WITHOUT, 0, 0.2)] != start[(WITH, 1, 0.2)]
    # Initial-state noise moves the start away from the unperturbed trajectory's.
    spread = [abs(t["yaw_deg"][0][0] - t["reference_yaw_deg"][0]) for t in trials if t["level"] == 0.2]
    assert max(spread) > 1.0
    assert (tmp_path / "robustness.png").stat().st_size > 0
    assert (tmp_path / "robustified_seed1" / "policy.npz").is_file()


def test_the_exact_paired_test_is_the_binomial_tail_of_the_discordant_pairs():
    from adroit_learner_node.studies import exact_paired_test

    assert exact_paired_test(0, 4) == 0.5 ** 4
    assert exact_paired_test(0, 5) == 0.5 ** 5
    assert exact_paired_test(2, 2) == 11 / 16  # P(X >= 2), X ~ B(4, 1/2)
    assert exact_paired_test(4, 0) == 1.0 and exact_paired_test(0, 0) == 1.0
