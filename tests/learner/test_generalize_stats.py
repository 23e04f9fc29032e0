"""The study's intervals and paired comparisons against their closed forms."""

import argparse
import math

import pytest

from adroit_learner_node.generalize import stats


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    center = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return center - half, center + half


def test_the_interval_is_wilsons_score_interval():
    for k, n in ((83, 100), (62, 100), (0, 10), (10, 10), (1, 3)):
        assert stats.interval(k, n) == pytest.approx(_wilson(k, n), abs=1e-9), (k, n)
    lo, hi = stats.interval(83, 100)
    assert lo < 0.83 < hi and stats.interval(830, 1000)[1] - stats.interval(830, 1000)[0] < hi - lo
    assert stats.interval(0, 0) == (0.0, 1.0)
    assert stats.rows_interval([{"success": True}] * 3 + [{"success": False}]) == pytest.approx(_wilson(3, 4))
    with pytest.raises(ValueError, match="successes"):
        stats.interval(11, 10)


def run_stats(argv: list[str]) -> int:
    """`adroit stats ARGV`: the subcommand's own arguments and run."""
    parser = argparse.ArgumentParser(prog="adroit stats")
    stats.add_arguments(parser)
    return stats.run(parser.parse_args(argv))


def _rows(outcomes):
    return [{"yaw_deg": 3.0 * i, "angle_deg": 3.0 * i + 0.1, "seed": 1000 + i, "success": s} for i, s in enumerate(outcomes)]


def test_a_paired_comparison_is_the_exact_mcnemar_test_on_the_discordant_trials():
    """10 trials only the first policy succeeds in, none only the second, 5 both, 5 neither: the
    two-sided exact p is 2 * 0.5^10; the same counts the other way round are the mirror image; as many
    discordant trials each way, or none, tell nothing."""
    a = [True] * 10 + [True] * 5 + [False] * 5
    b = [False] * 10 + [True] * 5 + [False] * 5
    c = stats.paired("big", _rows(a), "small", _rows(b))
    assert (c.trials, c.only_first, c.only_second) == (20, 10, 0)
    assert c.difference == pytest.approx(0.5) and c.p_value == pytest.approx(2 * 0.5 ** 10)
    assert c.verdict == "above" and c.to_dict()["verdict"] == "above"
    back = stats.paired("small", _rows(b), "big", _rows(a))
    assert back.verdict == "below" and back.p_value == pytest.approx(c.p_value) and back.difference == -0.5
    even = stats.paired("x", _rows([True, False] * 3), "y", _rows([False, True] * 3))
    assert (even.only_first, even.only_second, even.p_value, even.verdict) == (3, 3, 1.0, "not told apart")
    same = stats.paired("x", _rows(a), "y", _rows(a))
    assert (same.p_value, same.difference, same.verdict) == (1.0, 0.0, "not told apart")
    # 4 to 0 is not enough at 0.05 (p = 0.125), 6 to 0 is (p = 0.03125).
    assert stats.paired("x", _rows([True] * 4), "y", _rows([False] * 4)).p_value == pytest.approx(0.125)
    assert stats.paired("x", _rows([True] * 6), "y", _rows([False] * 6)).verdict == "above"


def test_a_comparison_of_policies_that_played_different_trials_is_refused_by_name():
    rows = _rows([True, False, True])
    other = [dict(r, seed=r["seed"] + 1) for r in rows]
    with pytest.raises(ValueError, match="nn_small and nn_blind_touch: expected the same trials"):
        stats.paired("nn_small", rows, "nn_blind_touch", other)
    with pytest.raises(ValueError, match="expected the same trials"):
        stats.paired("x", rows, "y", rows + rows[:1])  # a trial twice


def _study(root, name, outcomes: dict, best=3, conditions=2, span_deg=18.0):
    """A finished study's files as `stats.study_rows` and `stats.study_cells` read them: summary.json,
    study.json's conditions and the trial rows."""
    import json

    d = root / name
    (d / "evals" / "random").mkdir(parents=True)
    (d / "evals" / "fig14_local_range").mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps({"best_local_condition": best}))
    (d / "study.json").write_text(json.dumps({"conditions": conditions, "span_deg": span_deg}))
    for policy, wins in outcomes.items():
        path = (d / "evals" / "fig14_local_range" / f"c{best:02d}.jsonl" if policy == "best_local"
                else d / "evals" / "random" / f"{policy}.jsonl")
        path.write_text("".join(json.dumps(r) + "\n" for r in _rows(wins)))
    return d


