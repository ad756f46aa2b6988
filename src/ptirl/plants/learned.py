"""A plant whose drift is a fitted model: ``ẋ = f̂(x) + g(x)(u + a) + k(x) d``.

The model-based protocol (``[learner.search] kind = "model-based"``) optimises its policy on
this plant instead of the real one: ``f̂`` comes from measured windows
(:func:`ptirl.learner.model.fit_drift`), ``g`` and ``k`` are the known maps the learner has
anyway. Nothing of the real drift enters.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import final

import ptirl._jax  # noqa: F401

# isort: split
import jax

from ptirl.learner.model import DriftFit
from ptirl.plants.base import ControlAffinePlant

__all__ = ["LearnedPlant"]


@final
@dataclasses.dataclass(frozen=True, eq=False)
class LearnedPlant(ControlAffinePlant):
    """``f̂`` of a :class:`~ptirl.learner.model.DriftFit` with the known ``g`` and ``k``.

    Parameters
    ----------
    fit : DriftFit
    known_input_map, known_disturbance_map : callables ``x ↦ (n, m)`` and ``x ↦ (n, s)``
        The known maps (JAX-traceable), as the controller receives them.
    n_state, n_input, n_disturbance : int
    """

    fit: DriftFit
    known_input_map: Callable[[jax.Array], jax.Array]
    known_disturbance_map: Callable[[jax.Array], jax.Array]
    n_state: int
    n_input: int
    n_disturbance: int

    def drift(self, x: jax.Array) -> jax.Array:
        """``f̂(x)``."""
        return self.fit.drift(x)

    def input_map(self, x: jax.Array) -> jax.Array:
        """The known ``g(x)``."""
        return self.known_input_map(x)

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """The known ``k(x)``."""
        return self.known_disturbance_map(x)
