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

import jax
import jax.numpy as jnp
import numpy as np

import ptirl.learner.critic as critic_module
from ptirl import BUILTIN, PaperAttack, PaperDisturbance
from ptirl.experiments import build
from ptirl.experiments.batch import (
    BatchSimulator,
    ChunkTask,
    DataInputs,
    LocalExecutor,
    RunInputs,
    SimulatorConfig,
)
from ptirl.experiments.protocol import build_stack
from ptirl.experiments.sweep import SweepSpec, draw_runs, run_sweep
from ptirl.learner.prox import loss_terms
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
    plant = build.build_plant(sc)
    basis = build.build_basis(sc, plant.n_state)
    res = build.design_for(sc.design, n_basis=basis.size)
    game = build.build_game(sc, plant, res.lambda_x)
    ctrl = build.build_controller(sc, plant, basis, game, build.build_critic(sc, res))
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
    draws = draw_runs(SweepSpec(scenario=sc, n_runs=b), b, None, 0)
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


def _per_run_step_us(
    sim: BatchSimulator, inputs: RunInputs, data: DataInputs, repeat: int
) -> float:
    sim.run(inputs, data)
    wall, _ = _median_time(lambda: sim.run(inputs, data), repeat)
    b = int(np.asarray(inputs.lambda_x).shape[0])
    return wall / (b * (sim.config.n_steps + 1)) * 1e6


def ceiling(env: dict[str, Any], size: int, seconds: float, repeat: int) -> dict[str, Any]:
    """How far batching can go on this machine, measured on the same program.

    * ``no_critic``: the batched loop with the critic never switched on (``learn_from``
      beyond the horizon: plant, RK4, basis, policy, windows, statistics), at batch 1 and
      at ``size``. Their ratio is what batching would give if the critic step were free.
    * ``newton_iteration``: one damped-Newton iteration of the batched critic step (the
      residuals, gradient, packed Hessian product and solve of ``batched_prox_step``,
      without its line search and stopping logic) per lane at ``size``: times the measured
      iterations per step, the least an exact implicit step can cost with this method.
    * ``bound_per_core``: one-by-one µs per step / (no-critic batched + that floor): the
      largest speed-up over one-by-one any implementation of this critic solve reaches on
      one core; ``× workers`` with independent chunks on every core.
    """
    sc, data = env["sc"], env["data"]
    n_steps = round(seconds / sc.simulation.dt)
    frozen = sc.model_copy(
        update={"learner": sc.learner.model_copy(update={"learn_from": 10 * seconds + 1.0})}
    )
    out: dict[str, Any] = {"size": size}
    for name, scen in (("no_critic", frozen), ("with_critic", sc)):
        row = {}
        for b in (1, size):
            sim = BatchSimulator(SimulatorConfig(scenario=scen, n_steps=n_steps))
            row[str(b)] = _per_run_step_us(sim, _inputs(env, b, n_steps), data, repeat)
        row["ratio"] = row["1"] / row[str(size)]
        out[name] = row
    # one Newton iteration of the batched step, per lane (shared stack, as in a bank sweep)
    stack = jnp.asarray(data.omega)
    k, n = stack.shape
    upper = np.triu_indices(n)
    outer = stack[:, upper[0]] * stack[:, upper[1]]
    rng = np.random.default_rng(1)
    w = jnp.asarray(W_FIXED + 0.01 * rng.standard_normal((size, n)))
    online = jnp.asarray(stack[rng.integers(0, k, size)])
    target = jnp.asarray(np.tile(np.append(data.target0, 0.0), (size, 1)))
    inv = 1.0 / (env["res"].alpha_c * sc.simulation.dt)
    exps = (float(sc.design.gamma1), float(sc.design.gamma2))

    def one_iteration(w: Any) -> Any:
        e = jnp.concatenate([w @ stack.T, jnp.sum(online * w, -1, keepdims=True)], -1) + target
        val, g_e, c_e = loss_terms(e, exps, fast=True)
        grad = g_e[:, :-1] @ stack + g_e[:, -1:] * online + inv * (w - W_FIXED)
        packed = c_e[:, :-1] @ outer + c_e[:, -1:] * online[:, upper[0]] * online[:, upper[1]]
        hess = jnp.zeros((size, n, n)).at[:, upper[0], upper[1]].set(packed)
        hess = hess + jnp.swapaxes(jnp.triu(hess, 1), 1, 2) + inv * jnp.eye(n)
        d = jax.vmap(lambda a, b: jax.scipy.linalg.solve(a, b, assume_a="pos"))(hess, grad)
        return w - d + 0.0 * jnp.sum(val)

    fn = jax.jit(one_iteration)
    jax.block_until_ready(fn(w))
    wall, _ = _median_time(lambda: fn(w), max(repeat, 20))
    out["newton_iteration_us_per_lane"] = wall / size * 1e6
    return out


