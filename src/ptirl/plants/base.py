"""Control-affine plants ``ẋ = f(x) + g(x)(u + a) + k(x) d`` (``eq:plant``).

Only the simulator evaluates the drift ``f``; the learner receives ``g`` and ``k`` as
functions and never imports this package.
"""

from __future__ import annotations

import abc
import functools
import inspect
from collections.abc import Callable
from typing import Any, ClassVar, cast

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401
from ptirl._checks import import_attribute

# isort: split
import jax
import jax.numpy as jnp

__all__ = ["ControlAffinePlant", "load_plant", "validate_plant"]

_MAPS = ("drift", "input_map", "disturbance_map")
_DIMS = ("n_state", "n_input", "n_disturbance")


class ControlAffinePlant(abc.ABC):
    """A plant ``ẋ = f(x) + g(x)(u + a) + k(x) d`` (``eq:plant``).

    Subclasses set the integer attributes ``n_state`` (n), ``n_input`` (m, also the
    dimension of the matched attack ``a``) and ``n_disturbance`` (s), and implement the
    three maps as JAX-traceable functions of one state ``x`` of shape ``(n,)``. Concrete
    plants are final frozen dataclasses (``eq=False``) so they can be closed over by
    ``jax.jit``.
    """

    n_state: int
    n_input: int
    n_disturbance: int
    #: ``True``: the simulator evaluates ``ẋ`` by one :meth:`dynamics` call per RK4 stage
    #: instead of the three maps (a plant whose every evaluation is a call to an outside
    #: simulator, such as :class:`ptirl.plants.mjcf.MujocoPlant`).
    fused_dynamics: ClassVar[bool] = False
    #: ``False``: the maps are host callbacks, which JAX cannot differentiate (what
    #: optimises through ``g`` and ``k``, the model-based search, cannot run on the plant).
    differentiable: ClassVar[bool] = True

    @property
    def sampled(self) -> bool:
        """``True``: the closed loop measures the plant one sample at a time by :meth:`sample`
        instead of integrating ``ẋ`` (:class:`ptirl.plants.host.MeasuredPlant`)."""
        return False

    def sample(self, x: jax.Array, v: jax.Array, d: jax.Array, dt: float) -> jax.Array:
        """The state after one sample of length ``dt`` from ``x``, the input ``v = u + a`` and
        the disturbance ``d`` held; only for a plant with :attr:`sampled`."""
        raise NotImplementedError(f"{type(self).__name__} is integrated, not sampled")

    @abc.abstractmethod
    def drift(self, x: jax.Array) -> jax.Array:
        """``f(x)``, shape ``(n,)``; ``f(0) = 0`` (Assumption ``ass:plant_regularity``)."""

    @abc.abstractmethod
    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x)``, shape ``(n, m)``."""

    @abc.abstractmethod
    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x)``, shape ``(n, s)``."""

    def dynamics(self, x: ArrayLike, u: ArrayLike, a: ArrayLike, d: ArrayLike) -> jax.Array:
        """``ẋ = f(x) + g(x)(u + a) + k(x) d`` at one state."""
        x = jnp.asarray(x, dtype=jnp.float64)
        return (
            self.drift(x)
            + self.input_map(x)
            @ (jnp.asarray(u, dtype=jnp.float64) + jnp.asarray(a, dtype=jnp.float64))
            + self.disturbance_map(x) @ jnp.asarray(d, dtype=jnp.float64)
        )

    def linearization(self, x0: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B) = (∂f/∂x(x0), g(x0))`` as float64 NumPy arrays, ``A`` by ``jax.jacfwd``.

        ``x0`` defaults to the origin. Useful for LQR references and warm starts.
        """
        x = jnp.zeros(self.n_state) if x0 is None else jnp.asarray(x0, dtype=jnp.float64)
        A = np.asarray(jax.jit(jax.jacfwd(self.drift))(x), dtype=np.float64)
        B = np.asarray(jax.jit(self.input_map)(x), dtype=np.float64)
        return A, B


def _dims(plant: Any) -> dict[str, int]:
    out = {}
    for name in _DIMS:
        v = getattr(plant, name, None)
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise ValueError(f"{type(plant).__name__}.{name} = {v!r}; allowed: an integer >= 1")
        out[name] = int(v)
    return out


def validate_plant(plant: Any, x: ArrayLike | None = None) -> None:
    """Check a plant's maps at ``x``: shapes, finiteness and JAX traceability.

    Each map is traced with ``jax.eval_shape`` and evaluated under ``jax.jit``. Raises
    ``ValueError`` naming the method, the returned shape and the expected shape, or the
    non-finite entries, or the tracing error. ``x`` defaults to the origin, where the drift
    must also vanish (``f(0) = 0``, Assumption ``ass:plant_regularity``). A sampled plant
    (:attr:`ControlAffinePlant.sampled`) has its :meth:`~ControlAffinePlant.sample` checked
    instead of a drift, and must stay at the origin for one sample without input.
    """
    name = type(plant).__name__
    for method in _MAPS:
        if not callable(getattr(plant, method, None)):
            raise ValueError(f"{name} has no method {method}(x); allowed: a ControlAffinePlant")
    dims = _dims(plant)
    n, m, s = dims["n_state"], dims["n_input"], dims["n_disturbance"]
    at_origin = x is None
    x_ = jnp.zeros(n) if x is None else jnp.asarray(x, dtype=jnp.float64)
    if x_.shape != (n,):
        raise ValueError(f"validate_plant got x of shape {x_.shape}; expected ({n},)")
    sampled = bool(getattr(plant, "sampled", False))
    host_check = getattr(plant, "host_check", None)
    if callable(host_check):  # a plant evaluated on the host: its own methods, plain errors
        host_check(np.asarray(x_, dtype=np.float64), _CHECK_DT)
    expected: dict[str, tuple[int, ...]] = {"input_map": (n, m), "disturbance_map": (n, s)}
    expected = {"sample": (n,), **expected} if sampled else {"drift": (n,), **expected}
    for method, shape in expected.items():
        fn: Callable[[jax.Array], Any] = getattr(plant, method)
        if method == "sample":
            fn = functools.partial(_quiet_sample, plant)
        try:
            abstract = jax.eval_shape(fn, x_)
            value = jax.jit(fn)(x_)
        except Exception as exc:  # any failure to trace is the user's plant's fault
            raise ValueError(
                f"{name}.{method}(x) is not a JAX-traceable array function: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        for label, out in (("returned", value), ("traced", abstract)):
            got = getattr(out, "shape", None)
            if got != shape:
                raise ValueError(f"{name}.{method}(x) {label} shape {got}; expected {shape}")
        arr = np.asarray(value, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}.{method}(x) has non-finite entries at x = {np.asarray(x_)}")
    if at_origin and sampled:
        x1 = np.asarray(jax.jit(functools.partial(_quiet_sample, plant))(x_))
        if np.max(np.abs(x1)) > 1e-12:
            raise ValueError(
                f"{name}.sample(0, 0, 0, dt = {_CHECK_DT:g}) = {x1.tolist()}; allowed: 0 "
                "(the origin must be an equilibrium)"
            )
    elif at_origin:
        f0 = np.asarray(plant.drift(x_))
        if np.max(np.abs(f0)) > 1e-12:
            raise ValueError(f"{name}.drift(0) = {f0.tolist()}; allowed: f(0) = 0")


#: The sample length at which :func:`validate_plant` checks a sampled plant [s].
_CHECK_DT = 1e-3


def _quiet_sample(plant: Any, x: jax.Array) -> jax.Array:
    """One sample of a sampled plant from ``x`` with no input or disturbance."""
    zeros = (jnp.zeros(plant.n_input), jnp.zeros(plant.n_disturbance))
    return cast(jax.Array, plant.sample(x, *zeros, _CHECK_DT))


def load_plant(path: str, **params: Any) -> ControlAffinePlant:
    """Instantiate a user plant from ``"package.module:ClassName"`` with ``**params``.

    The class must subclass :class:`ControlAffinePlant` or provide the same interface
    (``n_state``, ``n_input``, ``n_disturbance``, ``drift``, ``input_map``,
    ``disturbance_map``). The instance is checked at the origin with :func:`validate_plant`.
    Raises ``ValueError`` for a malformed path, a missing module or attribute, an attribute
    that is not a class, bad parameters or a wrong interface.
    """
    obj, attr = import_attribute(path, what="plant", allowed="'package.module:ClassName'")
    if not inspect.isclass(obj):
        raise ValueError(f"plant path {path!r}: {attr!r} is a {type(obj).__name__}, not a class")
    # Dimensions may be set in __init__, so only the maps are checked on the class.
    missing = [a for a in _MAPS if not callable(getattr(obj, a, None))]
    if missing:
        raise ValueError(
            f"plant path {path!r}: class {attr} lacks {missing}; allowed: the "
            "ControlAffinePlant interface (n_state, n_input, n_disturbance, drift, "
            "input_map, disturbance_map)"
        )
    try:
        plant = obj(**params)
    except TypeError as exc:
        raise ValueError(
            f"plant path {path!r}: cannot construct {attr}(**{params!r}): {exc}"
        ) from exc
    validate_plant(plant)
    return cast(ControlAffinePlant, plant)
