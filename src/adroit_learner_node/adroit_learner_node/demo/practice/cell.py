"""A strategy measured where the generalization study uses it: its teleop law over a study cell.

`measure` (``adroit practice --cell DIR``) measures one strategy at the study condition of a
heading, as the study measures it (`generalize.study.measure_cell`); `cell_scorer` turns that
measure into the score of ``--method cell``'s coordinate search.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
from pathlib import Path

from adroit_learner_node.demo.strategy import Strategy
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.generalize.plan import StudyPlan
from adroit_learner_node.generalize.settings import StudySettings
from adroit_learner_node.generalize.study import measure_cell
from adroit_learner_node.outputs import atomic_write_text

GROUPS = (("fig12c_start", "teleop law (figure 12c)"), ("fig12b_local", "local policy (figure 12b)"))
"""The evaluation groups a cell measure may hold, and how they are printed."""


def condition_of(heading_deg: float, angles, option: str = "--cell and --method cell") -> int:
    """Index of the study condition at `heading_deg`; a ValueError naming the conditions otherwise."""
    found = [i for i, a in enumerate(angles) if math.isclose(a, heading_deg, abs_tol=1e-6)]
    if not found:
        raise ValueError(f"--heading {heading_deg:g}: {option} work at a condition of the study, "
                         "whose headings are " + ", ".join(f"{a:g}" for a in angles) + " deg")
    return found[0]


def cell_scorer(heading_deg: float, study_seed: int = 3, trials: int = 100, pool=None):
    """`score(strategy)`: the success of its teleop law over the default study's cell of `heading_deg`
    on study seed `study_seed`'s cell trials (`measure_cell`, in a scratch directory), on the trial
    pool `pool` (None: in process)."""
    settings = StudySettings(out=Path("."), seed=study_seed, trials=trials)
    i = condition_of(heading_deg, StudyPlan(settings).angles)

    def score(strategy: Strategy) -> float:
        with tempfile.TemporaryDirectory() as d:
            cell = measure_cell(dataclasses.replace(settings, out=Path(d)), i, strategy, pool)
        return cell.success("fig12c_start")

    return score


def measure(heading_deg: float, strategy: Strategy | None, out: Path, study_seed: int = 0, learn: bool = False,
            trials: int = 100, workers: int = 1) -> int:
    """``--cell``: `measure_cell` at the default study's condition of `heading_deg` (`strategy` None:
    the library's, which the operator plays); prints the success by sixth of the cell and writes
    ``out/cell.json``."""
    try:
        settings = StudySettings(out=out, seed=study_seed, trials=trials, workers=workers)
    except ValueError as exc:
        raise ValueError(f"--cell: {exc}") from exc
    i = condition_of(heading_deg, StudyPlan(settings).angles)
    try:
        with tr.TrialPool(workers) as pool:
            cell = measure_cell(settings, i, strategy, pool, learn)
    except FileExistsError as exc:
        raise ValueError(f"--cell: {exc}") from exc
    lo = cell.heading_deg - cell.half_cell_deg
    print(f"condition c{i:02d} at {cell.heading_deg:g} deg (cell {lo:g} to {cell.heading_deg + cell.half_cell_deg:g} "
          f"deg, study seed {study_seed}): its demonstration {'succeeds' if cell.demo_success else 'fails'}")
    record = {"heading_deg": cell.heading_deg, "condition": i, "study_seed": study_seed,
              "strategy": None if strategy is None else dataclasses.asdict(strategy),
              "demo_success": cell.demo_success, "groups": {}}
    for group, label in GROUPS:
        if group in cell.rows:
            parts = cell.by_part(group)
            record["groups"][group] = {"success": cell.success(group), "trials": len(cell.rows[group]),
                                       "by_part": parts}
            print(f"{label}: {100 * cell.success(group):.0f} % of {len(cell.rows[group])} trials; by sixth of "
                  f"the cell from {lo:g} deg: " + " ".join(f"{a}/{b}" for a, b in parts))
    atomic_write_text(Path(out) / "cell.json", json.dumps(record, indent=1) + "\n")
    return 0