def machine_throughput(
    env: dict[str, Any], size: int, seconds: float, workers: int
) -> dict[str, Any]:
    """Batched throughput with ``workers`` chunks of ``size`` running at once (threads, as
    ``ptirl sweep --workers``): what the whole machine does, not one core."""
    sc = env["sc"]
    n_steps = round(seconds / sc.simulation.dt)
    cfg = SimulatorConfig(scenario=sc, n_steps=n_steps).model_dump_json()
    tasks = [ChunkTask(cfg, _inputs(env, size, n_steps), env["data"], size)] * (2 * workers)
    list(LocalExecutor(1).map(tasks[:1]))  # compile
    t = time.perf_counter()
    list(LocalExecutor(workers).map(tasks))
    wall = time.perf_counter() - t
    runs = len(tasks) * size
    return {
        "workers": workers,
        "size": size,
        "runs": runs,
        "wall_s": wall,
        "run_seconds_per_wall_second": runs * seconds / wall,
    }


def newton_iterations(env: dict[str, Any], seconds: float) -> dict[str, float]:
    """Mean Newton iterations per critic step on one run (``prox_step(...,
    iterations=True)`` with a host callback that records them; the weights are the same)."""
    counts: list[int] = []
    original = critic_module.prox_step

    def counted(*args: Any, **kw: Any) -> Any:
        w, it = original(*args, **kw, iterations=True)
        jax.debug.callback(lambda a: counts.append(int(a)), it)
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
    return {"newton_per_step": float(np.mean(counts))}


def flops_per_step(n: int, m: int, n_basis: int, k: int, iters: float) -> dict[str, float]:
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
    per_iter_ls = resid  # the line's direction Ωd and its trials (a few vector operations)
    outside = basis + policy + cost_window + rk4
    return {
        "outside_critic": outside,
        "newton_iteration_single": newton_single,
        "newton_iteration_batched": newton_batched,
        "per_step_single": outside + iters * (newton_single + per_iter_ls),
        "per_step_batched": outside + iters * (newton_batched + per_iter_ls),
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
    mid = 64 if 64 in args.sizes else max(args.sizes)
    print(f"ceiling of batching (batch {mid}):")
    cl = ceiling(env, mid, args.seconds, args.repeat)
    floor_us = cl["newton_iteration_us_per_lane"] * it["newton_per_step"]
    cl["critic_floor_us_per_lane_step"] = floor_us
    one_us = cl["with_critic"]["1"]
    cl["bound_per_core"] = one_us / (cl["no_critic"][str(mid)] + floor_us)
    cl["bound_machine"] = cl["bound_per_core"] * args.workers
    report["ceiling"] = cl
    mt = machine_throughput(env, mid, args.seconds, args.workers)
    mt["ratio_to_one_by_one"] = (
        mt["run_seconds_per_wall_second"]
        / report["batched"]["one_by_one"]["run_seconds_per_wall_second"]
    )
    report["machine_throughput"] = mt
    fl = flops_per_step(4, 2, 10, 200, it["newton_per_step"])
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
        (
            f"batch {mid} on {args.workers} threads: run·s per wall s",
            mt["run_seconds_per_wall_second"],
        ),
        (f"batch {mid} on {args.workers} threads: ratio to one by one", mt["ratio_to_one_by_one"]),
        ("no critic: µs per run-step, batch 1", cl["no_critic"]["1"]),
        (f"no critic: µs per run-step, batch {mid}", cl["no_critic"][str(mid)]),
        ("no critic: batching ratio (critic-free ceiling)", cl["no_critic"]["ratio"]),
        (f"with critic: batching ratio at {mid}", cl["with_critic"]["ratio"]),
        ("one Newton iteration: µs per lane", cl["newton_iteration_us_per_lane"]),
        ("critic floor: µs per lane-step", floor_us),
        ("bound on the ratio, one core", cl["bound_per_core"]),
        (f"bound on the ratio, {args.workers} cores", cl["bound_machine"]),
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
