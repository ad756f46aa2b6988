"""The ``ptirl`` command line: the only package that parses arguments or prints for people.

One module per command (``_design``, ``_run``, …), each with ``add_parser(subparsers)``;
:data:`COMMANDS` lists them in help order. Every failure caused by the user's input ends
with a one-line message on stderr and exit code 2, never a traceback.

Startup stays fast: :func:`main` imports only the module of the command it runs (and the
modules import JAX, NumPy or matplotlib only inside their handlers), so ``ptirl --version``,
``ptirl --help``, ``ptirl COMMAND --help`` and argument errors never import JAX. The other
commands appear in the parser as placeholders with their one-line help.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any, NoReturn

if TYPE_CHECKING:
    from ptirl.cli._design import format_design_table

#: The commands in help order: name -> (module, the one-line help of ``ptirl --help``).
#: The line is the one the module registers (``tests/test_startup.py`` checks that they
#: agree); it is repeated here so that listing the commands imports none of them.
_COMMANDS: dict[str, tuple[str, str]] = {
    "design": (
        "ptirl.cli._design",
        "compute the deadline allocation, lambda_x and the critic gain alpha_c",
    ),
    "run": (
        "ptirl.cli._run",
        "run one scenario (a built-in name or a TOML file) and write its results",
    ),
    "reproduce": (
        "ptirl.cli._reproduce",
        "reproduce the paper's experiment: runs, baselines, figures and a claims report",
    ),
    "sweep": (
        "ptirl.cli._sweep",
        "batched Monte-Carlo runs: deadline compliance and the minimum feasible deadline",
    ),
    "warmstart": (
        "ptirl.cli._warmstart",
        "build the Koopman (EDMD) warm start of App. B and check its certificate",
    ),
    "scenario": (
        "ptirl.cli._scenario",
        "print a scenario as a complete TOML file, or check one before running it",
    ),
    "show": (
        "ptirl.cli._show",
        "summarise a results directory and verify its files against the manifest",
    ),
}

__all__ = ["COMMANDS", "build_parser", "format_design_table", "main"]


def __getattr__(name: str) -> Any:
    """``COMMANDS`` (the command modules, in help order) and ``format_design_table``,
    imported on first use."""
    if name == "COMMANDS":
        return tuple(importlib.import_module(module) for module, _ in _COMMANDS.values())
    if name == "format_design_table":
        return importlib.import_module("ptirl.cli._design").format_design_table
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _Parser(argparse.ArgumentParser):
    """argparse exits with code 2 on bad usage already; keep its one-line style.

    Only the ``prog: error: message`` line is printed, not the usage block, so a bad flag
    reads like every other input error.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _Version(argparse.Action):
    """``--version``: reads the installed version only when asked (package metadata)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("help", "show program's version number and exit")
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> NoReturn:
        from ptirl import __version__

        print(f"ptirl {__version__}")
        parser.exit()


def _command_module(name: str) -> ModuleType:
    return importlib.import_module(_COMMANDS[name][0])


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``ptirl`` argument parser with one sub-command per module of :data:`COMMANDS`.

    ``only``: build that command's parser alone and list the others by name and help
    (what :func:`main` does, so that it imports one command module); default: all.
    """
    parser = _Parser(
        prog="ptirl",
        description="Predefined-time resilient integral reinforcement learning: design the gains "
        "from a deadline, run and reproduce the learning controller.",
    )
    parser.add_argument("--version", action=_Version)
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (_, help_line) in _COMMANDS.items():
        if only is None or name == only:
            _command_module(name).add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=help_line)
    return parser


def _requested_command(argv: Sequence[str]) -> str:
    """The command named in ``argv``, or ``""`` (``ptirl``'s own options take no value, so
    the first argument that is not an option is the command)."""
    for arg in argv:
        if arg == "--":
            break
        if not arg.startswith("-"):
            return arg if arg in _COMMANDS else ""
    return ""


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``ptirl`` with ``argv`` (default: ``sys.argv[1:]``); return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=_requested_command(argv))
    args = parser.parse_args(argv)
    from ptirl.cli._cache import compile_cache
    from ptirl.cli._signals import exit_code, stop_signals, stopped_by

    try:
        with stop_signals(), compile_cache(args):
            return int(args.handler(args))
    except ValueError as exc:
        # One line whatever the message holds (keys and values from a file may hold breaks).
        print(" ".join(f"ptirl {args.command}: error: {exc}".split()), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"ptirl {args.command}: interrupted ({stopped_by()}); nothing was written",
            file=sys.stderr,
        )
        return exit_code()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