def test_studies_pool_their_trials_without_merging_those_that_share_a_heading_and_seed(tmp_path, capsys):
    """Two studies whose trials have the same headings and seeds (as `_rows` makes them) pool to
    twice the trials: 3 + 1 of 8 for nearest neighbor, and 2 trials only the blind network
    succeeds in against none only the small one (p = 0.5, not told apart); the best local policy's
    rows come from each study's own best condition; a directory that is not a finished study is
    refused by name."""
    from adroit_learner_node.generalize import stats

    a = _study(tmp_path, "a", {"nearest_neighbor": [True, True, True, False], "nn_blind_touch": [True] * 4,
                                "nn_small": [True, True, False, False], "best_local": [False] * 4})
    b = _study(tmp_path, "b", {"nearest_neighbor": [True, False, False, False], "nn_blind_touch": [True] * 4,
                                "nn_small": [True, True, True, True], "best_local": [False] * 4}, best=7)
    rows = stats.pooled([stats.study_rows(a)["nn_small"], stats.study_rows(b)["nn_small"]])
    assert len({stats.trial_key(r) for r in rows}) == 8
    assert run_stats([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "nearest_neighbor      4 of    8   50.0 %" in out and "(by study: 75 / 25 %)" in out
    assert "nn_blind_touch against nn_small: +25.0 points, 2 trials only the first" in out
    assert "p = 0.5: not told apart" in out
    assert "nearest_neighbor against best_local: +50.0 points, 4 trials only the first" in out
    with pytest.raises(ValueError, match="nowhere: not a finished generalization study"):
        run_stats([str(a), str(tmp_path / "nowhere")])


def test_cells_and_their_parts_split_the_span_at_the_midpoints_between_conditions():
    """Ten conditions over 180 deg (centers -81 ... +81): a heading belongs to its nearest condition's
    cell, the cell's halves meet at the condition, and headings at or beyond the span's ends count
    in the end parts."""
    from adroit_learner_node.generalize.plan import condition_angles

    centers = condition_angles(10, 180.0)
    for yaw in (-90.0, -85.0, -72.5, -10.0, 44.0, 80.9, 89.9):
        cell = stats.part_of(yaw, 10, 180.0, 1)
        assert cell == min(range(10), key=lambda i: abs(centers[i] - yaw)), yaw
    parts = stats.cell_parts(10, 180.0, 2)
    assert [(p.condition, p.part, p.lo_deg, p.hi_deg) for p in parts[-2:]] == [(9, 0, 72.0, 81.0), (9, 1, 81.0, 90.0)]
    assert parts[0].label == "c00 -90 to -81" and stats.part_of(0.0, 10, 180.0, 1) == 5  # a cell holds its low end
    assert [stats.part_of(y, 10, 180.0, 2) for y in (-95.0, -90.0, -81.0, 80.99, 81.0, 90.0, 95.0)] == [0, 0, 1, 18, 19, 19, 19]
    rows = [{"yaw_deg": y, "success": s} for y, s in ((-88.0, False), (-80.0, True), (85.0, False), (86.0, False),
                                                      (75.0, True), (75.5, False))]
    counts = stats.by_part(rows, 10, 180.0, 2)
    assert counts[0] == (1, 1) and counts[1] == (0, 1) and counts[18] == (1, 2) and counts[19] == (2, 2)
    assert sum(t for _, t in counts) == len(rows) and sum(f for f, _ in counts) == 4
    with pytest.raises(ValueError, match="parts: expected at least 1, got 0"):
        stats.cell_parts(10, 180.0, 0)


def test_the_pooled_failures_are_counted_by_cell_and_drawn(tmp_path, capsys):
    """Two studies of two conditions over 18 deg (cells -9 ... 0 and 0 ... +9; `_rows` puts the trials
    at 0, 3, 6 and 9 deg, all in the upper cell): nearest neighbor's 4 failures of 8 are all there,
    in its upper half with --parts 2 (4.5 deg and up: 3 of 4) and lower half (1 of 4); --figure writes
    the maps; studies of different conditions are refused, naming them."""
    a = _study(tmp_path, "a", {"nearest_neighbor": [True, True, True, False], "best_local": [False] * 4})
    b = _study(tmp_path, "b", {"nearest_neighbor": [True, False, False, False], "best_local": [False] * 4})
    assert run_stats([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    table = out[out.index("cell (deg)"):].splitlines()
    assert table[0].split() == ["cell", "(deg)", "nearest_neighbor", "best_local"]
    assert table[1].split() == ["c00", "-9", "to", "+0", "0", "of", "0", "0", "of", "0"]
    assert table[2].split() == ["c01", "+0", "to", "+9", "4", "of", "8", "8", "of", "8"]
    figure = tmp_path / "pooled.png"
    assert run_stats([str(a), str(b), "--parts", "2", "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    table = out[out.index("cell (deg)"):].splitlines()
    assert [line.split()[:8] for line in table[3:5]] == [["c01", "+0", "to", "+4.5", "1", "of", "4", "4"],
                                                        ["c01", "+4.5", "to", "+9", "3", "of", "4", "4"]]
    assert figure.stat().st_size > 10_000 and figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="different conditions"):
        run_stats([str(a), str(_study(tmp_path, "c", {"nearest_neighbor": [True] * 4, "best_local": [True] * 4},
                                                conditions=3))])
    with pytest.raises(ValueError, match="--parts: expected at least 1, got 0"):
        run_stats([str(a), "--parts", "0"])
    with pytest.raises(ValueError, match="no directory"):
        run_stats([str(a), "--figure", str(tmp_path / "nowhere" / "f.png")])
    assert not (tmp_path / "nowhere").exists()
    d = _study(tmp_path, "d", {"nearest_neighbor": [True] * 4, "best_local": [True] * 4})
    (d / "study.json").unlink()
    with pytest.raises(ValueError, match="d: cannot read its conditions from study.json"):
        run_stats([str(a), str(d)])
