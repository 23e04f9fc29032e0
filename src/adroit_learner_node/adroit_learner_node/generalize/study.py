"""``adroit generalize``: the paper's section 8 as one resumable study.

    adroit generalize --out DIR [--config STUDY.yaml] [--seed S] [--conditions N] [--span-deg D]
                      [--iterations K] [--samples N] [--trials M] [--workers W] [--cluster ADDRESS]
                      [--no-video] [--resume]

The study file (`settings.DEFAULT_CONFIG` unless ``--config``) holds every setting; the options
override the few that are varied most. `Study.run` runs the stages (`stages`) in a pool of
`workers` processes (or as a Ray cluster's tasks, ``--cluster``), each stage skipping the artifacts that exist (``--resume``), then writes the
figures, tables, ``report.md`` and ``summary.json`` (`report`); one progress bar shows the whole
study. `measure_cell` measures one condition's demonstration as the study does, without a study.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_learner_node.cluster import cluster_address
from adroit_learner_node.demo.operator import ScriptedOperator, demonstrate
from adroit_learner_node.generalize import stages, trials as tr
from adroit_learner_node.generalize.figures import rate
from adroit_learner_node.generalize.plan import StudyPlan, named_conditions
from adroit_learner_node.generalize.report import write_report
from adroit_learner_node.generalize.settings import SettingError, StudySettings, load_settings
from adroit_learner_node.outputs import atomic_write_text
from adroit_learner_node.progress import Progress
from adroit_learner_node.tasks import pickup

STAGES = (("1/6 demonstrations", stages.demos), ("2/6 local policies", stages.local_policies),
          ("3/6 network data", stages.network_data), ("4/6 networks", stages.networks),
          ("5/6 evaluations", stages.evaluations))
"""The stages before the report, by the names the progress bar and ``timings.json`` give them."""


class Study(StudyPlan):
    """One study: its plan (`StudyPlan`), run stage by stage, and its report."""

    def __init__(self, settings: StudySettings):
        super().__init__(settings)
        self.timings: dict[str, float] = {}

    def learning_jobs(self) -> list[stages.LearnJob]:
        """The jobs of the local policies' learning, one per condition."""
        return stages.learning_jobs(self)

    def prepare(self) -> None:
        """Check the directory (a study there must have the same settings, and `resume`), make its
        folders and write ``study.json``: the settings' identity and the study file's settings."""
        if self.out.exists() and not self.out.is_dir():
            raise NotADirectoryError(f"--out {self.out}: exists and is not a directory")
        info = self.out / "study.json"
        now = self.s.identity()
        if info.exists():
            if not self.s.resume:
                raise FileExistsError(f"{self.out} already holds a study; pass --resume or choose another --out")
            before = json.loads(info.read_text())
            before.pop("config", None)
            if before != now:
                differ = sorted(k for k in set(before) | set(now) if before.get(k) != now.get(k))
                raise ValueError(f"{info}: the study there was run with other settings ({', '.join(differ)}); "
                                 "choose another --out")
        for d in ["policies", "evals", "figures", "tables", "networks"]:
            (self.out / d).mkdir(parents=True, exist_ok=True)
        for i in range(self.s.conditions):
            self.cdir(i).mkdir(parents=True, exist_ok=True)
        source = None if self.s.config_file is None else str(self.s.config_file)
        atomic_write_text(info, json.dumps({**now, "config": {"file": source, "settings": self.s.config()}},
                                           indent=1) + "\n")

    def run(self) -> dict:
        """Every stage, then the report; returns summary.json's content."""
        self.prepare()
        with Progress(self.total_units(), "", "u") as progress:
            with tr.TrialPool(self.s.workers, self.s.cluster) as pool:
                for name, stage in STAGES:
                    progress.stage(name)
                    start = time.monotonic()
                    stage(self, pool, progress)
                    self.timings = stages.record_time(self.out, name, time.monotonic() - start)
            progress.stage("6/6 report")
            return write_report(self, self.timings)

    def total_units(self) -> float:
        """The whole study's work in progress units (`stages.WORK_UNITS`)."""
        s, u = self.s, stages.WORK_UNITS
        n_eval = s.conditions * s.trials * 4 + s.trials * (3 + 2 * len(s.networks))
        n_eval += (s.conditions + 2) * len(named_conditions(s.conditions)) * s.cell_trials
        if s.nn_seeds > 1:
            n_eval += len(s.networks) * s.nn_seeds * s.nn_select_trials
        return (s.conditions * (u["demo"] + u["iteration"] * s.iterations + s.nn_samples)
                + u["network"] * len(s.networks) * s.trainings + n_eval)


# -- one condition's demonstration, measured as the study measures it -------------------------------


