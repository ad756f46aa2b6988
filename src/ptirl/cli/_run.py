"""``ptirl run SCENARIO``: one complete experiment, written to a results directory."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl run SCENARIO``: one complete experiment."""
    p = subparsers.add_parser(
        "run",
        help="run one scenario (a built-in name or a TOML file) and write its results",
        description="Run one experiment: design the gains from the deadline, collect the data, "
        "simulate the learning closed loop, and write summary.json, trajectory.npz and figures. "
        "Built-in scenarios: paper-tp2.2, paper-tp10.",
    )
    p.add_argument("scenario", help="built-in scenario name or path to a scenario TOML file")
    p.add_argument(
        "--out", metavar="DIR", default=None, help="results directory [default: runs/NAME]"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing results directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(handler=_run_run)
    return p


def _progress(msg: str) -> None:
    print(f"[ptirl] {msg}", file=sys.stderr, flush=True)


def _run_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ptirl.experiments.runner import run_scenario
    from ptirl.experiments.scenario import load_scenario
    from ptirl.results import write_json, write_npz, write_results

    scenario = load_scenario(args.scenario)
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    if out.exists() and not args.force:
        raise ValueError(f"output directory {out} exists; pass --force to overwrite it")
    _progress(f"scenario {scenario.name}: deadline T_p = {scenario.design.deadline:g} s")
    result = run_scenario(scenario, progress=_progress)
    summary = result.summary()

    def writer(tmp: Path) -> None:
        write_json(tmp / "summary.json", summary)
        write_npz(tmp / "trajectory.npz", result.trajectory.arrays())
        (tmp / "scenario.json").write_text(scenario.model_dump_json(indent=2), encoding="utf-8")
        if not args.no_figures:
            from ptirl.plotting import save_run_figures

            save_run_figures(
                tmp,
                result.trajectory,
                labels=result.basis_labels,
                u_bar=scenario.game.u_bar,
                deadline=result.design.T_p,
                r_x=scenario.simulation.r_x,
                sigma_req=scenario.design.sigma_req,
                bank_sigma=result.metrics["sigma_min"] if scenario.learner.data == "bank" else None,
            )

    write_results(out, force=args.force, writer=writer)
    m = result.metrics
    print(
        f"{scenario.name}: status {result.status}"
        + (f" ({result.reason})" if result.reason else "")
    )
    for key in (
        "state_norm_at_deadline",
        "entry_time",
        "max_abs_u",
        "final_state_norm",
        "sigma_min",
        "cond",
    ):
        print(f"  {key:24s} {m[key]}")
    print(f"results in {out}")
    return 0 if result.status == "ok" else 2
