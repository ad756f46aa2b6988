"""Benchmark: the batched simulator of ``ptirl sweep`` against runs done one by one.

Reports, on this machine:

* one ``paper-tp2.2`` run (12 s at dt = 1e-3) through :func:`ptirl.simulate.make_simulator`:
  compilation time, wall time after compilation, steps per second (as
  ``bench_simulate.py``);
* the batched program (:class:`ptirl.experiments.batch.BatchSimulator`) for batch sizes
  1, 64 and 1024 (``--sizes``) on ``--seconds`` simulated seconds: compilation time and
  throughput in runs × simulated seconds per wall second, and its ratio to the same runs
  one by one (the single-run program, compiled once, called per run);
* a full ``ptirl sweep`` of the paper scenario with ``--sweep-runs`` runs (12 s each, data
  protocol, compilation and statistics included), and whether it finished in 10 minutes;
* an estimate of the floating-point work per step (counted from the operations, with the
  mean number of Newton iterations of the critic measured on a run) and the fraction of the
  machine's peak (a large NumPy float64 matrix product) the batched path reaches.

The runs are the paper's plant and game with random attacks and disturbances within the
paper's bounds, initial states on the paper's five radii, a fixed stabilising start and a
data bank (as ``bench_simulate.py``), so every run reaches the horizon. Times are medians
of ``--repeat`` calls; these machines are shared, so compare ratios from one invocation.

    python benchmarks/bench_sweep.py [--sizes 1 64 1024] [--seconds 1.0] [--sweep-runs 1024]
        [--workers 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

import ptirl.learner.critic as critic_module
from ptirl.experiments import runner as R
from ptirl.experiments.batch import (
    BatchSimulator,
    DataInputs,
    LocalExecutor,
    RunInputs,
    SimulatorConfig,
    _controller,
)
from ptirl.experiments.protocol import build_stack
from ptirl.experiments.scenario import BUILTIN
from ptirl.experiments.sweep import SweepSpec, _draw, run_sweep
from ptirl.signals import PaperAttack, PaperDisturbance
from ptirl.simulate import make_simulator

W_FIXED = np.array([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])


def _median_time(fn: Any, repeat: int) -> tuple[float, list[float]]:
    walls = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        walls.append(time.perf_counter() - t)
    return statistics.median(walls), walls


def setup() -> dict[str, Any]:
    sc = BUILTIN["paper-tp2.2"]
    plant = R.build_plant(sc)
    basis = R.build_basis(sc, plant.n_state)
    res = R._design(sc.design, n_basis=basis.size)
    ctrl = _controller(sc, plant, basis, res.lambda_x, R.build_critic(sc, res))
    stack = build_stack(
        plant,
        ctrl,
        jnp.asarray(W_FIXED),
        k=sc.design.stack_size,
        n_windows=600,
        radius=1.0,
        rng=np.random.default_rng(0),
    )
    data = DataInputs(
        W_FIXED,
        np.asarray(stack.omega),
        np.asarray(stack.target),
        np.zeros(stack.size),
        np.asarray(stack.filled),
    )
    return {"sc": sc, "plant": plant, "res": res, "ctrl": ctrl, "stack": stack, "data": data}


def single_run(env: dict[str, Any], repeat: int) -> dict[str, Any]:
    """One paper-tp2.2 run through make_simulator (the path of ``ptirl run``)."""
    sc, ctrl = env["sc"], env["ctrl"]
    n_steps = round(sc.simulation.horizon / sc.simulation.dt)
    x0 = jnp.asarray(sc.simulation.x0)
    state0 = ctrl.init(jnp.asarray(W_FIXED), env["stack"])
    t0 = time.perf_counter()
    run = make_simulator(
        env["plant"], ctrl, attack=PaperAttack(), disturbance=PaperDisturbance(), n_steps=n_steps
    )
    compiled = run.lower(x0, state0).compile()
    t_compile = time.perf_counter() - t0
    wall, walls = _median_time(lambda: compiled(x0, state0), repeat)
    return {
        "steps": n_steps + 1,
        "compile_s": t_compile,
        "wall_after_compile_s": wall,
        "wall_runs_s": walls,
        "steps_per_s": (n_steps + 1) / wall,
        "per_step_us": wall / (n_steps + 1) * 1e6,
    }


def _inputs(env: dict[str, Any], b: int, n_steps: int) -> RunInputs:
    sc, res = env["sc"], env["res"]
    draws = _draw(SweepSpec(scenario=sc, n_runs=b), b, None, 0)
    return RunInputs(
        x0=draws.x0,
        attack=draws.attack,
        disturbance=draws.disturbance,
        lambda_x=np.full(b, res.lambda_x),
        gain=np.full(b, res.alpha_c),
        u_bar=np.full((b, 2), 8.0),
        deadline_index=np.full(b, min(round(res.T_p / sc.simulation.dt), n_steps)),
    )


def batched(env: dict[str, Any], sizes: list[int], seconds: float, repeat: int) -> dict[str, Any]:
    sc = env["sc"]
    n_steps = round(seconds / sc.simulation.dt)
    out: dict[str, Any] = {"simulated_seconds": seconds, "sizes": {}}
    for b in sizes:
        sim = BatchSimulator(SimulatorConfig(scenario=sc, n_steps=n_steps))
        inputs = _inputs(env, b, n_steps)
        t0 = time.perf_counter()
        first = sim.run(inputs, env["data"])
        t_first = time.perf_counter() - t0
        wall, walls = _median_time(lambda s=sim, i=inputs: s.run(i, env["data"]), repeat)
        out["sizes"][str(b)] = {
            "first_call_s": t_first,
            "compile_s_estimate": max(t_first - wall, 0.0),
            "wall_s": wall,
            "wall_runs_s": walls,
            "run_seconds_per_wall_second": b * seconds / wall,
            "per_run_step_us": wall / (b * (n_steps + 1)) * 1e6,
            "failed_runs": int(np.sum(first["fail_index"] >= 0)),
        }
        print(f"  batch {b:5d}: {b * seconds / wall:8.2f} run·s/s  (first call {t_first:.1f} s)")
    # the same runs one by one: the single-run program, compiled once, called per run
    sim1 = BatchSimulator(SimulatorConfig(scenario=sc, n_steps=n_steps))
    many = _inputs(env, max(sizes), n_steps)
    n_one = min(8, max(sizes))
    sim1.run(jax.tree.map(lambda a: np.asarray(a)[:1], many), env["data"])
    t = time.perf_counter()
    for i in range(n_one):
        sim1.run(jax.tree.map(lambda a, i=i: np.asarray(a)[i : i + 1], many), env["data"])
    per_run = (time.perf_counter() - t) / n_one
    one = seconds / per_run
    out["one_by_one"] = {
        "runs_timed": n_one,
        "wall_per_run_s": per_run,
        "run_seconds_per_wall_second": one,
    }
    for row in out["sizes"].values():
        row["ratio_to_one_by_one"] = row["run_seconds_per_wall_second"] / one
    return out


def newton_iterations(env: dict[str, Any], seconds: float) -> dict[str, float]:
    """Mean Newton iterations and Armijo halvings per critic step on one run (a copy of
    ``prox_step`` with counters; the numbers it computes are the same)."""
    counts: list[tuple[int, int]] = []
    original = critic_module.prox_step
    losses = critic_module._loss_terms

    def counted(weights, omega, target, mask, step, exponents, *, max_iter=40, xtol=1e-12):  # type: ignore[no-untyped-def]
        w_mask = mask.astype(weights.dtype)
        inv_step = 1.0 / step
        eye = jnp.eye(weights.shape[0])

        def objective(w):  # type: ignore[no-untyped-def]
            val, _, _ = losses(omega @ w + target, exponents)
            return jnp.sum(w_mask * val) + 0.5 * inv_step * jnp.sum((w - weights) ** 2)

        def newton(c):  # type: ignore[no-untyped-def]
            w, it, _, nls = c
            _, g_e, c_e = losses(omega @ w + target, exponents)
            grad = omega.T @ (w_mask * g_e) + inv_step * (w - weights)
            hess = (omega * (w_mask * c_e)[:, None]).T @ omega + inv_step * eye
            d = jax.scipy.linalg.solve(hess, grad, assume_a="pos")
            f0, slope = objective(w), jnp.dot(grad, d)
            t, n = jax.lax.while_loop(
                lambda ls: (objective(w - ls[0] * d) > f0 - 1e-4 * ls[0] * slope) & (ls[1] < 50),
                lambda ls: (0.5 * ls[0], ls[1] + 1),
                (jnp.asarray(1.0), jnp.asarray(0)),
            )
            w_new = w - t * d
            done = jnp.max(jnp.abs(t * d)) <= xtol * (1.0 + jnp.max(jnp.abs(w_new)))
            return w_new, it + 1, done, nls + n

        w, it, _, nls = jax.lax.while_loop(
            lambda c: (~c[2]) & (c[1] < max_iter),
            newton,
            (weights, jnp.asarray(0), jnp.asarray(False), jnp.asarray(0)),
        )
        jax.debug.callback(lambda a, b: counts.append((int(a), int(b))), it, nls)
        return w

    critic_module.prox_step = counted
    try:
        sc, ctrl = env["sc"], env["ctrl"]
        run = make_simulator(
            env["plant"],
            ctrl,
            attack=PaperAttack(),
            disturbance=PaperDisturbance(),
            n_steps=round(seconds / sc.simulation.dt),
        )
        jax.block_until_ready(
            run(jnp.asarray(sc.simulation.x0), ctrl.init(jnp.asarray(W_FIXED), env["stack"]))
        )
    finally:
        critic_module.prox_step = original
    c = np.asarray(counts, dtype=float)
    return {"newton_per_step": float(c[:, 0].mean()), "halvings_per_step": float(c[:, 1].mean())}


def flops_per_step(
    n: int, m: int, n_basis: int, k: int, iters: float, halvings: float
) -> dict[str, float]:
    """Floating-point operations per step, counted from the main operations (a
    transcendental counts as one; estimates, not hardware counters)."""
    rows = k + 1
    basis = 3 * n_basis * n  # φ and its Jacobian (forward mode, quadratic monomials)
    policy = 2 * n_basis * n + 2 * n * m * 2 + 60  # ∇V = ∇φᵀW, gᵀ∇V, kᵀ∇V, tanh, 2×2 solves
    cost_window = 60 + 6 * n_basis  # ℓ̂, ring buffers, normalisation
    rk4 = 4 * 260  # drift with M⁻¹, C, D, G (trig), g(u + a), k d, two multi-sines
    resid = 2 * rows * n_basis + 12 * rows  # e = Ωw + c and the power terms
    newton_single = (
        resid + 2 * rows * n_basis + 2 * rows * n_basis * n_basis + n_basis**3 // 3 + 2 * n_basis**2
    )
    newton_batched = newton_single - 2 * rows * n_basis * n_basis + rows * n_basis * (n_basis + 1)
    per_iter_ls = resid
    outside = basis + policy + cost_window + rk4
    return {
        "outside_critic": outside,
        "newton_iteration_single": newton_single,
        "newton_iteration_batched": newton_batched,
        "per_step_single": outside + iters * newton_single + (iters + halvings) * per_iter_ls,
        "per_step_batched": outside + iters * newton_batched + (iters + halvings) * per_iter_ls,
    }


def peak_gflops() -> dict[str, float]:
    """Float64 matrix product rate of NumPy's BLAS (all cores, then one thread)."""
    a = np.random.default_rng(0).standard_normal((2000, 2000))
    a @ a
    t = time.perf_counter()
    for _ in range(3):
        a @ a
    all_cores = 3 * 2 * 2000**3 / (time.perf_counter() - t) / 1e9
    return {"numpy_dgemm_gflops": all_cores}


