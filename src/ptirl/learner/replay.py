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
  (singular-value-maximising concurrent learning, Chowdhary & Johnson 2011).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

import ptirl._jax  # noqa: F401  (float64)

RECORDING_POLICIES = ("none", "fill", "maximize")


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

    def swap(s: ReplayStack) -> ReplayStack:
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

    if policy == "fill":
        return jax.lax.cond(accept & ~full, append, lambda s: s, stack)
    return jax.lax.cond(accept, lambda s: jax.lax.cond(full, swap, append, s), lambda s: s, stack)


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
