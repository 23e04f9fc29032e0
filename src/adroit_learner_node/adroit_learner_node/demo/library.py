"""The scripted operator's strategy library: one tuned `Strategy` per practiced heading.

The library is data, ``demo/data/strategies.yaml`` in the package (`LIBRARY_PATH`), so that
retuning a strategy changes that file, not the code. ``adroit practice --out FILE`` writes
(adds or replaces) an entry of such a file. Its format::

    strategies:
    - heading_deg: -45.0          # the heading (deg) it was practiced at
      note: grasps with the wrist turned clockwise ...          # optional: what it does
      command: adroit practice --heading -45 --turn 0.45 ...    # what produced it; null: by hand
      floor:                      # what the library's test holds it to
        rate: 0.9                 # least share of the floor's rollouts that succeed
        offsets_deg: [-8.0, -4.0, 0.0, 4.0, 8.0]   # played at heading_deg + each offset
        seeds: [1, 2]             # from each initial-state noise seed
        noise: 0.01               # initial-state noise fraction (0: exact)
      parameters:                 # the Strategy fields that differ from the defaults
        wrist_dev: -0.4232201492127391
        ...

Every entry's demonstration at its heading (`operator.demonstrate`, noise-free) must
succeed; the floor's rollouts play the strategy under the teleop as `practice` rehearses it.
A floor of one rollout at offset 0 from seed 0 without noise is the demonstration itself.
Parameters are written at full precision (PyYAML writes a float as its ``repr``, which reads
back bit for bit): contact makes the outcome sensitive to the last digits. A file with an
unknown or missing field, or a value that is not a finite number, is refused by a
ValueError naming the entry and the field.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import yaml

from adroit_msgs_py.geometry import heading_distance_deg
from adroit_learner_node.demo.strategy import Strategy

LIBRARY_PATH = Path(__file__).resolve().parent / "data" / "strategies.yaml"
"""The package's strategy library, the one the operator plays."""
HEADER = """\
# The scripted operator's strategy library: one tuned strategy per practiced heading
# (adroit_learner_node.demo.library describes the format). `adroit practice --out FILE`
# adds or replaces an entry; superseded strategies are deleted (git keeps them).
"""
ENTRY_FIELDS = ("heading_deg", "note", "command", "floor", "parameters")
OPTIONAL_FIELDS = frozenset({"note"})
FLOOR_FIELDS = ("rate", "offsets_deg", "seeds", "noise")
PARAMETERS = tuple(f.name for f in fields(Strategy))
DEFAULTS = Strategy()


@dataclass(frozen=True)
class Floor:
    """What an entry is tested against: at least `rate` of its rollouts succeed, played under
    the teleop at ``heading_deg + offset`` for each of `offsets_deg`, from each initial-state
    noise seed of `seeds`, with initial-state noise fraction `noise`."""

    rate: float = 1.0
    offsets_deg: tuple[float, ...] = (0.0,)
    seeds: tuple[int, ...] = (0,)
    noise: float = 0.0

    @property
    def is_demonstration(self) -> bool:
        """True if the one rollout is the demonstration itself (offset 0, seed 0, no noise)."""
        return self.offsets_deg == (0.0,) and self.seeds == (0,) and self.noise == 0.0

    @property
    def count(self) -> int:
        """Rollouts of the floor."""
        return len(self.offsets_deg) * len(self.seeds)

    def least(self) -> int:
        """Successes the rate asks for, of `count`."""
        return math.ceil(self.rate * self.count - 1e-9)

    def rollouts(self, heading_deg: float) -> list[tuple[float, int]]:
        """(heading in deg, initial-state seed) of each rollout, headings outermost."""
        return [(heading_deg + offset, seed) for offset in self.offsets_deg for seed in self.seeds]


@dataclass(frozen=True)
class LibraryEntry:
    """A strategy of the library: `strategy`, practiced at `heading_deg` (deg) by `command`
    (None: tuned by hand), held to `floor`; `note` says what it does."""

    heading_deg: float
    strategy: Strategy
    command: str | None
    floor: Floor
    note: str = ""


def load_library(path: Path | str | None = None) -> tuple[LibraryEntry, ...]:
    """The entries of a library file (default `LIBRARY_PATH`), by heading; ValueError naming the
    entry and the field for anything that is not a library."""
    path = LIBRARY_PATH if path is None else Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not YAML ({exc})") from exc
    return parse_library(data, str(path))


def parse_library(data: object, source: str = "library") -> tuple[LibraryEntry, ...]:
    """The entries of a library's loaded YAML `data`, by heading (see `load_library`)."""
    if not isinstance(data, Mapping) or set(data) != {"strategies"}:
        keys = sorted(data) if isinstance(data, Mapping) else type(data).__name__
        raise ValueError(f"{source}: expected a mapping with the one field 'strategies', got {keys}")
    items = data["strategies"]
    if not isinstance(items, list):
        raise ValueError(f"{source}: 'strategies' must be a list of entries")
    entries = [_entry(item, f"{source}: entry {i}") for i, item in enumerate(items)]
    for i, a in enumerate(entries):
        for b in entries[:i]:
            if heading_distance_deg(a.heading_deg, b.heading_deg) == 0.0:
                raise ValueError(f"{source}: entries at heading_deg {b.heading_deg:g} and {a.heading_deg:g} "
                                 "are the same heading (a tube has no front)")
    return tuple(sorted(entries, key=lambda e: e.heading_deg))


