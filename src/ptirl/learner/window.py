"""Finite-window integral data: ``Δφ`` (``eq:Dphi``) and ``ρ`` (``eq:rho``) from samples.

The window of length ``T = n_window · dt`` is kept in ring buffers of the basis values and
of the running integral of the learned running cost, so each step costs O(N): the
window difference of the cumulative integral is ``ρ``. The integral uses the trapezoidal
rule on the controller's samples (second order in ``dt``).

An optional third buffer accumulates an off-policy correction ``∫ c(τ) dτ`` that is
subtracted from ``Δφ`` (see :class:`ptirl.learner.IRLController` for what ``c`` is). The
applied input is held over each sample interval while ``x`` moves, so the integrand at the
right end of ``[t_{n-1}, t_n]`` is evaluated at ``x_n`` with the *held* input ``u_{n-1}``
(``corr_right``) and at the left end with ``u_n`` (``corr_left``, kept for the next
interval); the trapezoidal rule over these two values is second order in ``dt``, like ``ρ``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

import ptirl._jax  # noqa: F401  (float64)


class WindowState(NamedTuple):
    """Ring buffers over the last ``n_window + 1`` samples."""

    phi: jnp.ndarray  # (n_window + 1, N) basis values φ(x_j)
    cost: jnp.ndarray  # (n_window + 1,) cumulative ∫ ℓ̂ up to sample j
    corr: jnp.ndarray  # (n_window + 1, N) cumulative off-policy correction
    n_pushed: jnp.ndarray  # number of samples pushed so far (int)
    last_cost_rate: jnp.ndarray  # ℓ̂ at the previous sample
    last_corr_left: jnp.ndarray  # correction integrand at the previous sample, its input


def window_init(n_basis: int, n_window: int) -> WindowState:
    """Empty window buffers for ``n_basis`` functions and a window of ``n_window`` steps."""
    z = jnp.zeros
    return WindowState(
        phi=z((n_window + 1, n_basis)),
        cost=z((n_window + 1,)),
        corr=z((n_window + 1, n_basis)),
        n_pushed=jnp.asarray(0),
        last_cost_rate=jnp.asarray(0.0),
        last_corr_left=z((n_basis,)),
    )


def window_push(
    state: WindowState,
    phi_x: jnp.ndarray,
    cost_rate: jnp.ndarray,
    corr_left: jnp.ndarray,
    corr_right: jnp.ndarray,
    dt: float,
) -> tuple[WindowState, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Push one sample; return ``(state, Δφ, ρ, valid)``.

    ``corr_right``/``corr_left``: the correction integrand at this sample with the input
    held over the interval that ends / starts here.

    ``Δφ = φ(x(t)) − φ(x(t−T)) − ∫ c`` and ``ρ = ∫_{t−T}^t ℓ̂``; ``valid`` is
    true once a whole window has been seen.
    """
    size = state.phi.shape[0]
    n = state.n_pushed
    first = n == 0
    cost_prev = state.cost[(n - 1) % size]
    corr_prev = state.corr[(n - 1) % size]
    cost_now = jnp.where(first, 0.0, cost_prev + 0.5 * dt * (state.last_cost_rate + cost_rate))
    corr_now = jnp.where(first, 0.0, corr_prev + 0.5 * dt * (state.last_corr_left + corr_right))
    pos = n % size
    new = WindowState(
        phi=state.phi.at[pos].set(phi_x),
        cost=state.cost.at[pos].set(cost_now),
        corr=state.corr.at[pos].set(corr_now),
        n_pushed=n + 1,
        last_cost_rate=jnp.asarray(cost_rate, dtype=jnp.float64),
        last_corr_left=corr_left,
    )
    old = (n + 1) % size  # the sample one window back
    dphi = phi_x - new.phi[old] - (corr_now - new.corr[old])
    rho = cost_now - new.cost[old]
    valid = n >= size - 1
    return new, dphi, rho, valid
