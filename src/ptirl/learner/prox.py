"""The implicit (proximal) critic step, for one problem and for a batch of them.

Every critic law of :mod:`ptirl.learner.critic` advances its weights by one backward-Euler
step of its gradient flow ``Ẇ = −α ∇L(W)``, the proximal step

    W⁺ = argmin_W  L(W) + ‖W − W⁻‖² / (2 α h),

with ``L(W) = Σ_j mask_j Σ_q |ω_jᵀW + c_j|^{q+1}/(q+1)``: a strongly convex problem, solved
by damped Newton iterations. :func:`prox_step` solves one problem and
:func:`batched_prox_step` a batch of them (leading lane axis); both run the same code
(:func:`_newton_lanes`; one problem is a batch of one, whose Hessian is formed directly
instead of from packed products), so a lane of a batch goes through the iterates its
problem goes through alone, up to the rounding of the batched products.

The line search. Along the Newton direction ``d`` the objective ``φ(t) = L(W − t d) +
‖W − t d − W⁻‖²/(2αh)`` is convex, so its descent rate ``s(t) = −φ'(t)`` falls with ``t``.
The residuals are linear in ``t`` (``e(t) = e − t Ωd``), so ``s(t)`` costs a few vector
operations and no product with ``Ω``. The Newton step ``t = 1`` is taken when ``s(1) ≥ 0``
(``φ`` still falls there); otherwise the line's minimum lies in ``(0, 1)`` and is found by
regula falsi with the Illinois rule on ``s``, keeping only points with ``s ≥ 0`` (so
``φ(t) ≤ φ(0)``: the step never increases the objective), until ``s`` is below
``SLOPE_SHARE`` of its starting value. A test on ``φ`` itself (Armijo's) cannot tell
decreases below the rounding of ``φ`` (about ``1e-16 |φ|``), which stopped iterations up to
``1e-7`` from the minimiser, and plain Newton oscillates on ``|e|^{1.5}`` where a residual
of the minimiser is 0 (``e ↦ −e``); the slope test has neither defect.
docs/results.md ("The critic's implicit step") measures both against a minimiser computed
in extended precision.

The iterations stop when a step is below ``xtol (1 + ‖W‖∞)`` (``xtol = 1e-12``) or after
``max_iter`` (40) iterations. A line search that finds no point with ``s ≥ 0`` in
``MAX_TRIALS`` trials (``s`` is then rounding noise: the iterate is at the minimiser to
rounding) takes no step, and the iterations stop there.

Batched step. Under a plain ``vmap`` the ``while_loop`` runs every lane until the slowest
lane of the batch is done. :func:`batchable_prox_step` is :func:`prox_step` with
:func:`batched_prox_step` as its ``vmap`` rule (``jax.custom_batching.custom_vmap``), and
:func:`batched_prox_step`

* iterates the batch while more than half of its lanes are running; the rest are gathered
  into a batch of half the size, recursively; line searches are finished the same way;
* takes the replay stack, the same in every lane of a data-bank sweep, as one matrix with
  the upper triangles of its rows' outer products, so residuals, gradients and (packed,
  symmetric) Hessians are matrix products over the batch. One problem is solved the same
  way, its rows but the last the "stack", except that its Hessian is ``Ωᵀ diag(c) Ω``
  without the packed products (building them cost more than they saved for one lane);
* evaluates half-integer powers of the loss with ``sqrt`` (a float64 ``pow`` is a scalar
  library call; :func:`loss_terms` with ``fast=True``).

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
    "E_FLOOR",
    "GROUP_DIVISOR",
    "MAX_TRIALS",
    "SLOPE_SHARE",
    "batchable_prox_step",
    "batched_prox_step",
    "loss_terms",
    "prox_step",
]

#: Most trial steps of the line search per Newton iteration.
MAX_TRIALS = 50
#: The line search stops once the descent rate along the Newton direction is below this
#: share of its value at the start (a point near the line's minimum).
SLOPE_SHARE = 0.1


def _pow(x: Any, p: float) -> Any:
    return x**p


#: Curvature floor: ``|e|^{γ-1}`` is infinite at ``e = 0`` for ``γ < 1``; below this ``|e|``
#: the Hessian under-estimates the curvature and the line search takes over.
E_FLOOR = 1e-12


def loss_terms(e: Any, exponents: tuple[float, ...], *, fast: bool = False) -> tuple[Any, Any, Any]:
    """Value, derivative and curvature of ``Σ_q |e|^{q+1}/(q+1)`` at each residual ``e``.

    The curvature ``Σ_q q |e|^{q-1}`` is taken at ``max(|e|, E_FLOOR)``. ``fast``: powers by
    :func:`_power` (``sqrt`` and products for half-integer powers, a few ulp from ``pow``),
    as the Newton iterations evaluate them.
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
    stack: jnp.ndarray | None = None,
    max_iter: int = 40,
    xtol: float = 1e-12,
    iterations: bool = False,
) -> Any:
    """One implicit step of ``Ẇ = −∇L`` with step ``step = α h``.

    Minimises ``Σ_j mask_j Σ_q |ω_jᵀW + c_j|^{q+1}/(q+1) + ‖W − weights‖²/(2·step)``.

    Parameters
    ----------
    weights : (N,) the current weights ``W⁻``.
    omega, target, mask : (M, N), (M,), (M,) normalised regressors, targets and which rows
        take part; with ``stack`` given, ``omega`` is the last row alone, (N,).
    step : ``α h`` > 0.
    exponents : residual powers: ``(γ1, γ2)`` for the two-power law, ``(1.0,)`` for the
        quadratic loss (then one Newton iteration is exact).
    stack : optional (M − 1, N) rows that come before ``omega`` (a replay stack); the same
        problem, passed without concatenating it.
    iterations : also return the number of Newton iterations taken: ``(W⁺, iterations)``.
    """
    omega = jnp.asarray(omega, dtype=jnp.float64)
    if stack is None:
        stack, omega = omega[:-1], omega[-1]
    w, it = batched_prox_step(
        jnp.asarray(weights, dtype=jnp.float64)[None],
        omega[None],
        jnp.asarray(target)[None],
        jnp.asarray(mask)[None],
        jnp.asarray(step, dtype=jnp.float64)[None],
        exponents,
        stack=jnp.asarray(stack, dtype=jnp.float64),
        max_iter=max_iter,
        xtol=xtol,
        iterations=True,
    )
    return (w[0], it[0]) if iterations else w[0]