def _entry(item: object, where: str) -> LibraryEntry:
    if not isinstance(item, Mapping):
        raise ValueError(f"{where}: expected a mapping of {list(ENTRY_FIELDS)}, got {type(item).__name__}")
    if "heading_deg" in item:
        where = f"{where} (heading_deg {item['heading_deg']})"
    _check_fields(item, ENTRY_FIELDS, OPTIONAL_FIELDS, where)
    heading = _number(item["heading_deg"], where, "heading_deg")
    command = item["command"]
    if command is not None and not isinstance(command, str):
        raise ValueError(f"{where}: field 'command' must be a string or null, got {command!r}")
    note = item.get("note", "")
    if not isinstance(note, str):
        raise ValueError(f"{where}: field 'note' must be a string, got {note!r}")
    parameters = item["parameters"]
    if parameters is None:
        parameters = {}
    if not isinstance(parameters, Mapping):
        raise ValueError(f"{where}: field 'parameters' must be a mapping of Strategy fields")
    unknown = sorted(set(parameters) - set(PARAMETERS), key=str)
    if unknown:
        raise ValueError(f"{where}: unknown field 'parameters.{unknown[0]}'; the Strategy fields are "
                         f"{list(PARAMETERS)}")
    values = {name: _number(value, where, f"parameters.{name}") for name, value in parameters.items()}
    return LibraryEntry(heading, Strategy(**values), command, _floor(item["floor"], where), note)


def _floor(floor: object, where: str) -> Floor:
    if not isinstance(floor, Mapping):
        raise ValueError(f"{where}: field 'floor' must be a mapping of {list(FLOOR_FIELDS)}")
    _check_fields(floor, FLOOR_FIELDS, frozenset(), where, "floor.")
    rate = _number(floor["rate"], where, "floor.rate")
    if not 0.0 <= rate <= 1.0:
        raise ValueError(f"{where}: field 'floor.rate' must be in [0, 1], got {rate}")
    offsets = floor["offsets_deg"]
    seeds = floor["seeds"]
    if not isinstance(offsets, list) or not offsets:
        raise ValueError(f"{where}: field 'floor.offsets_deg' must be a non-empty list of degrees")
    if not isinstance(seeds, list) or not seeds or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ValueError(f"{where}: field 'floor.seeds' must be a non-empty list of seeds (integers >= 0), "
                         f"got {seeds!r}")
    noise = _number(floor["noise"], where, "floor.noise")
    if noise < 0.0:
        raise ValueError(f"{where}: field 'floor.noise' must be >= 0, got {noise}")
    return Floor(rate, tuple(_number(o, where, "floor.offsets_deg") for o in offsets), tuple(seeds), noise)


def _check_fields(item: Mapping, expected: tuple[str, ...], optional: frozenset, where: str,
                  prefix: str = "") -> None:
    unknown = [k for k in item if k not in expected]
    if unknown:
        raise ValueError(f"{where}: unknown field '{prefix}{unknown[0]}'; expected {list(expected)}")
    missing = [k for k in expected if k not in item and k not in optional]
    if missing:
        raise ValueError(f"{where}: missing field '{prefix}{missing[0]}'")


def _number(value: object, where: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}: field '{name}' must be a finite number, got {value!r}")
    return float(value)


def parameters_of(strategy: Strategy) -> dict[str, float]:
    """The fields of `strategy` that differ from the defaults, in declaration order."""
    return {name: value for name, value in asdict(strategy).items() if not _same(value, getattr(DEFAULTS, name))}


def _same(a: float, b: float) -> bool:
    """Bit for bit: equal, and of the same sign (-0.0 is not the default 0.0)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def with_entry(entries: Iterable[LibraryEntry], entry: LibraryEntry) -> tuple[LibraryEntry, ...]:
    """`entries` with `entry` added, replacing one at the same heading (modulo 180 deg), by heading."""
    kept = [e for e in entries if heading_distance_deg(e.heading_deg, entry.heading_deg) != 0.0]
    return tuple(sorted(kept + [entry], key=lambda e: e.heading_deg))


class _Flow(list):
    """A list written on one line."""


class _Dumper(yaml.SafeDumper):
    pass


_Dumper.add_representer(_Flow, lambda d, data: d.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=True))


def dump_library(entries: Iterable[LibraryEntry]) -> str:
    """The text of a library file holding `entries` (which `load_library` reads back exactly)."""
    items = []
    for e in sorted(entries, key=lambda e: e.heading_deg):
        item = {"heading_deg": float(e.heading_deg)}
        if e.note:
            item["note"] = e.note
        item["command"] = e.command
        item["floor"] = {"rate": float(e.floor.rate), "offsets_deg": _Flow(float(o) for o in e.floor.offsets_deg),
                         "seeds": _Flow(int(s) for s in e.floor.seeds), "noise": float(e.floor.noise)}
        item["parameters"] = {k: float(v) for k, v in parameters_of(e.strategy).items()}
        items.append(item)
    body = yaml.dump({"strategies": items}, Dumper=_Dumper, sort_keys=False, allow_unicode=True,
                     default_flow_style=False, width=1_000_000)
    return HEADER + body
