"""The study's figures (PNG) and tables (markdown), in the layout of the paper's figures 12-22.

Trial rows are the dicts of `trials.run_trial`: ``yaw_deg`` (requested heading,
deg), ``angle_deg`` (actual initial heading, deg), ``success``, ``cost``. A success map puts heading on x, a green
circle for a success and a red cross for a failure, as the paper does.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def rate(rows: Sequence[dict]) -> float:
    """Success fraction of trial rows (0 for none)."""
    return float(np.mean([r["success"] for r in rows])) if rows else 0.0


def held_rate(rows: Sequence[dict]) -> float:
    """Fraction of trial rows whose tube ends lifted and held, at any angle (the paper's "lifted",
    section 7.1: "in complete control of the hand ... all points above the ground by a certain
    height"); the success rule, as the paper's for its generalization figures (section 8.1), also
    wants it along x (0 for none)."""
    return float(np.mean([bool(r["lifted"]) and bool(r["stationary"]) for r in rows])) if rows else 0.0


def mean_cost(rows: Sequence[dict]) -> float | None:
    costs = [r["cost"] for r in rows if r.get("cost") is not None]
    return float(np.mean(costs)) if costs else None


def heading(row: dict) -> float:
    """A trial's actual initial heading (deg), taken modulo 180 deg (a tube has no front) to lie
    within 90 deg of the requested one, so a trial requested at -89 deg is not drawn at +90."""
    return row["yaw_deg"] + (row["angle_deg"] - row["yaw_deg"] + 90.0) % 180.0 - 90.0


def _map(ax, rows: Sequence[dict], marks: Sequence[float], xlim: tuple[float, float] | None) -> None:
    ok = [heading(r) for r in rows if r["success"]]
    bad = [heading(r) for r in rows if not r["success"]]
    ax.scatter(ok, np.zeros(len(ok)), marker="o", facecolors="none", edgecolors="green", s=18)
    ax.scatter(bad, np.zeros(len(bad)), marker="x", color="red", s=18)
    for m in marks:
        ax.axvline(m, color="k", lw=1.5)
    ax.set_yticks([])
    if xlim:
        ax.set_xlim(*xlim)


def plot_map_grid(panels: Sequence[tuple[str, Sequence[dict], Sequence[float]]], path: Path, title: str,
                  xlim: tuple[float, float] | None = None, xlabel: str = "rod angle (deg)") -> Path:
    """One success-map panel per (label, rows, vertical marks); panel titles give the success, y labels the cost."""
    plt = _plt()
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 0.95 * len(panels) + 1.0), squeeze=False)
    for ax, (label, rows, marks) in zip(axes[:, 0], panels):
        _map(ax, rows, marks, xlim)
        cost = mean_cost(rows)
        ax.set_title(f"{label}: {rate(rows):.0%} of {len(rows)}", fontsize=8, pad=2)
        ax.set_ylabel("" if cost is None else f"cost\n{cost:.3g}", fontsize=7, rotation=0, labelpad=18)
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_comparison(labels: Sequence[str], series: dict[str, tuple[Sequence[float], Sequence[float | None]]],
                    path: Path, title: str) -> Path:
    """The paper's figure 13: per condition, success (bars) and mean cost (lines) of each series."""
    plt = _plt()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(series))
    for k, (name, (rates, costs)) in enumerate(series.items()):
        top.bar(x + (k - (len(series) - 1) / 2) * width, np.array(rates) * 100, width, label=name)
        bottom.plot(x, [np.nan if c is None else c for c in costs], "o-", label=name)
    top.set_ylabel("success (%)")
    top.set_ylim(0, 100)
    top.legend(fontsize=8)
    bottom.set_ylabel("mean cost")
    bottom.set_xticks(x, labels, fontsize=8)
    bottom.set_xlabel("condition (rod angle)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_table(rows: Sequence[str], cols: Sequence[str], values: np.ndarray, path: Path, title: str) -> Path:
    """A heat-map table of success fractions (rows x cols), the layout of the paper's figure 22."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(1.3 * len(cols) + 2.5, 0.4 * len(rows) + 1.4))
    ax.imshow(values, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            ax.text(j, i, f"{values[i, j]:.0%}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(cols)), cols, fontsize=8)
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_training(histories: dict[str, dict], path: Path) -> Path:
    """Training and validation loss per epoch of each network (log scale), the kept epoch marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    for k, (name, h) in enumerate(histories.items()):
        color = f"C{k}"
        ax.plot(h["train_loss"], color=color, ls="--", lw=1)
        ax.plot(h["val_loss"], color=color, label=f"{name} (val; best epoch {h['best_epoch']})")
        ax.plot([h["best_epoch"]], [h["best_val_loss"]], "o", color=color)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE of valve commands (dashed: train)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A GitHub markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def pct(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f} %"
