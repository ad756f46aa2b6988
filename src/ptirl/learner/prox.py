"""The implicit (proximal) critic step, for one problem and for a batch of them.

Every critic law of :mod:`ptirl.learner.critic` advances its weights by one backward-Euler
step of its gradient flow ``Ẇ = −α ∇L(W)``, the proximal step

    W⁺ = argmin_W  L(W) + ‖W − W⁻‖² / (2 α h),

with ``L(W) = Σ_j mask_j Σ_q |ω_jᵀW + c_j|^{q+1}/(q+1)``: a strongly convex problem, solved
by damped Newton iterations with Armijo backtracking (plain Newton oscillates on
``|e|^{1.5}``). :func:`prox_step` solves one problem; :func:`batched_prox_step` solves a
batch of them (leading lane axis), lane by lane with the same Newton direction, the same
Armijo halving and the same stopping test.

Batched step. Under a plain ``vmap`` the damped-Newton ``while_loop`` runs every lane until
the slowest lane of the batch is done, and a lane in its last iteration can halve its
line-search step up to the cap of 50 (its Armijo test fails by rounding). One step of the
paper's critic takes 3.5 Newton iterations on average but up to 40, so a plain ``vmap``
over 64 runs was slower per run than 64 single runs. :func:`batchable_prox_step` is
:func:`prox_step` with :func:`batched_prox_step` as its ``vmap`` rule
(``jax.custom_batching.custom_vmap``), and :func:`batched_prox_step`

* iterates the batch while more than half of its lanes are running; the rest are gathered
  into a batch of half the size, recursively; line searches are finished the same way;
* takes the replay stack, the same in every lane of a data-bank sweep, as one matrix, so
  residuals, gradients and (packed, symmetric) Hessians are matrix products over the batch;
* evaluates half-integer powers of the loss with ``sqrt`` (a float64 ``pow`` is a scalar
  library call; :func:`loss_terms` with ``fast=True``).

The two forms stop at slightly different iterates (the Newton solve stops at a 1e-12 step
tolerance and its Armijo accept/reject decisions are discontinuous in rounding): the
weights agree to about 1e-7 (tests/test_sweep.py).

This module sees only regressors, targets and weights: no plant, no simulator.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap

import ptirl._jax  # noqa: F401  (float64)

__all__ = [
    "ARMIJO_SLOPE",
    "E_FLOOR",
    "GROUP_DIVISOR",
    "MAX_HALVINGS",
    "batchable_prox_step",
    "batched_prox_step",
    "loss_terms",
    "prox_step",
]

#: Sufficient-decrease constant of the Armijo test ``L(w − t d) ≤ L(w) − c t ∇Lᵀd``.
ARMIJO_SLOPE = 1e-4
#: Most halvings of the line-search step per Newton iteration.
MAX_HALVINGS = 50


def _pow(x: Any, p: float) -> Any:
    return x**p


#: Curvature floor: ``|e|^{γ-1}`` is infinite at ``e = 0`` for ``γ < 1``; below this ``|e|``
#: the Hessian under-estimates the curvature and the line search takes over.
E_FLOOR = 1e-12


def loss_terms(e: Any, exponents: tuple[float, ...], *, fast: bool = False) -> tuple[Any, Any, Any]:
    """Value, derivative and curvature of ``Σ_q |e|^{q+1}/(q+1)`` at each residual ``e``.

    The curvature ``Σ_q q |e|^{q-1}`` is taken at ``max(|e|, E_FLOOR)``. ``fast``: powers by
    :func:`_power` (``sqrt`` and products for half-integer powers, a few ulp from ``pow``),
    as the batched step evaluates them.
    """
    pw = _power if fast else _pow
    abs_e = jnp.abs(e)
    val = sum(pw(abs_e, q + 1.0) / (q + 1.0) for q in exponents)
    grad = sum(jnp.sign(e) * pw(abs_e, q) for q in exponents)
    safe = jnp.maximum(abs_e, E_FLOOR)
    curv = sum(q * pw(safe, q - 1.0) for q in exponents)
    return val, grad, curv


def prox_step(
    weights: jnp.ndarray,
    omega: jnp.ndarray,
    target: jnp.ndarray,
    mask: jnp.ndarray,
    step: float | jnp.ndarray,
    exponents: tuple[float, ...],
    *,
    max_iter: int = 40,
    xtol: float = 1e-12,
) -> jnp.ndarray:
    """One implicit step of ``Ẇ = −∇L`` with step ``step = α h``.

    Minimises ``Σ_j mask_j Σ_q |ω_jᵀW + c_j|^{q+1}/(q+1) + ‖W − weights‖²/(2·step)``.

    Parameters
    ----------
    weights : (N,) the current weights ``W⁻``.
    omega, target, mask : (M, N), (M,), (M,) normalised regressors, targets and which rows
        take part.
    step : ``α h`` > 0.
    exponents : residual powers: ``(γ1, γ2)`` for the two-power law, ``(1.0,)`` for the
        quadratic loss (then one Newton iteration is exact).
    """
    w_mask = mask.astype(weights.dtype)
    inv_step = 1.0 / step
    eye = jnp.eye(weights.shape[0], dtype=weights.dtype)

    def objective(w: jnp.ndarray) -> jnp.ndarray:
        val, _, _ = loss_terms(omega @ w + target, exponents)
        return jnp.sum(w_mask * val) + 0.5 * inv_step * jnp.sum((w - weights) ** 2)

    def newton(carry: tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]) -> Any:
        w, it, _ = carry
        _, g_e, c_e = loss_terms(omega @ w + target, exponents)
        grad = omega.T @ (w_mask * g_e) + inv_step * (w - weights)
        hess = (omega * (w_mask * c_e)[:, None]).T @ omega + inv_step * eye
        d = jax.scipy.linalg.solve(hess, grad, assume_a="pos")
        f0 = objective(w)
        slope = jnp.dot(grad, d)

        def shrink(ls: tuple[jnp.ndarray, jnp.ndarray]) -> tuple[jnp.ndarray, jnp.ndarray]:
            t, n = ls
            return 0.5 * t, n + 1

        def too_long(ls: tuple[jnp.ndarray, jnp.ndarray]) -> jnp.ndarray:
            t, n = ls
            return (objective(w - t * d) > f0 - ARMIJO_SLOPE * t * slope) & (n < MAX_HALVINGS)

        t, _ = jax.lax.while_loop(too_long, shrink, (jnp.asarray(1.0), jnp.asarray(0)))
        w_new = w - t * d
        done = jnp.max(jnp.abs(t * d)) <= xtol * (1.0 + jnp.max(jnp.abs(w_new)))
        return w_new, it + 1, done

    def keep_going(carry: tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]) -> jnp.ndarray:
        _, it, done = carry
        return (~done) & (it < max_iter)

    w_final, _, _ = jax.lax.while_loop(
        keep_going, newton, (weights, jnp.asarray(0), jnp.asarray(False))
    )
    return w_final


#: Lanes still searching (Armijo) are gathered once at most ``B // GROUP_DIVISOR`` are.
GROUP_DIVISOR = 8
#: The Newton iterations stop halving the batch below this size (each level is code to
#: compile; a handful of lanes costs little more than one).
_SMALLEST_GROUP = 4


def _power(x: Any, p: float) -> Any:
    """``x**p`` for ``x ≥ 0``; half-integer ``p`` through ``sqrt`` and products.

    XLA evaluates a float64 ``pow`` with a scalar library call, which is most of the cost of
    a critic step; ``sqrt`` and products vectorise. The value differs from ``pow`` by a few
    ulp at most.
    """
    twice = 2.0 * p
    if twice != round(twice) or abs(p) > 8:
        return x**p
    n = round(twice)
    whole, half = divmod(abs(n), 2)
    out = jax.lax.integer_pow(x, whole) if whole else None
    if half:
        root = jnp.sqrt(x)
        out = root if out is None else out * root
    if out is None:
        return jnp.ones_like(x)
    return 1.0 / out if n < 0 else out


class _Lanes(NamedTuple):
    """Per-lane constants of one prox problem (leading lane axis)."""

    weights: Any  # (B, N) W⁻
    omega: Any  # (B, M, N) all rows, or (B, N): the online row only (shared stack)
    target: Any  # (B, M)
    w_mask: Any  # (B, M)
    inv_step: Any  # (B,)


def _lane_algebra(
    lanes: _Lanes, shared: tuple[Any, Any] | None
) -> tuple[Callable[[Any], Any], Callable[[Any], Any], Callable[[Any], Any]]:
    """``e(w)``, ``Ωᵀv`` and ``Ωᵀ diag(c) Ω`` for every lane.

    ``shared = (Ω_s, P)``: the first ``k`` rows (the replay stack, the same in every lane)
    and the upper triangles of their outer products ``P_i = ω_i ω_iᵀ``, ``(k, N(N+1)/2)``;
    the lanes then differ only by the online row, and the three operations are matrix
    products over the whole batch (``(B, k) @ (k, N(N+1)/2)`` for the Hessians) instead
    of B small products.
    """
    if shared is None:
        om = lanes.omega
        return (
            lambda w: jnp.einsum("bmn,bn->bm", om, w),
            lambda v: jnp.einsum("bmn,bm->bn", om, v),
            lambda c: jnp.einsum("bmn,bmk->bnk", om * c[..., None], om),
        )
    stack, outer = shared
    row = lanes.omega
    n = row.shape[-1]
    upper = np.triu_indices(n)
    # entry (a, b) of a symmetric n×n matrix in the packed upper triangle
    packed = np.zeros((n, n), dtype=int)
    packed[upper] = np.arange(len(upper[0]))
    packed = np.maximum(packed, packed.T)

    def resid(w: Any) -> Any:
        return jnp.concatenate([w @ stack.T, jnp.sum(row * w, axis=-1, keepdims=True)], axis=-1)

    def transpose(v: Any) -> Any:
        return v[:, :-1] @ stack + v[:, -1:] * row

    def gram(c: Any) -> Any:
        head = (c[:, :-1] @ outer)[:, packed]  # the Gram matrix is symmetric: half the work
        return head + c[:, -1, None, None] * row[:, :, None] * row[:, None, :]

    return resid, transpose, gram


def _newton_lanes(
    state: tuple[Any, Any, Any],
    lanes: _Lanes,
    shared: tuple[Any, Any] | None,
    exponents: tuple[float, ...],
    *,
    max_iter: int,
    xtol: float,
    keep_above: int = 0,
) -> tuple[Any, Any, Any]:
    """Damped-Newton iterations of ``prox_step`` on a batch of lanes, each lane exactly as
    ``prox_step`` iterates it. Stops when at most ``keep_above`` lanes are still running.
    ``state = (w, it, done)`` with a leading lane axis."""
    weights = lanes.weights
    eye = jnp.eye(weights.shape[-1], dtype=weights.dtype)
    size = weights.shape[0]
    ls_group = max(1, size // GROUP_DIVISOR)

    def objective_of(ln: _Lanes, w: Any, val: Any) -> Any:
        return jnp.sum(ln.w_mask * val, axis=-1) + 0.5 * ln.inv_step * jnp.sum(
            (w - ln.weights) ** 2, axis=-1
        )

    def objective(ln: _Lanes, w: Any) -> Any:
        prod = _lane_algebra(ln, shared)[0]
        val, _, _ = loss_terms(prod(w) + ln.target, exponents, fast=True)
        return objective_of(ln, w, val)

    def running(s: tuple[Any, Any, Any]) -> Any:
        _, it, done = s
        return (~done) & (it < max_iter)

    def too_long(ln: _Lanes, w: Any, d: Any, f0: Any, slope: Any, t: Any, n: Any) -> Any:
        """The Armijo test of ``prox_step`` fails (and fewer than 50 halvings so far)."""
        return (objective(ln, w - t[:, None] * d) > f0 - ARMIJO_SLOPE * t * slope) & (
            n < MAX_HALVINGS
        )

    def line_search(ln: _Lanes, args: tuple[Any, ...], ls: Any, above: int) -> Any:
        """Halve ``t`` of the lanes still searching until at most ``above`` of them are."""

        def ls_body(c: tuple[Any, Any, Any]) -> tuple[Any, Any, Any]:
            t, n, act = c
            t = jnp.where(act, 0.5 * t, t)
            n = jnp.where(act, n + 1, n)
            w, d, f0, slope = args
            return t, n, act & too_long(ln, w, d, f0, slope, t, n)

        return jax.lax.while_loop(lambda c: jnp.sum(c[2]) > above, ls_body, ls)

    def body(s: tuple[Any, Any, Any]) -> tuple[Any, Any, Any]:
        w, it, done = s
        active = running(s)
        prod, transpose, gram = _lane_algebra(lanes, shared)
        val, g_e, c_e = loss_terms(prod(w) + lanes.target, exponents, fast=True)
        grad = transpose(lanes.w_mask * g_e) + lanes.inv_step[:, None] * (w - weights)
        hess = gram(lanes.w_mask * c_e) + lanes.inv_step[:, None, None] * eye
        d = jax.vmap(lambda a, b: jax.scipy.linalg.solve(a, b, assume_a="pos"))(hess, grad)
        f0 = objective_of(lanes, w, val)
        slope = jnp.sum(grad * d, axis=-1)
        t0 = jnp.ones_like(f0)
        n0 = jnp.zeros(f0.shape, dtype=it.dtype)
        # the whole batch while many lanes search; the last few (a converged lane can halve
        # 50 times: its Armijo test fails by rounding) finish gathered
        args = (w, d, f0, slope)
        act0 = active & too_long(lanes, w, d, f0, slope, t0, n0)
        gather = ls_group < size
        t, n, act = line_search(lanes, args, (t0, n0, act0), ls_group if gather else 0)
        if gather:
            (sel,) = jnp.nonzero(act, size=ls_group, fill_value=size)
            valid = sel < size
            take = jnp.minimum(sel, size - 1)
            pick = functools.partial(jax.tree.map, lambda a: a[take])
            t_s, _, _ = line_search(
                pick(lanes), pick(args), (t[take], n[take], act[take] & valid), 0
            )
            t = t.at[jnp.where(valid, sel, size)].set(t_s, mode="drop")
        step = t[:, None] * d
        w_new = w - step
        done_new = jnp.max(jnp.abs(step), axis=-1) <= xtol * (
            1.0 + jnp.max(jnp.abs(w_new), axis=-1)
        )
        return (
            jnp.where(active[:, None], w_new, w),
            jnp.where(active, it + 1, it),
            jnp.where(active, done_new, done),
        )

    return jax.lax.while_loop(lambda s: jnp.sum(running(s)) > keep_above, body, state)


def batched_prox_step(
    weights: Any,
    omega: Any,
    target: Any,
    mask: Any,
    step: Any,
    exponents: tuple[float, ...],
    *,
    stack: Any = None,
    max_iter: int = 40,
    xtol: float = 1e-12,
) -> Any:
    """:func:`prox_step` for a batch (leading axis of every argument).

    Lane ``b`` goes through the iterates ``prox_step`` computes for it (up to the rounding
    of the batched products and of :func:`_power`). The whole batch iterates while more
    than half of the lanes are running; those left are gathered into a batch of half the
    size, and so on (:func:`_halving`).

    ``stack``: the ``(k, N)`` rows shared by every lane; then ``omega`` is ``(B, N)``, the
    online row of each lane (the problem's rows are ``stack`` followed by it).
    """
    shared = None
    if stack is not None:
        upper = np.triu_indices(stack.shape[1])
        shared = (stack, stack[:, upper[0]] * stack[:, upper[1]])
    lanes = _Lanes(weights, omega, target, mask.astype(weights.dtype), 1.0 / step)
    size = weights.shape[0]
    state = (weights, jnp.zeros(size, dtype=jnp.int32), jnp.zeros(size, dtype=bool))
    return _halving(state, lanes, shared, exponents, max_iter=max_iter, xtol=xtol)[0]


def _halving(
    state: tuple[Any, Any, Any],
    lanes: _Lanes,
    shared: tuple[Any, Any] | None,
    exponents: tuple[float, ...],
    **kw: Any,
) -> tuple[Any, Any, Any]:
    """Iterate all lanes while more than half run, then finish the rest (at most half)
    gathered into a batch of half the size, recursively: every iteration keeps at least
    half of its lanes busy."""
    size = state[0].shape[0]
    half = size // 2
    if half < _SMALLEST_GROUP:
        return _newton_lanes(state, lanes, shared, exponents, **kw)
    state = _newton_lanes(state, lanes, shared, exponents, keep_above=half, **kw)
    _, it, done = state
    (sel,) = jnp.nonzero((~done) & (it < kw["max_iter"]), size=half, fill_value=size)
    valid = sel < size
    take = jnp.minimum(sel, size - 1)
    w_s, it_s, done_s = (a[take] for a in state)
    # padding lanes count as done, so they neither iterate nor hold the loops
    sub = _halving(
        (w_s, it_s, done_s | ~valid),
        jax.tree.map(lambda a: a[take], lanes),
        shared,
        exponents,
        **kw,
    )
    idx = jnp.where(valid, sel, size)  # out of range: dropped
    w_n, it_n, done_n = (a.at[idx].set(b, mode="drop") for a, b in zip(state, sub, strict=True))
    return w_n, it_n, done_n


@functools.cache
def batchable_prox_step(exponents: tuple[float, ...]) -> Callable[..., Any]:
    """``prox_step`` for one lane, :func:`batched_prox_step` as its ``vmap`` rule.

    Arguments ``(weights, stack, online, target, mask, step)``: the rows of the problem
    are ``stack`` (k, N) followed by ``online`` (N,).
    """

    @custom_vmap
    def prox(weights: Any, stack: Any, online: Any, target: Any, mask: Any, step: Any) -> Any:
        omega = jnp.concatenate([stack, online[None]])
        return prox_step(weights, omega, target, mask, step, exponents)

    @prox.def_vmap
    def _rule(axis_size: int, in_batched: Sequence[Any], *args: Any) -> tuple[Any, bool]:
        def full(a: Any, batched: Any) -> Any:
            return a if batched else jnp.broadcast_to(a, (axis_size, *jnp.shape(a)))

        weights, stack, online, target, mask, step = (
            full(a, b) for a, b in zip(args, in_batched, strict=True)
        )
        if not in_batched[1]:
            shared_stack = args[1]
            out = batched_prox_step(
                weights, online, target, mask, step, exponents, stack=shared_stack
            )
        else:
            omega = jnp.concatenate([stack, online[:, None]], axis=1)
            out = batched_prox_step(weights, omega, target, mask, step, exponents)
        return out, True

    return prox