#: Lanes still in their line search are gathered once at most ``B // GROUP_DIVISOR`` are.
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
    lanes: _Lanes, shared: tuple[Any, Any | None] | None
) -> tuple[Callable[[Any], Any], Callable[[Any], Any], Callable[[Any], Any]]:
    """``e(w)``, ``Ωᵀv`` and ``Ωᵀ diag(c) Ω`` for every lane.

    ``shared = (Ω_s, P)``: the first ``k`` rows (the replay stack, the same in every lane)
    and the upper triangles of their outer products ``P_i = ω_i ω_iᵀ``, ``(k, N(N+1)/2)``;
    the lanes then differ only by the online row, and the three operations are matrix
    products over the whole batch (``(B, k) @ (k, N(N+1)/2)`` for the Hessians) instead
    of B small products. ``P = None`` (one lane): the stack's part of the Hessian is
    ``Ω_sᵀ diag(c) Ω_s``, the online row's term added as with ``P``.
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
        if outer is None:  # one lane: the stack's Gram matrix directly
            head = jnp.einsum("kn,bk,km->bnm", stack, c[:, :-1], stack)
        else:  # the Gram matrix is symmetric: half the work
            head = (c[:, :-1] @ outer)[:, packed]
        return head + c[:, -1, None, None] * row[:, :, None] * row[:, None, :]

    return resid, transpose, gram


def _newton_lanes(
    state: tuple[Any, Any, Any],
    lanes: _Lanes,
    shared: tuple[Any, Any | None] | None,
    exponents: tuple[float, ...],
    *,
    max_iter: int,
    xtol: float,
    keep_above: int = 0,
) -> tuple[Any, Any, Any]:
    """Damped-Newton iterations (the module docstring) on a batch of lanes, each lane as
    it iterates alone. Stops when at most ``keep_above`` lanes are still running.
    ``state = (w, it, done)`` with a leading lane axis."""
    weights = lanes.weights
    eye = jnp.eye(weights.shape[-1], dtype=weights.dtype)
    size = weights.shape[0]
    ls_group = max(1, size // GROUP_DIVISOR)

    def running(s: tuple[Any, Any, Any]) -> Any:
        _, it, done = s
        return (~done) & (it < max_iter)

    def rate(ln: _Lanes, line: tuple[Any, ...], t: Any) -> Any:
        """The descent rate ``s(t) = dᵀ∇(L + prox term)(w − t d)`` along the line."""
        w, d, e, od = line
        _, g_e, _ = loss_terms(e - t[:, None] * od, exponents, fast=True)
        w_t = w - t[:, None] * d
        return jnp.sum(ln.w_mask * g_e * od, axis=-1) + ln.inv_step * jnp.sum(
            d * (w_t - ln.weights), axis=-1
        )

    def line_search(ln: _Lanes, line: tuple[Any, ...], ls: Any, above: int) -> Any:
        """Regula falsi (Illinois) on ``s`` in ``[lo, hi]`` (``s(lo) ≥ 0 > s(hi)``) for the
        lanes still searching, until at most ``above`` of them are."""

        def ls_body(c: tuple[Any, ...]) -> tuple[Any, ...]:
            lo, hi, s_lo, s_hi, side, n, act, s0 = c
            t = lo + (hi - lo) * s_lo / (s_lo - s_hi)
            # away from lo only (a point near hi is how a slight overshoot of the Newton
            # step is found; Illinois moves a stalled end)
            t = jnp.clip(t, lo + 1e-3 * (hi - lo), hi)
            s_t = rate(ln, line, t)
            left = s_t >= 0.0
            # Illinois: a side kept twice in a row has its rate halved
            new_lo = jnp.where(left, t, lo)
            new_hi = jnp.where(left, hi, t)
            new_s_lo = jnp.where(left, s_t, jnp.where(side < 0, 0.5 * s_lo, s_lo))
            new_s_hi = jnp.where(left, jnp.where(side > 0, 0.5 * s_hi, s_hi), s_t)
            new_side = jnp.where(left, 1, -1)
            n = n + 1
            still = (
                ~(left & (s_t <= SLOPE_SHARE * s0))
                & (n < MAX_TRIALS)
                & (new_hi - new_lo > 1e-15 * new_hi)
            )

            def pick(a: Any, b: Any) -> Any:
                return jnp.where(act, a, b)

            return (
                pick(new_lo, lo),
                pick(new_hi, hi),
                pick(new_s_lo, s_lo),
                pick(new_s_hi, s_hi),
                pick(new_side, side),
                pick(n, c[5]),
                act & still,
                s0,
            )

        return jax.lax.while_loop(lambda c: jnp.sum(c[6]) > above, ls_body, ls)

    def body(s: tuple[Any, Any, Any]) -> tuple[Any, Any, Any]:
        w, it, done = s
        active = running(s)
        prod, transpose, gram = _lane_algebra(lanes, shared)
        e = prod(w) + lanes.target
        _, g_e, c_e = loss_terms(e, exponents, fast=True)
        grad = transpose(lanes.w_mask * g_e) + lanes.inv_step[:, None] * (w - weights)
        hess = gram(lanes.w_mask * c_e) + lanes.inv_step[:, None, None] * eye
        d = jax.vmap(lambda a, b: jax.scipy.linalg.solve(a, b, assume_a="pos"))(hess, grad)
        line = (w, d, e, prod(d))
        slope = jnp.sum(grad * d, axis=-1)  # s(0) > 0
        one = jnp.ones_like(slope)
        s_one = rate(lanes, line, one)
        # the Newton step when φ still falls at t = 1, else search [0, 1]
        act0 = active & (s_one < 0.0)
        ls0 = (
            jnp.zeros_like(slope),
            one,
            slope,
            s_one,
            jnp.zeros(slope.shape, dtype=it.dtype),
            jnp.zeros(slope.shape, dtype=it.dtype),
            act0,
            slope,
        )
        gather = ls_group < size
        ls = line_search(lanes, line, ls0, ls_group if gather else 0)
        if gather:
            (sel,) = jnp.nonzero(ls[6], size=ls_group, fill_value=size)
            valid = sel < size
            take = jnp.minimum(sel, size - 1)
            pick = functools.partial(jax.tree.map, lambda a: a[take])
            sub = pick(ls)
            sub = (*sub[:6], sub[6] & valid, sub[7])
            sub = line_search(pick(lanes), pick(line), sub, 0)
            idx = jnp.where(valid, sel, size)
            ls = tuple(a.at[idx].set(b, mode="drop") for a, b in zip(ls, sub, strict=True))
        t = jnp.where(act0, ls[0], one)  # a searched lane takes its point with s ≥ 0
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
    iterations: bool = False,
) -> Any:
    """:func:`prox_step` for a batch (leading axis of every argument).

    Lane ``b`` goes through the iterates ``prox_step`` computes for it (up to the rounding
    of the batched products). The whole batch iterates while more
    than half of the lanes are running; those left are gathered into a batch of half the
    size, and so on (:func:`_halving`).

    ``stack``: the ``(k, N)`` rows shared by every lane; then ``omega`` is ``(B, N)``, the
    online row of each lane (the problem's rows are ``stack`` followed by it).
    ``iterations``: also return each lane's number of Newton iterations, ``(W⁺, (B,))``.
    """
    shared = None
    if stack is not None:
        # a batch: the rows' packed outer products once, then one product over the batch per
        # Hessian; one problem (the controller's step): Ωᵀ diag(c) Ω directly, which costs
        # less than building the packed products at every call (docs/results.md)
        outer = None
        if weights.shape[0] > 1:
            upper = np.triu_indices(stack.shape[1])
            outer = stack[:, upper[0]] * stack[:, upper[1]]
        shared = (stack, outer)
    lanes = _Lanes(weights, omega, target, mask.astype(weights.dtype), 1.0 / step)
    size = weights.shape[0]
    state = (weights, jnp.zeros(size, dtype=jnp.int32), jnp.zeros(size, dtype=bool))
    w, it, _ = _halving(state, lanes, shared, exponents, max_iter=max_iter, xtol=xtol)
    return (w, it) if iterations else w


def _halving(
    state: tuple[Any, Any, Any],
    lanes: _Lanes,
    shared: tuple[Any, Any | None] | None,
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
        return prox_step(weights, online, target, mask, step, exponents, stack=stack)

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
