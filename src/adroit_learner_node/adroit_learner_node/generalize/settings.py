"""The settings of a generalization study, and the YAML study file they are read from.

A study file (``adroit generalize --config FILE.yaml``) is a mapping of `StudySettings`'s keys
(every field except ``out``, ``workers``, ``resume`` and ``config_file``, which belong to one
invocation); a key it leaves out keeps its default. The default study is `DEFAULT_CONFIG`,
shipped in the package, whose values are the dataclass's defaults. A misspelt key, or a value
outside its range, is refused with a message naming the key and the file.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import yaml

from adroit_msgs_py.policy_payloads import SELECTOR_FULL_STATE, SELECTOR_PROPRIO, SELECTOR_PROPRIO_TOUCH
from adroit_learner_node.algorithm.config import OVER_BUDGET, TrajOptConfig
from adroit_learner_node.demo import operator
from adroit_learner_node.generalize.trials import default_workers
from adroit_learner_node.tasks.pickup import DEMO_INITS, DEMO_VARIANCE

DEFAULT_CONFIG = Path(__file__).parent / "data" / "study.yaml"
"""The default study file: the paper's section 8 with this project's defaults."""


@dataclass(frozen=True)
class NetworkSpec:
    """One network of the study: name, inputs, size, and the paper's figure and number."""

    name: str
    selector: str
    hidden_layers: int
    width: int
    paper_figure: str
    paper_success: float | None
    paper_note: str


NETWORKS: tuple[NetworkSpec, ...] = (
    NetworkSpec("nn_full", SELECTOR_FULL_STATE, 6, 150, "17", None,
                "below nearest neighbor (no number given)"),
    NetworkSpec("nn_blind_touch", SELECTOR_PROPRIO_TOUCH, 6, 150, "18", 0.74, "74 %"),
    NetworkSpec("nn_small", SELECTOR_PROPRIO_TOUCH, 4, 80, "19", None, "clearly below the 6x150 network"),
    NetworkSpec("nn_proprio", SELECTOR_PROPRIO, 6, 150, "20", None, "nearly the same as with touch (~74 %)"),
)
"""The paper's networks (figures 17-20)."""
NETWORK_SELECTORS = (SELECTOR_FULL_STATE, SELECTOR_PROPRIO_TOUCH, SELECTOR_PROPRIO)
NETWORK_SAMPLES = ("successful", "all")
"""Which episodes of the local policies the networks learn from (`StudySettings.network_samples`)."""
DEVICES = ("auto", "cpu", "cuda")
"""Where the networks train (`StudySettings.device`, `distill.train`): "auto" is a GPU when torch
sees one, else the CPU."""
RESERVED_NAMES = ("nearest_neighbor", "best_local")
"""Policy names the report gives to other policies; no network may take them."""


class SettingError(ValueError):
    """A setting out of its range; `keys` names the settings, the message starts with them."""

    def __init__(self, keys: str | tuple[str, ...], detail: str):
        self.keys = (keys,) if isinstance(keys, str) else tuple(keys)
        self.detail = detail
        super().__init__(f"{' and '.join(self.keys)}: {detail}")


def _require(ok: bool, keys: str | tuple[str, ...], detail: str) -> None:
    if not ok:
        raise SettingError(keys, detail)


