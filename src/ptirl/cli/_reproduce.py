"""``ptirl reproduce``: the paper's whole experiment, every figure and a claims report."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from ptirl.cli._cache import add_cache_flag


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl reproduce [--out DIR] [--quick] [--variants] [--model-based] [--seed N] ...``."""
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's experiment: runs, baselines, figures and a claims report",
        description="Run the paper's experiment (§VI): PT-IRL at T_p = 2.2 s and 10 s, five "
        "initial conditions, the fixed-time IRL and ADP-IRL baselines on the same data, under "
        "four data protocols, and model-based references; write every figure (PNG and PDF), "
        "report.json and report.md with each claim of the paper next to the measured value. "
        "Progress goes to stderr.",
    )
    p.add_argument(
        "--out", metavar="DIR", default="results", help="results directory [default: results]"
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="coarse smoke test (fewer bank windows and rounds, dt = 2 ms, 10 s, 2 initial "
        "states); its numbers are not the reproduction's",
    )
    p.add_argument(
        "--variants",
        action="store_true",
        help="also run the design variants at T_p = 2.2 s (a few minutes more)",
    )
    p.add_argument(
        "--model-based",
        action="store_true",
        help="also run the model-based protocol, built to meet the deadline (beyond the paper; "
        "minutes per deadline and baseline)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="N",
        help="seed of every run: data banks, probing signal, the policy searches' starts "
        "(the paper's numbers are scored at the default) [default: 0]",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="worker processes (the two deadlines run in parallel) [default: min(2, CPUs)]",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing results directory")
    add_cache_flag(p)
    p.set_defaults(handler=_run_reproduce)
    return p


def _progress(msg: str) -> None:
    print(f"[ptirl] {msg}", file=sys.stderr, flush=True)


def _run_reproduce(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ptirl.results import ManifestStart, check_writable
    from ptirl.studies.paper import reproduce, write_reproduction

    out = Path(args.out)
    check_writable(out, force=args.force)
    start = time.perf_counter()
    started = ManifestStart("reproduce", {})
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs = {args.jobs}: must be an integer >= 1")
    if args.seed < 0:
        raise ValueError(f"--seed = {args.seed}: must be an integer >= 0")
    repro = reproduce(
        quick=args.quick,
        variants=args.variants,
        model_based=args.model_based,
        jobs=args.jobs,
        seed=args.seed,
        progress=_progress,
    )
    _progress(f"writing figures and reports to {out}")
    report = write_reproduction(
        repro, out, force=args.force, started=started, jobs=repro.settings["jobs"]
    )
    wall = time.perf_counter() - start
    claims = report["claims"]
    print(
        f"reproduction{' (quick)' if args.quick else ''}"
        f"{f', seed {args.seed}' if args.seed else ''}, headline protocol "
        f"{report['headline_protocol']}: {sum(c['pass'] for c in claims)} of {len(claims)} "
        "claims pass"
    )
    for c in claims:
        print(f"  claim {c['id']}: {'pass' if c['pass'] else 'FAIL'}  {c['measured']}")
    dn = report["design_numbers"]
    print(f"  design numbers: {sum(e['pass'] for e in dn)} of {len(dn)} match the paper")
    print(f"  |u| < ū in every run: {'yes' if report['all_runs_respect_u_bound'] else 'NO'}")
    print(
        f"wall time {wall:.1f} s with {repro.settings['jobs']} worker process(es) "
        f"(report.json: {report['wall_time_s']:.1f} s)"
    )
    print(
        f"results in {out} (report.md, report.json, manifest.json, "
        f"{len(report['figures'])} figure files; check them with: ptirl show {out})"
    )
    return 0
