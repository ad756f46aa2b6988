"""Plants evaluated outside JAX: host callbacks, and the measured-plant protocol.

A plant that ptirl cannot integrate (an outside simulator, a Python model, anything that can
be set to a state and stepped) is a :class:`MeasuredPlant`: it is *measured* one sample at a
time, ``x(t + dt) = measure(x(t), v, d, dt)`` with ``v = u + a`` and ``d`` held over the
sample, and it gives the known maps ``g(x)``, ``k(x)`` as numbers. ptirl's closed loop
(:func:`ptirl.simulate.closed_loop`) calls it instead of its RK4 step, so the data bank, the
warm start's policy iteration, stack selection, the finite-difference policy search and the
run all work on it unchanged; the learner still sees no drift, and the plant has none to give.
(The model-based search differentiates through ``g`` and ``k``, which JAX cannot do through a
host callback: it is refused on such a plant.)

The calls go through :func:`host_call` (``jax.pure_callback``); under ``vmap`` (a bank of
windows) the plant receives the whole batch at once.
"""

from __future__ import annotations

import abc
import threading
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401
from ptirl.plants.base import ControlAffinePlant

# isort: split
import jax
import jax.numpy as jnp

__all__ = ["MeasuredPlant", "host_call", "rows"]


def host_call(fn: Callable[..., Any], shape: tuple[int, ...], *args: jax.Array) -> jax.Array:
    """``fn(*args)`` on the host from traced code, float64 of ``(*batch, *shape)`` where
    ``batch`` is the broadcast of the arguments' leading axes (all but the last); under
    ``vmap`` the batch axes come first and ``fn`` receives them all in one call."""
    batch = jnp.broadcast_shapes(*(jnp.shape(a)[:-1] for a in args))
    out = jax.ShapeDtypeStruct((*batch, *shape), jnp.float64)
    return jax.pure_callback(fn, out, *args, vmap_method="broadcast_all")


def rows(
    fn: Callable[..., Any], dims: tuple[int, ...], shape: tuple[int, ...], *args: ArrayLike
) -> np.ndarray:
    """Apply ``fn`` (one row of each argument -> an array of ``shape``) to every row of
    arguments of trailing sizes ``dims``, broadcast over their leading axes: ``(*batch,
    *shape)``."""
    arrays = [np.asarray(a, dtype=np.float64) for a in args]
    batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
    flat = [
        np.broadcast_to(a, (*batch, d)).reshape(-1, d) for a, d in zip(arrays, dims, strict=True)
    ]
    out = np.empty((flat[0].shape[0] if flat else 0, *shape))
    for i, row in enumerate(zip(*flat, strict=True)):
        out[i] = np.asarray(fn(*row), dtype=np.float64)
    return out.reshape(*batch, *shape)


