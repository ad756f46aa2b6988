"""Benchmark: the controller's step driven from a Python loop, as an outside simulator or a
hardware loop drives it, against the same step inside a compiled scan.

At the paper's sizes (``paper-tp2.2``: N = 10 basis functions, a stack of k = 200), one
sample is: NumPy state in, the step (:meth:`ptirl.IRLController.compiled_step`), the
input back as NumPy (what the loop applies). Three paths over the same ``--steps`` measured
states (a closed-loop trajectory of the plant, recorded first):

* ``scan``: the step alone in one ``lax.scan`` over the recorded states (the step's own
  compute, no Python between samples);
* ``loop``: one call per sample from Python, the maps ``g(x)``, ``k(x)`` evaluated by the
  controller;
* ``loop, g and k as numbers``: the same with ``step(..., g=G, k=K)``, the maps computed by
  the caller in NumPy (as a MuJoCo or hardware loop has them);
* ``donated``: that loop with ``compiled_step(donate=True)`` (the state's buffers reused);
* ``flat``: :meth:`ptirl.IRLController.flat_step`, the state as one vector in and out, g
  and k as numbers;
* ``flat, 1 kHz``: that loop paced at one sample a millisecond, as a hardware loop runs
  (it sleeps until 0.2 ms before each sample's time and spins the rest; a sample that
  overran starts the next period from its end), only the steps timed: the mean and the
  99th percentile of a sample's step.

``loop − scan`` is the price of driving the step from Python (dispatch, transfers); an
empty compiled call with the controller's state in and out (a pytree of 14 arrays), and one
with the state as one flat array, show how much of it is the call itself. The
paths give the same inputs (checked). Medians of ``--repeat``; compare numbers of one
invocation (these machines are shared and noisy).

    python benchmarks/bench_external_step.py [--steps 2000] [--repeat 3] [--pin CPU]
        [--dispatch inline|async] [--json FILE]

``--pin CPU`` runs the process on one CPU, as a hardware loop is run (docs/results.md has
both). ``--dispatch`` is how JAX's CPU runtime runs a call: ``inline`` (the default here)
in the calling thread (``jax_cpu_enable_async_dispatch = False``, set before the first
computation); ``async`` is JAX's default, which hands every call to a worker thread and
wakes the caller when it is done.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.learner import FlatStep

sys.path.insert(0, str(Path(__file__).parent))
from paper_controller import (
    machine,
    median_seconds,
    paper_controller,
    parse_pinned,
    report_out,
    step_parser,
)


def flat_loop(flat: FlatStep, samples: tuple, period: float | None = None) -> tuple:
    """The flat loop over ``samples = (ts, xs, gs, ks)``: back to back, or at one sample per
    ``period`` [s] as a hardware loop runs (it sleeps until 0.2 ms before each sample's time
    and spins the rest; a sample that overran starts the next period from its end). Returns
    the inputs and the time of each step (input back on the host) [s]."""
    ts, xs, gs, ks = samples
    z, us, took = flat.z0, np.empty((len(ts), gs.shape[-1])), np.empty(len(ts))
    due = time.perf_counter()
    for i in range(len(ts)):
        if period is not None:
            due += period
            while time.perf_counter() < due - 2e-4:
                time.sleep(1e-4)
            while time.perf_counter() < due:
                pass
        start = time.perf_counter()
        z, u = flat.step(z, ts[i], xs[i], gs[i], ks[i])
        us[i] = np.asarray(u)
        end = time.perf_counter()
        took[i], due = end - start, max(due, end)
    return us, took


def empty_call_us(carry: object, ts: np.ndarray, xs: np.ndarray, repeat: int) -> float:
    """µs a call of a compiled function that computes nothing, ``carry`` in and out, from a
    Python loop over the samples (median of ``repeat``, after compiling)."""
    noop = jax.jit(lambda c, t, x: (c, x[:2]))

    def calls() -> None:
        for t, x in zip(ts, xs, strict=True):
            _, u = noop(carry, t, x)
            np.asarray(u)

    calls()  # compile
    return median_seconds(calls, repeat) / len(ts) * 1e6


def main() -> None:
    ap = step_parser(__doc__ or "", 2000)
    ap.add_argument("--dispatch", choices=("inline", "async"), default="inline")
    args = parse_pinned(ap)
    # read when JAX's CPU client is made, at the first computation: so before any
    jax.config.update("jax_cpu_enable_async_dispatch", args.dispatch == "async")

    paper = paper_controller()
    sc, plant, ctrl = paper.scenario, paper.plant, paper.controller
    state0 = ctrl.init(paper.w0, paper.stack)
    dt, n = sc.simulation.dt, args.steps
    # the measured states: a closed-loop run of the plant (the learner never sees f)
    records = paper.records(n)
    xs = np.asarray(records.x)[:n]
    ts = np.arange(n) * dt
    gs = np.stack([np.asarray(plant.input_map(jnp.asarray(x))) for x in xs])
    ks = np.stack([np.asarray(plant.disturbance_map(jnp.asarray(x))) for x in xs])

    def scan_body(state, tx):
        t, x = tx
        state, out = ctrl.step(state, t, x)
        return state, out.u

    scan = jax.jit(lambda s, t, x: jax.lax.scan(scan_body, s, (t, x))[1])
    u_scan = np.asarray(scan(state0, jnp.asarray(ts), jnp.asarray(xs)))  # compile
    t_scan = median_seconds(
        lambda: scan(state0, jnp.asarray(ts), jnp.asarray(xs)).block_until_ready(), args.repeat
    )

    steps = {False: ctrl.compiled_step(), True: ctrl.compiled_step(donate=True)}

    def loop(with_maps: bool, donate: bool = False) -> np.ndarray:
        step = steps[donate]
        # a donated state is consumed: start from a copy, never from the shared stack
        state = jax.tree.map(jnp.copy, state0) if donate else state0
        us = np.empty((n, plant.n_input))
        for i in range(n):
            if with_maps:
                state, out = step(state, ts[i], xs[i])
            else:
                state, out = step(state, ts[i], xs[i], gs[i], ks[i])
            us[i] = np.asarray(out.u)  # the input the loop applies, on the host
        return us

    flat = ctrl.flat_step(state0)
    samples = (ts, xs, gs, ks)

    paths = {"loop": (True, False), "numbers": (False, False), "donated": (False, True)}
    per = {"scan": t_scan / n * 1e6}
    # where the loop's time goes: a compiled call that computes nothing, with the
    # controller's state (its pytree of arrays) in and out, and with one flat array instead
    per["dispatch_state"] = empty_call_us(state0, ts, xs, args.repeat)
    per["dispatch_flat"] = empty_call_us(flat.z0, ts, xs, args.repeat)
    for name, (with_maps, donate) in paths.items():
        u = loop(with_maps, donate)  # compile
        np.testing.assert_allclose(u, u_scan, rtol=1e-9, atol=1e-12)
        per[name] = median_seconds(lambda: loop(with_maps, donate), args.repeat) / n * 1e6  # noqa: B023
    u, _ = flat_loop(flat, samples)  # and compile
    np.testing.assert_allclose(u, u_scan, rtol=1e-9, atol=1e-12)
    per["flat"] = median_seconds(lambda: flat_loop(flat, samples), args.repeat) / n * 1e6
    paced = []
    for _ in range(args.repeat):
        u, took = flat_loop(flat, samples, period=1e-3)
        np.testing.assert_allclose(u, u_scan, rtol=1e-9, atol=1e-12)
        paced.append(took * 1e6)
    per["paced"] = statistics.median(float(np.mean(p)) for p in paced)
    per["paced_p99"] = statistics.median(float(np.percentile(p, 99)) for p in paced)
    report = {
        **machine(),
        "dispatch": args.dispatch,
        "steps": n,
        "basis_size": ctrl.basis.size,
        "stack_size": sc.design.stack_size,
        "scan_us_per_step": per["scan"],
        "loop_us_per_step": per["loop"],
        "loop_numbers_us_per_step": per["numbers"],
        "loop_numbers_donated_us_per_step": per["donated"],
        "loop_flat_us_per_step": per["flat"],
        "flat_over_scan": per["flat"] / per["scan"],
        "loop_flat_1khz_us_per_step": per["paced"],
        "loop_flat_1khz_p99_us": per["paced_p99"],
        "python_overhead_us": per["loop"] - per["scan"],
        "python_overhead_numbers_us": per["numbers"] - per["scan"],
        "python_overhead_donated_us": per["donated"] - per["scan"],
        "python_overhead_flat_us": per["flat"] - per["scan"],
        "empty_call_with_state_us": per["dispatch_state"],
        "empty_call_with_flat_state_us": per["dispatch_flat"],
    }
    report_out(report, args.json)


if __name__ == "__main__":
    main()
