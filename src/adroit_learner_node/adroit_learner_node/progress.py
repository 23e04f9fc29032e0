"""The one progress reporter: a terminal progress bar for long work.

Learning runs, evaluations and studies show how far they are, with their latest
figures beside the bar. Work is counted in units (iterations, episodes, or weighted
units of a study); `set` jumps to a count reported from elsewhere (the learner's
/diagnostics), `advance` adds to it.
"""

from __future__ import annotations

from collections.abc import Mapping


class Progress:
    """A tqdm bar over `total` units of work, titled `title`.

    Args:
        total: units of work in all.
        title: the bar's description (a task title, a stage name).
        unit: what one unit is, for the rate (``it``, ``ep``, ``u``).
    """

    def __init__(self, total: float, title: str = "", unit: str = "it"):
        from tqdm import tqdm  # a terminal dependency, loaded only by what shows progress

        self.bar = tqdm(total=round(total), desc=title, unit=unit, dynamic_ncols=True, smoothing=0.05)
        self.done = 0

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def stage(self, title: str) -> None:
        """Name the stage the work is in now."""
        self.bar.set_description_str(title)

    def advance(self, units: float = 1.0, **figures: object) -> None:
        """Add `units` of finished work, and show `figures` beside the bar."""
        step = round(units)
        self.done += step
        self.bar.update(step)
        if figures:
            self.note(**figures)

    def set(self, done: int) -> None:
        """Move the bar to `done` units (never backwards)."""
        if done > self.done:
            self.advance(done - self.done)

    def note(self, **figures: object) -> None:
        """Show `figures` beside the bar (floats with 4 significant digits)."""
        self.bar.set_postfix(format_figures(figures), refresh=False)

    def close(self) -> None:
        self.bar.close()


def format_figures(figures: Mapping[str, object]) -> dict[str, str]:
    """Figures as short strings: floats to 4 significant digits, the rest as they print."""
    return {k: f"{v:.4g}" if isinstance(v, float) else str(v) for k, v in figures.items()}