class MeasuredPlant(ControlAffinePlant):
    """A plant measured one sample at a time instead of integrated (module docstring).

    Subclasses set ``n_state``, ``n_input``, ``n_disturbance`` and implement, in NumPy:

    * :meth:`measure` ``(x, v, d, dt) -> x_next``: set the plant to ``x``, apply the input
      ``v = u + a`` (the attacked command) and the disturbance ``d``, both held for ``dt``,
      and return the state measured after it;
    * :meth:`known_input_map` ``(x) -> g(x)`` (n×m) and :meth:`known_disturbance_map`
      ``(x) -> k(x)`` (n×s): the maps the learner is allowed to know.

    By default each is called once per row (one state); a subclass that handles a batch of
    rows in one call (leading axes, as ``numpy`` broadcasting does) sets ``batched = True``.
    The origin must be an equilibrium: ``measure(0, 0, 0, dt) = 0``. ptirl's own RK4 does not
    run on such a plant, so the plant's own integrator sets the accuracy, and the signals
    ``a``, ``d`` are held over each sample (as a sampled actuator channel holds them).
    """

    #: ``True``: the NumPy methods accept a batch of rows in one call.
    batched: ClassVar[bool] = False
    #: The maps are host callbacks: JAX cannot differentiate them.
    differentiable: ClassVar[bool] = False
    #: Serialises the calls into the plant's code (XLA calls back from several threads).
    _lock: ClassVar[threading.Lock] = threading.Lock()

    @property
    def sampled(self) -> bool:
        """``True``: ptirl's closed loop calls :meth:`sample` instead of integrating."""
        return True

    @abc.abstractmethod
    def measure(self, x: np.ndarray, v: np.ndarray, d: np.ndarray, dt: float) -> np.ndarray:
        """The state after one sample of length ``dt`` from ``x`` under ``v`` and ``d`` held."""

    @abc.abstractmethod
    def known_input_map(self, x: np.ndarray) -> np.ndarray:
        """``g(x)``, shape (n, m), as numbers."""

    @abc.abstractmethod
    def known_disturbance_map(self, x: np.ndarray) -> np.ndarray:
        """``k(x)``, shape (n, s), as numbers."""

    def host_check(self, x: np.ndarray, dt: float) -> None:
        """Call the NumPy methods at ``x`` (zero input and disturbance) and check what they
        return: shapes and finiteness, one ``ValueError`` line naming the method."""
        n, m, s = self.n_state, self.n_input, self.n_disturbance
        calls = {
            "measure": (lambda: self.measure(x, np.zeros(m), np.zeros(s), dt), (n,)),
            "known_input_map": (lambda: self.known_input_map(x), (n, m)),
            "known_disturbance_map": (lambda: self.known_disturbance_map(x), (n, s)),
        }
        name = type(self).__name__
        for method, (call, shape) in calls.items():
            try:
                out = np.asarray(call(), dtype=np.float64)
            except Exception as exc:  # the user's code failed: say which method, and how
                raise ValueError(f"{name}.{method} raised {type(exc).__name__}: {exc}") from exc
            if out.shape != shape:
                raise ValueError(f"{name}.{method}(x) returned shape {out.shape}; expected {shape}")
            if not np.all(np.isfinite(out)):
                raise ValueError(f"{name}.{method}(x) has non-finite entries at x = {x.tolist()}")

    def _host(
        self, fn: Callable[..., Any], dims: tuple[int, ...], shape: tuple[int, ...]
    ) -> Callable[..., np.ndarray]:
        def call(*args: np.ndarray) -> np.ndarray:
            with self._lock:
                if self.batched:
                    return np.asarray(fn(*(np.asarray(a) for a in args)), dtype=np.float64)
                return rows(fn, dims, shape, *args)

        return call

    def sample(self, x: jax.Array, v: jax.Array, d: jax.Array, dt: float) -> jax.Array:
        """:meth:`measure` from traced code (one sample, ``v`` and ``d`` held)."""
        n, m, s = self.n_state, self.n_input, self.n_disturbance
        step = self._host(lambda x, v, d: self.measure(x, v, d, dt), (n, m, s), (n,))
        args = (jnp.asarray(a, dtype=jnp.float64) for a in (x, v, d))
        return host_call(step, (n,), *args)

    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x)`` from :meth:`known_input_map`."""
        shape = (self.n_state, self.n_input)
        fn = self._host(self.known_input_map, (self.n_state,), shape)
        return host_call(fn, shape, jnp.asarray(x, dtype=jnp.float64))

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x)`` from :meth:`known_disturbance_map`."""
        shape = (self.n_state, self.n_disturbance)
        fn = self._host(self.known_disturbance_map, (self.n_state,), shape)
        return host_call(fn, shape, jnp.asarray(x, dtype=jnp.float64))

    def drift(self, x: jax.Array) -> jax.Array:
        """Not available: a measured plant has no drift model (ptirl only measures it)."""
        raise NotImplementedError(
            f"{type(self).__name__} is a MeasuredPlant: it has no drift f(x), ptirl measures "
            "it one sample at a time (what needs f, e.g. the true-model references, cannot "
            "run on it)"
        )

    def linearization(self, x0: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Not available (no drift); see :meth:`drift`."""
        raise NotImplementedError(
            f"{type(self).__name__} is a MeasuredPlant: it has no drift to linearise"
        )
