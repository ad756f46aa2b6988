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
  and k as numbers.

``loop − scan`` is the price of driving the step from Python (dispatch, transfers); an
empty compiled call with the controller's state in and out (a pytree of 14 arrays), and one
with the state as one flat array, show how much of it is the call itself. The
paths give the same inputs (checked). Medians of ``--repeat``; compare numbers of one
invocation (these machines are shared and noisy).

    python benchmarks/bench_external_step.py [--steps 2000] [--repeat 3] [--pin CPU] [--json FILE]

``--pin CPU`` runs the process on one CPU, as a hardware loop is run; on this 2-core machine
that halves the loops' times (docs/results.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from paper_controller import machine, median_seconds, paper_controller, report_out, step_arguments


def main() -> None:
    args = step_arguments(__doc__ or "", 2000)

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

    def flat_loop() -> np.ndarray:
        z = flat.z0
        us = np.empty((n, plant.n_input))
        for i in range(n):
            z, u = flat.step(z, ts[i], xs[i], gs[i], ks[i])
            us[i] = np.asarray(u)
        return us

    paths = {"loop": (True, False), "numbers": (False, False), "donated": (False, True)}
    per = {"scan": t_scan / n * 1e6}
    # where the loop's time goes: a compiled call that computes nothing, with the
    # controller's state (its pytree of arrays) in and out, and with one flat array instead
    for name, carry in (("dispatch_state", state0), ("dispatch_flat", flat.z0)):
        noop = jax.jit(lambda c, t, x: (c, x[:2]))

        def calls(noop=noop, carry=carry) -> None:
            for i in range(n):
                _, u = noop(carry, ts[i], xs[i])
                np.asarray(u)

        calls()  # compile
        per[name] = median_seconds(calls, args.repeat) / n * 1e6
    for name, (with_maps, donate) in paths.items():
        u = loop(with_maps, donate)  # compile
        np.testing.assert_allclose(u, u_scan, rtol=1e-9, atol=1e-12)
        per[name] = median_seconds(lambda: loop(with_maps, donate), args.repeat) / n * 1e6  # noqa: B023
    np.testing.assert_allclose(flat_loop(), u_scan, rtol=1e-9, atol=1e-12)  # and compile
    per["flat"] = median_seconds(flat_loop, args.repeat) / n * 1e6
    report = {
        **machine(),
        "steps": n,
        "basis_size": ctrl.basis.size,
        "stack_size": sc.design.stack_size,
        "scan_us_per_step": per["scan"],
        "loop_us_per_step": per["loop"],
        "loop_numbers_us_per_step": per["numbers"],
        "loop_numbers_donated_us_per_step": per["donated"],
        "loop_flat_us_per_step": per["flat"],
        "flat_over_scan": per["flat"] / per["scan"],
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
