"""`adroit demo record`: record a demonstration into a rosbag2 MCAP file.

    adroit demo record --out FILE.mcap [--namespace NS] [--duration S]
    adroit demo record --out FILE.mcap --operator scripted [--heading DEG] [--timing T] [--namespace NS]

Without ``--operator`` it attaches to a running graph and records its
demonstration topics until Ctrl-C, SIGTERM or ``--duration`` (`bag.record_attached`).
With ``--operator scripted`` it brings up the pickup graph with the scripted
operator, the tube at ``--heading`` degrees, and records one demonstration
(`record_scripted.record_scripted`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from adroit_msgs_py import names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``adroit demo``'s subcommand ``record`` and its arguments."""
    record = parser.add_subparsers(dest="demo_command", required=True, metavar="SUBCOMMAND").add_parser(
        "record", help="record a demonstration (attach to a graph, or bring one up with --operator)")
    add_record_arguments(record)


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``adroit demo record``."""
    parser.add_argument("--out", required=True, type=Path, help="output bag file (.mcap); must not exist")
    parser.add_argument("--namespace", default=names.DEFAULT_NAMESPACE,
                        help="namespace of the ADROIT graph (default %(default)s)")
    parser.add_argument("--duration", type=float, default=None,
                        help="without --operator: stop after this many seconds (default: until Ctrl-C)")
    parser.add_argument("--operator", choices=["scripted"], default=None,
                        help="bring up the pickup graph with this operator and record one demonstration")
    parser.add_argument("--heading", type=float, default=0.0,
                        help="with --operator: the tube's heading on the table, deg (default %(default)s)")
    parser.add_argument("--timing", choices=list(names.TIMINGS), default=names.TIMING_LOCKSTEP,
                        help="with --operator: sim timing (default %(default)s)")


def run(args: argparse.Namespace) -> int:
    """``adroit demo record`` as `args` say; the exit status (0: a demonstration was recorded).

    Raises:
        ValueError: a bad argument, before any node starts or any file is created.
    """
    # The recorders load rclpy and mcap: imported here, so building the parser does not.
    if args.operator is not None:
        if args.duration is not None:
            raise ValueError("--duration: the scripted operator records its own length; leave it out")
        from adroit_learner_node.demo.record_scripted import record_scripted

        return record_scripted(args.out, args.namespace, args.heading, args.timing)
    if args.duration is not None and not args.duration > 0:
        raise ValueError(f"--duration: must be positive, got {args.duration}")
    from adroit_learner_node.demo.bag import record_attached

    return record_attached(args.out, args.namespace, args.duration)
