"""A drift model fitted from measured trajectories, in the integral form (no ``f`` needed).

Over a window ``[t_j, t_{j+w}]`` of a measured trajectory the plant ``ẋ = f(x) + g(x)u``
(no attack, no disturbance: the experiments before ``t = 0``) gives::

    x(t_{j+w}) − x(t_j) − ∫ g(x) u dt = ∫ f(x) dt ≈ Θᵀ ∫ ψ(x) dt

for a feature map ``ψ`` (any :class:`ptirl.basis.Basis`). The integrals are trapezoid sums
over the samples (``u`` is held over each sample, so ``∫ g u`` is ``½(g(x_k) + g(x_{k+1}))
u_k dt`` per sample). ``Θ`` is the ridge-regularised least-squares solution over every
window, with the feature columns scaled to unit RMS (so the ridge acts alike on all of them).
Only measured states, the held inputs and the known ``g`` enter: this is the integral form
of the data windows the critic uses (``eq:integral_HJI``), applied to the dynamics.

:func:`fit_drift` returns a :class:`DriftFit`; :func:`window_residual` measures its error on
windows it was not fitted on. :class:`ptirl.plants.learned.LearnedPlant` turns it into a
plant for model-based policy optimisation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int, check_positive
from ptirl.basis import Basis

__all__ = ["DriftFit", "fit_drift", "integral_windows", "window_residual"]

Trajectories = Sequence[tuple[Any, Any]]  # ((T, K+1, n) states, (T, K, m) held inputs)


@dataclass(frozen=True, eq=False)
class DriftFit:
    """``f̂(x) = Θᵀψ(x̄)``, ``x̄ = x·min(1, radius/‖x‖)``: the fit is trusted on the ball of
    the data (``radius``) and held at its boundary outside, so that a rollout of the model
    cannot blow up in finite time where there were no data.

    ``residual``: the relative RMS residual ``‖Y − AΘ‖/‖Y‖`` of the fitted windows;
    ``n_windows``: how many windows were fitted.
    """

    features: Basis
    theta: np.ndarray  # (F, n)
    radius: float
    residual: float
    n_windows: int

    def drift(self, x: jax.Array) -> jax.Array:
        """``f̂(x)`` at one state (JAX-traceable)."""
        norm = jnp.sqrt(jnp.sum(x * x) + 1e-300)
        inside = x * jnp.minimum(1.0, self.radius / norm)
        return self.features(inside) @ jnp.asarray(self.theta)


def integral_windows(
    features: Basis,
    input_map: Callable[[jax.Array], jax.Array],
    trajectories: Trajectories,
    *,
    dt: float,
    window: int = 5,
    radius: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """``(A, Y)``: ``A[j] = ∫ψ(x) dt`` and ``Y[j] = Δx − ∫ g u dt`` of every window of
    ``window`` samples that stays in ``‖x‖ ≤ radius`` (see the module docstring)."""
    h = check_positive("dt", dt)
    w = check_int("window", window, low=1)
    feats = jax.jit(jax.vmap(features))
    gmap = jax.jit(jax.vmap(input_map))
    rows_a, rows_y = [], []
    for X_, U_ in trajectories:
        X, U = np.asarray(X_, dtype=np.float64), np.asarray(U_, dtype=np.float64)
        if X.ndim != 3 or U.ndim != 3 or X.shape[:2] != (U.shape[0], U.shape[1] + 1):
            raise ValueError(
                f"trajectories: states {X.shape} and inputs {U.shape}; expected (T, K+1, n) "
                "and (T, K, m)"
            )
        T, K1, n = X.shape
        flat = jnp.asarray(X.reshape(-1, n))
        psi = np.asarray(feats(flat)).reshape(T, K1, -1)
        G = np.asarray(gmap(flat)).reshape(T, K1, n, -1)
        if G.shape[3] != U.shape[2]:
            raise ValueError(
                f"trajectories: inputs of width {U.shape[2]} for an input map g with "
                f"{G.shape[3]} columns"
            )
        gu = 0.5 * (
            np.einsum("tkij,tkj->tki", G[:, :-1], U) + np.einsum("tkij,tkj->tki", G[:, 1:], U)
        )
        psi_int = 0.5 * (psi[:, :-1] + psi[:, 1:]) * h
        norms = np.linalg.norm(X, axis=2)
        for j in range(0, K1 - w, w):
            ok = np.all(norms[:, j : j + w + 1] <= radius, axis=1) & np.all(
                np.isfinite(norms[:, j : j + w + 1]), axis=1
            )
            rows_a.append(psi_int[ok, j : j + w].sum(axis=1))
            rows_y.append((X[ok, j + w] - X[ok, j]) - gu[ok, j : j + w].sum(axis=1) * h)
    if not rows_a:
        raise ValueError(f"no trajectory is longer than window = {w} samples")
    return np.concatenate(rows_a), np.concatenate(rows_y)


def fit_drift(
    features: Basis,
    input_map: Callable[[jax.Array], jax.Array],
    trajectories: Trajectories,
    *,
    dt: float,
    window: int = 5,
    radius: float,
    ridge: float = 1e-8,
) -> DriftFit:
    """Fit ``f̂ = Θᵀψ`` to the windows of measured ``trajectories`` inside ``‖x‖ ≤ radius``
    (module docstring). ``ridge`` is relative: ``λ = ridge · (number of windows)`` on the
    scaled columns. Raises ``ValueError`` with fewer windows than features."""
    R = check_positive("radius", radius)
    lam = float(ridge)
    if not (math.isfinite(lam) and lam >= 0.0):
        raise ValueError(f"ridge = {ridge!r}; allowed: finite and >= 0")
    A, Y = integral_windows(features, input_map, trajectories, dt=dt, window=window, radius=R)
    n_win, n_feat = A.shape
    if n_win < n_feat:
        raise ValueError(
            f"{n_win} data windows inside ‖x‖ <= {R:g} for {n_feat} drift features; measure "
            "more or longer trajectories, or use fewer features"
        )
    scale = np.sqrt(np.mean(A * A, axis=0))
    scale = np.where(scale > 0.0, scale, 1.0)
    An = A / scale
    theta = np.linalg.solve(An.T @ An + lam * n_win * np.eye(n_feat), An.T @ Y) / scale[:, None]
    resid = _relative(Y - A @ theta, Y)
    theta.setflags(write=False)
    return DriftFit(features, theta, R, resid, n_win)


def window_residual(
    fit: DriftFit,
    input_map: Callable[[jax.Array], jax.Array],
    trajectories: Trajectories,
    *,
    dt: float,
    window: int = 5,
) -> float:
    """``‖Y − AΘ‖/‖Y‖`` of ``fit`` on the windows of other ``trajectories`` (held-out
    measured data) inside its radius; NaN when none is."""
    A, Y = integral_windows(
        fit.features, input_map, trajectories, dt=dt, window=window, radius=fit.radius
    )
    if len(Y) == 0:
        return math.nan
    return _relative(Y - A @ fit.theta, Y)


def _relative(err: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(err)) / max(float(np.linalg.norm(ref)), 1e-300)
