"""The scripted operator over the half-turn of headings, in-process, without initial-state noise:

    python bench/bench_operator.py [--step 3]

Plays its demonstration every --step deg from -90 to 90 deg and prints how many lift the tube
square to x, and at which headings it fails. Each is one deterministic demonstration.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from adroit_msgs_py.layout import HAND_OBJECT
from adroit_learner_node.demo.operator import demonstrate
from adroit_learner_node.tasks import pickup
from results import recorded


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--step", type=float, default=3.0, help="deg between headings (default %(default)s)")
    args = parser.parse_args()
    if not (math.isfinite(args.step) and 0.0 < args.step <= 90.0):
        parser.error(f"--step: expected a step in (0, 90] deg, got {args.step}")
    headings = np.arange(-90.0, 90.0 + 1e-9, args.step)
    failed = []
    for i, deg in enumerate(headings):
        if not pickup.evaluate(demonstrate(math.radians(deg)).x, HAND_OBJECT).success:
            failed.append(deg)
        print(f"\r{i + 1}/{len(headings)} headings", end="", file=sys.stderr, flush=True)  # progress, not a figure
    print(file=sys.stderr)
    print(f"operator: {len(headings) - len(failed)} of {len(headings)} headings every {args.step:g} deg; "
          f"fails at {', '.join(f'{d:g}' for d in failed) or 'none'} deg")


if __name__ == "__main__":
    with recorded("bench_operator"):
        main()
