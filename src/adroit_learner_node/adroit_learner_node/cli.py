"""The `adroit` command line: one command, a subcommand per tool.

    adroit learn TASK ...          learn a task through the ROS graph
    adroit demo record ...         record a demonstration (rosbag2 MCAP)
    adroit evaluate POLICY ...     success of a policy or demonstration over tube headings
    adroit study NAME ...          the paper's studies of section 6 (figures 6 and 7)
    adroit generalize ...          the paper's section 8: generalization over tube headings
    adroit practice ...            search the scripted operator's strategy at a heading
    adroit stats DIR ...           pool generalization studies
    adroit render ...              a video of the hand
    adroit driver check DRIVER     run the driver contract checks against a hand driver

Each subcommand lives in its own module, which exposes ``add_arguments(parser)``
and ``run(args) -> int``; only the chosen one is imported, so a command starts
without loading what the others need (torch, rclpy).
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from adroit_msgs_py import dds

COMMANDS: dict[str, tuple[str, str]] = {
    "learn": ("adroit_learner_node.learn", "learn a task through the ROS graph"),
    "demo": ("adroit_learner_node.demo.record", "record demonstrations"),
    "evaluate": ("adroit_learner_node.evaluate", "success of a policy or demonstration over tube headings"),
    "study": ("adroit_learner_node.studies", "the paper's studies of section 6 (figures 6 and 7)"),
    "generalize": ("adroit_learner_node.generalize.study", "the paper's section 8: generalization over headings"),
    "practice": ("adroit_learner_node.demo.practice", "search the scripted operator's strategy at a heading"),
    "stats": ("adroit_learner_node.generalize.stats", "pool generalization studies (intervals, paired tests)"),
    "render": ("adroit_sim_node.render", "a video of the hand, live or from recorded states"),
    "driver": ("adroit_learner_node.driver_cli", "hand drivers: check one against the driver contract"),
}
"""Subcommand -> (the module that implements it, its one-line help)."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that takes a value beginning with a minus and a digit (``-15:15:5``,
    ``-63``) as a value, not as an option; none of our options looks like a number."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")


def build_parser(command: str | None) -> Parser:
    """The parser with every subcommand listed and `command`'s arguments added."""
    parser = Parser(prog="adroit", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (module, text) in COMMANDS.items():
        sub_parser = sub.add_parser(name, help=text, description=text)
        if name == command:
            importlib.import_module(module).add_arguments(sub_parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    if argv is None:  # the `adroit` executable: its in-process nodes are loopback-only too
        dds.limit_exposure()
    argv = sys.argv[1:] if argv is None else argv
    command = next((a for a in argv if not a.startswith("-")), None)
    args = build_parser(command if command in COMMANDS else None).parse_args(argv)
    try:
        return importlib.import_module(COMMANDS[args.command][0]).run(args)
    except (ValueError, FileExistsError, NotADirectoryError) as exc:
        print(f"adroit {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
