"""The replay stack of frozen integral tuples (``eq:memory``, ``eq:recorded_delta``).

Each stored window is kept already normalised (``eq:recorded_normalization``): the
regressor ``ω_i = Δφ_i / m_i`` and the target ``c_i = ρ_i / m_i`` with
``m_i = 1 + Δφ_iᵀΔφ_i``, so the recorded residual is ``e_i = ω_iᵀW + c_i``
(``eq:residual_weight_dependence``).

Informativity (``eq:richness``) is measured by the singular values of
``Ω̄ = [ω_1 … ω_k]``: ``σ_min(Ω̄)`` and ``cond(Ω̄)``, computed from the N×N Gram matrix
``Ω̄ Ω̄ᵀ`` (cheap for ``k ≫ N``).

Recording policies (``record``):

* ``"fill"`` -- append until the stack is full, then keep it.
* ``"maximize"`` -- append until full; afterwards a new window replaces the stored window
  whose removal-and-replacement raises ``σ_min`` the most, and only if it does
  (singular-value-maximising concurrent learning, Chowdhary & Johnson 2011). An offer that
  a Rayleigh-Ritz bound shows cannot replace anything skips the k candidate eigenproblems;
  the stack is the same either way.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

import ptirl._jax  # noqa: F401  (float64)

RECORDING_POLICIES = ("none", "fill", "maximize")
#: Relative margin of the ``"maximize"`` policy's screen (see :func:`record`): an offer is
#: skipped only when its bound is below σ_min² by more than this times ``λ_max`` of the Gram
#: matrix, far above the rounding of the eigenvalues (~1e-15 relative).
_SCREEN_MARGIN = 1e-9


class ReplayStack(NamedTuple):
    """``k`` frozen, normalised tuples; rows with ``filled == False`` are empty."""

    omega: jnp.ndarray  # (k, N)
    target: jnp.ndarray  # (k,)
    filled: jnp.ndarray  # (k,) bool

    @staticmethod
    def empty(k: int, n_basis: int) -> ReplayStack:
        """A stack of ``k`` empty rows for a basis of ``n_basis`` functions."""
        return ReplayStack(
            omega=jnp.zeros((k, n_basis)),
            target=jnp.zeros((k,)),
            filled=jnp.zeros((k,), dtype=bool),
        )

    @property
    def size(self) -> int:
        """The capacity ``k`` (filled or not)."""
        return int(self.omega.shape[0])


def normalize(dphi: jnp.ndarray, rho: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(ω, c) = (Δφ/m, ρ/m)`` with ``m = 1 + ΔφᵀΔφ`` (``eq:online_normalization``).

    The residual ``e = ωᵀW + c`` is then ``δ/m`` (``eq:normalized_errors``), and
    ``‖ω‖ = ‖Δφ‖/(1 + ‖Δφ‖²) ≤ ½`` (``eq:normalized_regressor_bound``).
    """
    m = 1.0 + jnp.dot(dphi, dphi)
    return dphi / m, rho / m


def _gram(omega: jnp.ndarray, filled: jnp.ndarray) -> jnp.ndarray:
    w = jnp.where(filled[:, None], omega, 0.0)
    return w.T @ w


