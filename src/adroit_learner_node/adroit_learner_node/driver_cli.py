"""``adroit driver check DRIVER``: run the driver contract kit against a driver and say how it does.

    adroit driver check mock
    adroit driver check udp_hand --reads 500
    adroit driver check my_package.hand:MyHand --scene rotation

DRIVER is a builtin name, an entry point name or ``package.module:Class``
(`adroit_sim_node.driver.resolve_driver`). Every check that the driver's declared
capabilities make applicable runs (`adroit_sim_node.driver_check.CHECKS`); each prints one
line, ``PASS name``, ``FAIL name: reason`` or ``SKIP name: why``. Exit status: 0 if every
applicable check passed, 1 if one failed (the last line names the failures), 2 if the
driver cannot be resolved or configured. No ROS: run it next to the hardware, no graph needed.
"""

from __future__ import annotations

import argparse

from adroit_sim_node.driver import resolve_driver
from adroit_sim_node.driver_check import CHECKS, DEFAULT_READS, FAIL, SKIP, iter_checks

from adroit_sim_node import scenes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``adroit driver``'s subcommand ``check`` and its arguments."""
    sub = parser.add_subparsers(dest="driver_command", required=True, metavar="SUBCOMMAND")
    check = sub.add_parser("check", help="run the driver contract checks against a driver",
                           description="Run every check of the driver contract that the driver's "
                                       "declared capabilities make applicable. Exit status: 0 all "
                                       "passed, 1 a check failed, 2 the driver cannot be resolved "
                                       "or configured.",
                           epilog="checks: " + ", ".join(c.name for c in CHECKS))
    check.add_argument("driver", metavar="DRIVER",
                       help="a builtin driver (mujoco, mock), an entry point name or package.module:Class")
    check.add_argument("--scene", choices=scenes.SCENES, default=scenes.POSITIONING,
                       help="the scene the driver is configured with (default %(default)s)")
    check.add_argument("--reads", type=int, default=DEFAULT_READS,
                       help="reads timed against the node's deadline (default %(default)s)")


def run(args: argparse.Namespace) -> int:
    """``adroit driver check`` as `args` say; the exit status (0 pass, 1 a check failed).

    Raises:
        ValueError: an unknown driver, one that cannot be loaded or configured, or a bad
            ``--reads`` (the command line prints it and exits 2).
    """
    try:
        cls = resolve_driver(args.driver)
    except ValueError:
        raise
    except Exception as exc:  # a driver module or entry point that fails to load
        raise ValueError(f"driver: cannot load {args.driver!r}: {type(exc).__name__}: {exc}") from exc
    results = []
    for result in iter_checks(cls, scene=args.scene, reads=args.reads):
        print(result.line(), flush=True)
        results.append(result)
    failed = [r.name for r in results if r.outcome == FAIL]
    if failed:
        print(f"{FAIL}: {len(failed)} of {len(results)} checks failed: {', '.join(failed)}")
        return 1
    skipped = sum(r.outcome == SKIP for r in results)
    print(f"OK: {cls.name}: {len(results) - skipped} checks passed, {skipped} skipped (not applicable)")
    return 0
