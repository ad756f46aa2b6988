"""An inverted pendulum, written as a user plant for ptirl (the tutorial *Bring your own plant*).

``x = (θ, θ̇)`` with ``θ`` measured from the upright position, torque ``u`` at the pivot, a
matched attack ``a`` on the torque channel and a torque disturbance ``d``::

    m l² θ̈ = m g l sin θ − b θ̇ + u + a + d

so ``f(x) = [θ̇; (g/l) sin θ − b θ̇/(m l²)]`` and ``g(x) = k(x) = [0; 1/(m l²)]``. The upright
equilibrium ``x = 0`` is unstable: without a controller the pendulum falls.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from ptirl import ControlAffinePlant


@dataclasses.dataclass(frozen=True, eq=False)
class InvertedPendulum(ControlAffinePlant):
    """A point mass ``mass`` [kg] on a massless rod ``length`` [m], viscous ``damping``."""

    mass: float = 1.0
    length: float = 1.0
    damping: float = 0.1
    gravity: float = 9.81
    n_state: int = dataclasses.field(default=2, init=False)
    n_input: int = dataclasses.field(default=1, init=False)
    n_disturbance: int = dataclasses.field(default=1, init=False)

    def drift(self, x: jax.Array) -> jax.Array:
        """``f(x)``: gravity tips the pendulum over, damping slows it."""
        inertia = self.mass * self.length**2
        theta, omega = x[0], x[1]
        alpha = self.gravity / self.length * jnp.sin(theta) - self.damping / inertia * omega
        return jnp.stack([omega, alpha])

    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x) = [0; 1/(m l²)]``."""
        return jnp.array([[0.0], [1.0 / (self.mass * self.length**2)]])

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x) = g(x)``: the disturbance is a torque too."""
        return self.input_map(x)


def attack(t: jax.Array) -> jax.Array:
    """A decaying false-data injection on the torque channel [N·m] (bound 1.5)."""
    return jnp.array([1.5 * jnp.exp(-0.5 * t) * jnp.sin(6.0 * t)])


def disturbance(t: jax.Array) -> jax.Array:
    """A small decaying torque disturbance [N·m] (bound 0.3)."""
    return jnp.array([0.3 * jnp.exp(-0.3 * t) * jnp.cos(9.0 * t)])
