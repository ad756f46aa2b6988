"""The known-value benchmark of Vamvoudakis & Lewis (2010), SPEC §5."""

from __future__ import annotations

import dataclasses
from typing import final

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl.plants.base import ControlAffinePlant

__all__ = ["VamvoudakisLewis2010"]


@final
@dataclasses.dataclass(frozen=True, eq=False)
class VamvoudakisLewis2010(ControlAffinePlant):
    """Nonlinear benchmark with a known value function (Vamvoudakis & Lewis, 2010).

    ``f(x) = [−x1 + x2; −0.5 x1 − 0.5 x2 (1 − (cos 2x1 + 2)²)]``,
    ``g(x) = [0; cos 2x1 + 2]``, and no disturbance channel (``k = zeros((2, 1))``).

    With ``Q = I``, ``R = 1`` and no input constraint, the optimal value is
    ``V*(x) = ½ x1² + x2²`` and the optimal control ``u*(x) = −(cos 2x1 + 2) x2``, so the
    basis ``[x1², x1x2, x2²]`` has ideal weights ``W* = [0.5, 0, 1]``. Use it with a large
    ``ū`` (``U(u) → r u²``), no attack and ``λx = 0`` as a known-value test of a learner.
    """

    n_state: int = dataclasses.field(default=2, init=False, repr=False)
    n_input: int = dataclasses.field(default=1, init=False, repr=False)
    n_disturbance: int = dataclasses.field(default=1, init=False, repr=False)

    def drift(self, x: jax.Array) -> jax.Array:
        """``f(x)``."""
        x = jnp.asarray(x, dtype=jnp.float64)
        c = jnp.cos(2.0 * x[0]) + 2.0
        return jnp.array([-x[0] + x[1], -0.5 * x[0] - 0.5 * x[1] * (1.0 - c * c)])

    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x) = [0; cos 2x1 + 2]``, shape (2, 1)."""
        x = jnp.asarray(x, dtype=jnp.float64)
        return jnp.array([[0.0], [jnp.cos(2.0 * x[0]) + 2.0]])

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x) = 0``, shape (2, 1)."""
        return jnp.zeros((2, 1))

    @staticmethod
    def optimal_value(x: jax.Array) -> jax.Array:
        """``V*(x) = ½ x1² + x2²`` (``Q = I``, ``R = 1``, unconstrained)."""
        x = jnp.asarray(x, dtype=jnp.float64)
        return 0.5 * x[..., 0] ** 2 + x[..., 1] ** 2

    @staticmethod
    def optimal_control(x: jax.Array) -> jax.Array:
        """``u*(x) = −(cos 2x1 + 2) x2``, shape ``(..., 1)``."""
        x = jnp.asarray(x, dtype=jnp.float64)
        return (-(jnp.cos(2.0 * x[..., 0]) + 2.0) * x[..., 1])[..., None]
