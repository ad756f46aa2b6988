"""Switch JAX to float64 before any array is created.

Every number that matters in ptirl is float64: the critic gain is of order 1e4, the replay
Gram matrix has eigenvalues spread over several decades, the two-power critic law takes
fractional powers of residuals near zero, and ``tanh`` of the control pre-activation rounds
to ±1 in single precision long before it does in double. JAX defaults to float32, so every
ptirl module that imports JAX imports this module first::

    import ptirl._jax  # noqa: F401
    import jax.numpy as jnp
"""

import jax

jax.config.update("jax_enable_x64", True)
