"""The ``ptirl`` command line: the only module that parses arguments or prints for people.

Every failure caused by the user's input ends with a one-line message on stderr and exit
code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ptirl import __version__


class _Parser(argparse.ArgumentParser):
    """argparse exits with code 2 on bad usage already; keep its one-line style."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ptirl", description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--version", action="version", version=f"ptirl {__version__}")
    parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except ValueError as exc:
        print(f"ptirl {args.command}: error: {exc}".replace("\n", " "), file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
