"""How sure the study's success rates are: intervals and paired comparisons.

A success rate over 100 trials moves by several points from one study seed to
the next, so the report gives each rate on random
orientations a 95 % Wilson score interval, and compares policies where the
issue's targets compare them ("clearly below", "well below") on the trials
they share: every policy on random orientations plays the same headings with
the same initial-state seeds, so two policies' outcomes are paired, and the
exact McNemar test (a two-sided binomial test on the trials where exactly one of
them succeeds) says whether their difference is more than the luck of those
trials.

Over several studies (``adroit generalize --seed S``) the same figures pool their trials:

    adroit stats runs/generalize runs/seed1 runs/seed2
    adroit stats ... --parts 2 --figure pooled.png

and say where each policy fails: its failures in each condition's cell (the headings nearest
that condition, the ones nearest neighbor gives its local policy), or in each of ``--parts``
equal parts of every cell, and, with ``--figure``, the pooled success maps.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

from scipy import stats

from adroit_learner_node.generalize.figures import plot_map_grid, rate
from adroit_learner_node.generalize.plan import condition_angles, read_jsonl

LEVEL = 0.05
"""Significance level of a paired comparison's verdict (and 1 - the intervals' confidence)."""


COMPARISONS = (("nearest_neighbor", "best_local", "a single local policy against the switch over all of them "
                "(target: well below)"),
               ("nn_blind_touch", "nn_small", "the paper's 6x150 against its 4x80, the same inputs (target: the small "
                "one clearly below)"),
               ("nearest_neighbor", "nn_blind_touch", "the blind network against the controllers it imitates"),
               ("nn_full", "nn_blind_touch", "what the tube's pose adds to a network"),
               ("nn_blind_touch", "nn_proprio", "what touch adds (paper figure 20)"))
"""Paired comparisons on random orientations: (first, second, what it asks)."""


def interval(successes: int, trials: int, confidence: float = 1.0 - LEVEL) -> tuple[float, float]:
    """Wilson score interval of a success fraction; (0, 1) for no trials."""
    if not 0 <= successes <= trials:
        raise ValueError(f"successes: expected 0..{trials}, got {successes}")
    if trials == 0:
        return 0.0, 1.0
    ci = stats.binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def rows_interval(rows: Sequence[dict]) -> tuple[float, float]:
    """`interval` of trial rows' ``success``."""
    return interval(sum(bool(r["success"]) for r in rows), len(rows))


@dataclass(frozen=True)
class Paired:
    """Two policies on the same trials.

    Attributes:
        first, second: the policies' names.
        trials: trials both played.
        only_first, only_second: trials where one succeeded and the other did not.
        difference: first's success fraction minus second's.
        p_value: exact two-sided McNemar p (1 when no trial tells them apart).
    """

    first: str
    second: str
    trials: int
    only_first: int
    only_second: int
    difference: float
    p_value: float

    @property
    def verdict(self) -> str:
        """"above", "below" (at `LEVEL`) or "not told apart", of first against second."""
        if self.p_value >= LEVEL:
            return "not told apart"
        return "above" if self.difference > 0 else "below"

    def to_dict(self) -> dict:
        return {**asdict(self), "verdict": self.verdict}


def trial_key(row: dict) -> tuple[int, float, int]:
    """What makes two policies' trials the same trial: the study (`pooled`), the heading and the
    initial-state seed."""
    return int(row.get("study", 0)), float(row["yaw_deg"]), int(row["seed"])


def pooled(studies: Sequence[Sequence[dict]]) -> list[dict]:
    """One policy's trial rows from several studies as one set, each row tagged with its study's
    index so that `trial_key` tells the studies' trials apart."""
    return [dict(r, study=i) for i, rows in enumerate(studies) for r in rows]


def paired(first: str, first_rows: Sequence[dict], second: str, second_rows: Sequence[dict]) -> Paired:
    """The comparison of two policies' trial rows, paired by `trial_key`; ValueError, naming the
    policies, if they did not play the same trials."""
    a = {trial_key(r): bool(r["success"]) for r in first_rows}
    b = {trial_key(r): bool(r["success"]) for r in second_rows}
    if len(a) != len(first_rows) or len(b) != len(second_rows) or a.keys() != b.keys():
        raise ValueError(f"{first} and {second}: expected the same trials (heading, seed), got "
                         f"{len(first_rows)} and {len(second_rows)} rows, {len(a.keys() & b.keys())} shared")
    only_first = sum(a[k] and not b[k] for k in a)
    only_second = sum(b[k] and not a[k] for k in a)
    discordant = only_first + only_second
    p = float(stats.binomtest(only_first, discordant, 0.5).pvalue) if discordant else 1.0
    n = len(a)
    return Paired(first, second, n, only_first, only_second, (only_first - only_second) / n if n else 0.0, min(p, 1.0))


