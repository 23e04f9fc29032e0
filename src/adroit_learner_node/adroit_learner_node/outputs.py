"""What a learning run leaves on disk: metrics, checkpoints, learning curves.

* ``metrics.jsonl``: one JSON object per finished iteration, appended and
  fsynced, so a crash loses at most the iteration in progress.
* checkpoints: ``.npz`` (allow_pickle=False) written to a temporary file in
  the same directory, fsynced and renamed over the old one (atomic on POSIX).
* the learning curve: a PNG of the cost (mean and spread, each term) and the
  task's own figure per iteration.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import BinaryIO

import numpy as np


def atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> None:
    """Write `path` through `write(file)` so that a reader sees the old file or the new one,
    never half: a temporary file in the same directory, fsynced, then renamed over it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_save_npz(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Write `arrays` to `path` atomically (`atomic_write`)."""
    atomic_write(path, lambda f: np.savez(f, **{k: np.asarray(v) for k, v in arrays.items()}))


def atomic_write_text(path: Path, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically (`atomic_write`)."""
    atomic_write(path, lambda f: f.write(text.encode()))


def atomic_write_json(path: Path, value: object) -> None:
    """Write `value` as indented JSON to `path` atomically (`atomic_write`)."""
    atomic_write_text(path, json.dumps(value, indent=2) + "\n")


def load_npz(path: Path) -> dict[str, np.ndarray]:
    """Load an npz written by `atomic_save_npz`; a damaged file raises ValueError naming it."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable checkpoint ({exc})") from exc


class MetricsLog:
    """Append-only ``metrics.jsonl``."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def read(self) -> list[dict]:
        if not self.path.exists():
            return []
        rows = []
        for n, line in enumerate(self.path.read_text().splitlines(), 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError as exc:
                    raise ValueError(f"{self.path}:{n}: not JSON ({exc})") from exc
        return rows

    def rewrite(self, rows: list[dict]) -> None:
        """Replace the file's content by `rows` (what a checkpoint holds)."""
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
        os.replace(tmp, self.path)

    def append(self, row: Mapping) -> None:
        with open(self.path, "a") as f:
            f.write(json.dumps(dict(row), allow_nan=False) + "\n")
            f.flush()
            os.fsync(f.fileno())


def plot_learning_curve(rows: list[dict], path: Path, title: str, figure_key: str | None = None) -> None:
    """Cost per iteration (mean +/- std, and each cost term) and the task figure, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = np.array([r["iteration"] for r in rows])
    mean = np.array([r["cost_mean"] for r in rows])
    std = np.array([r["cost_std"] for r in rows])
    ncols = 2 if figure_key else 1
    fig, axes = plt.subplots(1, ncols, figsize=(6 * ncols, 4), squeeze=False)
    ax = axes[0, 0]
    ax.plot(it, mean, "o-", color="k", label="total cost")
    ax.fill_between(it, mean - std, mean + std, color="k", alpha=0.15)
    terms = sorted({k for r in rows for k in r if k.startswith("cost_") and k not in ("cost_mean", "cost_std")})
    for term in terms:
        ax.plot(it, [r.get(term, np.nan) for r in rows], ".--", label=term[len("cost_"):])
    ax.set_xlabel("iteration")
    ax.set_ylabel("cost per episode")
    ax.set_yscale("log" if np.all(mean > 0) else "linear")
    ax.set_title(title)
    ax.legend(fontsize=7)
    if figure_key:
        ax2 = axes[0, 1]
        ax2.plot(it, [r.get(figure_key, np.nan) for r in rows], "o-", color="tab:blue")
        ax2.set_xlabel("iteration")
        ax2.set_ylabel(figure_key)
        ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
