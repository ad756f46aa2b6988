"""Benchmark: writing the figures of ``ptirl reproduce`` in one process against two.

``write_reproduction(..., jobs=2)`` (what the command does on two CPUs) draws the method
comparisons of the protocols after the headline in a spawned second process while the main
process draws the rest (``ptirl.studies.paper.save_figures``). This times both ways on the same
:class:`~ptirl.studies.paper.Reproduction`, alternately, and reports the medians and
their ratio (these machines are shared and noisy: compare the ratio of one invocation).

The reproduction is ``reproduce(quick=True)`` (about 75 s), or one saved with ``--save``
and given back with ``--load`` (a pickle: load only files you wrote yourself).

    python benchmarks/bench_figures.py [--repeat 3] [--full] [--save F | --load F] [--json F]
"""

from __future__ import annotations

import argparse
import json
import pickle
import platform
import statistics
import tempfile
import time
from pathlib import Path

from ptirl.studies import paper as RP
from ptirl.studies.paper.figures import drawn_apart


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--full", action="store_true", help="the full reproduction (~3 min)")
    ap.add_argument("--save", type=Path, default=None, help="pickle the reproduction here")
    ap.add_argument("--load", type=Path, default=None, help="a pickle from --save")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    if args.load is not None:
        with args.load.open("rb") as fh:
            repro = pickle.load(fh)  # the user's own file (see the docstring)
    else:
        print(f"running reproduce(quick={not args.full}) ...", flush=True)
        repro = RP.reproduce(quick=not args.full)
        if args.save is not None:
            with args.save.open("wb") as fh:
                pickle.dump(repro, fh)
    stems = list(RP.figure_builders(repro))
    apart = [s for s in stems if drawn_apart(s)]
    times: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(args.repeat):
        for jobs in (1, 2):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                names = RP.save_figures(repro, Path(tmp), jobs)
                times[jobs].append(time.perf_counter() - t0)
                assert len(names) == 2 * len(stems), names
    one, two = (statistics.median(times[j]) for j in (1, 2))
    result = {
        "machine": platform.processor() or platform.machine(),
        "reproduction": "quick" if repro.quick else "full",
        "figures": len(stems),
        "drawn_apart": apart,
        "one_process_s": one,
        "two_processes_s": two,
        "speedup": one / two,
        "all_s": {str(j): t for j, t in times.items()},
    }
    print(
        f"{len(stems)} figures (PNG + PDF), {len(apart)} drawn apart: one process {one:.2f} s, "
        f"two {two:.2f} s (median of {args.repeat}; {one / two:.2f}×)"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
