"""Monomial bases: all monomials of given total degrees (quadratic, quartic, ...)."""

from __future__ import annotations

import dataclasses
import itertools
from collections import Counter
from typing import final

import numpy as np

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int
from ptirl.basis.base import Basis

__all__ = ["PolynomialBasis"]


def _label(combo: tuple[int, ...]) -> str:
    counts = Counter(combo)
    return "*".join(f"x{i + 1}" if p == 1 else f"x{i + 1}^{p}" for i, p in sorted(counts.items()))


@final
@dataclasses.dataclass(frozen=True, eq=False)
class PolynomialBasis(Basis):
    """All monomials of the given total degrees, ``φ(0) = 0`` (``eq:value_approx``).

    Order: by degree as listed in ``degrees`` (sorted increasing), then graded
    lexicographic (``itertools.combinations_with_replacement``): for ``n = 2``, degree 2
    gives ``x1^2, x1*x2, x2^2``. The number of monomials of degree ``d`` in ``n``
    variables is ``C(n + d − 1, d)``: 4 states, degrees (2, 4) → 10 + 35 = 45.

    Parameters
    ----------
    n_state : int
        State dimension ``n ≥ 1``.
    degrees : tuple of int
        Distinct total degrees, each ``≥ 1`` (degree 0 would give ``φ(0) ≠ 0``).

        Examples
        --------
        >>> basis = PolynomialBasis(2, degrees=(2,))
        >>> basis.labels
        ('x1^2', 'x1*x2', 'x2^2')
        >>> basis([3.0, -1.0]).tolist()
        [9.0, -3.0, 1.0]
    """

    n_state: int
    degrees: tuple[int, ...] = (2,)
    labels: tuple[str, ...] = dataclasses.field(init=False, repr=False)
    indices: tuple[np.ndarray, ...] = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        n = check_int("n_state", self.n_state, low=1)
        degs = tuple(check_int("degrees[i]", d, low=1) for d in self.degrees)
        if not degs or len(set(degs)) != len(degs):
            raise ValueError(
                f"degrees = {self.degrees!r}; allowed: a non-empty tuple of distinct ints >= 1"
            )
        degs = tuple(sorted(degs))
        labels: list[str] = []
        indices: list[np.ndarray] = []
        for d in degs:
            combos = list(itertools.combinations_with_replacement(range(n), d))
            labels.extend(_label(c) for c in combos)
            indices.append(np.asarray(combos, dtype=np.intp).reshape(len(combos), d))
        object.__setattr__(self, "n_state", n)
        object.__setattr__(self, "degrees", degs)
        object.__setattr__(self, "labels", tuple(labels))
        object.__setattr__(self, "indices", tuple(indices))

    def _evaluate(self, x: jax.Array) -> jax.Array:
        parts = []
        for idx in self.indices:
            # Repeated products, not x**e: the derivative of x**0 at x = 0 is NaN in JAX.
            v = x[idx[:, 0]]
            for c in range(1, idx.shape[1]):
                v = v * x[idx[:, c]]
            parts.append(v)
        return jnp.concatenate(parts)
