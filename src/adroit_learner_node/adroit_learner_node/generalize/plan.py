"""What a generalization study runs and where it keeps it: headings, directory layout, trials.

A study directory (``adroit generalize --out DIR``) holds:

* ``study.json``: the settings the artifacts depend on (`StudySettings.identity`) and the study
  file's settings (``config``);
* ``conditions/cNN/``: the demonstration (``demo.npz``), its open-loop replay (``replay.npz``),
  the teleop law the learning starts from (``start.npz``), the learning run (``run/``), the
  local policy (``local.npz``) and the networks' data (``samples.npz``);
* ``networks/``: every training of every network and its record; ``policies/``: the deployed
  networks and the nearest-neighbor set;
* ``evals/<group>/<label>.jsonl``: the trial rows of each evaluation (`Evaluation`);
* ``figures/``, ``tables/``, ``videos/``, ``report.md``, ``summary.json`` and ``timings.json``.

Every trial's heading and seed derive from the study seed (`adroit_learner_node.seeds`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adroit_msgs_py.policy_payloads import with_time
from adroit_learner_node import seeds
from adroit_learner_node.demo.operator import ScriptedOperator
from adroit_learner_node.generalize import trials as tr
from adroit_learner_node.generalize.figures import rate
from adroit_learner_node.generalize.settings import NetworkSpec, StudySettings

NEAREST_NEIGHBOR = "nearest_neighbor"
"""The policy name of the nearest-neighbor set over the local policies."""
BLIND_NETWORK = "nn_blind_touch"
"""The network that the cross-validation and the videos show beside nearest neighbor."""
CELL_POLICIES = {"fig12a_demo": "replay.npz", "fig12b_local": "local.npz", "fig12c_start": "start.npz"}
"""The policy file each evaluation group of a condition's own cell (figure 12) evaluates."""


def condition_angles(n: int, span_deg: float) -> list[float]:
    """(n,) headings, deg: centers of n equal cells over [-span/2, span/2]."""
    return [round(-span_deg / 2 + span_deg * (i + 0.5) / n, 6) for i in range(n)]


def named_conditions(n: int) -> list[int]:
    """Four conditions spread over the range (fewer if n < 4): the cross-validation's columns."""
    return sorted({int(round(v)) for v in np.linspace(0, n - 1, min(4, n))})


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


@dataclass(frozen=True)
class Evaluation:
    """Trials of one policy, written to ``evals/<group>/<label>.jsonl``."""

    group: str
    label: str
    specs: tuple[tr.TrialSpec, ...]


