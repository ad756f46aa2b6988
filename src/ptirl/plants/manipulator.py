"""The two-link manipulator of the paper's experiment (``sec:simulation``)."""

from __future__ import annotations

import dataclasses
from typing import final

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_positive, check_real
from ptirl.plants.base import ControlAffinePlant

__all__ = ["TwoLinkManipulator"]


@final
@dataclasses.dataclass(frozen=True, eq=False)
class TwoLinkManipulator(ControlAffinePlant):
    """``M(q)q̈ + C(q, q̇)q̇ + Dq̇ + G(q) = u + a + τ_d`` with ``x = (q1, q2, q̇1, q̇2)``.

    With the defaults (the paper's values, ``sec:simulation``)::

        M11 = a + 2b cos q2 = 2.70 + 0.70 cos q2,  M12 = M21 = c + b cos q2 = 0.80 + 0.35 cos q2,
        M22 = c = 0.80,
        C11 = −b q̇2 sin q2,  C12 = −b (q̇1 + q̇2) sin q2,  C21 = b q̇1 sin q2,  C22 = 0,
        D = diag(0.12, 0.08),
        G1 = 8.5 sin q1 + 2.6 sin(q1 + q2),  G2 = 2.6 sin(q1 + q2).

    Hence ``f(x) = [q̇; M⁻¹(−Cq̇ − Dq̇ − G)]``, ``g(x) = [0; M⁻¹]`` and, because the
    torque disturbance enters like the input, ``k(x) = [0; M⁻¹]`` (4×2; this is why
    :meth:`ptirl.game.Game.paper` uses ``S = I2`` instead of the paper's ``I4``). The
    origin is the hanging-down equilibrium. The parameterisation by ``(a, b, c)`` keeps
    ``Ṁ − 2C`` skew-symmetric for any values.

    Parameters
    ----------
    inertia_a, inertia_b, inertia_c : float
        ``a``, ``b``, ``c`` above; ``M`` is positive definite for every ``q2`` iff
        ``c > 0`` and ``a c − c² − b² > 0``.
    damping1, damping2 : float
        Viscous friction ``D = diag(damping1, damping2)``, ``≥ 0``.
    gravity1, gravity2 : float
        Gravity coefficients of ``G``.

        Examples
        --------
        The origin (hanging down) is an equilibrium, and ``g = k``:

        >>> import numpy as np
        >>> arm = TwoLinkManipulator()
        >>> np.asarray(arm.drift(np.zeros(4))).tolist()
        [0.0, 0.0, 0.0, 0.0]
        >>> bool(np.all(arm.input_map(np.ones(4)) == arm.disturbance_map(np.ones(4))))
        True
    """

    inertia_a: float = 2.70
    inertia_b: float = 0.35
    inertia_c: float = 0.80
    damping1: float = 0.12
    damping2: float = 0.08
    gravity1: float = 8.5
    gravity2: float = 2.6
    n_state: int = dataclasses.field(default=4, init=False, repr=False)
    n_input: int = dataclasses.field(default=2, init=False, repr=False)
    n_disturbance: int = dataclasses.field(default=2, init=False, repr=False)

    def __post_init__(self) -> None:
        c = check_positive("inertia_c", self.inertia_c)
        a = check_real("inertia_a", self.inertia_a)
        b = check_real("inertia_b", self.inertia_b)
        if a * c - c * c - b * b <= 0.0:
            raise ValueError(
                f"inertia (a, b, c) = ({a:g}, {b:g}, {c:g}) gives a mass matrix that is not "
                f"positive definite for all q2: a c − c² − b² = {a * c - c * c - b * b:g}; "
                "allowed: > 0"
            )
        for name in ("damping1", "damping2"):
            check_real(name, getattr(self, name), low=0.0, low_open=False)
        for name in ("gravity1", "gravity2"):
            check_real(name, getattr(self, name))

    def mass_matrix(self, q: jax.Array) -> jax.Array:
        """``M(q)``, shape (2, 2)."""
        cos2 = jnp.cos(q[1])
        m11 = self.inertia_a + 2.0 * self.inertia_b * cos2
        m12 = self.inertia_c + self.inertia_b * cos2
        return jnp.array([[m11, m12], [m12, self.inertia_c]])

    def mass_matrix_inverse(self, q: jax.Array) -> jax.Array:
        """``M(q)⁻¹`` in closed form (adjugate over determinant), shape (2, 2)."""
        cos2 = jnp.cos(q[1])
        m11 = self.inertia_a + 2.0 * self.inertia_b * cos2
        m12 = self.inertia_c + self.inertia_b * cos2
        m22 = self.inertia_c
        det = m11 * m22 - m12 * m12
        return jnp.array([[m22, -m12], [-m12, m11]]) / det

    def coriolis_matrix(self, q: jax.Array, qd: jax.Array) -> jax.Array:
        """``C(q, q̇)``, shape (2, 2)."""
        h = self.inertia_b * jnp.sin(q[1])
        return jnp.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])

    def damping_matrix(self) -> jax.Array:
        """``D``, shape (2, 2)."""
        return jnp.diag(jnp.array([self.damping1, self.damping2], dtype=jnp.float64))

    def gravity(self, q: jax.Array) -> jax.Array:
        """``G(q)``, shape (2,)."""
        s12 = self.gravity2 * jnp.sin(q[0] + q[1])
        return jnp.array([self.gravity1 * jnp.sin(q[0]) + s12, s12])

    def drift(self, x: jax.Array) -> jax.Array:
        """``f(x) = [q̇; M⁻¹(−Cq̇ − Dq̇ − G)]``."""
        x = jnp.asarray(x, dtype=jnp.float64)
        q, qd = x[:2], x[2:]
        bias = self.coriolis_matrix(q, qd) @ qd + self.damping_matrix() @ qd + self.gravity(q)
        return jnp.concatenate([qd, -self.mass_matrix_inverse(q) @ bias])

    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x) = [0; M⁻¹]``, shape (4, 2)."""
        x = jnp.asarray(x, dtype=jnp.float64)
        return jnp.concatenate([jnp.zeros((2, 2)), self.mass_matrix_inverse(x[:2])])

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x) = [0; M⁻¹]``, shape (4, 2): the torque disturbance enters like ``u``."""
        return self.input_map(x)
