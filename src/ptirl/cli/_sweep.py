"""``ptirl sweep SCENARIO``: batched Monte-Carlo runs, deadline compliance, minimum deadline."""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from pathlib import Path
from typing import Any

from ptirl.cli._cache import add_cache_flag

#: ``--quick``: a small study that shows the whole pipeline in a few minutes.
QUICK = {"n_runs": 16, "runs_per_radius": 8, "max_steps": 4}
#: ``--quick``'s radii on the paper's Ω (radius 4); scaled to the scenario's Ω.
QUICK_RADII = [0.55, 1.48, 2.40]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl sweep SCENARIO``: many runs, their statistics and the minimum deadline."""
    p = subparsers.add_parser(
        "sweep",
        help="batched Monte-Carlo runs: deadline compliance and the minimum feasible deadline",
        description="Run many closed loops of one scenario at once (initial states on spheres "
        "‖x0‖ = r, random attacks and disturbances within the bounds ā, d̄) for each deadline, "
        "and write per-run tables, statistics per deadline, method and radius, and figures. "
        "With --min-deadline, also find for each radius the smallest T_p that a fraction of "
        "the runs meet (bisection), for the scenario's ū and other bounds. SCENARIO is a "
        "built-in name or a TOML file; a [sweep] table in the file sets any field of the "
        "sweep (see ptirl.experiments.sweep.SweepSpec); flags override it.",
    )
    p.add_argument("scenario", help="built-in scenario name or path to a scenario TOML file")
    p.add_argument("--out", metavar="DIR", default=None, help="results directory")
    p.add_argument("--n-runs", type=int, default=None, help="runs per method and deadline")
    p.add_argument("--radii", type=float, nargs="+", default=None, help="‖x0‖ shells (or balls)")
    p.add_argument(
        "--balls",
        action="store_true",
        help="initial states uniform in the balls ‖x0‖ <= r of the radii, not on their spheres",
    )
    p.add_argument(
        "--horizon",
        type=float,
        default=None,
        help="simulated time of every run [s] (a run meets T_p when it stays in r_x from T_p "
        "to here) [the scenario's]",
    )
    p.add_argument("--deadlines", type=float, nargs="+", default=None, help="T_p values [s]")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per compiled call")
    p.add_argument("--seed", type=int, default=None, help="seed of every draw")
    p.add_argument(
        "--min-deadline", action="store_true", help="search the minimum feasible deadline"
    )
    p.add_argument(
        "--fraction", type=float, default=None, help="share of runs that must meet T_p [0.95]"
    )
    p.add_argument(
        "--u-bar-scales",
        type=float,
        nargs="+",
        default=None,
        help="ū multiples for the search [1 0.75 1.5]",
    )
    p.add_argument(
        "--protocol",
        choices=("shared", "per-deadline"),
        default=None,
        help="data protocol across deadlines [shared]",
    )
    p.add_argument(
        "--method",
        dest="methods",
        action="append",
        metavar="LAW[:GAIN]",
        default=None,
        help="a critic law to compare, repeatable: predefined_time (gain from the design), "
        "fixed_time:GAIN, gradient:GAIN [default: the scenario's learner.law]",
    )
    p.add_argument("--quick", action="store_true", help="a small study (16 runs, 3 radii)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="Dask scheduler address: send chunks to a cluster (pip install 'ptirl[distributed]')",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="local threads running chunks at once [min(2, CPUs)]",
    )
    p.add_argument("--trajectories", action="store_true", help="keep full trajectories (small)")
    p.add_argument("--force", action="store_true", help="overwrite an existing results directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    add_cache_flag(p)
    p.set_defaults(handler=_run_sweep)
    return p


def _overrides(args: argparse.Namespace, omega_radius: float = 4.0) -> dict[str, Any]:
    """The sweep fields the flags set; ``--quick``'s radii scaled down to an Ω
    (``omega_radius``) smaller than the paper's (radius 4), like the default radii."""
    from ptirl.experiments.sweep_methods import method_tables

    quick = args.quick
    out: dict[str, Any] = {
        "n_runs": args.n_runs if args.n_runs is not None else QUICK["n_runs"] if quick else None,
        "deadlines": args.deadlines,
        "chunk_size": args.chunk_size,
        "seed": args.seed,
        "protocol": args.protocol,
        "keep_trajectories": True if args.trajectories else None,
        "methods": method_tables(args.methods) if args.methods else None,
        "horizon": args.horizon,
    }
    scale = min(1.0, omega_radius / 4.0)
    quick_radii = [r * scale for r in QUICK_RADII] if scale != 1.0 else QUICK_RADII
    radii = args.radii or (quick_radii if quick else None)
    # --radii alone means shells (over a file's box or list); --balls keeps the file's radii
    init: dict[str, Any] = {"radii": radii} if radii else {}
    if args.balls or radii:
        init["sampling"] = "balls" if args.balls else "shells"
    if init:
        out["initial_states"] = init
    md: dict[str, Any] = {}
    if args.fraction is not None:
        md["fraction"] = args.fraction
    if args.u_bar_scales:
        md["u_bar_scales"] = args.u_bar_scales
    elif quick:
        md["u_bar_scales"] = [1.0]
    if quick:
        md.update(runs_per_radius=QUICK["runs_per_radius"], max_steps=QUICK["max_steps"])
    if args.min_deadline:
        out["min_deadline"] = md
    return out


