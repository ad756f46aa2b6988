"""``ptirl run SCENARIO``: one complete experiment, written to a results directory."""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ptirl.cli._cache import add_cache_flag
from ptirl.results import EXPORT_FORMATS

if TYPE_CHECKING:
    from ptirl.experiments.runner import RunResult
    from ptirl.experiments.scenario import Scenario
    from ptirl.results import ManifestStart

#: Exit code after Ctrl-C (128 + SIGINT), as shells use.
EXIT_INTERRUPTED = 130


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl run SCENARIO``: one complete experiment."""
    p = subparsers.add_parser(
        "run",
        help="run one scenario (a built-in name or a TOML file) and write its results",
        description="Run one experiment: design the gains from the deadline, collect the data, "
        "simulate the learning closed loop, and write summary.json, the trajectory, figures "
        "and manifest.json (versions, the resolved scenario and its hash, SHA-256 of every "
        "file). A run that stops part-way (Ctrl-C, the plant raised or returned NaN, the "
        "state left the domain) still writes what it computed, marked incomplete. "
        "Built-in scenarios: paper-tp2.2, paper-tp10.",
    )
    p.add_argument("scenario", help="built-in scenario name or path to a scenario TOML file")
    p.add_argument(
        "--out", metavar="DIR", default=None, help="results directory [default: runs/NAME]"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing results directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--format",
        choices=EXPORT_FORMATS,
        default="npz",
        help="trajectory file: npz (NumPy, trajectory.npz), mat (MATLAB, trajectory.mat) or "
        "csv (trajectory/NAME.csv, one file per signal with a header row) [default: npz]",
    )
    add_cache_flag(p)
    p.set_defaults(handler=_run_run)
    return p


def _progress(msg: str) -> None:
    print(f"[ptirl] {msg}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def quiet_jax_callbacks() -> Iterator[None]:
    """Keep JAX from logging the traceback of a user's host callback that raised.

    The run reports it in one line and stores the full traceback in ``summary.json``.
    """
    logger = logging.getLogger("jax._src.callback")
    before = logger.disabled
    logger.disabled = True
    try:
        yield
    finally:
        logger.disabled = before


def save_run(
    out: Path,
    result: RunResult,
    *,
    force: bool,
    manifest: ManifestStart,
    fmt: str = "npz",
    figures: bool = True,
) -> Path:
    """Write a :class:`~ptirl.experiments.runner.RunResult` as a results directory.

    ``summary.json``, ``scenario.json`` and ``scenario.toml`` (rerun it with ``ptirl run``),
    the trajectory in ``fmt``, the figures, and ``manifest.json`` (marked incomplete with the
    reason unless the run completed). Raises ``ValueError`` if it cannot be written.
    """
    from ptirl.experiments.scenario import scenario_to_toml
    from ptirl.results import write_run

    scenario = result.scenario
    draw = None
    if figures:

        def draw(directory: Path) -> None:
            draw_run_figures(directory, result.trajectory, scenario, result.summary())

    return write_run(
        out,
        force=force,
        manifest=manifest,
        summary=result.summary(),
        arrays=result.trajectory.arrays(),
        fmt=fmt,
        files={
            "scenario.json": scenario.model_dump_json(indent=2) + "\n",
            "scenario.toml": scenario_to_toml(scenario),
        },
        figures=draw,
    )


def draw_run_figures(
    directory: Path, trajectory: Any, scenario: Scenario, summary: dict[str, Any]
) -> list[str]:
    """The run figures of :func:`ptirl.plotting.save_run_figures` from a run's data."""
    from ptirl.plotting import save_run_figures

    metrics = summary.get("metrics", {})
    return save_run_figures(
        directory,
        trajectory,
        labels=summary.get("critic", {}).get("basis_labels", []),
        u_bar=scenario.game.u_bar,
        deadline=scenario.design.deadline,
        r_x=scenario.simulation.r_x,
        sigma_req=scenario.design.sigma_req,
        bank_sigma=metrics.get("sigma_min") if scenario.learner.data == "bank" else None,
        summary=summary,
        plant_model=scenario.plant.model,
    )


def _run_run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ptirl.cli._signals import exit_code, stopped_by
    from ptirl.experiments.build import check_scenario
    from ptirl.experiments.metrics import describe_verdict
    from ptirl.experiments.runner import RunInterrupted, run_scenario
    from ptirl.experiments.scenario import load_scenario
    from ptirl.results import ManifestStart, check_writable

    scenario = load_scenario(args.scenario)
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    # Before any work and any progress line: a bad scenario is one error line, and a run of
    # minutes must not end in "cannot write".
    check_scenario(scenario)
    check_writable(out, force=args.force)
    manifest = ManifestStart(
        "run", {"scenario": scenario.model_dump(mode="json")}, seed=scenario.seed
    )
    _progress(f"scenario {scenario.name}: deadline T_p = {scenario.design.deadline:g} s")
    interrupted = False
    try:
        with quiet_jax_callbacks():
            result = run_scenario(scenario, progress=_progress)
    except RunInterrupted as stop:
        result, interrupted = stop.partial, True
        if stopped_by() != "Ctrl-C" and result.reason:
            result = replace(result, reason=result.reason.replace("Ctrl-C", stopped_by()))
        _progress(f"{result.reason}; saving what was computed")
    save_run(
        out,
        result,
        force=args.force,
        manifest=manifest,
        fmt=args.format,
        figures=not args.no_figures,
    )
    m = result.metrics
    print(
        f"{scenario.name}: status {result.status}"
        + (f" ({result.reason})" if result.reason else "")
    )
    verdict = m.get("deadline_verdict")
    if isinstance(verdict, dict):
        print(f"  {describe_verdict(verdict)}")
    for key in (
        "state_norm_at_deadline",
        "entry_time",
        "max_abs_u",
        "final_state_norm",
        "sigma_min",
        "cond",
    ):
        if key in m:
            print(f"  {key:24s} {'null (not reached)' if m[key] is None else m[key]}")
    print(f"results in {out}")
    for key in result.violated_assumptions:
        check = result.assumptions[key]
        print(
            f"ptirl run: warning: assumption violated: {check['message']}; the design's "
            "guarantees do not cover this run",
            file=sys.stderr,
        )
    if interrupted:
        print(
            f"ptirl run: interrupted ({stopped_by()}): partial results in {out} (marked "
            "incomplete)",
            file=sys.stderr,
        )
        return exit_code()
    if not result.complete:
        print(
            f"ptirl run: error: run incomplete: {result.reason}; partial results in {out}",
            file=sys.stderr,
        )
        return 2
    return 0
