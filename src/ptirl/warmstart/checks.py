"""Shared argument checks and the sampling of ``Ω`` for the warm start (App. B).

``Policy`` is the type of a warm-start feedback ``x ↦ u``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax

from ptirl._checks import check_int, check_positive, check_real

__all__ = ["check_matrix", "check_symmetric", "check_u_bar", "sample_ball"]


#: A warm-start feedback ``x ↦ u`` (JAX-traceable).
Policy = Callable[[jax.Array], jax.Array]


def check_matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape``; ``ValueError`` naming ``name``."""
    m = np.array(value, dtype=np.float64)
    if m.shape != shape:
        raise ValueError(f"{name} has shape {m.shape}; expected {shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} has non-finite entries; allowed: finite")
    return m


def check_symmetric(name: str, value: ArrayLike, size: int, *, definite: bool) -> np.ndarray:
    """``value`` as a symmetric ``(size, size)`` matrix, positive definite (``definite``) or
    semidefinite; symmetrised to rounding, ``ValueError`` naming ``name`` otherwise."""
    m = check_matrix(name, value, (size, size))
    scale = max(1.0, float(np.max(np.abs(m))))
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12 * scale):
        raise ValueError(f"{name} is not symmetric; allowed: {name} = {name}ᵀ")
    m = 0.5 * (m + m.T)
    lam = float(np.linalg.eigvalsh(m).min())
    if (lam <= 0.0) if definite else (lam < -1e-12 * scale):
        kind = "positive definite" if definite else "positive semidefinite"
        raise ValueError(f"{name} is not {kind} (smallest eigenvalue {lam:.3g}); allowed: {kind}")
    return m


def check_u_bar(u_bar: ArrayLike, m: int) -> np.ndarray:
    """Actuator bounds ``ū`` as a positive finite ``(m,)`` array (a scalar is broadcast)."""
    v = np.array(u_bar, dtype=np.float64)
    if v.ndim == 0:
        v = np.full(m, float(v))
    if v.shape != (m,) or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"u_bar = {v.tolist()}; allowed: a positive finite scalar or shape ({m},)")
    return v


def sample_ball(
    n_state: int, radius: float, n_samples: int, seed: int, *, boundary_fraction: float = 0.0
) -> np.ndarray:
    """Points of the ball ``Ω = {‖x‖ ≤ radius}``, shape ``(n_samples, n_state)``, float64.

    A fraction ``boundary_fraction`` of the points lies on the sphere ``‖x‖ = radius`` (where
    a mostly linear feedback is largest); the rest are uniform in the ball. Deterministic
    given ``seed`` (``numpy.random.default_rng``).
    """
    n = check_int("n_state", n_state, low=1)
    r = check_positive("radius", radius)
    count = check_int("n_samples", n_samples, low=1)
    frac = check_real(
        "boundary_fraction", boundary_fraction, low=0.0, high=1.0, low_open=False, high_open=False
    )
    rng = np.random.default_rng(check_int("seed", seed, low=0))
    d = rng.standard_normal((count, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rho = r * rng.uniform(size=(count, 1)) ** (1.0 / n)
    n_boundary = round(frac * count)
    rho[:n_boundary] = r
    return d * rho