def study_rows(study: Path) -> dict[str, list[dict]]:
    """A finished study's trial rows on random orientations, by policy name (the best local policy's
    from figure 14); ValueError naming what is missing."""
    try:
        summary = json.loads((study / "summary.json").read_text())
        best = int(summary["best_local_condition"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{study}: not a finished generalization study (its summary.json: {exc})") from exc
    files = {p.stem: p for p in sorted((study / "evals" / "random").glob("*.jsonl"))}
    files["best_local"] = study / "evals" / "fig14_local_range" / f"c{best:02d}.jsonl"
    rows = {}
    for name, path in files.items():
        try:
            rows[name] = read_jsonl(path)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{study}: cannot read {path.relative_to(study)} ({exc})") from exc
    return rows


def study_cells(study: Path) -> tuple[int, float]:
    """A study's condition count and span (deg), from its study.json; ValueError naming what is wrong."""
    try:
        settings = json.loads((study / "study.json").read_text())
        n, span = int(settings["conditions"]), float(settings["span_deg"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{study}: cannot read its conditions from study.json ({exc})") from exc
    if n < 1 or not 0 < span <= 360:
        raise ValueError(f"{study}: study.json has conditions {n} and span_deg {span}")
    return n, span


@dataclass(frozen=True)
class Part:
    """Part `part` (of `parts`, counted from the low end) of condition `condition`'s cell: the
    requested headings from `lo_deg` (included) to `hi_deg`."""

    condition: int
    part: int
    lo_deg: float
    hi_deg: float

    @property
    def label(self) -> str:
        return f"c{self.condition:02d} {self.lo_deg:+g} to {self.hi_deg:+g}"


def cell_parts(n: int, span_deg: float, parts: int) -> list[Part]:
    """The `parts` equal parts of each of `n` equal cells over [-span/2, span/2], low end first."""
    if parts < 1:
        raise ValueError(f"parts: expected at least 1, got {parts}")
    width = span_deg / n / parts
    return [Part(i, k, -span_deg / 2 + width * (i * parts + k), -span_deg / 2 + width * (i * parts + k + 1))
            for i in range(n) for k in range(parts)]


def part_of(yaw_deg: float, n: int, span_deg: float, parts: int) -> int:
    """Index into `cell_parts` of a requested heading: its cell is the nearest condition's (the
    centers of `plan.condition_angles`); a heading outside the span counts in the end part."""
    j = int((yaw_deg + span_deg / 2) // (span_deg / (n * parts)))
    return min(max(j, 0), n * parts - 1)


def by_part(rows: Sequence[dict], n: int, span_deg: float, parts: int = 1) -> list[tuple[int, int]]:
    """(failures, trials) of trial rows in each of `cell_parts`, by their requested heading."""
    counts = [[0, 0] for _ in range(n * parts)]
    for r in rows:
        c = counts[part_of(float(r["yaw_deg"]), n, span_deg, parts)]
        c[0] += not r["success"]
        c[1] += 1
    return [(f, t) for f, t in counts]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("studies", nargs="+", type=Path, metavar="DIR",
                        help="study directories (adroit generalize --out)")
    parser.add_argument("--parts", type=int, default=1,
                        help="count the failures in this many equal parts of each condition's cell (default 1)")
    parser.add_argument("--figure", type=Path, help="write the pooled success maps to this PNG")


def run(args) -> int:
    """Print the pooled rates, comparisons and failures by cell (and draw the maps with ``--figure``)."""
    if args.parts < 1:
        raise ValueError(f"--parts: expected at least 1, got {args.parts}")
    if args.figure and not args.figure.parent.is_dir():
        raise ValueError(f"--figure {args.figure}: no directory {args.figure.parent} to write it in")
    each = [study_rows(d) for d in args.studies]
    cells = {d: study_cells(d) for d in args.studies}
    if len(set(cells.values())) > 1:
        raise ValueError("the studies have different conditions (conditions, span_deg): "
                         + ", ".join(f"{d} {c}" for d, c in cells.items()))
    conditions, span = cells[args.studies[0]]
    names = [n for n in each[0] if all(n in rows for rows in each)]
    print(f"{len(args.studies)} studies: " + ", ".join(str(d) for d in args.studies))
    rows = {n: pooled([r[n] for r in each]) for n in names}
    for n in names:
        k = sum(bool(r["success"]) for r in rows[n])
        lo, hi = rows_interval(rows[n])
        per = " / ".join(f"{100 * rate(r[n]):.0f}" for r in each)
        print(f"{n:18s} {k:4d} of {len(rows[n]):4d}  {100 * rate(rows[n]):5.1f} %  95 % interval "
              f"{100 * lo:5.1f}-{100 * hi:5.1f} %  (by study: {per} %)")
    for a, b, question in COMPARISONS:
        if a in rows and b in rows:
            c = paired(a, rows[a], b, rows[b])
            print(f"{a} against {b}: {100 * c.difference:+.1f} points, {c.only_first} trials only the first succeeds "
                  f"in and {c.only_second} only the second, p = {c.p_value:.2g}: {c.verdict} — {question}")
    counts = {name: by_part(rows[name], conditions, span, args.parts) for name in names}
    where = "each condition's cell" if args.parts == 1 else f"{args.parts} parts of each condition's cell"
    print(f"failures of trials by requested heading, in {where} (a cell: the headings nearest its condition):")
    print(f"{'cell (deg)':17s}" + "".join(f"  {name:>18s}" for name in names))
    for j, part in enumerate(cell_parts(conditions, span, args.parts)):
        print(f"{part.label:17s}" + "".join(f"  {f'{counts[name][j][0]} of {counts[name][j][1]}':>18s}"
                                             for name in names))
    if args.figure:
        marks = condition_angles(conditions, span)
        studies = f"{len(args.studies)} studies pooled" if len(args.studies) > 1 else "one study"
        plot_map_grid([(name, rows[name], marks) for name in names], args.figure,
                      f"{studies}: success (green) and failure (red) by initial heading", xlim=(-span / 2, span / 2))
        print(f"wrote {args.figure}")
    return 0
