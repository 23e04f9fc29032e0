"""`adroit generalize`: conditions, nearest-neighbor selection, the study file, and a reduced study end
to end with resume."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from adroit_learner_node.generalize.plan import condition_angles, named_conditions
from adroit_learner_node.generalize.settings import NETWORKS, StudySettings
from adroit_learner_node.generalize.study import Study
from adroit_msgs_py.geometry import heading_of_rotvec
from adroit_msgs_py.layout import HAND_OBJECT, N_CYLINDERS
from adroit_msgs_py.payloads import LinearGaussianPolicy
from adroit_msgs_py.policy_payloads import NearestNeighborPolicySet
from adroit_policy_node.nearest import NearestNeighborController

LAY = HAND_OBJECT


def test_conditions_evenly_span_the_range_without_duplicating_a_heading():
    angles = condition_angles(10, 180.0)
    assert angles[0] == -81 and angles[-1] == 81 and np.allclose(np.diff(angles), 18)
    assert named_conditions(10) == [0, 3, 6, 9] and named_conditions(2) == [0, 1]


def state_at_yaw(yaw_deg: float) -> np.ndarray:
    x = np.zeros(LAY.dim)
    x[LAY.slice("obj_rot")] = [0.0, 0.0, math.radians(yaw_deg)]
    x[LAY.slice("q")] = 0.3  # the hand's pose must not matter to the choice
    return x


def test_nearest_neighbor_chooses_the_local_policy_of_the_nearest_initial_heading():
    angles = condition_angles(10, 180.0)
    locals_ = tuple(LinearGaussianPolicy(K=np.zeros((3, N_CYLINDERS, LAY.dim)), k=np.full((3, N_CYLINDERS), i / 10),
                                         chol=np.zeros((3, N_CYLINDERS, N_CYLINDERS)), dt=0.05) for i in range(10))
    keys = np.stack([state_at_yaw(a)[LAY.slice("obj_rot")] for a in angles])
    controller = NearestNeighborController(NearestNeighborPolicySet(policies=locals_, keys=keys), LAY)
    for yaw, expected in ((-89.0, 0), (-72.5, 0), (-71.5, 1), (0.5, 5), (-0.5, 4), (80.0, 9), (44.0, 7)):
        assert controller.select(state_at_yaw(yaw)) == expected, yaw
    chosen, meta = controller.start_episode(state_at_yaw(10.0), {})
    assert meta == {"nearest_index": "5"} and chosen.mean(0, state_at_yaw(10.0), {})[0] == pytest.approx(0.5)


def reduced(tmp_path, **changes) -> StudySettings:
    """Two conditions, one short iteration, a few trials, tiny networks: the default code path, small."""
    nets = tuple(replace(n, hidden_layers=2, width=16) for n in NETWORKS)
    base = StudySettings(out=tmp_path / "study", conditions=2, span_deg=30.0, iterations=1, samples=2, trials=2,
                         cv_trials=1, nn_samples=2, horizon=30, networks=nets, max_epochs=2, workers=2, videos=1)
    return replace(base, **changes)


def test_reduced_study_writes_every_artifact_and_resumes(tmp_path, monkeypatch):
    settings = reduced(tmp_path, nn_noise_scale=3.0, nn_seeds=2, nn_select_trials=2, nn_ensemble=1, kl_step=0.2,
                       over_budget="nearest")
    summary = Study(settings).run()
    out = settings.out
    for key in ("nearest_neighbor_success", "nn_full_success", "nn_blind_touch_success", "nn_small_success",
                "nn_proprio_success", "best_local_success"):
        assert 0.0 <= summary[key] <= 1.0, key
        # Lifted and held at any angle counts every success (which also wants x) and more.
        assert summary["lifted_any_angle_success"][key] >= summary[key], key
    assert json.loads((out / "summary.json").read_text())["settings"] == settings.identity()
    figures = {p.name for p in (out / "figures").glob("*.png")}
    assert figures == {"fig12a_demo.png", "fig12b_local.png", "fig12c_start.png", "fig13_demo_vs_local.png", "fig14_local_range.png",
                       "fig15_nearest_neighbor.png", "fig17_nn_full.png", "fig18_nn_blind_touch.png",
                       "fig19_nn_small.png", "fig20_nn_proprio.png", "fig22_cross_validation.png",
                       "training.png", "caveat_randomized_hand.png"}
    assert {p.name for p in (out / "tables").glob("*.md")} == {
        "conditions.md", "global_policies.md", "training.md", "cross_validation.md", "caveat.md", "comparisons.md",
        "failures_by_cell.md"}
    # Where each policy fails: its failures and trials in each half of the two cells add up to
    # its trials on random orientations and its rate's failures.
    failures = summary["random_failures_by_half_cell"]
    assert failures["parts"] == [[-15.0, -7.5], [-7.5, 0.0], [0.0, 7.5], [7.5, 15.0]]
    for name, counts in failures["failures_trials"].items():
        key = name + "_success"
        assert sum(t for _, t in counts) == settings.trials, name
        assert sum(f for f, _ in counts) == round((1 - summary[key]) * settings.trials), name
    assert "Where the policies fail" in (out / "report.md").read_text()
    # Each rate on random orientations has its interval, and the paired comparisons are the
    # differences of the summary's rates, trial by trial.
    from adroit_learner_node.generalize.stats import COMPARISONS

    for key, (lo, hi) in summary["success_interval_95"].items():
        assert lo <= summary[key] <= hi, key
    assert [(c["first"], c["second"]) for c in summary["paired_comparisons"]] == [(a, b) for a, b, _ in COMPARISONS]
    for c in summary["paired_comparisons"]:
        rate = {name: summary[name + "_success"]
                for name in (c["first"], c["second"])}
        assert c["difference"] == pytest.approx(rate[c["first"]] - rate[c["second"]]), c
        assert c["only_first"] - c["only_second"] == round(c["difference"] * c["trials"]) and c["trials"] == 2
    report = (out / "report.md").read_text()
    assert all(f"figures/{name}" in report for name in figures) and "90.8 %" in report and "74 %" in report
    # One rollout video per policy on the same trial, linked from the report, whose re-run ends
    # as its evaluation did (the same machine: the same episode, bit for bit).
    videos = summary["rollout_videos"]
    assert [v["policy"] for v in videos] == ["nearest_neighbor", "nn_blind_touch"]
    assert videos[0]["trial"] == videos[1]["trial"]
    for v in videos:
        assert (out / v["file"]).stat().st_size > 1000 and f"({v['file']})" in report
        assert v["replayed_success"] == v["success"]
    for i in range(2):
        for name in ("demo.npz", "replay.npz", "start.npz", "local.npz", "samples.npz", "run/checkpoint.npz"):
            assert (out / "conditions" / f"c{i:02d}" / name).exists(), name
    rows = [json.loads(line) for line in (out / "evals" / "random" / "nn_blind_touch.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and {"success", "angle_deg", "lifted"} <= set(rows[0])
    cv = summary["cross_validation"]
    assert cv["columns"][-1] == "random" and len(cv["rows"]) == 4 and len(cv["success"][0]) == 3
    # The networks' data explore with the local policy's noise times nn_noise_scale: whitened by
    # the policy's covariance, the deviation from its mean action has that standard deviation.
    from adroit_learner_node.generalize.distill import mean_actions
    from adroit_learner_node.outputs import load_npz
    from adroit_policy_node.policy_files import load_policy

    local, data = load_policy(out / "conditions" / "c00" / "local.npz"), load_npz(out / "conditions" / "c00" / "samples.npz")
    white = np.concatenate([np.linalg.solve(local.chol, (a - mean_actions(local, x))[..., None])[..., 0]
                            for x, a in zip(data["states"], data["actions"])])
    assert 0.8 * settings.nn_noise_scale < white.std() < 1.6 * settings.nn_noise_scale, white.std()

    # start.npz is the teleop law of the demonstration, which the learning starts from, and it is
    # evaluated on the same headings and seeds as the local policy.
    from adroit_learner_node.generalize.trials import load_demo_npz
    from adroit_learner_node.tasks import pickup
    from adroit_msgs_py.layout import COMMAND_LIMIT

    demo = load_demo_npz(out / "conditions" / "c00" / "demo.npz")
    law = pickup.teleop_controller(demo.glove[:settings.horizon], HAND_OBJECT, pickup.DEMO_VARIANCE)
    x = demo.x[:settings.horizon]
    np.testing.assert_allclose(mean_actions(load_policy(out / "conditions" / "c00" / "start.npz"), x),
                               np.clip(np.einsum("tux,tx->tu", law.K, x) + law.k, -COMMAND_LIMIT, COMMAND_LIMIT),
                               atol=1e-9)
    start_rows, local_rows = (Study(settings).results(g, "c00") for g in ("fig12c_start", "fig12b_local"))
    assert [(r["yaw_deg"], r["seed"]) for r in start_rows] == [(r["yaw_deg"], r["seed"]) for r in local_rows]
    assert start_rows[0]["policy"].endswith("start.npz") and len(summary["start_neighborhood_success"]) == 2
    # The local policies learn with the study's trust region: epsilon = kl_step * T at the first update.
    first = json.loads((out / "conditions" / "c00" / "run" / "metrics.jsonl").read_text().splitlines()[0])
    assert first["epsilon"] == pytest.approx(settings.kl_step * settings.horizon)
    # By default they learn over their whole cell: headings within +- half a cell of the condition
    # (7.5 deg here) and the evaluations' initial-state noise from the first iteration.
    from adroit_learner_node.generalize.stages import local_learning

    run_info = json.loads((out / "conditions" / "c00" / "run" / "run.json").read_text())
    assert run_info["heading_spread_deg"] == pytest.approx(7.5)
    job = Study(settings).learning_jobs()[0]
    config = local_learning(job)[1]
    assert (config.init_policy.initial_state_noise, config.init_policy.robustify_from_iteration) == (
        settings.init_noise, 0)
    # over_budget: nearest (keep is the default) reaches the local policies' trajectory update.
    assert job.over_budget == "nearest" and config.traj_opt.over_budget == "nearest"
    default_job = Study(replace(settings, over_budget=StudySettings.over_budget)).learning_jobs()[0]
    assert local_learning(default_job)[1].traj_opt.over_budget == "keep"
    with pytest.raises(ValueError, match="over_budget"):
        replace(settings, over_budget="sometimes")
    # local_init: commands (teleop is the default) starts each local policy from its demonstration's
    # commands, the open-loop replay's mean (the paper's initialization).
    assert job.init == "teleop" and np.any(local_learning(job)[2].policy().K)
    commands_job = Study(replace(settings, local_init="commands")).learning_jobs()[0]
    first = local_learning(commands_job)[2].policy()
    demo = load_demo_npz(commands_job.demo)
    assert commands_job.init == "commands" and not np.any(first.K)
    assert np.max(np.abs(first.k - np.asarray(demo.u)[:len(first.k)])) <= 1e-12
    with pytest.raises(ValueError, match="local_init"):
        replace(settings, local_init="replay")
    # local_variance is the first controller's exploration variance, for either start.
    eye = np.eye(first.chol.shape[1])
    np.testing.assert_allclose(first.chol, np.sqrt(settings.local_variance) * np.broadcast_to(eye, first.chol.shape))
    wider_job = Study(replace(settings, local_variance=1e-3)).learning_jobs()[0]
    np.testing.assert_allclose(local_learning(wider_job)[2].policy().chol[0], np.sqrt(1e-3) * eye)
    with pytest.raises(ValueError, match="local_variance"):
        replace(settings, local_variance=0.0)
    assert "`learn_cell: true`" in report
    # The networks' data start over each condition's cell too (nn_data_cell).
    # Each episode starts at its own heading (within the initial-state noise, which moves the tube too).
    asked = Study(settings).data_angles(0)
    assert all(abs(a - Study(settings).angles[0]) <= 7.5 for a in asked) and np.ptp(asked) > 2.0
    starts = [heading_of_rotvec(x[0, LAY.slice("obj_rot")]) for x in data["states"]]
    assert starts == pytest.approx(np.radians(asked), abs=0.03)
    assert "`nn_data_cell: true`" in report
    # Each network trained twice; the kept one is the candidate with the best selection success.
    from adroit_learner_node.generalize.stages import choose_candidate

    for name in ("nn_full", "nn_blind_touch", "nn_small", "nn_proprio"):
        record = json.loads((out / "networks" / f"{name}.json").read_text())
        assert len(record["selection_success"]) == 2 and record["selected"] == choose_candidate(
            record["selection_success"])
        kept = load_policy(out / "policies" / f"{name}.npz")
        chosen = load_policy(out / "networks" / f"{name}_seed{record['selected']}.npz")
        assert all(np.array_equal(a, b) for a, b in zip(kept.weights, chosen.weights))
        assert len((out / "evals" / "selection" / f"{name}_seed1.jsonl").read_text().splitlines()) == 2
    first, second = (load_policy(out / "networks" / f"nn_full_seed{j}.npz") for j in (0, 1))
    assert not np.array_equal(first.weights[0], second.weights[0])  # the seeds differ
    assert "`nn_seeds`" in report
    # By default the networks also take the control step: one input more than their base selector's,
    # and the deployed blind network's action changes with t alone.
    from adroit_policy_node.nn_policy import NeuralNetworkController, feature_dim

    blind = load_policy(out / "policies" / "nn_blind_touch.npz")
    assert blind.selector == "proprio_touch+time" and blind.input_dim == feature_dim("proprio_touch", LAY) + 1
    assert "inputs proprio_touch+time" in report and "`nn_time: true`" in report
    controller, x = NeuralNetworkController(blind, LAY), data["states"][0][5]
    obs = {"tactile": data["tactile"][0][5]}
    assert not np.array_equal(controller.mean(5, x, obs), controller.mean(25, x, obs))

    # A strategy measured as the study measures it (practice --cell): for the practiced strategy
    # the demonstration and the teleop law's cell trials are the study's own; another strategy
    # demonstrates differently; a directory that holds a measurement is refused.
    from adroit_learner_node.demo.operator import FRONT, TURNED, strategy_for
    from adroit_learner_node.generalize.study import measure_cell

    own = measure_cell(replace(settings, out=tmp_path / "cell"), 1, learn=True)
    key = ("yaw_deg", "seed", "success", "cost", "end_heights_m")
    for group in ("fig12c_start", "fig12b_local"):
        assert json.loads(json.dumps([[r[k] for k in key] for r in own.rows[group]])) == [
            [r[k] for k in key] for r in Study(settings).results(group, "c01")], group
    assert own.demo_success == pickup.evaluate(load_demo_npz(out / "conditions" / "c01" / "demo.npz").x, LAY).success
    assert sum(b for _, b in own.by_part("fig12c_start")) == settings.trials
    other = TURNED if strategy_for(math.radians(Study(settings).angles[1])) != TURNED else FRONT
    measure_cell(replace(settings, out=tmp_path / "other"), 1, other)
    assert not np.array_equal(load_demo_npz(tmp_path / "other" / "conditions" / "c01" / "demo.npz").glove,
                              load_demo_npz(out / "conditions" / "c01" / "demo.npz").glove)
    with pytest.raises(FileExistsError, match="already holds a measurement"):
        measure_cell(replace(settings, out=tmp_path / "cell"), 1)
    with pytest.raises(ValueError, match=r"conditions 0\.\.1"):
        measure_cell(replace(settings, out=tmp_path / "none"), 2)

    with pytest.raises(FileExistsError):
        Study(settings).prepare()
    with pytest.raises(ValueError, match=r"other settings \(trials\)"):
        Study(replace(settings, trials=3, resume=True)).prepare()
    # Nor does it continue a study whose demonstrations another operator played.
    from adroit_learner_node.demo import operator

    with monkeypatch.context() as m:
        m.setattr(operator, "STRATEGIES", operator.STRATEGIES[1:])
        with pytest.raises(ValueError, match=r"other settings \(operator\)"):
            Study(replace(settings, resume=True)).prepare()
    stamp = (out / "policies" / "nn_full.npz").stat().st_mtime_ns
    (out / "evals" / "caveat" / "best_local.jsonl").unlink()  # an interrupted evaluation
    again = Study(replace(settings, resume=True)).run()
    assert (out / "policies" / "nn_full.npz").stat().st_mtime_ns == stamp  # finished stages are skipped
    assert again["caveat_randomized_hand_success"] == summary["caveat_randomized_hand_success"]
    assert again["nn_blind_touch_success"] == summary["nn_blind_touch_success"]


def test_the_most_successful_candidate_network_is_kept_and_ties_go_to_the_first_seed():
    from adroit_learner_node.generalize.stages import choose_candidate

    assert choose_candidate([0.2, 0.5, 0.4]) == 1
    assert choose_candidate([0.3, 0.3, 0.1]) == 0
    with pytest.raises(ValueError):
        choose_candidate([])
    with pytest.raises(ValueError, match="nn_seeds"):
        StudySettings(out=Path("x"), nn_seeds=0)


def test_cli_registers_generalize(capsys):
    from adroit_learner_node.cli import main

    with pytest.raises(SystemExit):
        main(["generalize", "--help"])
    help_text = capsys.readouterr().out
    assert "--span-deg" in help_text and "--config" in help_text


@pytest.mark.parametrize("option, value", [
    ("--conditions", "0"), ("--span-deg", "500"), ("--span-deg", "nan"), ("--trials", "0"), ("--iterations", "-3"),
    ("--workers", "0"), ("--seed", "-1"),
])
def test_a_bad_setting_is_refused_by_name_before_anything_is_written(tmp_path, capsys, option, value):
    from adroit_learner_node.cli import main

    out = tmp_path / "study"
    assert main(["generalize", "--out", str(out), option, value]) == 2
    err = capsys.readouterr().err
    assert option in err and value in err and "StudySettings(" not in err, err
    assert not out.exists()


@pytest.mark.parametrize("key, value", [("max_epochs", "0"), ("horizon", "0"), ("nn_ensemble", "0"), ("videos", "5"),
                                        ("conditions", "ten"), ("networks[1].width", "0"),
                                        ("device", "tpu")])
def test_a_bad_setting_in_the_study_file_is_refused_naming_the_key_and_the_file(tmp_path, capsys, key, value):
    from adroit_learner_node.cli import main

    config = tmp_path / "bad.yaml"
    if key.startswith("networks"):
        nets = [asdict(n) for n in NETWORKS]
        nets[1]["width"] = int(value)
        config.write_text(yaml.safe_dump({"networks": nets}))
    else:
        config.write_text(f"{key}: {value}\n")
    out = tmp_path / "study"
    assert main(["generalize", "--config", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{config}: {key}: " in err and value in err and "StudySettings(" not in err, err
    assert not out.exists()


def test_a_misspelt_key_in_the_study_file_is_refused_naming_it_and_the_file(tmp_path, capsys):
    from adroit_learner_node.cli import main
    from adroit_learner_node.generalize.settings import load_settings

    config, out = tmp_path / "typo.yaml", tmp_path / "study"
    config.write_text("conditions: 2\nconditons: 3\n")
    with pytest.raises(ValueError, match=r"typo\.yaml: unknown key 'conditons'; did you mean 'conditions'\?"):
        load_settings(config, out=out)
    assert main(["generalize", "--config", str(config), "--out", str(out)]) == 2
    assert f"{config}: unknown key 'conditons'" in capsys.readouterr().err and not out.exists()
    nets = [asdict(n) for n in NETWORKS]
    nets[0]["widht"] = nets[0].pop("width")
    config.write_text(yaml.safe_dump({"networks": nets}))
    with pytest.raises(ValueError, match=r"typo\.yaml: networks\[0\]: unknown key 'widht'; did you mean 'width'"):
        load_settings(config, out=out)
    config.write_text("workers: 3\n")  # the invocation's, not the study's
    with pytest.raises(ValueError, match=r"typo\.yaml: 'workers' is given on the command line"):
        load_settings(config, out=out)
    assert main(["generalize", "--config", str(tmp_path / "none.yaml"), "--out", str(out)]) == 2
    assert "none.yaml: cannot read the study file" in capsys.readouterr().err


def test_the_default_study_file_holds_the_settings_defaults():
    from adroit_learner_node.generalize.settings import (
        CONFIG_KEYS,
        DEFAULT_CONFIG,
        load_settings,
    )

    defaults, loaded = StudySettings(out=Path("x")), load_settings(out=Path("x"))
    assert loaded == defaults and loaded.videos == defaults.videos and loaded.networks == NETWORKS
    assert loaded.config_file == DEFAULT_CONFIG and loaded.identity() == defaults.identity()
    text = yaml.safe_load(DEFAULT_CONFIG.read_text())
    assert text == defaults.config() and set(text) == set(CONFIG_KEYS)
    for key, value in text.items():  # the same types too: an integer where a float goes would print otherwise
        assert type(value) is type(defaults.config()[key]), key


def test_study_json_echoes_the_study_file_with_the_options(tmp_path):
    import argparse

    from adroit_learner_node.generalize.study import add_arguments, settings_from_args

    config, out = tmp_path / "small.yaml", tmp_path / "study"
    config.write_text("conditions: 2\nspan_deg: 30\ntrials: 7\n")
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    settings = settings_from_args(parser.parse_args(["--config", str(config), "--out", str(out), "--trials", "3",
                                                     "--no-video", "--workers", "1"]))
    assert (settings.conditions, settings.span_deg, settings.trials, settings.videos, settings.workers) == (
        2, 30.0, 3, 0, 1)
    Study(settings).prepare()
    info = json.loads((out / "study.json").read_text())
    echo = info.pop("config")
    assert echo == {"file": str(config),
                    "settings": {**StudySettings(out=out).config(), "conditions": 2, "span_deg": 30.0, "trials": 3,
                                 "videos": 0}}
    assert info == settings.identity()
    # The echo is not the study's identity: the same settings from another file resume it.
    other = tmp_path / "same.yaml"
    other.write_text("conditions: 2\nspan_deg: 30.0\ntrials: 3\n")
    Study(replace(settings, resume=True, config_file=other)).prepare()
    assert json.loads((out / "study.json").read_text())["config"]["file"] == str(other)
    with pytest.raises(ValueError, match=r"other settings \(trials\)"):
        Study(replace(settings, resume=True, trials=4)).prepare()


def test_evaluate_reads_headings_as_a_range_or_a_list_and_negative_starts():
    from adroit_learner_node.evaluate import parse_headings

    assert parse_headings("-15:15:5") == [-15, -10, -5, 0, 5, 10, 15]
    assert parse_headings("-10,0,12.5") == [-10.0, 0.0, 12.5] and parse_headings("-7") == [-7.0]
    for bad in ("15:-15:5", "0:10:0", "a,b", "1:2"):
        with pytest.raises(ValueError, match="--headings"):
            parse_headings(bad)


def test_an_out_that_is_a_file_is_refused_by_name(tmp_path, capsys):
    from adroit_learner_node.cli import main

    out = tmp_path / "study"
    out.write_text("not a study")
    assert main(["generalize", "--out", str(out), "--conditions", "2", "--trials", "2"]) == 2
    assert f"--out {out}: exists and is not a directory" in capsys.readouterr().err
    assert out.read_text() == "not a study"


def test_the_papers_rule_counts_a_lifted_held_tube_at_any_angle():
    from adroit_learner_node.generalize.figures import held_rate, rate

    rows = [dict(success=lifted and aligned and still, lifted=lifted, aligned=aligned, stationary=still)
            for lifted in (False, True) for aligned in (False, True) for still in (False, True)]
    assert rate(rows) == pytest.approx(1 / 8)  # ours: lifted, held and along x
    assert held_rate(rows) == pytest.approx(2 / 8)  # the paper's: lifted and held, any angle
    assert held_rate([]) == 0.0


def test_reduced_study_with_ensembles_deploys_the_mean_of_every_training(tmp_path):
    from adroit_learner_node.generalize.distill import ensemble
    from adroit_policy_node.policy_files import load_policy

    settings = reduced(tmp_path, nn_ensemble=2, trials=1, nn_time=False, learn_cell=False, nn_data_cell=False,
                       networks=tuple(replace(n, hidden_layers=1, width=8) for n in NETWORKS))
    summary = Study(settings).run()
    out = settings.out
    for name in ("nn_full", "nn_blind_touch", "nn_small", "nn_proprio"):
        members = [load_policy(out / "networks" / f"{name}_seed{j}.npz") for j in range(2)]
        deployed = load_policy(out / "policies" / f"{name}.npz")
        assert deployed.weights[0].shape[0] == 16 and not np.array_equal(members[0].weights[0], members[1].weights[0])
        assert all(np.array_equal(a, b) for a, b in zip(deployed.weights, ensemble(members).weights))
        record = json.loads((out / "networks" / f"{name}.json").read_text())
        assert record["ensemble_members"] == 2 and len(set(record["member_seeds"])) == 2
        assert deployed.selector == {n.name: n.selector for n in NETWORKS}[name]  # nn_time: false, the paper's inputs
    assert "`nn_ensemble`" in (out / "report.md").read_text() and summary["settings"]["nn_ensemble"] == 2
    # learn_cell: false, the paper's learning, every episode at the condition's heading.
    assert json.loads((out / "conditions" / "c01" / "run" / "run.json").read_text())["heading_spread_deg"] == 0.0
    assert "`learn_cell: false`" in (out / "report.md").read_text()
    # nn_data_cell: false, every data episode of a condition at its heading (within the initial-state noise).
    from adroit_learner_node.outputs import load_npz

    data = load_npz(out / "conditions" / "c01" / "samples.npz")
    starts = [heading_of_rotvec(x[0, LAY.slice("obj_rot")]) for x in data["states"]]
    assert Study(settings).data_angles(1) == [Study(settings).angles[1]] * settings.nn_samples
    assert starts == pytest.approx([math.radians(Study(settings).angles[1])] * len(starts), abs=0.03)
    with pytest.raises(ValueError, match="choose one"):
        reduced(tmp_path, nn_ensemble=2, nn_seeds=2)


def test_a_machine_that_cannot_render_still_gets_the_report(tmp_path, monkeypatch):
    """The rollout videos come last and depend on OpenGL; without it the report says so and is whole."""
    from adroit_sim_node import render

    def no_gl(*args, **kwargs):
        raise RuntimeError("no OpenGL context")

    monkeypatch.setattr(render, "render_states", no_gl)
    settings = reduced(tmp_path, nn_ensemble=1)
    summary = Study(settings).run()
    report = (settings.out / "report.md").read_text()
    assert summary["rollout_videos"] == [] and "nearest_neighbor_success" in summary
    assert "could not be rendered on this machine** (RuntimeError: no OpenGL context)" in report
    assert not list((settings.out / "videos").glob("*.mp4"))
