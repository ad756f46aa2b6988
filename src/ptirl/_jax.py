"""float64 for JAX, switched on in this one place, without importing JAX.

Every number that matters in ptirl is float64: the critic gain is of order 1e4, the replay
Gram matrix has eigenvalues spread over several decades, the two-power critic law takes
fractional powers of residuals near zero, and ``tanh`` of the control pre-activation rounds
to ±1 in single precision long before it does in double. JAX defaults to float32.

``import ptirl`` calls :func:`enable_x64` before anything else, so it holds for every ptirl
module (each of which is imported after ``ptirl`` itself) and for the user's own JAX code:

* JAX not imported yet: ``JAX_ENABLE_X64=1`` is put in the environment, which JAX reads when
  it is first imported. JAX itself is not imported here, so ``ptirl --help`` and
  ``ptirl --version`` start without it.
* JAX imported already (``import jax`` before ``import ptirl``): ``jax.config`` is updated.

The variable is set even where the user set ``JAX_ENABLE_X64=0``: ptirl's numbers need
float64. Child processes (e.g. sweep workers) inherit it. Modules that use JAX keep the
historical ``import ptirl._jax  # noqa: F401`` line; it is harmless and documents the need.
"""

from __future__ import annotations

import os
import sys

__all__ = ["enable_x64"]


def enable_x64() -> None:
    """Make JAX compute in float64, now if JAX is imported, else from its first import."""
    os.environ["JAX_ENABLE_X64"] = "1"
    jax = sys.modules.get("jax")
    config = getattr(jax, "config", None)  # None also while JAX is only part-way imported
    if config is not None:
        config.update("jax_enable_x64", True)


enable_x64()
