"""Where a benchmark's printed figures are kept: ``results/<bench>.txt``.

Every bench prints its figures; `recorded(name)` also copies what it prints into
``results/<name>.txt`` under a header that says when, on what machine and with
which command it was measured, so the docs can point to the figures they quote.
The file is written when the bench finishes, and only then (atomically): a
bench stopped half-way leaves the last complete reading in place.
"""

from __future__ import annotations

import contextlib
import io
import os
import platform
import sys
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path

from adroit_learner_node.outputs import atomic_write_text

RESULTS_DIR = Path(__file__).resolve().parents[1] / "results"


class _Tee(io.TextIOBase):
    """Writes to the terminal and keeps a copy."""

    def __init__(self, terminal):
        self.terminal, self.copy = terminal, io.StringIO()

    def write(self, text: str) -> int:
        self.copy.write(text)
        return self.terminal.write(text)

    def flush(self) -> None:
        self.terminal.flush()


def machine() -> str:
    """The machine kind: cores, architecture, and whether an NVIDIA GPU is present."""
    gpu = "with a GPU" if Path("/dev/nvidia0").exists() else "no GPU"
    return f"{os.cpu_count()}-core {platform.machine()}, {gpu}"


@contextlib.contextmanager
def recorded(name: str, results_dir: Path = RESULTS_DIR) -> Iterator[None]:
    """Print as usual, and on success write what was printed to ``results_dir/<name>.txt``."""
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    header = (f"# {name}: measured {stamp} on a {machine()} machine "
              f"(load average {os.getloadavg()[0]:.2f} at the end)\n"
              f"# command: python bench/{Path(sys.argv[0]).name} {' '.join(sys.argv[1:])}".rstrip() + "\n")
    results_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(results_dir / f"{name}.txt", header + tee.copy.getvalue())
