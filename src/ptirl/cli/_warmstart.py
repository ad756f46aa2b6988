"""``ptirl warmstart SCENARIO``: the data-driven admissible start of App. B (Koopman/EDMD)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ptirl.cli._cache import add_cache_flag


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``ptirl warmstart``."""
    p = subparsers.add_parser(
        "warmstart",
        help="build the Koopman (EDMD) warm start of App. B and check its certificate",
        description="From excitation experiments on the scenario's plant (measured x and u "
        "only), fit a lifted linear predictor, design a constrained LQR on it, check App. B's "
        "admissibility certificate on Ω, and fit initial critic weights. Writes "
        "warmstart.json; the weights can be used as learner.initial_weights.",
    )
    p.add_argument("scenario", help="built-in scenario name or path to a scenario TOML file")
    p.add_argument(
        "--out", metavar="DIR", default=None, help="results directory [default: warmstart/NAME]"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing results directory")
    p.add_argument(
        "--radius", type=float, default=None, help="Ω radius [default: learner.warm_start.radius]"
    )
    p.add_argument("--n-traj", type=int, default=40, help="excitation trajectories [default: 40]")
    p.add_argument(
        "--horizon", type=float, default=1.0, help="length of each trajectory [s] [default: 1]"
    )
    p.add_argument(
        "--proceed-without-certificate",
        action="store_true",
        help="write the result even if the App. B certificate does not hold (it is reported)",
    )
    add_cache_flag(p)
    p.set_defaults(handler=_run_warmstart)
    return p


def _run_warmstart(args: argparse.Namespace) -> int:
    import numpy as np

    from ptirl.experiments import runner
    from ptirl.experiments.scenario import load_scenario, merged, validate_scenario
    from ptirl.results import ManifestStart, check_writable, write_json, write_results

    sc = load_scenario(args.scenario)
    manifest = ManifestStart("warmstart", {"scenario": sc.model_dump(mode="json")}, seed=sc.seed)
    out = Path(args.out) if args.out else Path("warmstart") / sc.name
    check_writable(out, force=args.force)
    radius = sc.learner.warm_start.radius if args.radius is None else args.radius
    koopman = {
        "kind": "koopman",
        "radius": radius,
        "trajectories": args.n_traj,
        "horizon": args.horizon,
        "proceed_without_certificate": args.proceed_without_certificate,
    }
    # the flags checked by the schema, before any work or progress line
    sc_koopman = validate_scenario(
        merged(sc.model_dump(), {"learner": {"warm_start": koopman}}),
        source=f"{sc.name} with the command's flags",
    )
    built = runner.build_scenario(sc)
    plant, basis = built.plant, built.basis
    game = runner.build_game(sc, plant, built.design.lambda_x)  # the design's λx
    print(
        f"[ptirl] Koopman warm start for {sc.name}: {args.n_traj} trajectories of "
        f"{args.horizon:g} s in ‖x‖ <= {radius:g}",
        file=sys.stderr,
        flush=True,
    )
    ws = runner.koopman_for_scenario(
        sc_koopman,
        plant,
        basis,
        game,
        proceed_hint="pass --proceed-without-certificate to write the uncertified warm start",
    )
    summary = ws.summary()
    record = {
        "scenario": sc.name,
        "omega_radius": radius,
        "summary": summary,
        "initial_weights": [float(v) for v in np.asarray(ws.weights)],
        "basis_labels": list(basis.labels),
    }
    write_results(
        out,
        force=args.force,
        writer=lambda tmp: write_json(tmp / "warmstart.json", record),
        manifest=manifest,
    )
    cert = "holds" if summary.get("certificate_holds") else "does NOT hold"
    print(f"{sc.name}: App. B certificate {cert} on ‖x‖ <= {radius:g}")
    for failure in summary.get("certificate_failures", []):
        print(f"  failed: {failure}")
    for key in (
        "heldout_state_relative_error",
        "certificate_c_K",
        "certificate_c_K_allowed",
        "certificate_norm_P",
        "certificate_lambda_min_Q",
        "certificate_lhs",
        "certificate_scale",
        "weight_fit_relative_residual",
        "data_time",
    ):
        if key in summary:
            print(f"  {key:32s} {summary[key]}")
    print(f"results in {out}")
    return 0
