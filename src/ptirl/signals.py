"""Exogenous signals: FDI attacks, disturbances and probing inputs (``sec:simulation``).

A signal is a frozen object with ``dim``, ``bound`` and ``__call__(t) -> (dim,)`` in JAX
(``t`` a scalar, traceable). ``bound`` is an upper bound on the Euclidean norm ``‖s(t)‖``
for all ``t ≥ 0``: the ``ā``, ``d̄`` of Assumption ``ass:bounded_exogenous``.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Callable
from typing import Any, final

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import (
    check_finite_array,
    check_int,
    check_positive,
    check_real,
    import_attribute,
)

__all__ = [
    "DecayingMultiSine",
    "FunctionSignal",
    "MultiSineProbe",
    "PaperAttack",
    "PaperDisturbance",
    "Signal",
    "ZeroSignal",
    "load_signal",
]

_HALF_PI = 0.5 * math.pi


class Signal(abc.ABC):
    """An exogenous signal ``t ↦ s(t) ∈ R^dim`` with ``‖s(t)‖ ≤ bound`` for ``t ≥ 0``."""

    dim: int
    bound: float

    @abc.abstractmethod
    def __call__(self, t: ArrayLike) -> jax.Array:
        """``s(t)``, shape ``(dim,)``, float64; ``t`` is a scalar (possibly traced)."""


def _table(name: str, value: ArrayLike, shape: tuple[int, ...] | None = None) -> np.ndarray:
    v = np.array(value, dtype=np.float64)
    if v.ndim == 1:
        v = v[None, :]
    if v.ndim != 2 or v.size == 0:
        raise ValueError(f"{name} has shape {v.shape}; allowed: (dim, K)")
    if shape is not None and v.shape != shape:
        raise ValueError(f"{name} has shape {v.shape}; expected {shape} like amplitudes")
    return check_finite_array(name, v)


@final
@dataclasses.dataclass(frozen=True, eq=False)
class DecayingMultiSine(Signal):
    """``s_i(t) = e^{−decay·t} Σ_k A_ik sin(ω_ik t + φ_ik)``.

    A cosine term ``A cos(ωt + φ)`` is the sine term ``A sin(ωt + φ + π/2)``; rows with
    fewer terms are padded with zero amplitudes.

    Parameters
    ----------
    amplitudes, freqs, phases : (dim, K) arrays
    decay : float
        Exponential decay rate ``≥ 0``.

    Attributes
    ----------
    bound : float
        ``‖(Σ_k |A_1k|, …, Σ_k |A_dim,k|)‖₂ ≥ ‖s(t)‖`` for ``t ≥ 0``.
    """

    amplitudes: np.ndarray
    freqs: np.ndarray
    phases: np.ndarray
    decay: float = 0.0
    dim: int = dataclasses.field(init=False)
    bound: float = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        amp = _table("amplitudes", self.amplitudes)
        object.__setattr__(self, "amplitudes", amp)
        object.__setattr__(self, "freqs", _table("freqs", self.freqs, amp.shape))
        object.__setattr__(self, "phases", _table("phases", self.phases, amp.shape))
        object.__setattr__(self, "decay", check_real("decay", self.decay, low=0.0, low_open=False))
        object.__setattr__(self, "dim", int(amp.shape[0]))
        object.__setattr__(self, "bound", float(np.linalg.norm(np.abs(amp).sum(axis=1))))

    def __call__(self, t: ArrayLike) -> jax.Array:
        t = jnp.asarray(t, dtype=jnp.float64)
        terms = jnp.asarray(self.amplitudes) * jnp.sin(
            jnp.asarray(self.freqs) * t + jnp.asarray(self.phases)
        )
        return jnp.exp(-self.decay * t) * jnp.sum(terms, axis=1)


def PaperAttack() -> DecayingMultiSine:
    """The matched FDI attack of ``sec:simulation``: ``a(t) = e^{−0.26t}(ψa1, ψa2)``.

    ``ψa1 = 1.45 sin(5.6t + 0.20) + 0.95 sin(11.8t − 0.10) + 0.48 cos(17.4t + 0.35)``,
    ``ψa2 = −1.30 cos(6.2t − 0.25) + 0.82 sin(12.5t + 0.40) − 0.42 cos(18.6t − 0.15)``.
    """
    return DecayingMultiSine(
        amplitudes=np.array([[1.45, 0.95, 0.48], [-1.30, 0.82, -0.42]]),
        freqs=np.array([[5.6, 11.8, 17.4], [6.2, 12.5, 18.6]]),
        phases=np.array(
            [[0.20, -0.10, 0.35 + _HALF_PI], [-0.25 + _HALF_PI, 0.40, -0.15 + _HALF_PI]]
        ),
        decay=0.26,
    )


def PaperDisturbance() -> DecayingMultiSine:
    """The torque disturbance of ``sec:simulation``: ``τd(t) = e^{−0.31t}(ψd1, ψd2)``.

    ``ψd1 = 0.40 sin(6.8t + 0.15) + 0.22 cos(13.2t + 0.25) + 0.11 sin(19.5t − 0.30)``,
    ``ψd2 = −0.35 cos(6.1t − 0.50) + 0.20 sin(12.6t + 0.05) − 0.10 cos(18.8t + 0.38)``.
    """
    return DecayingMultiSine(
        amplitudes=np.array([[0.40, 0.22, 0.11], [-0.35, 0.20, -0.10]]),
        freqs=np.array([[6.8, 13.2, 19.5], [6.1, 12.6, 18.8]]),
        phases=np.array(
            [[0.15, 0.25 + _HALF_PI, -0.30], [-0.50 + _HALF_PI, 0.05, 0.38 + _HALF_PI]]
        ),
        decay=0.31,
    )


@final
@dataclasses.dataclass(frozen=True, eq=False)
class ZeroSignal(Signal):
    """``s(t) = 0 ∈ R^dim`` (no attack, no disturbance)."""

    dim: int
    bound: float = dataclasses.field(default=0.0, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dim", check_int("dim", self.dim, low=1))

    def __call__(self, t: ArrayLike) -> jax.Array:
        del t  # constant
        return jnp.zeros(self.dim, dtype=jnp.float64)


@final
@dataclasses.dataclass(frozen=True, eq=False)
class MultiSineProbe(Signal):
    """Bounded multi-sine probing signal ``p_i(t) = (amplitude/K) Σ_k sin(ω_k t + φ_ik)``.

    Every channel satisfies ``|p_i(t)| ≤ amplitude``. The paper does not specify its
    probing signal (SPEC §4); this is a persistently exciting default.

    Parameters
    ----------
    amplitude : float
        Peak bound per channel, ``> 0``.
    freqs : (K,) array
        Angular frequencies ``ω_k`` (rad/s), shared by the channels.
    phases : (dim, K) array, optional
        Defaults to independent uniform draws in ``[0, 2π)`` from
        ``numpy.random.default_rng(seed)``.
    dim : int
    seed : int
    """

    amplitude: float
    freqs: tuple[float, ...]
    phases: np.ndarray | None = None
    dim: int = 1
    seed: int = 0
    bound: float = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        amp = check_positive("amplitude", self.amplitude)
        dim = check_int("dim", self.dim, low=1)
        freqs = tuple(check_real("freqs[k]", w) for w in np.atleast_1d(self.freqs))
        if not freqs:
            raise ValueError("freqs is empty; allowed: at least one frequency")
        shape = (dim, len(freqs))
        if self.phases is None:
            rng = np.random.default_rng(check_int("seed", self.seed, low=0))
            phases = rng.uniform(0.0, 2.0 * math.pi, size=shape)
        else:
            phases = np.array(self.phases, dtype=np.float64)
        phases = _table("phases", phases, shape)
        object.__setattr__(self, "amplitude", amp)
        object.__setattr__(self, "dim", dim)
        object.__setattr__(self, "freqs", freqs)
        object.__setattr__(self, "phases", phases)
        object.__setattr__(self, "bound", amp * math.sqrt(dim))

    def __call__(self, t: ArrayLike) -> jax.Array:
        t = jnp.asarray(t, dtype=jnp.float64)
        w = jnp.asarray(self.freqs, dtype=jnp.float64)
        terms = jnp.sin(w[None, :] * t + jnp.asarray(self.phases))
        return (self.amplitude / len(self.freqs)) * jnp.sum(terms, axis=1)


@final
@dataclasses.dataclass(frozen=True, eq=False)
class FunctionSignal(Signal):
    """A user function ``t ↦ (dim,)`` wrapped as a :class:`Signal`.

    ``bound`` is whatever the user declares (``inf`` when unknown: then Assumption
    ``ass:bounded_exogenous`` cannot be certified from the signal alone).
    """

    fn: Callable[[jax.Array], Any]
    dim: int
    bound: float = math.inf

    def __call__(self, t: ArrayLike) -> jax.Array:
        return jnp.asarray(self.fn(jnp.asarray(t, dtype=jnp.float64)), dtype=jnp.float64)


def load_signal(path: str, *, bound: float = math.inf) -> Signal:
    """Load ``"package.module:name"``: a :class:`Signal` instance or a function ``t ↦ (dim,)``.

    A function is wrapped in :class:`FunctionSignal` with the declared ``bound``; its
    output at ``t = 0`` must be a finite 1-D array, and it must trace under ``jax.jit``.
    Raises ``ValueError`` for a malformed path, a missing module or attribute, an object that
    is not callable, or a bad output.
    """
    obj, attr = import_attribute(path, what="signal", allowed="'package.module:function'")
    if isinstance(obj, Signal):
        return obj
    if not callable(obj) or isinstance(obj, type):
        raise ValueError(
            f"signal path {path!r}: {attr!r} is a {type(obj).__name__}; allowed: a Signal or "
            "a function of t"
        )
    t0 = jnp.zeros((), dtype=jnp.float64)
    try:
        out = np.asarray(obj(t0), dtype=np.float64)
        traced = jax.eval_shape(obj, t0)
    except Exception as exc:  # the user's function failed: report it as a bad signal
        raise ValueError(
            f"signal path {path!r}: {attr}(t) is not a JAX-traceable function of a scalar t: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    if out.ndim != 1 or out.size == 0 or getattr(traced, "shape", None) != out.shape:
        raise ValueError(
            f"signal path {path!r}: {attr}(0) has shape {out.shape}; expected (dim,) with dim >= 1"
        )
    if not np.all(np.isfinite(out)):
        raise ValueError(f"signal path {path!r}: {attr}(0) = {out.tolist()} is not finite")
    b = float(bound)
    if math.isnan(b) or b < 0.0:
        raise ValueError(f"bound = {bound!r} is outside its allowed range [0, inf]")
    return FunctionSignal(fn=obj, dim=int(out.shape[0]), bound=b)