@dataclass(frozen=True)
class StudySettings:
    """Everything the study's results depend on (`videos`, `workers`, `resume` and `config_file` excepted).

    Attributes:
        out: the study directory.
        conditions, span_deg: tube headings, the centers of `conditions` equal cells over
            [-span/2, span/2] deg (a tube has no front: -90 and 90 deg are the same tube).
        iterations, samples: of each local policy's learning run (paper: 10 iterations, N = 5).
        kl_step: the local policies' KL budget per time step (epsilon = kl_step * T).
        over_budget: the local policies' `TrajOptConfig.over_budget` ("keep" or "nearest").
        local_init: the local policies' first controller (`pickup.DEMO_INITS`): "teleop", the
            teleop law of the demonstration, or "commands", its commands (the paper's).
        local_variance: that controller's exploration variance (valve units^2,
            `pickup.DEMO_VARIANCE`).
        trials: per evaluation cell (neighborhood, whole range, random orientations).
        cv_trials: per cross-validation cell at a named condition (None: trials // 5, >= 2).
        nn_samples: episodes of each local policy in the networks' training data (paper: 50).
        nn_noise_scale: multiplier of the local policies' exploration noise (std) in those episodes.
        nn_augment, nn_augment_scale: perturbed copies of every step of the networks' data, within
            `nn_augment_scale` times the local policy's spread, labeled by its controller
            (`distill.augment_dataset`; 0 copies = the paper's plain regression).
        nn_seeds, nn_select_trials: trainings per network, the most successful in `nn_select_trials`
            closed-loop trials on headings of their own kept (1 = a single training).
        nn_ensemble: trainings averaged into each network, merged into one wider MLP
            (`distill.ensemble`; 1 = a single training). Not together with `nn_seeds` > 1.
        nn_time: the networks also take the episode's control step (the ``+time`` selectors).
        learn_cell: each local policy learns from episodes spread over its cell (headings and
            `init_noise` from the first iteration; False = all at its condition's heading).
        nn_data_cell: the networks' data episodes start at headings over each condition's cell.
        horizon: episode length T, control steps (None: the demonstration's).
        init_noise: initial-state noise of every trial, fraction of each variable's range.
        caveat_noise: the randomized initial state of the caveat study, the same way.
        networks: the networks to distill; max_epochs bounds their training.
        device: where they train (`DEVICES`; "auto": a GPU when torch sees one). Each device is
            deterministic for a seed; a GPU's networks differ from the CPU's by rounding.
        network_samples: "all" (every episode of every local policy, as the paper) or
            "successful" (those that pick the tube up; all if fewer than two do).
        seed: study seed (0 <= seed < 1000).
        videos: rollout videos in the report, at this many named conditions (0..4).
        workers: processes; resume: continue in an existing `out`.
        cluster: a Ray cluster's address whose tasks run the study's jobs (None: `workers` local
            processes); the results are the same.
        config_file: the study file the settings were read from (None: built in code).
    """

    out: Path
    conditions: int = 10
    span_deg: float = 180.0
    iterations: int = 10
    samples: int = 5
    kl_step: float = 0.1
    over_budget: str = TrajOptConfig.over_budget
    local_init: str = "teleop"
    local_variance: float = DEMO_VARIANCE
    trials: int = 100
    cv_trials: int | None = None
    nn_samples: int = 50
    nn_noise_scale: float = 1.0
    nn_augment: int = 4
    nn_augment_scale: float = 1.0
    nn_seeds: int = 1
    nn_select_trials: int = 30
    nn_ensemble: int = 3
    nn_time: bool = True
    learn_cell: bool = True
    nn_data_cell: bool = True
    horizon: int | None = None
    init_noise: float = 0.01
    caveat_noise: float = 0.05
    networks: tuple[NetworkSpec, ...] = NETWORKS
    max_epochs: int = 6
    network_samples: str = "all"
    device: str = field(default="auto", compare=False)
    seed: int = 0
    videos: int = field(default=4, compare=False)
    workers: int = field(default_factory=default_workers, compare=False)
    resume: bool = field(default=False, compare=False)
    cluster: str | None = field(default=None, compare=False)
    config_file: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        self._check_types()
        _require(1 <= self.conditions <= 100, "conditions", f"expected 1..100, got {self.conditions}")
        _require(math.isfinite(self.span_deg) and 0 < self.span_deg <= 180, "span_deg",
                 f"expected a value in (0, 180], got {self.span_deg}")
        for name in ("iterations", "samples", "trials", "nn_samples", "max_epochs", "workers"):
            _require(getattr(self, name) >= 1, name, f"expected >= 1, got {getattr(self, name)}")
        _require(0 <= self.seed < 1000, "seed", f"expected 0..999, got {self.seed}")
        _require(0 <= self.videos <= 4, "videos", f"expected 0..4 (one per named condition), got {self.videos}")
        for name in ("horizon", "cv_trials"):
            value = getattr(self, name)
            _require(value is None or value >= 1, name, f"expected >= 1 or null, got {value}")
        _require(self.network_samples in NETWORK_SAMPLES, "network_samples",
                 f"expected one of {list(NETWORK_SAMPLES)}, got {self.network_samples!r}")
        for name in ("nn_noise_scale", "nn_augment_scale", "init_noise", "caveat_noise"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value >= 0, name, f"expected a finite value >= 0, got {value}")
        _require(0 <= self.nn_augment <= 100, "nn_augment", f"expected 0..100, got {self.nn_augment}")
        _require(self.over_budget in OVER_BUDGET, "over_budget",
                 f"expected one of {list(OVER_BUDGET)}, got {self.over_budget!r}")
        _require(self.local_init in DEMO_INITS, "local_init",
                 f"expected one of {list(DEMO_INITS)}, got {self.local_init!r}")
        for name in ("kl_step", "local_variance"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value > 0, name, f"expected a finite value > 0, got {value}")
        _require(1 <= self.nn_seeds <= 10, "nn_seeds", f"expected 1..10, got {self.nn_seeds}")
        _require(self.nn_select_trials >= 1, "nn_select_trials", f"expected >= 1, got {self.nn_select_trials}")
        _require(1 <= self.nn_ensemble <= 10, "nn_ensemble", f"expected 1..10, got {self.nn_ensemble}")
        _require(self.nn_ensemble == 1 or self.nn_seeds == 1, ("nn_ensemble", "nn_seeds"),
                 "choose one (an ensemble keeps every training, selection keeps one); set the other to 1")
        _require(self.conditions * self.nn_samples >= 2, ("conditions", "nn_samples"),
                 "the validation split needs at least two training trajectories")
        _require(self.device in DEVICES, "device", f"expected one of {list(DEVICES)}, got {self.device!r}")
        self._check_networks()

    def _check_types(self) -> None:
        """Each setting of its type (a YAML file can hold anything); integers where floats go become floats."""
        for f in fields(self):
            value, kind = getattr(self, f.name), f.type
            if f.name in ("out", "networks", "config_file", "cluster"):
                continue
            if kind == "float" and isinstance(value, int) and not isinstance(value, bool):
                object.__setattr__(self, f.name, float(value))
                continue
            allowed = {"int": (int,), "float": (float,), "bool": (bool,), "str": (str,),
                       "int | None": (int, type(None))}[kind]
            ok = isinstance(value, allowed) and (bool in allowed or not isinstance(value, bool))
            _require(ok, f.name, f"expected {'an integer' if int in allowed else f'a {kind}'}"
                     f"{' or null' if type(None) in allowed else ''}, got {value!r}")

    def _check_networks(self) -> None:
        _require(isinstance(self.networks, tuple) and all(isinstance(n, NetworkSpec) for n in self.networks),
                 "networks", f"expected a tuple of NetworkSpec, got {self.networks!r}")
        names = [n.name for n in self.networks]
        _require(len(set(names)) == len(names), "networks", f"expected distinct names, got {names}")
        for k, n in enumerate(self.networks):
            key = f"networks[{k}]"
            _require(isinstance(n.name, str) and re.fullmatch(r"[A-Za-z0-9_]+", n.name) is not None
                     and n.name not in RESERVED_NAMES, f"{key}.name",
                     f"expected letters, digits and _ other than {list(RESERVED_NAMES)}, got {n.name!r}")
            _require(n.selector in NETWORK_SELECTORS, f"{key}.selector",
                     f"expected one of {list(NETWORK_SELECTORS)}, got {n.selector!r}")
            for name in ("hidden_layers", "width"):
                value = getattr(n, name)
                _require(isinstance(value, int) and not isinstance(value, bool) and value >= 1, f"{key}.{name}",
                         f"expected an integer >= 1, got {value!r}")
            _require(isinstance(n.paper_figure, str) and isinstance(n.paper_note, str), key,
                     "expected paper_figure and paper_note as strings")
            _require(n.paper_success is None or (isinstance(n.paper_success, float) and 0 <= n.paper_success <= 1),
                     f"{key}.paper_success", f"expected a fraction in [0, 1] or null, got {n.paper_success!r}")

    @property
    def trainings(self) -> int:
        """Trainings per network: the selection's candidates or the ensemble's members."""
        return max(self.nn_seeds, self.nn_ensemble)

    @property
    def cell_trials(self) -> int:
        return self.cv_trials or max(2, self.trials // 5)

    def config(self) -> dict:
        """The settings as a study file holds them (`load_settings` of it gives these settings)."""
        d = {k: getattr(self, k) for k in CONFIG_KEYS}
        d["networks"] = [asdict(n) for n in self.networks]
        return d

    def identity(self) -> dict:
        """The settings that the artifacts depend on, as JSON, and the operator's strategies' digest."""
        d = {k: v for k, v in self.config().items() if k in IDENTITY_KEYS}
        d["operator"] = operator_digest()
        return d


RUNTIME_KEYS = ("out", "workers", "resume", "cluster", "config_file")
"""`StudySettings` fields that belong to one invocation, not to the study file."""
CONFIG_KEYS = tuple(f.name for f in fields(StudySettings) if f.name not in RUNTIME_KEYS)
"""The keys of a study file."""
IDENTITY_KEYS = tuple(f.name for f in fields(StudySettings) if f.compare and f.name != "out")
"""The settings that a study's artifacts depend on (study.json; `--resume` compares them)."""
_NETWORK_KEYS = tuple(f.name for f in fields(NetworkSpec))


def operator_digest() -> str:
    """A digest of the scripted operator's strategies and demonstration length: every
    demonstration, and so everything after it, depends on them, and ``--resume`` must not mix
    the artifacts of two operators."""
    return hashlib.sha256(repr((operator.DEMO_DURATION_S, operator.STRATEGIES)).encode()).hexdigest()[:16]


def _unknown(source: str, key: object, known: tuple[str, ...]) -> ValueError:
    close = difflib.get_close_matches(str(key), known, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else f"; expected one of {list(known)}"
    return ValueError(f"{source}: unknown key {key!r}{hint}")


def read_config(path: Path) -> dict:
    """A study file's mapping, its keys checked (networks as `NetworkSpec`s); ValueError naming the file."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the study file ({exc})") from None
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a mapping of study settings, got {type(data).__name__}")
    for key in data:
        if key in RUNTIME_KEYS:
            raise ValueError(f"{path}: {key!r} is given on the command line, not in the study file")
        if key not in CONFIG_KEYS:
            raise _unknown(str(path), key, CONFIG_KEYS)
    data = dict(data)
    if "networks" in data:
        nets = data["networks"]
        if not isinstance(nets, list) or not all(isinstance(n, Mapping) for n in nets):
            raise ValueError(f"{path}: networks: expected a list of mappings, got {nets!r}")
        specs = []
        for k, n in enumerate(nets):
            for key in n:
                if key not in _NETWORK_KEYS:
                    raise _unknown(f"{path}: networks[{k}]", key, _NETWORK_KEYS)
            missing = [key for key in _NETWORK_KEYS if key not in n]
            if missing:
                raise ValueError(f"{path}: networks[{k}]: missing {missing}")
            spec = dict(n)
            if isinstance(spec["paper_success"], int) and not isinstance(spec["paper_success"], bool):
                spec["paper_success"] = float(spec["paper_success"])
            specs.append(NetworkSpec(**spec))
        data["networks"] = tuple(specs)
    return data


def load_settings(path: Path | None = None, overrides: Mapping[str, object] | None = None,
                  **runtime: object) -> StudySettings:
    """`StudySettings` from the study file `path` (None: `DEFAULT_CONFIG`), with `overrides` of its
    keys (the command line's) and the invocation's `runtime` fields (out, workers, resume, cluster).

    A problem of the file raises ValueError naming the file and the key; a bad override raises
    `SettingError` naming its key, which the caller turns into its option's name.
    """
    path = DEFAULT_CONFIG if path is None else Path(path)
    overrides = dict(overrides or {})
    for key in overrides:
        if key not in CONFIG_KEYS:
            raise _unknown("overrides", key, CONFIG_KEYS)
    values = {**read_config(path), **overrides}
    try:
        return StudySettings(**values, **runtime, config_file=path)
    except SettingError as exc:
        if set(exc.keys) & (set(overrides) | set(runtime)):
            raise
        raise ValueError(f"{path}: {exc}") from None
