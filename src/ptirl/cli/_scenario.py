"""``ptirl scenario show|check|list``: print a scenario as TOML, or validate one before work."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl scenario``: ``show NAME``, ``check FILE`` and ``list``."""
    p = subparsers.add_parser(
        "scenario",
        help="print a scenario as a complete TOML file, or check one before running it",
        description="Scenario files: 'show' prints a built-in scenario (or a file) as a complete "
        "TOML file, every field with its default, unit and range; 'check' validates a file "
        "against the schema and against its plant's dimensions without simulating; 'list' "
        "names the built-ins.",
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    show = actions.add_parser("show", help="print a scenario as a complete, commented TOML file")
    show.add_argument("name", help="built-in scenario name (see 'list') or a TOML file")
    show.add_argument(
        "--no-comments", action="store_true", help="omit the description comment of each field"
    )
    show.set_defaults(handler=_show)
    check = actions.add_parser(
        "check",
        help="validate a scenario: schema, shapes against the plant, SPD weights, design",
        description="Validate a scenario without collecting data or simulating: unknown keys, "
        "types, ranges, the deadline's feasibility, shapes against the plant's dimensions, "
        "symmetric positive-definite R, T, S, Qx. Prints 'ok: NAME', or every problem in one "
        "line and exits with code 2.",
    )
    check.add_argument("file", help="scenario TOML file (or a built-in name)")
    check.set_defaults(handler=_check)
    listing = actions.add_parser("list", help="list the built-in scenarios")
    listing.set_defaults(handler=_list)
    return p


def _show(args: argparse.Namespace) -> int:
    from ptirl.experiments.scenario import load_scenario, scenario_to_toml

    print(scenario_to_toml(load_scenario(args.name), comments=not args.no_comments), end="")
    return 0


def _check(args: argparse.Namespace) -> int:
    from ptirl.experiments.runner import check_scenario
    from ptirl.experiments.scenario import load_scenario

    scenario = load_scenario(args.file)
    try:
        check_scenario(scenario)
    except ValueError as exc:
        raise ValueError(f"invalid scenario {args.file}: {exc}") from None
    print(f"ok: {scenario.name}")
    return 0


def _list(args: argparse.Namespace) -> int:
    from ptirl.experiments.scenario import BUILTIN

    for name, scenario in BUILTIN.items():
        print(f"{name:14s} {scenario.description}")
    return 0
