"""Gaussian radial basis functions shifted so that ``φ(0) = 0`` (paper §VI, SPEC §4)."""

from __future__ import annotations

import dataclasses
from typing import final

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int, check_positive
from ptirl.basis.base import Basis

__all__ = ["RBFBasis"]


@final
@dataclasses.dataclass(frozen=True, eq=False)
class RBFBasis(Basis):
    """Shifted Gaussian RBFs ``φ_j(x) = exp(−‖x−c_j‖²/(2σ_j²)) − exp(−‖c_j‖²/(2σ_j²))``.

    The paper's critic (``sec:simulation``) uses ``L = 20`` Gaussians
    ``exp(−‖x−μ_j‖²/(2σ_j²))`` but also requires ``φ(0) = 0`` (§III); the constant shift
    makes both hold and leaves ``∇φ`` unchanged. Centres and widths are not given in the
    paper: choose them (:meth:`grid_in_box`, :meth:`random_in_ball`).

    Parameters
    ----------
    centres : (L, n) array
    widths : (L,) array or scalar
        ``σ_j > 0``.
    prefix : str
        Labels are ``f"{prefix}{j}"``, ``j = 1..L``.
    """

    centres: np.ndarray
    widths: np.ndarray
    prefix: str = "rbf"
    labels: tuple[str, ...] = dataclasses.field(init=False, repr=False)
    n_state: int = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        c = np.array(self.centres, dtype=np.float64)
        if c.ndim != 2 or c.shape[0] == 0 or c.shape[1] == 0:
            raise ValueError(f"centres has shape {c.shape}; allowed: (L, n) with L, n >= 1")
        if not np.all(np.isfinite(c)):
            raise ValueError("centres has non-finite entries; allowed: finite")
        w = np.array(self.widths, dtype=np.float64)
        if w.ndim == 0:
            w = np.full(c.shape[0], float(w))
        if w.shape != (c.shape[0],):
            raise ValueError(f"widths has shape {w.shape}; allowed: scalar or ({c.shape[0]},)")
        if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
            raise ValueError(f"widths = {w.tolist()} is outside its allowed range (0, inf)")
        c.setflags(write=False)
        w.setflags(write=False)
        object.__setattr__(self, "centres", c)
        object.__setattr__(self, "widths", w)
        object.__setattr__(self, "n_state", int(c.shape[1]))
        object.__setattr__(
            self, "labels", tuple(f"{self.prefix}{j + 1}" for j in range(c.shape[0]))
        )

    def _evaluate(self, x: jax.Array) -> jax.Array:
        c = jnp.asarray(self.centres)
        inv2s2 = 1.0 / (2.0 * self.widths**2)
        log_shift = np.sum(self.centres**2, axis=1) * inv2s2  # ‖c‖²/(2σ²)
        # ‖x − c‖² = ‖c‖² − (2xᵀc − ‖x‖²): φ_j = e^{−‖c‖²/(2σ²)} expm1(t_j), which is exactly
        # 0 at x = 0 (t = 0) whatever XLA fuses. t_j ≤ ‖c‖²/(2σ²), so expm1 cannot overflow
        # where the shift is representable; for the others use the direct difference.
        t = (2.0 * (c @ x) - x @ x) * jnp.asarray(inv2s2)
        small = log_shift < 700.0
        t_safe = jnp.where(jnp.asarray(small), t, 0.0)
        shifted = jnp.asarray(np.exp(-log_shift)) * jnp.expm1(t_safe)
        direct = jnp.exp(t - jnp.asarray(log_shift)) - jnp.asarray(np.exp(-log_shift))
        return jnp.where(jnp.asarray(small), shifted, direct)

    @classmethod
    def grid_in_box(
        cls,
        *,
        lower: ArrayLike,
        upper: ArrayLike,
        points_per_axis: int | tuple[int, ...],
        width: float,
        prefix: str = "rbf",
    ) -> RBFBasis:
        """Centres on a regular grid in the box ``[lower, upper]`` (C order), one width.

        ``lower`` and ``upper`` are ``(n,)`` arrays; ``points_per_axis`` an int or one int
        per axis (``1`` puts the axis' centre coordinate at the box midpoint).
        """
        lo = np.atleast_1d(np.asarray(lower, dtype=np.float64))
        hi = np.atleast_1d(np.asarray(upper, dtype=np.float64))
        if lo.shape != hi.shape or lo.ndim != 1 or np.any(~(hi > lo)):
            raise ValueError(
                f"lower = {lo.tolist()}, upper = {hi.tolist()}; allowed: same shape (n,), "
                "lower < upper"
            )
        ppa = (points_per_axis,) * lo.size if isinstance(points_per_axis, int) else points_per_axis
        if len(ppa) != lo.size:
            raise ValueError(
                f"points_per_axis = {points_per_axis!r}; allowed: int or {lo.size} ints"
            )
        axes = []
        for i, p in enumerate(ppa):
            p = check_int(f"points_per_axis[{i}]", p, low=1)
            axes.append(np.array([(lo[i] + hi[i]) / 2]) if p == 1 else np.linspace(lo[i], hi[i], p))
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lo.size)
        return cls(centres=grid, widths=np.asarray(check_positive("width", width)), prefix=prefix)

    @classmethod
    def random_in_ball(
        cls,
        n_state: int,
        n_centres: int,
        radius: float,
        width: float,
        seed: int = 0,
        *,
        prefix: str = "rbf",
    ) -> RBFBasis:
        """``n_centres`` centres uniform in the ball ``‖c‖ ≤ radius``, one width.

        Deterministic given ``seed`` (``numpy.random.default_rng``).
        """
        n = check_int("n_state", n_state, low=1)
        L = check_int("n_centres", n_centres, low=1)
        rad = check_positive("radius", radius)
        rng = np.random.default_rng(check_int("seed", seed, low=0))
        direction = rng.standard_normal((L, n))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        rho = rad * rng.uniform(size=(L, 1)) ** (1.0 / n)
        return cls(
            centres=direction * rho,
            widths=np.asarray(check_positive("width", width)),
            prefix=prefix,
        )