@dataclass(frozen=True)
class CellMeasure:
    """A demonstration's results in its condition's cell (`measure_cell`).

    Attributes:
        heading_deg, half_cell_deg: the condition's heading and the cell's half-width, deg.
        demo_success: whether the demonstration itself picks the tube up (the success rule).
        rows: the trial rows of each evaluation group (figure 12c's, and 12b's if learned).
    """

    heading_deg: float
    half_cell_deg: float
    demo_success: bool
    rows: dict[str, list[dict]]

    def success(self, group: str) -> float:
        return rate(self.rows[group])

    def by_part(self, group: str, parts: int = 6) -> list[tuple[int, int]]:
        """(successes, trials) in each of `parts` equal parts of the cell, from its lowest heading up."""
        lo, width = self.heading_deg - self.half_cell_deg, 2 * self.half_cell_deg / parts
        counts = [[0, 0] for _ in range(parts)]
        for r in self.rows[group]:
            part = counts[min(parts - 1, max(0, int((r["yaw_deg"] - lo) // width)))]
            part[0] += int(r["success"])
            part[1] += 1
        return [(a, b) for a, b in counts]


def measure_cell(settings: StudySettings, i: int, strategy=None, pool: tr.TrialPool | None = None,
                 learn: bool = False, only: Sequence[int] | None = None) -> CellMeasure:
    """Condition i demonstrated by `strategy` (an operator `Strategy`; None: the practiced one that
    the study's operator plays), measured in its cell exactly as the study measures it.

    In `settings.out`, a directory of its own, the demonstration is recorded, its teleop law
    written down (`stages.start_job`) and, with `learn`, the local policy learned from it
    (`stages.learn_job`); each is evaluated on condition i's cell trials (`StudyPlan.cell_evaluation`:
    figure 12c's, and 12b's), so for the practiced strategy the rows are the study's own. `only`:
    the indices of the cell's trials to run (None: all), so two strategies can be compared on the
    trials where they differ. Refuses a directory that already holds a measurement of condition i,
    and indices outside the cell's trials.
    """
    study = StudyPlan(settings)
    if not 0 <= i < settings.conditions:
        raise ValueError(f"condition {i}: the study has conditions 0..{settings.conditions - 1}")
    if study.path(i, "demo.npz").exists():
        raise FileExistsError(f"{study.cdir(i)} already holds a measurement; choose another directory")
    if only is not None and not all(0 <= k < settings.trials for k in only):
        raise ValueError(f"only: trial indices must be in 0..{settings.trials - 1}, got {list(only)}")
    study.cdir(i).mkdir(parents=True, exist_ok=True)
    yaw = math.radians(study.angles[i])
    demo = demonstrate(yaw, None if strategy is None else ScriptedOperator(yaw, strategy))
    tr.save_demo(study.path(i, "demo.npz"), demo)
    job = stages.learning_jobs(study)[i]
    stages.start_job(job)
    groups = ["fig12c_start"]
    if learn:
        stages.learn_job(job)
        groups.append("fig12b_local")
    with tr.TrialPool(1) if pool is None else nullcontext(pool) as trials:
        specs = {g: study.cell_evaluation(g, i).specs for g in groups}
        rows = {g: trials.map(tr.run_trial, v if only is None else [v[k] for k in only]) for g, v in specs.items()}
    return CellMeasure(study.angles[i], study.half_cell, bool(pickup.evaluate(demo.x, HAND_OBJECT).success), rows)


# -- the command line -----------------------------------------------------------------------------


OPTIONS = {"seed": "--seed", "conditions": "--conditions", "span_deg": "--span-deg", "iterations": "--iterations",
           "samples": "--samples", "trials": "--trials", "workers": "--workers", "cluster": "--cluster",
           "videos": "--no-video",
           "out": "--out", "resume": "--resume"}
"""The settings that options give, by setting; every other setting is the study file's."""
SUMMARY_KEYS = ("nearest_neighbor_success", "nn_full_success", "nn_blind_touch_success", "nn_small_success",
                "nn_proprio_success", "best_local_success")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = StudySettings(out=Path("."))

    def default(key: str) -> str:
        return f"(default: the study file's; {getattr(d, key)} in the default study)"

    parser.add_argument("--config", type=Path, default=None, metavar="STUDY.yaml",
                        help="the study file: every setting of the study, echoed into DIR/study.json "
                             "(default: the package's generalize/data/study.yaml)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="study directory")
    parser.add_argument("--seed", type=int, default=None, help=f"study seed, 0..999 {default('seed')}")
    parser.add_argument("--conditions", type=int, default=None, help=f"tube headings {default('conditions')}")
    parser.add_argument("--span-deg", type=float, default=None, help=f"range they span, deg {default('span_deg')}")
    parser.add_argument("--iterations", type=int, default=None, help=f"per local policy {default('iterations')}")
    parser.add_argument("--samples", type=int, default=None, help=f"episodes per iteration {default('samples')}")
    parser.add_argument("--trials", type=int, default=None, help=f"per evaluation {default('trials')}")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: cores)")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="run the study's jobs as tasks of the Ray cluster at ADDRESS (host:port; "
                             "default RAY_ADDRESS if set, else local processes)")
    parser.add_argument("--no-video", action="store_true", help="no rollout videos in the report")
    parser.add_argument("--resume", action="store_true", help="continue the study in --out")


def settings_from_args(args) -> StudySettings:
    """The study file's settings with the options' overrides; ValueError naming the option or the file's key."""
    given = {key: getattr(args, key) for key in ("seed", "conditions", "span_deg", "iterations", "samples", "trials")
             if getattr(args, key) is not None}
    if args.no_video:
        given["videos"] = 0
    runtime = {"out": args.out, "resume": bool(args.resume)}
    if args.workers is not None:
        runtime["workers"] = args.workers
    runtime["cluster"] = cluster_address(args.cluster)
    try:
        return load_settings(args.config, given, **runtime)
    except SettingError as exc:
        names = [OPTIONS[k] if k in given or k in runtime else k for k in exc.keys]
        raise ValueError(f"{' and '.join(names)}: {exc.detail}") from None


def run(args) -> int:
    settings = settings_from_args(args)
    start = time.monotonic()
    summary = Study(settings).run()
    print(json.dumps({k: summary.get(k) for k in SUMMARY_KEYS}))
    print(f"done in {time.monotonic() - start:.0f} s; report: {settings.out / 'report.md'}")
    return 0