def sweep_1024(runs: int, workers: int, chunk: int) -> dict[str, Any]:
    sc = BUILTIN["paper-tp2.2"]
    spec = SweepSpec(scenario=sc, n_runs=runs, chunk_size=chunk)
    t = time.perf_counter()
    res = run_sweep(spec, executor=LocalExecutor(workers))
    wall = time.perf_counter() - t
    row = next(r for r in res.statistics if r["radius"] is None)
    return {
        "runs": runs,
        "chunk_size": chunk,
        "workers": workers,
        "wall_s": wall,
        "under_10_minutes": wall < 600,
        "timings_s": res.timings,
        "fraction_meets_deadline": row["fraction_meets_deadline"],
        "fraction_inside_at_deadline": row["fraction_inside_at_deadline"],
        "n_failed": row["n_failed"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 1024])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per batch run")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--sweep-runs", type=int, default=1024, help="0 skips the full sweep")
    ap.add_argument("--sweep-chunk", type=int, default=256)
    ap.add_argument("--workers", type=int, default=2, help="threads for the full sweep")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    report: dict[str, Any] = {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "cpu_count": os.cpu_count(),
        "load_average_start": os.getloadavg(),
        "device": str(jax.devices()[0]),
        "jax": jax.__version__,
    }
    env = setup()
    print("single paper-tp2.2 run (make_simulator):")
    report["single_run"] = single_run(env, args.repeat)
    one = report["single_run"]
    print(f"  compile {one['compile_s']:.1f} s, run {one['wall_after_compile_s']:.2f} s")
    print(f"batched, {args.seconds:g} simulated s per run:")
    report["batched"] = batched(env, args.sizes, args.seconds, args.repeat)
    single_tp = 12.0 / report["single_run"]["wall_after_compile_s"]
    for row in report["batched"]["sizes"].values():
        row["ratio_to_make_simulator_run"] = row["run_seconds_per_wall_second"] / single_tp
    it = newton_iterations(env, 3.0)
    report["critic_iterations"] = it
    fl = flops_per_step(4, 2, 10, 200, it["newton_per_step"], it["halvings_per_step"])
    report["flops_per_step_estimate"] = fl
    peak = peak_gflops()
    report["peak"] = peak
    big = report["batched"]["sizes"][str(max(args.sizes))]
    achieved = fl["per_step_batched"] / (big["per_run_step_us"] * 1e-6) / 1e9
    report["batched_gflops"] = achieved
    report["fraction_of_peak"] = achieved / peak["numpy_dgemm_gflops"]
    if args.sweep_runs:
        print(f"full sweep of {args.sweep_runs} paper-tp2.2 runs ({args.workers} threads):")
        report["sweep"] = sweep_1024(args.sweep_runs, args.workers, args.sweep_chunk)
    report["load_average_end"] = os.getloadavg()

    print()
    rows = [
        ("single run: compile [s]", report["single_run"]["compile_s"]),
        ("single run: wall after compile [s]", report["single_run"]["wall_after_compile_s"]),
        ("single run: steps per second", report["single_run"]["steps_per_s"]),
    ]
    for b, row in report["batched"]["sizes"].items():
        rows += [
            (f"batch {b}: run·s per wall s", row["run_seconds_per_wall_second"]),
            (f"batch {b}: µs per run-step", row["per_run_step_us"]),
            (f"batch {b}: ratio to one by one", row["ratio_to_one_by_one"]),
            (f"batch {b}: ratio to make_simulator run", row["ratio_to_make_simulator_run"]),
            (f"batch {b}: first call (compile) [s]", row["first_call_s"]),
        ]
    rows += [
        (
            "one by one: run·s per wall s",
            report["batched"]["one_by_one"]["run_seconds_per_wall_second"],
        ),
        ("Newton iterations per step", it["newton_per_step"]),
        ("flop per step (batched path, est.)", fl["per_step_batched"]),
        ("flop per step (single path, est.)", fl["per_step_single"]),
        ("batched GFLOP/s (est.)", achieved),
        ("peak: NumPy dgemm GFLOP/s", peak["numpy_dgemm_gflops"]),
        ("fraction of peak", report["fraction_of_peak"]),
    ]
    if "sweep" in report:
        rows += [
            (f"sweep of {args.sweep_runs}: wall [s]", report["sweep"]["wall_s"]),
            ("sweep under 10 minutes", report["sweep"]["under_10_minutes"]),
        ]
    for name, val in rows:
        print(f"{name:42s} {val:.4g}" if isinstance(val, float) else f"{name:42s} {val}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
