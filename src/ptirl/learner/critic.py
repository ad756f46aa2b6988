"""Critic laws and the implicit ("consistent") step they share.

All three laws are negative gradient flows ``Ẇ = −α ∇L(W)`` (``eq:critic_gradient_flow``,
``eq:critic_objective_gradient``) of a convex loss built from
the online residual ``e = ωᵀW + c`` and the replay residuals ``e_i = ω_iᵀW + c_i``:

* :class:`PredefinedTimeCritic` -- the two-power loss of ``eq:critic_objective`` with the
  gain ``α_c`` computed by the design layer from the deadline (``eq:critic_update``).
* :class:`FixedTimeCritic` -- the same law with a gain that is *not* derived from a
  deadline (the fixed-time IRL baseline).
* :class:`GradientCritic` -- the quadratic loss ``½e²`` (normalised-gradient, conventional
  ADP-IRL baseline).

Why an implicit step: with ``α_c ≈ 1e4`` the flow is stiff (the replay Gram matrix has
eigenvalues up to about k/4) and the ``|e|^{γ1}`` term is not Lipschitz at 0, so explicit
Euler/RK at the plant step chatters or diverges. The backward-Euler step of a gradient flow
is the proximal step

    W⁺ = argmin_W  L(W) + ‖W − W⁻‖² / (2 α h),

a strongly convex problem, solved by damped Newton iterations with a line search on the
descent rate (plain Newton oscillates on ``|e|^{1.5}``): :func:`ptirl.learner.prox.prox_step`,
whose batched form :func:`ptirl.learner.prox.batched_prox_step` runs the same code. It is
unconditionally stable for every ``α h`` and has no chatter: ``L(W⁺) ≤ L(W⁻)`` at every step.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp

import ptirl._jax  # noqa: F401  (float64)
from ptirl._checks import check_positive, check_real
from ptirl.learner.prox import prox_step


class CriticLaw(abc.ABC):
    """A critic update law: a gain and the residual powers of its loss."""

    name: str
    gain: float

    @property
    @abc.abstractmethod
    def exponents(self) -> tuple[float, ...]:
        """Powers ``q`` of the loss terms ``|e|^{q+1}/(q+1)``."""

    def step(
        self,
        weights: jnp.ndarray,
        omega: jnp.ndarray,
        target: jnp.ndarray,
        mask: jnp.ndarray,
        dt: float,
        *,
        stack: jnp.ndarray | None = None,
    ) -> jnp.ndarray:
        """Advance the weights by one implicit step of length ``dt``.

        ``omega`` (M, N), ``target``, ``mask`` (M,): the rows of the loss; or, with ``stack``
        (the replay stack's M − 1 rows) given, ``omega`` is the last (online) row alone
        (:func:`ptirl.learner.prox.prox_step`).
        """
        return prox_step(weights, omega, target, mask, self.gain * dt, self.exponents, stack=stack)


@dataclass(frozen=True)
class _TwoPowerLaw(CriticLaw):
    """The two-power law ``eq:critic_update``: a gain and the powers ``(γ1, γ2)``."""

    gain: float
    gamma1: float = 0.5
    gamma2: float = 2.0

    def __post_init__(self) -> None:
        check_positive("gain", self.gain)
        check_real("gamma1", self.gamma1, low=0.0, high=1.0)
        check_real("gamma2", self.gamma2, low=1.0)

    @property
    def exponents(self) -> tuple[float, ...]:
        """``(γ1, γ2)``: the two powers of ``eq:critic_objective``."""
        return (float(self.gamma1), float(self.gamma2))


@dataclass(frozen=True)
class PredefinedTimeCritic(_TwoPowerLaw):
    """The predefined-time two-power law ``eq:critic_update`` with ``α_c`` from the design.

    Build it with :meth:`from_design` so the gain is the one the deadline implies.
    """

    name: str = "predefined_time"

    @classmethod
    def from_design(cls, design: Any) -> PredefinedTimeCritic:
        """Take ``α_c``, ``γ1``, ``γ2`` from a :class:`ptirl.design.DesignResult`."""
        p = design.parameters
        return cls(gain=float(design.alpha_c), gamma1=float(p.gamma1), gamma2=float(p.gamma2))


@dataclass(frozen=True)
class FixedTimeCritic(_TwoPowerLaw):
    """The two-power law with a fixed gain not derived from a deadline (fixed-time IRL)."""

    name: str = "fixed_time"


@dataclass(frozen=True)
class GradientCritic(CriticLaw):
    """Normalised-gradient law ``Ẇ = −α[ω e + Σ ω_i e_i]`` (conventional ADP-IRL)."""

    gain: float
    name: str = "gradient"

    def __post_init__(self) -> None:
        check_positive("gain", self.gain)

    @property
    def exponents(self) -> tuple[float, ...]:
        """``(1.0,)``: the quadratic loss ``½e²``."""
        return (1.0,)
