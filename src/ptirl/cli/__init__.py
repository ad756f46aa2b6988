"""The ``ptirl`` command line: the only package that parses arguments or prints for people.

One module per command (``_design``, ``_run``, …), each with ``add_parser(subparsers)``;
:data:`COMMANDS` lists them in help order. Every failure caused by the user's input ends
with a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from ptirl import __version__
from ptirl.cli import _design, _reproduce, _run, _scenario, _show, _sweep, _warmstart
from ptirl.cli._design import format_design_table

#: The command modules, in the order ``ptirl --help`` lists them.
COMMANDS = (_design, _run, _reproduce, _sweep, _warmstart, _scenario, _show)

__all__ = ["COMMANDS", "build_parser", "format_design_table", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse exits with code 2 on bad usage already; keep its one-line style.

    Only the ``prog: error: message`` line is printed, not the usage block, so a bad flag
    reads like every other input error.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``ptirl`` argument parser with one sub-command per module of :data:`COMMANDS`."""
    parser = _Parser(
        prog="ptirl",
        description="Predefined-time resilient integral reinforcement learning: design the gains "
        "from a deadline, run and reproduce the learning controller.",
    )
    parser.add_argument("--version", action="version", version=f"ptirl {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ptirl`` with ``argv`` (default: ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except ValueError as exc:
        # One line whatever the message holds (keys and values from a file may hold breaks).
        print(" ".join(f"ptirl {args.command}: error: {exc}".split()), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ptirl {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
