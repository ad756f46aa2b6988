"""Initial critic weights from the known input map: the damping-injection start.

Policy iteration needs an admissible first policy, and its first round evaluates that
policy's value from data. ``W = 0`` (no input) is admissible on the paper's manipulator,
because the hanging-down equilibrium is stable, but only just: with joint damping
``D = diag(0.12, 0.08)`` the free pendulum rings for tens of seconds, its value is very
large and badly conditioned, and the first round's fit from 0.05 s windows depends on the
seed (docs/results.md, "The warm start's first policy").

:func:`damping_weights` gives the weights of ``V0(x) = c‖Πx‖²``, with ``Π`` the orthogonal
projector onto the range of ``g(0)``. Its saddle policy is

    ``u = −ū tanh(½R⁻¹Ū⁻¹ g(x)ᵀ∇V0) = −ū tanh(c R⁻¹Ū⁻¹ g(x)ᵀΠx)``.

On a mechanical plant with ``g = [0; M(q)⁻¹]``, ``Π`` keeps the joint velocities and the
policy is damping injection through the known input map, ``u ≈ −c R⁻¹ M(q)⁻¹ q̇`` near the
origin: the energy argument makes it stabilising there, whatever the drift. Only ``g`` is
used, so the learner's boundary holds (no ``f``). Far from the origin the componentwise
``tanh`` of a non-diagonal ``M⁻¹q̇`` is not provably passive; on the paper's plant the
policy it starts is measured admissible (docs/results.md). On plants whose input does not
drive velocities this is not a stabilising start: give ``learner.initial_weights`` as a list.
"""

from __future__ import annotations

import warnings
from typing import Any

import jax
import numpy as np

#: Relative residual of the least-squares fit above which :func:`damping_weights` warns that
#: the basis represents ``‖Πx‖²`` only approximately (e.g. Gaussian RBFs).
FIT_WARN = 1e-6


def damping_weights(
    basis: Any,
    input_map_at_origin: Any,
    *,
    radius: float,
    scale: float = 1.0,
    n_samples: int | None = None,
) -> np.ndarray:
    """Weights ``W`` with ``φ(x)ᵀW ≈ scale·‖Πx‖²`` in the ball of ``radius``.

    ``Π = B B⁺`` projects onto the range of ``B = g(0)`` (``input_map_at_origin``, shape
    ``(n_state, n_input)``). The weights are the least-squares fit on ``n_samples`` points
    (default ``max(200, 20 N)``) uniform in the ball, drawn from a fixed generator, so the
    result does not depend on any run's seed. It is exact when the basis spans the
    quadratic form (the quadratic monomials do); otherwise a ``RuntimeWarning`` gives the
    fit's relative residual.
    """
    B = np.asarray(input_map_at_origin, dtype=np.float64)
    if B.ndim != 2 or B.shape[0] != basis.n_state:
        raise ValueError(
            f"input_map_at_origin has shape {B.shape}; expected ({basis.n_state}, n_input)"
        )
    if not np.all(np.isfinite(B)) or np.linalg.matrix_rank(B) == 0:
        raise ValueError("input_map_at_origin must be finite and nonzero")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be positive and finite; got {radius!r}")
    proj = B @ np.linalg.pinv(B)
    n = n_samples if n_samples is not None else max(200, 20 * basis.size)
    rng = np.random.default_rng(0)
    z = rng.standard_normal((n, basis.n_state))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    X = z * radius * rng.uniform(size=(n, 1)) ** (1.0 / basis.n_state)
    target = scale * np.sum((X @ proj) ** 2, axis=1)
    Phi = np.asarray(jax.vmap(basis)(X), dtype=np.float64)
    w, *_ = np.linalg.lstsq(Phi, target, rcond=None)
    residual = np.linalg.norm(Phi @ w - target) / np.linalg.norm(target)
    if residual > FIT_WARN:
        warnings.warn(
            f"the basis represents the damping start scale·‖Πx‖² only approximately "
            f"(relative residual {residual:.2g} of the least-squares fit in ‖x‖ <= {radius:g})",
            RuntimeWarning,
            stacklevel=2,
        )
    # an exact fit's rounding noise (1e-16) removed: the monomials of ‖Πx‖² get exactly
    # ``scale``, the others exactly 0
    return np.asarray(np.round(w, 12) + 0.0)  # (+ 0.0: no negative zeros in the JSON)
