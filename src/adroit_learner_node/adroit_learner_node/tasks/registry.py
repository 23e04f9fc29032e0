"""The registry of tasks: each task's name, its variants, its builder and its learner configuration.

Tasks (paper sections 6 and 7; variants as in tables 1 and 2):

* ``positioning`` (`tasks.positioning`): the hand alone, to a target pose;
* ``rotation`` (`tasks.rotation`): the tube turned in the up-facing hand;
* ``pickup`` (`tasks.pickup`): the tube lifted off a table, from a demonstration
  or from scratch.

Add a task by writing its module (a builder returning a `TaskSpec`, and its
variants) and registering it in `REGISTRY`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from adroit_learner_node.algorithm.config import LearnerConfig, load_config
from adroit_learner_node.tasks import pickup, positioning, rotation
from adroit_learner_node.tasks.spec import TaskSpec


@dataclass(frozen=True)
class TaskEntry:
    """A registered task: its variants (the first is the default) and its builder."""

    variants: tuple[str, ...]
    build: Callable[..., TaskSpec]


REGISTRY: dict[str, TaskEntry] = {
    "positioning": TaskEntry(positioning.VARIANTS, positioning.positioning),
    "rotation": TaskEntry(rotation.VARIANTS, rotation.rotation),
    "pickup": TaskEntry(pickup.VARIANTS, pickup.pickup),
}
TASKS: dict[str, tuple[str, ...]] = {name: entry.variants for name, entry in REGISTRY.items()}
"""Task name -> its variants, the default first."""

TASK_CONFIG_DIR = Path(__file__).parent / "config"
"""Per-task learner configurations shipped with the package (``<task>.yaml``)."""


def task_config(name: str) -> LearnerConfig:
    """The learner configuration tuned for task `name` (``TASK_CONFIG_DIR/<name>.yaml``), else the defaults.

    An explicit ``--config`` replaces it entirely; docs/learner.md says why rotation needs its own.
    """
    path = TASK_CONFIG_DIR / f"{name}.yaml"
    return load_config(path) if path.is_file() else LearnerConfig()


def make_task(name: str, variant: str | None = None, **options) -> TaskSpec:
    """The task `name` in `variant` (its default when None)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown task {name!r}; expected one of {sorted(REGISTRY)}")
    entry = REGISTRY[name]
    return entry.build(variant or entry.variants[0], **options)
