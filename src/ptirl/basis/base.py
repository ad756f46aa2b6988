"""The critic basis ``φ`` of ``eq:value_approx``: abstract base, concatenation, checks."""

from __future__ import annotations

import abc
import dataclasses
import functools
from typing import Any, final

import numpy as np

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

__all__ = ["Basis", "ConcatBasis", "check_vanishes_at_origin"]


class Basis(abc.ABC):
    """A critic basis ``φ: Rⁿ → R^N`` with ``φ(0) = 0`` (``eq:value_approx``).

    Concrete bases are final, frozen dataclasses with NumPy fields (``eq=False``, so they
    hash by identity and can be closed over by, or passed statically to, ``jax.jit``).
    They set two attributes:

    ``labels`` : tuple[str, ...]
        One readable name per basis function, in output order.
    ``n_state`` : int
        Dimension ``n`` of the argument.

    and implement :meth:`_evaluate` for a single point. :meth:`__call__` and
    :meth:`jacobian` then accept any leading batch axes. The Jacobian ``∇φ`` is obtained
    by forward-mode autodiff (``jax.jacfwd``), never written by hand.
    """

    labels: tuple[str, ...]
    n_state: int

    @abc.abstractmethod
    def _evaluate(self, x: jax.Array) -> jax.Array:
        """``φ(x)`` for one point ``x`` of shape ``(n,)``; returns shape ``(N,)``."""

    @property
    def size(self) -> int:
        """Number ``N`` of basis functions."""
        return len(self.labels)

    def _check(self, x: Any) -> jax.Array:
        x = jnp.asarray(x, dtype=jnp.float64)
        if x.ndim < 1 or x.shape[-1] != self.n_state:
            raise ValueError(
                f"{type(self).__name__} got x of shape {x.shape}; expected (..., {self.n_state})"
            )
        return x

    def __call__(self, x: Any) -> jax.Array:
        """``φ(x)``: shape ``(..., N)`` for ``x`` of shape ``(..., n)``, float64."""
        return _phi(self, self._check(x))

    def jacobian(self, x: Any) -> jax.Array:
        """``∇φ(x)``: shape ``(..., N, n)``, by ``jax.jacfwd``."""
        return _jacobian(self, self._check(x))


# Compiled once per (basis, input shape); a basis hashes by identity (eq=False), so it is a
# valid static argument. Inside an outer jit these calls are simply inlined.
@functools.partial(jax.jit, static_argnums=0)
def _phi(basis: Basis, x: jax.Array) -> jax.Array:
    return jnp.vectorize(basis._evaluate, signature="(n)->(k)")(x)


@functools.partial(jax.jit, static_argnums=0)
def _jacobian(basis: Basis, x: jax.Array) -> jax.Array:
    return jnp.vectorize(jax.jacfwd(basis._evaluate), signature="(n)->(k,n)")(x)


def check_vanishes_at_origin(basis: Basis, atol: float = 1e-12) -> None:
    """Raise ``ValueError`` naming the basis functions with ``|φ_j(0)| > atol``.

    The paper requires ``φ(0) = 0`` so that ``V̂(0) = 0`` for every weight (§III). A
    non-finite ``φ_j(0)`` is reported too.
    """
    phi0 = np.asarray(basis(np.zeros(basis.n_state)))
    bad = [
        f"{lab} (φ(0) = {v:.3g})"
        for lab, v in zip(basis.labels, phi0, strict=True)
        if not abs(v) <= atol  # NaN counts as offending
    ]
    if bad:
        raise ValueError(
            f"basis functions do not vanish at the origin: {', '.join(bad)}; "
            f"allowed |φ_j(0)| <= {atol:g}"
        )


@final
@dataclasses.dataclass(frozen=True, eq=False, init=False)
class ConcatBasis(Basis):
    """Several bases stacked: ``φ = [φ⁽¹⁾; φ⁽²⁾; …]``.

    Parameters
    ----------
    *bases : Basis
        Bases on the same state dimension, with pairwise distinct labels.
    """

    bases: tuple[Basis, ...]
    labels: tuple[str, ...]
    n_state: int

    def __init__(self, *bases: Basis) -> None:
        if not bases:
            raise ValueError("ConcatBasis needs at least one basis; got none")
        for b in bases:
            if not isinstance(b, Basis):
                raise ValueError(f"ConcatBasis got {b!r}; allowed: Basis instances")
        dims = {b.n_state for b in bases}
        if len(dims) != 1:
            raise ValueError(
                f"ConcatBasis got bases with n_state {[b.n_state for b in bases]}; "
                "allowed: all equal"
            )
        labels = tuple(lab for b in bases for lab in b.labels)
        dup = sorted({lab for lab in labels if labels.count(lab) > 1})
        if dup:
            raise ValueError(
                f"ConcatBasis labels are not unique: {dup}; rename them (e.g. RBFBasis prefix=)"
            )
        object.__setattr__(self, "bases", tuple(bases))
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "n_state", dims.pop())

    def _evaluate(self, x: jax.Array) -> jax.Array:
        return jnp.concatenate([b._evaluate(x) for b in self.bases])
