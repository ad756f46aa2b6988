"""Benchmark: one ``paper-tp2.2`` run (12 s at dt = 1e-3) in ptirl's compiled loop, against
the same closed loop in a plain NumPy loop (``numpy_reference.py``).

Reports compilation time, wall time after compilation, per-step cost and steps per second.
Times are medians of ``--repeat`` runs; compare ratios measured in one invocation (these
machines are shared and noisy). The NumPy loop is timed on ``--numpy-seconds`` simulated
seconds and scaled to 12 s (its cost per step is constant).

    python benchmarks/bench_simulate.py [--repeat 3] [--numpy-seconds 1.0] [--json FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ptirl import (
    PaperAttack,
    PaperDisturbance,
)
from ptirl.simulate import make_simulator

sys.path.insert(0, str(Path(__file__).parent))
import numpy_reference
from paper_controller import machine, paper_controller, report_out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--numpy-seconds", type=float, default=1.0)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    paper = paper_controller()
    sc, plant, res, ctrl = paper.scenario, paper.plant, paper.design, paper.controller
    w0, stack = paper.w0, paper.stack
    dt, horizon = sc.simulation.dt, sc.simulation.horizon
    n_steps = round(horizon / dt)
    x0 = jnp.asarray(sc.simulation.x0)
    state0 = ctrl.init(w0, stack)

    t0 = time.perf_counter()
    run = make_simulator(
        plant, ctrl, attack=PaperAttack(), disturbance=PaperDisturbance(), n_steps=n_steps
    )
    compiled = run.lower(x0, state0).compile()
    t_compile = time.perf_counter() - t0
    walls = []
    for _ in range(args.repeat):
        t1 = time.perf_counter()
        out = compiled(x0, state0)
        jax.block_until_ready(out)
        walls.append(time.perf_counter() - t1)
    wall = statistics.median(walls)

    n_np = round(args.numpy_seconds / dt)
    t2 = time.perf_counter()
    numpy_reference.run(
        np.asarray(x0),
        np.asarray(w0),
        np.asarray(stack.omega),
        np.asarray(stack.target),
        lambda_x=res.lambda_x,
        alpha=res.alpha_c,
        n_steps=n_np,
    )
    np_per_step = (time.perf_counter() - t2) / (n_np + 1)

    report = {
        **machine(),
        "steps": n_steps + 1,
        "basis_size": ctrl.basis.size,
        "stack_size": sc.design.stack_size,
        "compile_s": t_compile,
        "wall_after_compile_s": wall,
        "wall_runs_s": walls,
        "per_step_us": wall / (n_steps + 1) * 1e6,
        "steps_per_s": (n_steps + 1) / wall,
        "numpy_per_step_us": np_per_step * 1e6,
        "numpy_12s_estimate_s": np_per_step * (n_steps + 1),
        "speedup_vs_numpy": np_per_step * (n_steps + 1) / wall,
    }
    report_out(report, args.json)


if __name__ == "__main__":
    main()
