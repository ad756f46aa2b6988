"""Linear plants ``ẋ = Ax + B(u + a) + Ed``."""

from __future__ import annotations

import dataclasses
from typing import final

import numpy as np

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_finite_array
from ptirl.plants.base import ControlAffinePlant

__all__ = ["LinearPlant"]


def _matrix(name: str, value: object) -> np.ndarray:
    m = np.array(value, dtype=np.float64)
    if m.ndim != 2:
        raise ValueError(f"{name} has shape {m.shape}; allowed: a 2-D matrix")
    return check_finite_array(name, m)


@final
@dataclasses.dataclass(frozen=True, eq=False)
class LinearPlant(ControlAffinePlant):
    """``ẋ = Ax + B(u + a) + Ed``: drift ``Ax``, input map ``B``, disturbance map ``E``.

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    E : (n, s) array, optional
        Defaults to ``zeros((n, 1))`` (no disturbance channel).
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray | None = None
    n_state: int = dataclasses.field(init=False, repr=False)
    n_input: int = dataclasses.field(init=False, repr=False)
    n_disturbance: int = dataclasses.field(init=False, repr=False)

    def __post_init__(self) -> None:
        A = _matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n) or n == 0:
            raise ValueError(f"A has shape {A.shape}; allowed: (n, n) with n >= 1")
        B = _matrix("B", self.B)
        if B.shape[0] != n or B.shape[1] == 0:
            raise ValueError(f"B has shape {B.shape}; allowed: ({n}, m) with m >= 1")
        E = _matrix("E", np.zeros((n, 1)) if self.E is None else self.E)
        if E.shape[0] != n or E.shape[1] == 0:
            raise ValueError(f"E has shape {E.shape}; allowed: ({n}, s) with s >= 1")
        for name, value in (("A", A), ("B", B), ("E", E)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "n_state", n)
        object.__setattr__(self, "n_input", B.shape[1])
        object.__setattr__(self, "n_disturbance", E.shape[1])

    def drift(self, x: jax.Array) -> jax.Array:
        """``f(x) = Ax``."""
        return jnp.asarray(self.A) @ jnp.asarray(x, dtype=jnp.float64)

    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x) = B``."""
        return jnp.asarray(self.B)

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x) = E``."""
        return jnp.asarray(self.E)