def _sigma_from_eigs(eigs: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    lo = jnp.sqrt(jnp.maximum(eigs[..., 0], 0.0))
    hi = jnp.sqrt(jnp.maximum(eigs[..., -1], 0.0))
    cond = jnp.where(lo > 0, hi / jnp.where(lo > 0, lo, 1.0), jnp.inf)
    return lo, cond


def informativity(stack: ReplayStack) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(σ_min(Ω̄), cond(Ω̄))`` of the filled part of the stack (``eq:richness``).

    ``σ_min`` is 0 and ``cond`` infinite while fewer than N directions are spanned.
    """
    return _sigma_from_eigs(jnp.linalg.eigvalsh(_gram(stack.omega, stack.filled)))


def best_swap(s: ReplayStack, omega: jnp.ndarray, target: jnp.ndarray) -> ReplayStack:
    """The ``"maximize"`` policy on a full stack: replace the stored window whose
    replacement by ``omega`` raises ``σ_min`` the most, if any does."""
    gram = _gram(s.omega, s.filled)
    base = jnp.linalg.eigvalsh(gram)[0]
    outer_new = jnp.outer(omega, omega)
    candidates = gram[None] - jnp.einsum("ki,kj->kij", s.omega, s.omega) + outer_new[None]
    lam = jnp.linalg.eigvalsh(candidates)[:, 0]
    j = jnp.argmax(lam)
    better = lam[j] > base
    return jax.lax.cond(
        better,
        lambda q: ReplayStack(q.omega.at[j].set(omega), q.target.at[j].set(target), q.filled),
        lambda q: q,
        s,
    )


def _screened_swap(s: ReplayStack, omega: jnp.ndarray, target: jnp.ndarray) -> ReplayStack:
    """:func:`best_swap`, with the offers that cannot replace anything skipped cheaply.

    The k candidate eigenproblems of :func:`best_swap` are most of a data bank's selection time,
    and about half of the offers replace nothing. By Rayleigh-Ritz,
    ``λ_min(M_j) ≤ λ_min(VᵀM_jV)`` for the 2×2 compression of
    ``M_j = G − ω_jω_jᵀ + ωωᵀ`` on the two lowest eigenvectors ``V`` of the Gram matrix
    ``G``. When that bound is below ``λ_min(G) = σ_min²`` for every ``j`` (by the margin
    :data:`_SCREEN_MARGIN`), no candidate can win and :func:`best_swap` would keep the stack: the
    decision, and so the stack, is exactly :func:`best_swap`'s (tests/test_learner_window_replay).
    """
    return jax.lax.cond(
        cannot_improve(s, omega), lambda q: q, lambda q: best_swap(q, omega, target), s
    )


def ritz_bounds(s: ReplayStack, omega: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(λ_min(VᵀM_jV) for each j, eigenvalues of G)`` for :func:`_screened_swap` (for a
    one-function basis ``V = [1]`` and the "bound" is ``M_j`` itself)."""
    gram = _gram(s.omega, s.filled)
    lam_g, vec = jnp.linalg.eigh(gram)
    v = vec[:, :2]
    c = v.T @ gram @ v
    p_old, p_new = s.omega @ v, omega @ v
    a = c[0, 0] - p_old[:, 0] ** 2 + p_new[0] ** 2
    if v.shape[1] == 1:
        return a, lam_g
    d = c[1, 1] - p_old[:, 1] ** 2 + p_new[1] ** 2
    b = c[0, 1] - p_old[:, 0] * p_old[:, 1] + p_new[0] * p_new[1]
    return 0.5 * (a + d) - jnp.sqrt(0.25 * (a - d) ** 2 + b**2), lam_g


def cannot_improve(s: ReplayStack, omega: jnp.ndarray) -> jnp.ndarray:
    """True when no stored window's replacement by ``omega`` can raise ``σ_min``."""
    bound, lam_g = ritz_bounds(s, omega)
    return jnp.max(bound) < lam_g[0] - _SCREEN_MARGIN * jnp.abs(lam_g[-1])


def record(
    stack: ReplayStack, omega: jnp.ndarray, target: jnp.ndarray, accept: jnp.ndarray, policy: str
) -> ReplayStack:
    """Offer one normalised window to the stack under ``policy`` (see module docstring).

    ``accept`` (bool) gates the offer, so the call is traceable inside ``lax.scan``.
    """
    if policy not in RECORDING_POLICIES:
        raise ValueError(f"recording policy = {policy!r}; allowed: {', '.join(RECORDING_POLICIES)}")
    if policy == "none":
        return stack
    count = jnp.sum(stack.filled)
    full = count >= stack.size

    def append(s: ReplayStack) -> ReplayStack:
        j = jnp.minimum(count, s.size - 1)
        return ReplayStack(
            s.omega.at[j].set(omega), s.target.at[j].set(target), s.filled.at[j].set(True)
        )

    if policy == "fill":
        return jax.lax.cond(accept & ~full, append, lambda s: s, stack)
    return jax.lax.cond(
        accept,
        lambda s: jax.lax.cond(full, lambda q: _screened_swap(q, omega, target), append, s),
        lambda s: s,
        stack,
    )


def select_informative(
    omega: jnp.ndarray, target: jnp.ndarray, k: int, *, passes: int = 2
) -> ReplayStack:
    """Choose ``k`` windows of a data bank (rows of ``omega``/``target``) for a large ``σ_min``.

    Runs the ``"maximize"`` recording policy over the bank ``passes`` times (a second pass
    lets early windows be revisited once the stack is full).
    """
    n_bank, n_basis = omega.shape
    if n_bank < k:
        raise ValueError(
            f"data bank size = {n_bank} is below the stack size k = {k}; need >= k windows"
        )
    stack = ReplayStack.empty(k, n_basis)
    omega = jnp.asarray(omega, dtype=jnp.float64)
    target = jnp.asarray(target, dtype=jnp.float64)
    for _ in range(passes):
        stack = _maximize_pass(stack, omega, target)
    return stack


@jax.jit
def _maximize_pass(stack: ReplayStack, omega: jnp.ndarray, target: jnp.ndarray) -> ReplayStack:
    """One pass of the ``"maximize"`` policy over a bank (compiled once per shape)."""
    accept = jnp.ones((), dtype=bool)

    def body(st: ReplayStack, row: tuple[jnp.ndarray, jnp.ndarray]) -> tuple[ReplayStack, None]:
        return record(st, row[0], row[1], accept, "maximize"), None

    return jax.lax.scan(body, stack, (omega, target))[0]
