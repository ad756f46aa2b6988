"""Smoothed fractional powers of quadratic forms: ``(xᵀD x + ε²)^{p/2} − ε^p``.

With the predefined-time state penalty ``Q(x) = xᵀQx x + λx κ1 ‖x‖ + λx κ2 ‖x‖³`` the
optimal value grows like a fractional power of ``‖x‖`` near the origin (SPEC §3); a purely
quadratic critic cannot represent that. These terms can, while keeping ``φ(0) = 0`` and
``φ ∈ C¹`` (indeed ``C^∞``) everywhere: the smoothing ``ε > 0`` makes the gradient finite
(and zero) at the origin, and the term equals ``(xᵀD x)^{p/2}`` up to ``O(ε^p)`` away from it.
"""

from __future__ import annotations

import dataclasses
from typing import final

import numpy as np

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_positive
from ptirl.basis.base import Basis

__all__ = ["PowerBasis"]


def _as_psd(j: int, d: object, n: int | None) -> np.ndarray:
    a = np.array(d, dtype=np.float64)
    if a.ndim == 1:
        a = np.diag(a)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise ValueError(
            f"matrices[{j}] has shape {a.shape}; allowed: (n,) diagonal or (n, n) matrix"
        )
    if n is not None and a.shape[0] != n:
        raise ValueError(f"matrices[{j}] is {a.shape[0]}-dimensional; the others are {n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"matrices[{j}] has non-finite entries; allowed: finite")
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(a))))):
        raise ValueError(f"matrices[{j}] is not symmetric; allowed: symmetric PSD")
    a = 0.5 * (a + a.T)
    eig = np.linalg.eigvalsh(a)
    if eig[-1] <= 0.0 or eig[0] < -1e-12 * eig[-1]:
        raise ValueError(
            f"matrices[{j}] has eigenvalues in [{eig[0]:.3g}, {eig[-1]:.3g}]; "
            "allowed: positive semidefinite and not zero"
        )
    return a


@final
@dataclasses.dataclass(frozen=True, eq=False)
class PowerBasis(Basis):
    """Terms ``φ_{j,p}(x) = (xᵀD_j x + ε²)^{p/2} − ε^p`` for every matrix and power.

    ``φ(0) = 0`` exactly: the term is evaluated as ``ε^p · expm1(p/2 · log1p(xᵀD_j x/ε²))``.
    Its gradient ``p (xᵀD_j x + ε²)^{p/2−1} D_j x`` is finite everywhere and 0 at 0; for
    ``‖x‖ ≫ ε`` the term is ``(xᵀD_j x)^{p/2}`` (e.g. ``D = I, p = 1.5``: ``‖x‖^{3/2}``).

    Order: matrix-major (all powers of ``D_1``, then of ``D_2``, …).

    Parameters
    ----------
    matrices : sequence of (n,) or (n, n) arrays
        The PSD, nonzero ``D_j``; a 1-D entry is a diagonal.
    powers : sequence of float
        Distinct exponents ``p > 0`` (``p > 1`` for a C¹ limit as ``ε → 0``).
    eps : float
        Smoothing radius ``ε > 0`` [state units].
    prefix : str
        Labels are ``f"{prefix}{j}^{p:g}"``, ``j = 1..len(matrices)``.
    """

    matrices: tuple[np.ndarray, ...]
    powers: tuple[float, ...] = (1.5, 3.0)
    eps: float = 1e-3
    prefix: str = "pw"
    labels: tuple[str, ...] = dataclasses.field(init=False, repr=False)
    n_state: int = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        mats = list(self.matrices)
        if not mats:
            raise ValueError("matrices is empty; allowed: at least one PSD matrix")
        out: list[np.ndarray] = []
        n: int | None = None
        for j, d in enumerate(mats):
            a = _as_psd(j, d, n)
            n = a.shape[0]
            a.setflags(write=False)
            out.append(a)
        pw = tuple(float(p) for p in self.powers)
        if not pw or len(set(pw)) != len(pw) or any(not np.isfinite(p) or p <= 0 for p in pw):
            raise ValueError(
                f"powers = {self.powers!r}; allowed: a non-empty tuple of distinct finite p > 0"
            )
        eps = check_positive("eps", self.eps)
        assert n is not None
        object.__setattr__(self, "matrices", tuple(out))
        object.__setattr__(self, "powers", pw)
        object.__setattr__(self, "eps", eps)
        object.__setattr__(self, "n_state", n)
        object.__setattr__(
            self,
            "labels",
            tuple(f"{self.prefix}{j + 1}^{p:g}" for j in range(len(out)) for p in pw),
        )

    @classmethod
    def diagonal(
        cls,
        n_state: int,
        groups: tuple[tuple[int, ...], ...] | None = None,
        powers: tuple[float, ...] = (1.5, 3.0),
        eps: float = 1e-3,
        prefix: str = "pw",
    ) -> PowerBasis:
        """Norms of coordinate groups: ``D_j = diag(1 on groups[j], 0 elsewhere)``.

        ``groups = None`` gives the full norm only (``D = I``).
        """
        groups = groups if groups is not None else (tuple(range(n_state)),)
        mats = []
        for gi, grp in enumerate(groups):
            d = np.zeros(n_state)
            idx = list(grp)
            if not idx or any(not 0 <= i < n_state for i in idx):
                raise ValueError(f"groups[{gi}] = {grp!r}; allowed: indices in [0, {n_state})")
            d[idx] = 1.0
            mats.append(d)
        return cls(tuple(mats), powers=powers, eps=eps, prefix=prefix)

    def _evaluate(self, x: jax.Array) -> jax.Array:
        eps2 = self.eps * self.eps
        parts = []
        for d in self.matrices:
            q = x @ (jnp.asarray(d) @ x)
            l1p = jnp.log1p(q / eps2)
            for p in self.powers:
                parts.append(self.eps**p * jnp.expm1(0.5 * p * l1p))
        return jnp.stack(parts)
