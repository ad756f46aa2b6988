"""``--no-cache``: the commands that compile use the persistent compilation cache of
:mod:`ptirl.compile_cache` unless told not to."""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import Any


def add_cache_flag(parser: argparse.ArgumentParser) -> None:
    """Give a command that compiles its ``--no-cache`` flag."""
    parser.add_argument(
        "--no-cache",
        action="store_true",
        help="neither read nor write the compilation cache ($PTIRL_CACHE_DIR, else "
        "$XDG_CACHE_HOME/ptirl/jax or ~/.cache/ptirl/jax): every program is compiled afresh "
        "(reproduce still shares them among its own workers, in a temporary cache); the "
        "cache changes no number, only the time",
    )


def compile_cache(args: argparse.Namespace) -> contextlib.AbstractContextManager[Any]:
    """The cache for the command of ``args``: the user's, or none (``--no-cache``, or a
    command that does not compile)."""
    if not hasattr(args, "no_cache") or args.no_cache:
        return contextlib.nullcontext()
    from ptirl.compile_cache import compilation_cache, user_cache_dir

    path = user_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # e.g. a read-only home: the command still runs, only slower
        print(
            f"ptirl {args.command}: warning: compilation cache {path} not usable "
            f"({exc.strerror or exc}); compiling afresh (set PTIRL_CACHE_DIR or pass --no-cache)",
            file=sys.stderr,
        )
        return contextlib.nullcontext()
    return compilation_cache(path)
