"""Step 1 of App. B: a lifting ``z = ψ(x)`` with ``ψ(0) = 0`` that contains the state."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import final

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax

from ptirl._checks import check_int
from ptirl.basis import Basis, ConcatBasis, PolynomialBasis, RBFBasis, check_vanishes_at_origin

__all__ = ["Lifting"]


@final
@dataclasses.dataclass(frozen=True, eq=False)
class Lifting:
    """A lifting ``z = ψ(x)`` with ``ψ(0) = 0`` that contains the state, ``x = C_x z`` (App. B).

    App. B assumes the lifting contains the original state and is norm-equivalent on ``Ω``,
    ``c1‖x‖ ≤ ‖ψ(x)‖ ≤ c2‖x‖``. Containing the state gives ``c1 = 1`` (``C_x`` selects
    components, so ``‖x‖ = ‖C_x z‖ ≤ ‖z‖``); ``c2`` is estimated by :func:`scale_gain`.

    Parameters
    ----------
    basis : Basis
        The components of ``ψ``. Each state coordinate ``x_i`` must be one of them (found
        numerically, so any order works; the constructors below put ``x`` first, giving
        ``C_x = [I 0]``). Raises ``ValueError`` if ``ψ(0) ≠ 0`` or if a state coordinate is
        missing.

    Attributes
    ----------
    C_x : (n, N) array
        Selection matrix with ``x = C_x ψ(x)``.
    state_index : tuple of int
        ``state_index[i]`` is the component of ``ψ`` equal to ``x_{i+1}``.
    """

    basis: Basis
    C_x: np.ndarray = dataclasses.field(init=False, repr=False)
    state_index: tuple[int, ...] = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        basis = self.basis
        if not isinstance(basis, Basis):
            raise ValueError(f"Lifting got {basis!r}; allowed: a ptirl.basis.Basis")
        try:
            check_vanishes_at_origin(basis)
        except ValueError as exc:
            raise ValueError(f"lifting violates ψ(0) = 0 (App. B): {exc}") from None
        n, N = basis.n_state, basis.size
        pts = np.random.default_rng(0).uniform(-1.5, 1.5, size=(64, n))
        vals = np.asarray(basis(pts), dtype=np.float64)
        index: list[int] = []
        missing: list[str] = []
        for i in range(n):
            err = np.max(np.abs(vals - pts[:, i : i + 1]), axis=0)
            j = int(np.argmin(err))
            if err[j] <= 1e-12:
                index.append(j)
            else:
                missing.append(f"x{i + 1}")
        if missing:
            raise ValueError(
                f"the lifting does not contain the state: no component of ψ equals "
                f"{', '.join(missing)} (App. B needs x = C_x ψ(x)); use Lifting.polynomial, "
                "Lifting.rbf or Lifting.identity, which put x first"
            )
        C = np.zeros((n, N))
        C[np.arange(n), index] = 1.0
        C.setflags(write=False)
        object.__setattr__(self, "C_x", C)
        object.__setattr__(self, "state_index", tuple(index))

    @property
    def n_state(self) -> int:
        """State dimension ``n``."""
        return self.basis.n_state

    @property
    def size(self) -> int:
        """Lifted dimension ``N``."""
        return self.basis.size

    @property
    def labels(self) -> tuple[str, ...]:
        """One name per component of ``ψ``."""
        return self.basis.labels

    def __call__(self, x: ArrayLike) -> jax.Array:
        """``ψ(x)``: shape ``(..., N)`` for ``x`` of shape ``(..., n)``; JAX-traceable."""
        return self.basis(x)

    @classmethod
    def identity(cls, n_state: int) -> Lifting:
        """``ψ(x) = x`` (``N = n``): EDMD is then plain linear system identification."""
        return cls(PolynomialBasis(n_state, degrees=(1,)))

    @classmethod
    def polynomial(cls, n_state: int, degrees: Sequence[int] = (3,)) -> Lifting:
        """``ψ(x) = [x; monomials of the given total degrees]``, each degree ``≥ 2``."""
        degs = tuple(check_int("degrees[i]", d, low=2) for d in degrees)
        if not degs:
            raise ValueError("degrees is empty; allowed: one or more integers >= 2")
        return cls(PolynomialBasis(n_state, degrees=(1, *degs)))

    @classmethod
    def rbf(
        cls, n_state: int, n_centres: int, radius: float, width: float, seed: int = 0
    ) -> Lifting:
        """``ψ(x) = [x; shifted Gaussian RBFs]`` with centres uniform in ``‖c‖ ≤ radius``.

        The RBFs are shifted by their value at 0 (:class:`ptirl.basis.RBFBasis`), so
        ``ψ(0) = 0``.
        """
        rbf = RBFBasis.random_in_ball(n_state, n_centres, radius, width, seed, prefix="psi")
        return cls(ConcatBasis(PolynomialBasis(n_state, degrees=(1,)), rbf))
