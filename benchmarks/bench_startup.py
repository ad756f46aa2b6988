"""Benchmark: how long the ``ptirl`` command takes to start (``--version``, ``--help``, …).

Each command is run ``--repeat`` times as a fresh subprocess (the console script's own
entry, ``python -c "from ptirl.cli import main; main()"``) and the median wall time is
printed, with whether JAX was imported. Commands that only parse arguments must not import
JAX: the target is well under 0.5 s. These machines are shared and noisy: compare numbers
measured in one invocation, e.g. against ``python -c pass`` (the interpreter's own start).

    python benchmarks/bench_startup.py [--repeat 15] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

#: (label, arguments to ``ptirl``); a string is a Python statement timed for reference.
CASES: list[tuple[str, list[str] | str]] = [
    ("python -c pass", "pass"),
    ("python -c 'import numpy'", "import numpy"),
    ("python -c 'import jax'", "import jax"),
    ("ptirl --version", ["--version"]),
    ("ptirl --help", ["--help"]),
    ("ptirl run --help", ["run", "--help"]),
    ("ptirl design --help", ["design", "--help"]),
    ("ptirl sweep --help", ["sweep", "--help"]),
    ("ptirl run (bad flag)", ["run", "--no-such-flag"]),
]

#: Runs ``ptirl ARGS`` in-process as the console script does, then says if JAX was imported
#: (on stderr, after the command's own output, through an exit hook).
_DRIVER = (
    "import atexit, sys\n"
    "atexit.register(lambda: print('JAX_IMPORTED=' + str('jax' in sys.modules), file=sys.stderr))\n"
    "from ptirl.cli import main\n"
    "sys.argv[0] = 'ptirl'\n"
    "sys.exit(main(sys.argv[1:]))\n"
)


def time_case(args: list[str] | str, repeat: int) -> tuple[float, bool]:
    """Median wall time of ``repeat`` fresh runs, and whether JAX was imported."""
    cmd = (
        [sys.executable, "-c", args]
        if isinstance(args, str)
        else [sys.executable, "-c", _DRIVER, *args]
    )
    times, jax_imported = [], False
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
        times.append(time.perf_counter() - t0)
        jax_imported = jax_imported or "JAX_IMPORTED=True" in proc.stderr
    return statistics.median(times), jax_imported


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="runs per command [default: 15]")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")

    print("command: python " + " ".join(sys.argv))
    print(f"python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} CPUs")
    print(f"median of {args.repeat} fresh subprocess runs each")
    rows = []
    for label, case in CASES:
        seconds, jax_imported = time_case(case, args.repeat)
        rows.append({"command": label, "median_s": seconds, "jax_imported": jax_imported})
        jax_note = (
            "" if isinstance(case, str) else ("  imports JAX" if jax_imported else "  no JAX")
        )
        print(f"  {label:<26s} {seconds:7.3f} s{jax_note}")
    if args.json is not None:
        args.json.write_text(json.dumps({"repeat": args.repeat, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