class StudyPlan:
    """The headings, files and trials of one study (its settings `s`, its directory `out`)."""

    def __init__(self, settings: StudySettings):
        self.s = settings
        self.out = Path(settings.out)
        self.angles = condition_angles(settings.conditions, settings.span_deg)
        self.half_cell = settings.span_deg / (2 * settings.conditions)
        self.random_angles = seeds.uniform_headings(settings.trials, -settings.span_deg / 2,
                                                    settings.span_deg / 2, settings.seed, 1)

    @property
    def horizon(self) -> int:
        """T of every episode: `StudySettings.horizon`, else the scripted demonstration's length."""

        return self.s.horizon or ScriptedOperator(0.0).steps

    # paths
    def cdir(self, i: int) -> Path:
        return self.out / "conditions" / f"c{i:02d}"

    def path(self, i: int, name: str) -> Path:
        return self.cdir(i) / name

    def net_policy(self, name: str) -> Path:
        return self.out / "policies" / f"{name}.npz"

    def net_report(self, name: str) -> Path:
        """The deployed network's training record (the report reads it)."""
        return self.out / "networks" / f"{name}.json"

    def candidate(self, name: str, j: int) -> tuple[Path, Path]:
        """(policy, training report) of a network's j-th training; with one training, the network's own files."""
        if self.s.trainings == 1:
            return self.net_policy(name), self.net_report(name)
        return self.out / "networks" / f"{name}_seed{j}.npz", self.out / "networks" / f"{name}_seed{j}.json"

    def eval_path(self, ev: Evaluation) -> Path:
        return self.out / "evals" / ev.group / f"{ev.label}.jsonl"

    def results(self, group: str, label: str) -> list[dict]:
        return read_jsonl(self.out / "evals" / group / f"{label}.jsonl")

    # the networks
    def selector(self, net: NetworkSpec) -> str:
        """The inputs of `net` in this study: its selector, followed by the control step with `nn_time`."""
        return with_time(net.selector) if self.s.nn_time else net.selector

    def distill_config(self, net: NetworkSpec, j: int = 0):
        """The `DistillConfig` of one network's j-th training (torch is imported only here and in the workers)."""
        from adroit_learner_node.generalize.distill import DistillConfig

        return DistillConfig(self.selector(net), net.hidden_layers, net.width, max_epochs=self.s.max_epochs,
                             seed=seeds.network_training(self.s.seed, j), augment=self.s.nn_augment,
                             augment_scale=self.s.nn_augment_scale)

    def global_policies(self) -> list[str]:
        """The policies evaluated on random orientations: nearest neighbor and every network."""
        return [NEAREST_NEIGHBOR, *(n.name for n in self.s.networks)]

    # headings and seeds
    def seed0(self, block: int) -> int:
        return seeds.generalization_block(self.s.seed, block)

    def sample_seed(self, i: int, k: int) -> int:
        """Seed of the k-th episode of condition i's local policy in the networks' data."""
        return seeds.generalization_sample(self.s.seed, i, k)

    def cell_angles(self, i: int, n: int, stream: int) -> list[float]:
        """(n,) headings uniform within +- half a cell of condition i, drawn from the study's seed and `stream`."""
        a = self.angles[i]
        return seeds.uniform_headings(n, a - self.half_cell, a + self.half_cell, self.s.seed, stream, i)

    def neighborhood(self, i: int) -> list[float]:
        return self.cell_angles(i, self.s.trials, 2)

    def data_angles(self, i: int) -> list[float]:
        """The headings of condition i's episodes in the networks' data (`StudySettings.nn_data_cell`)."""
        if not self.s.nn_data_cell:
            return [self.angles[i]] * self.s.nn_samples
        return self.cell_angles(i, self.s.nn_samples, 5)

    # evaluations
    def specs(self, policy: Path, angles: list[float], seed0: int, noise: float, cost_of: int | None) -> tuple:
        demo = str(self.path(cost_of, "demo.npz")) if cost_of is not None else ""
        return tuple(tr.TrialSpec(str(policy), a, seed0 + k, noise, demo, ticks=self.horizon)
                     for k, a in enumerate(angles))

    def first_evaluations(self) -> list[Evaluation]:
        """Figures 12a, 12b (and the learner's start beside it), 14, 15, 17-20 and the cross-validation
        cells at named conditions."""
        s = self.s
        evs = [self.cell_evaluation(group, i) for i in range(s.conditions) for group in CELL_POLICIES]
        for i in range(s.conditions):
            evs.append(Evaluation("fig14_local_range", f"c{i:02d}", self.specs(
                self.path(i, "local.npz"), self.random_angles, self.seed0(0), s.init_noise, i)))
        for name in self.global_policies():
            evs.append(Evaluation("random", name, self.specs(self.net_policy(name), self.random_angles,
                                                             self.seed0(0), s.init_noise, None)))
        for label, policy in self.cv_rows():
            for j in named_conditions(s.conditions):
                evs.append(Evaluation("cross_validation", f"{label}@c{j:02d}", self.specs(
                    policy, [self.angles[j]] * s.cell_trials, self.seed0(200 + j), s.init_noise, j)))
        return evs

    def cell_evaluation(self, group: str, i: int) -> Evaluation:
        """Condition i's policy of `group` (`CELL_POLICIES`) in its own cell: the same headings and seeds
        for the demonstration's replay, the local policy and its start."""
        return Evaluation(group, f"c{i:02d}", self.specs(self.path(i, CELL_POLICIES[group]), self.neighborhood(i),
                                                         self.seed0(10 + i), self.s.init_noise, i))

    def cv_rows(self) -> list[tuple[str, Path]]:
        """(label, policy) rows of the cross-validation table: every local policy, nearest neighbor, blind network."""
        rows = [(f"local c{i:02d}", self.path(i, "local.npz")) for i in range(self.s.conditions)]
        rows.append(("nearest neighbor", self.net_policy(NEAREST_NEIGHBOR)))
        blind = [n.name for n in self.s.networks if n.name == BLIND_NETWORK]
        return rows + [(name, self.net_policy(name)) for name in blind]

    def caveat_evaluations(self) -> list[Evaluation]:
        """The paper's caveat: the same random orientations with the initial hand pose randomized."""
        evs = [Evaluation("caveat", n, self.specs(self.net_policy(n), self.random_angles, self.seed0(0),
                                                  self.s.caveat_noise, None)) for n in self.global_policies()]
        best = self.best_local()
        evs.append(Evaluation("caveat", "best_local", self.specs(self.path(best, "local.npz"), self.random_angles,
                                                                 self.seed0(0), self.s.caveat_noise, None)))
        return evs

    def selection_evaluations(self) -> list[Evaluation]:
        """Closed-loop trials of every candidate network on the selection headings."""
        angles = seeds.uniform_headings(self.s.nn_select_trials, -self.s.span_deg / 2, self.s.span_deg / 2,
                                        self.s.seed, 3)
        return [Evaluation("selection", f"{n.name}_seed{j}", self.specs(self.candidate(n.name, j)[0], angles,
                                                                         self.seed0(300), self.s.init_noise, None))
                for n in self.s.networks for j in range(self.s.nn_seeds)]

    def best_local(self) -> int:
        """The local policy with the highest success over the whole range (figure 14)."""
        rates = [rate(self.results("fig14_local_range", f"c{i:02d}")) for i in range(self.s.conditions)]
        return int(np.argmax(rates))
