"""Benchmark: the critic's implicit step (:func:`ptirl.learner.prox.prox_step`) on the
problems of a paper run, its cost and its distance to the exact minimiser.

The problems: ``--steps`` consecutive samples of the benchmarks' paper controller
(``paper-tp2.2``: N = 10, a stack of k = 200 plus the online row, ``α_c h ≈ 10.6``) in
closed loop under the paper's attack; at each sample the weights before the update and the
rows of the loss are recorded. The step is timed in one ``lax.scan`` over the problems.

The exact minimiser of each problem is computed independently in NumPy's extended
precision (``np.longdouble``, 80-bit on x86-64 Linux; where it is float64 the reference is
not more precise than the step): five Newton iterations from the step's answer, each with
an exact line search (bisection of the directional derivative, 64 halvings). The problem
is strongly convex with modulus ``1/(α h)``, so ``‖W − W*‖ ≤ α h ‖∇(W)‖``: the script
prints that bound for the reference (``reference_bound_max``).
Reported: the error ``max_i |W_i − W*_i|`` per problem (max, quantiles, counts above 1e-9
and 1e-12) and the microseconds per step.

    python benchmarks/bench_critic_step.py [--steps 4000] [--repeat 3] [--json FILE]
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.learner import prox_step

sys.path.insert(0, str(Path(__file__).parent))
from paper_controller import machine, median_seconds, paper_controller, report_out, step_arguments


def exact_minimiser(
    w_minus: np.ndarray,
    omega: np.ndarray,
    target: np.ndarray,
    step: float,
    exponents: tuple[float, ...],
    start: np.ndarray,
    newton: int = 5,
) -> tuple[np.ndarray, float]:
    """The minimiser of ``Σ Σ_q |ωᵀW + c|^{q+1}/(q+1) + ‖W − W⁻‖²/(2 step)`` in extended
    precision from ``start``, and the gradient's norm there."""
    ld = np.longdouble
    om, c, w0 = omega.astype(ld), target.astype(ld), w_minus.astype(ld)
    inv = ld(1) / ld(step)
    qs = [ld(q) for q in exponents]

    def grad(w: np.ndarray) -> np.ndarray:
        e = om @ w + c
        a = np.abs(e)
        return om.T @ (np.sign(e) * sum(a**q for q in qs)) + inv * (w - w0)

    w = start.astype(ld)
    for _ in range(newton):
        e = np.abs(om @ w + c)
        a = np.maximum(e, ld(1e-12))
        curv = sum(q * a ** (q - 1) for q in qs)
        hess = (om * curv[:, None]).T @ om + inv * np.eye(len(w), dtype=ld)
        g = grad(w)
        d = np.linalg.solve(hess.astype(np.float64), g.astype(np.float64)).astype(ld)
        lo, hi = ld(0), ld(2)
        for _ in range(64):  # φ'(t) = −dᵀ∇(w − t d) rises with t (convex)
            mid = (lo + hi) / 2
            if -d @ grad(w - mid * d) < 0:
                lo = mid
            else:
                hi = mid
        w = w - (lo + hi) / 2 * d
    return w, float(np.linalg.norm(grad(w).astype(np.float64)))


def main() -> None:
    args = step_arguments(__doc__ or "", 4000)

    paper = paper_controller()
    ctrl = paper.controller
    n = args.steps
    rec = paper.records(n)
    # the problems: the weights before each update and the online row of its window
    w_before = np.concatenate([np.asarray(paper.w0)[None], np.asarray(rec.weights)[: n - 1]])
    online, target, valid = (np.asarray(a)[:n] for a in (rec.omega, rec.target, rec.window_valid))
    stack = paper.stack
    rows = np.concatenate([np.asarray(stack.omega), np.zeros((1, ctrl.basis.size))])
    targets = np.concatenate(
        [np.broadcast_to(np.asarray(stack.target), (n, stack.size)), target[:, None]], axis=1
    )
    masks = np.concatenate(
        [np.broadcast_to(np.asarray(stack.filled), (n, stack.size)), valid[:, None]], axis=1
    )
    assert ctrl.critic is not None
    step, exponents = ctrl.critic.gain * ctrl.dt, ctrl.critic.exponents

    def body(carry: None, a: tuple[jax.Array, ...]) -> tuple[None, jax.Array]:
        w, row, c, m = a
        rows = jnp.concatenate([stack.omega, row[None]])  # the loss's rows: stack, then online
        return carry, prox_step(w, rows, c, m, step, exponents)

    solve = jax.jit(lambda *a: jax.lax.scan(body, None, a)[1])
    inputs = tuple(jnp.asarray(a) for a in (w_before, online, targets, masks))
    got = np.asarray(solve(*inputs))  # compile
    seconds = median_seconds(lambda: solve(*inputs).block_until_ready(), args.repeat)
    # the replayed updates are the run's own (same problems, same answers)
    np.testing.assert_allclose(got[: n - 1], np.asarray(rec.weights)[: n - 1], atol=1e-9)

    errors, grads = np.empty(n), np.empty(n)
    for i in range(n):
        rows[-1] = online[i]
        keep = masks[i]
        ref, grads[i] = exact_minimiser(
            w_before[i], rows[keep], targets[i][keep], step, exponents, got[i]
        )
        errors[i] = float(np.max(np.abs(got[i] - ref.astype(np.float64))))
    report = {
        **machine(),
        "problems": n,
        "basis_size": ctrl.basis.size,
        "stack_size": stack.size,
        "alpha_h": step,
        "us_per_step": seconds / n * 1e6,
        "error_max": float(errors.max()),
        "error_p999": float(np.quantile(errors, 0.999)),
        "error_p99": float(np.quantile(errors, 0.99)),
        "error_median": float(np.median(errors)),
        "above_1e-9": int(np.sum(errors > 1e-9)),
        "above_1e-12": int(np.sum(errors > 1e-12)),
        "reference_bound_max": float(step * grads.max()),
    }
    report_out(report, args.json)


if __name__ == "__main__":
    main()
