"""Benchmark: choosing the replay stack from a data bank, with and without the screen.

``select_informative`` runs the ``"maximize"`` recording policy twice over a bank. On a full
stack each offer used to solve one eigenproblem per stored window; the shipped policy first
checks a Rayleigh-Ritz bound and skips the offers that cannot replace anything
(``ptirl.learner.replay.cannot_improve``). This times both on the same bank of the paper's
manipulator (``paper-tp2.2``, 600 windows in ‖x‖ ≤ 2 under the scenario's initial weights,
k = 200), alternately, checks that the two stacks are equal bit for bit, and reports the
share of offers skipped. Times are medians of ``--repeat`` calls after compilation; compare
the ratio of one invocation (these machines are shared and noisy).

    python benchmarks/bench_replay.py [--repeat 5] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from dataclasses import replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ptirl import BUILTIN
from ptirl.experiments import protocol as P
from ptirl.experiments.build import build_scenario, scenario_controller
from ptirl.learner.replay import ReplayStack, best_swap, cannot_improve, record, select_informative


def _unscreened(omega: jnp.ndarray, target: jnp.ndarray, k: int, passes: int = 2):
    """``select_informative`` before the screen: the first ``k`` windows fill the stack (what
    the policy's append does), then every offer goes to :func:`best_swap`, ``passes`` times."""

    def body(st: ReplayStack, row: tuple[jnp.ndarray, jnp.ndarray]):
        return best_swap(st, row[0], row[1]), None

    @jax.jit
    def run(om: jnp.ndarray, tg: jnp.ndarray) -> ReplayStack:
        st = ReplayStack(om[:k], tg[:k], jnp.ones(k, dtype=bool))
        st = jax.lax.scan(body, st, (om[k:], tg[k:]))[0]
        for _ in range(passes - 1):
            st = jax.lax.scan(body, st, (om, tg))[0]
        return st

    return lambda: jax.block_until_ready(run(omega, target))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    sc = BUILTIN["paper-tp2.2"]
    built = build_scenario(sc)
    ctrl = replace(scenario_controller(sc, built), off_policy=sc.learner.off_policy)
    rng = np.random.default_rng(sc.seed)
    x0s = P.sample_ball(sc.learner.bank.windows, built.plant.n_state, sc.learner.bank.radius, rng)
    omega, target = P.collect_bank(built.plant, ctrl, jnp.asarray(built.weights), x0s)
    k = sc.design.stack_size

    def screened() -> ReplayStack:
        return jax.block_until_ready(select_informative(omega, target, k))  # the shipped path

    plain = _unscreened(omega, target, k)
    a, b = screened(), plain()  # compile both
    np.testing.assert_array_equal(np.asarray(a.omega), np.asarray(b.omega))
    np.testing.assert_array_equal(np.asarray(a.target), np.asarray(b.target))

    times: dict[str, list[float]] = {"screened": [], "unscreened": []}
    for _ in range(args.repeat):
        for name, fn in (("screened", screened), ("unscreened", plain)):
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)

    # the share of offers to a full stack that the screen skips, along the shipped path
    def count(st: ReplayStack, row: tuple[jnp.ndarray, jnp.ndarray]):
        full = jnp.sum(st.filled) >= st.size
        skip = full & cannot_improve(st, row[0])
        return record(st, row[0], row[1], jnp.asarray(True), "maximize"), (full, skip)

    @jax.jit
    def shares(om: jnp.ndarray, tg: jnp.ndarray):
        st = ReplayStack.empty(k, om.shape[1])
        out = []
        for _ in range(2):
            st, flags = jax.lax.scan(count, st, (om, tg))
            out.append(flags)
        return out

    flags = shares(omega, target)
    offers = sum(int(np.sum(np.asarray(f[0]))) for f in flags)
    skipped = sum(int(np.sum(np.asarray(f[1]))) for f in flags)
    s, u = (statistics.median(times[n]) for n in ("screened", "unscreened"))
    result = {
        "machine": platform.processor() or platform.machine(),
        "bank_windows": int(omega.shape[0]),
        "basis_size": int(omega.shape[1]),
        "stack_size": k,
        "offers_to_a_full_stack": offers,
        "skipped": skipped,
        "screened_s": s,
        "unscreened_s": u,
        "speedup": u / s,
        "same_stack": True,
        "all_s": times,
    }
    print(
        f"bank of {omega.shape[0]} windows, N = {omega.shape[1]}, k = {k}: unscreened {u:.3f} s, "
        f"screened {s:.3f} s ({u / s:.2f}×, medians of {args.repeat}); the screen skipped "
        f"{skipped} of {offers} offers to a full stack ({skipped / offers:.0%}); same stack"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