def _csv(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        path.write_text("", encoding="utf-8")
        return
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: "" if v is None else v for k, v in row.items()})


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, f"{key}."))
        elif isinstance(v, list):
            out[key] = json.dumps(v)
        else:
            out[key] = v
    return out


def _print_tables(result: Any) -> None:
    rows = [r for r in result.statistics if r["radius"] is None]
    if rows:
        print(
            f"{'method':18s} {'T_p':>6s} {'runs':>5s} {'meets':>6s} {'inside':>6s} "
            f"{'entry/T_p':>9s} {'peak|u|':>8s} {'failed':>6s}"
        )
        for r in rows:
            med = r["entry_over_deadline"]["median"]
            print(
                f"{r['method']:18s} {r['deadline']:6.3g} {r['n_runs']:5d} "
                f"{r['fraction_meets_deadline']:6.2f} {r['fraction_inside_at_deadline']:6.2f} "
                f"{'-' if med is None else f'{med:.3f}':>9s} "
                f"{r['max_abs_u']['max'] or float('nan'):8.3f} {r['n_failed']:6d}"
            )
    if result.min_deadline:
        print(f"\n{'method':18s} {'ū':>6s} {'‖x0‖':>6s} {'T_p,min':>8s}  bracket / verdict")
        for r in result.min_deadline:
            t = r["deadline_min"]
            lo, hi = r["bracket"]
            print(
                f"{r['method']:18s} {max(r['u_bar']):6.3g} {r['radius']:6.3g} "
                f"{'-' if t is None else f'{t:.3f}':>8s}  [{lo:.3f}, {hi:.3f}] {r['verdict']}"
            )


def _run_sweep(args: argparse.Namespace) -> int:
    from ptirl.cli._progress import TextProgress
    from ptirl.cli._signals import exit_code, stopped_by
    from ptirl.experiments.batch import DaskExecutor, LocalExecutor
    from ptirl.experiments.build import check_scenario
    from ptirl.experiments.sweep import load_sweep, run_sweep
    from ptirl.results import (
        ManifestStart,
        check_writable,
        write_json,
        write_npz,
        write_results,
    )

    if args.workers < 1:
        raise ValueError(f"--workers {args.workers}; allowed: an integer >= 1")
    overrides = _overrides(args)
    if args.quick and not args.radii:  # --quick's radii scaled to the scenario's Ω
        first = load_sweep(args.scenario, {**overrides, "initial_states": None})
        overrides = _overrides(args, first.scenario.simulation.omega_radius)
    spec = load_sweep(args.scenario, overrides)
    out = Path(args.out) if args.out else Path("runs") / f"{spec.scenario.name}-sweep"
    check_writable(out, force=args.force)
    try:  # every problem of the scenario before any data
        check_scenario(spec.scenario)
    except ValueError as exc:
        raise ValueError(f"invalid scenario {args.scenario}: {exc}") from None
    manifest = ManifestStart("sweep", {"sweep": spec.model_dump(mode="json")}, seed=spec.seed)
    executor = DaskExecutor(args.scheduler) if args.scheduler else LocalExecutor(args.workers)
    progress = TextProgress()
    try:
        result = run_sweep(spec, progress=progress, executor=executor)
    except KeyboardInterrupt:
        print(
            f"ptirl sweep: interrupted ({stopped_by()}) before any run finished; nothing written",
            file=sys.stderr,
        )
        return exit_code()
    finally:
        executor.close()

    def writer(tmp: Path) -> None:
        write_json(tmp / "summary.json", result.summary())
        _csv(tmp / "runs.csv", result.run_rows("grid"))
        _csv(tmp / "statistics.csv", [_flat(r) for r in result.statistics])
        if spec.min_deadline is not None:
            _csv(tmp / "min_deadline.csv", [_flat(r) for r in result.min_deadline])
            _csv(tmp / "search_runs.csv", result.run_rows("search"))
        arrays = {"norm_times": result.norm_times, "norm_grid": result.norm_grid}
        if result.runs:
            arrays["run"] = result.runs["run"]
            arrays["deadline"] = result.runs["deadline"]
        write_npz(tmp / "norms.npz", arrays)
        if result.trajectories:
            write_npz(tmp / "trajectories.npz", result.trajectories)
        if not args.no_figures:
            from ptirl.plotting import save_sweep_figures

            save_sweep_figures(
                tmp,
                runs=result.runs,
                norm_times=result.norm_times,
                norm_grid=result.norm_grid,
                min_deadline=result.min_deadline,
                u_bar=spec.scenario.game.u_bar,
                r_x=spec.scenario.simulation.r_x,
                fraction=spec.min_deadline.fraction if spec.min_deadline else 0.95,
                plant_model=spec.scenario.plant.model,
            )

    reason = None
    if result.interrupted:
        reason = f"interrupted ({stopped_by()}): {result.n_done} of {result.n_planned} runs done"
    write_results(
        out,
        force=args.force,
        writer=writer,
        manifest=manifest,
        complete=not result.interrupted,
        reason=reason,
    )
    _print_tables(result)
    if result.interrupted:
        print(f"{reason}; the partial tables are in {out}", file=sys.stderr)
        return exit_code()
    print(f"results in {out}")
    return 0
