"""Benchmark: one gradient of the measured-cost policy search (``ptirl.learner.search``) on
the paper's manipulator, measured as one vectorised batch against the same closed loops run
one by one.

A gradient needs ``2N + 1`` policies × ``learner.search.starts`` experiments of 4 s at 4 ms
(N = 10 weights, 16 starts: 336 closed loops of 1000 RK4 steps). The batch is what
``ptirl.experiments.protocol.closed_loop_costs`` compiles; one by one is the same compiled
closed loop called per policy and start. Times are medians of ``--repeat`` calls after
compilation; compare the ratio measured in one invocation (these machines are shared and
noisy).

    python benchmarks/bench_search.py [--repeat 3] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ptirl import BUILTIN, ZeroSignal
from ptirl.experiments import runner as R
from ptirl.experiments.protocol import closed_loop_costs, closed_loop_program, sample_ball
from ptirl.experiments.scenario import FiniteDifferenceSpec
from ptirl.learner.search import central_difference

sys.path.insert(0, str(Path(__file__).parent))
from paper_controller import machine, median_seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    sc = BUILTIN["paper-tp2.2"]
    lrn = sc.learner
    plant = R.build_plant(sc)
    basis = R.build_basis(sc, plant.n_state)
    res = R.design_for(sc.design, n_basis=basis.size)
    game = R.build_game(sc, plant, res.lambda_x)
    search = FiniteDifferenceSpec(iterations=1)  # the defaults of [learner.search]
    x0s = sample_ball(search.starts, plant.n_state, lrn.bank.radius, np.random.default_rng(0))
    horizon, dt = search.horizon, search.dt
    w = np.full(basis.size, 0.5)
    step = search.step

    measure = closed_loop_costs(plant, basis, game, x0s, horizon=horizon, dt=dt)
    t0 = time.perf_counter()
    batched_cost, batched_grad = central_difference(measure, w, step)
    compile_batch = time.perf_counter() - t0
    t_batch = median_seconds(lambda: central_difference(measure, w, step), args.repeat)

    _, loop = closed_loop_program(
        plant, basis, game, ZeroSignal(plant.n_input), ZeroSignal(plant.n_disturbance), horizon, dt
    )
    one = jax.jit(lambda wi, x0: loop(wi, x0)[2])

    def one_by_one(W: np.ndarray) -> np.ndarray:
        return np.array(
            [np.mean([float(one(jnp.asarray(r), jnp.asarray(x0))) for x0 in x0s]) for r in W]
        )

    t0 = time.perf_counter()
    serial_cost, serial_grad = central_difference(one_by_one, w, step)
    compile_serial = time.perf_counter() - t0
    t_serial = median_seconds(lambda: central_difference(one_by_one, w, step), args.repeat)
    # the two paths measure the same closed loops: agreement to rounding
    assert abs(batched_cost - serial_cost) <= 1e-9 * abs(serial_cost)
    assert np.allclose(batched_grad, serial_grad, rtol=1e-6, atol=1e-9)

    loops = (2 * basis.size + 1) * len(x0s)
    out = {
        **machine(),
        "backend": jax.default_backend(),
        "closed_loops_per_gradient": loops,
        "steps_per_closed_loop": round(horizon / dt),
        "batched_s": t_batch,
        "one_by_one_s": t_serial,
        "speedup": t_serial / t_batch,
        "first_call_batched_s": compile_batch,
        "first_call_one_by_one_s": compile_serial,
    }
    print(
        f"one gradient = {loops} closed loops of {out['steps_per_closed_loop']} steps: "
        f"batched {t_batch:.3f} s, one by one {t_serial:.3f} s, speed-up {out['speedup']:.1f}× "
        f"(first calls {compile_batch:.1f} s and {compile_serial:.1f} s, with compilation)"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
