"""How sure the study's success rates are: intervals and paired comparisons.

A success rate over 100 trials moves by several points from one study seed to
the next (docs/generalize.md), so the report gives each rate on random
orientations a 95 % Wilson score interval, and compares policies where the
issue's targets compare them ("clearly below", "well below") on the trials
they share: every policy on random orientations plays the same headings with
the same initial-state seeds, so two policies' outcomes are paired, and the
exact McNemar test (a two-sided binomial test on the trials where exactly one of
them succeeds) says whether their difference is more than the luck of those
trials.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Sequence

from scipy import stats

LEVEL = 0.05
"""Significance level of a paired comparison's verdict (and 1 - the intervals' confidence)."""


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


def trial_key(row: dict) -> tuple[float, int]:
    """What makes two policies' trials the same trial: the heading and the initial-state seed."""
    return float(row["yaw_deg"]), int(row["seed"])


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
