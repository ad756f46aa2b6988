"""Exogenous signals: the paper's formulas verbatim, bounds on dense grids, loading."""

from __future__ import annotations

import math
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.signals import (
    DecayingMultiSine,
    FunctionSignal,
    MultiSineProbe,
    PaperAttack,
    PaperDisturbance,
    Signal,
    ZeroSignal,
    load_signal,
)

T_CHECK = [0.0, 0.05, 0.3, 1.3, 2.2, 5.0, 12.0]
T_GRID = np.linspace(0.0, 12.0, 24_001)


def _attack_numpy(t: float) -> np.ndarray:
    """sec:simulation, typed in from the paper."""
    psi1 = (
        1.45 * np.sin(5.6 * t + 0.20)
        + 0.95 * np.sin(11.8 * t - 0.10)
        + 0.48 * np.cos(17.4 * t + 0.35)
    )
    psi2 = (
        -1.30 * np.cos(6.2 * t - 0.25)
        + 0.82 * np.sin(12.5 * t + 0.40)
        - 0.42 * np.cos(18.6 * t - 0.15)
    )
    return np.exp(-0.26 * t) * np.array([psi1, psi2])


def _disturbance_numpy(t: float) -> np.ndarray:
    psi1 = (
        0.40 * np.sin(6.8 * t + 0.15)
        + 0.22 * np.cos(13.2 * t + 0.25)
        + 0.11 * np.sin(19.5 * t - 0.30)
    )
    psi2 = (
        -0.35 * np.cos(6.1 * t - 0.50)
        + 0.20 * np.sin(12.6 * t + 0.05)
        - 0.10 * np.cos(18.8 * t + 0.38)
    )
    return np.exp(-0.31 * t) * np.array([psi1, psi2])


@pytest.mark.parametrize(
    ("signal", "reference"),
    [(PaperAttack(), _attack_numpy), (PaperDisturbance(), _disturbance_numpy)],
    ids=["attack", "disturbance"],
)
def test_paper_signals_match_the_formulas(signal: Signal, reference: object) -> None:
    assert signal.dim == 2
    jitted = jax.jit(signal.__call__)
    for t in T_CHECK:
        ref = reference(t)  # type: ignore[operator]
        eager, fast = signal(t), jitted(t)
        assert eager.shape == (2,)
        assert eager.dtype == fast.dtype == jnp.float64
        # cos θ is evaluated as sin(θ + π/2): equal up to rounding of the phase
        np.testing.assert_allclose(eager, ref, rtol=0, atol=5e-15)
        np.testing.assert_allclose(fast, ref, rtol=0, atol=5e-15)


@pytest.mark.parametrize(
    "signal",
    [
        PaperAttack(),
        PaperDisturbance(),
        MultiSineProbe(amplitude=0.7, freqs=(1.0, 2.7, 6.1, 13.3), dim=3, seed=2),
        ZeroSignal(2),
    ],
    ids=["attack", "disturbance", "probe", "zero"],
)
def test_bound_bounds_the_norm_on_a_dense_grid(signal: Signal) -> None:
    values = np.asarray(jax.jit(jax.vmap(signal.__call__))(T_GRID))
    assert values.shape == (T_GRID.size, signal.dim)
    assert values.dtype == np.float64
    peak = np.linalg.norm(values, axis=1).max()
    assert peak <= signal.bound
    if signal.bound > 0:
        assert peak > 0.35 * signal.bound  # and it is not absurdly loose


def test_paper_bounds_and_decay() -> None:
    a, d = PaperAttack(), PaperDisturbance()
    np.testing.assert_allclose(
        a.bound, math.hypot(1.45 + 0.95 + 0.48, 1.30 + 0.82 + 0.42), rtol=1e-15
    )
    np.testing.assert_allclose(
        d.bound, math.hypot(0.40 + 0.22 + 0.11, 0.35 + 0.20 + 0.10), rtol=1e-15
    )
    late = np.asarray(jax.vmap(a.__call__)(np.linspace(11.0, 12.0, 101)))
    assert np.abs(late).max() <= a.bound * math.exp(-0.26 * 11.0)


def test_multisine_probe() -> None:
    p = MultiSineProbe(amplitude=0.5, freqs=(1.0, 3.0, 7.0), dim=2, seed=4)
    q = MultiSineProbe(amplitude=0.5, freqs=(1.0, 3.0, 7.0), dim=2, seed=4)
    r = MultiSineProbe(amplitude=0.5, freqs=(1.0, 3.0, 7.0), dim=2, seed=5)
    assert p.phases is not None
    assert q.phases is not None
    assert r.phases is not None
    np.testing.assert_array_equal(p.phases, q.phases)
    assert not np.allclose(p.phases, r.phases)
    assert p.bound == pytest.approx(0.5 * math.sqrt(2))
    vals = np.asarray(jax.vmap(p.__call__)(T_GRID))
    assert np.abs(vals).max() <= 0.5
    t = 0.77
    ref = 0.5 / 3 * np.sin(np.array([1.0, 3.0, 7.0])[None, :] * t + p.phases).sum(1)
    np.testing.assert_allclose(p(t), ref, rtol=1e-14)
    fixed = MultiSineProbe(amplitude=1.0, freqs=(2.0,), dim=1, phases=np.array([[0.0]]))
    np.testing.assert_allclose(fixed(0.25), [np.sin(0.5)], rtol=1e-15)
    with pytest.raises(ValueError, match=r"phases has shape \(1, 2\); expected \(1, 1\)"):
        MultiSineProbe(amplitude=1.0, freqs=(2.0,), phases=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="amplitude = 0 is outside"):
        MultiSineProbe(amplitude=0.0, freqs=(2.0,))


def test_decaying_multisine_general_and_errors() -> None:
    s = DecayingMultiSine(
        amplitudes=np.array([[1.0, 0.0], [2.0, -1.0]]),
        freqs=np.array([[3.0, 0.0], [1.0, 5.0]]),
        phases=np.array([[0.1, 0.0], [0.0, 0.2]]),
        decay=0.5,
    )
    t = 1.7
    ref = np.exp(-0.5 * t) * np.array([np.sin(3 * t + 0.1), 2 * np.sin(t) - np.sin(5 * t + 0.2)])
    np.testing.assert_allclose(s(t), ref, rtol=1e-14)
    assert s.bound == pytest.approx(math.hypot(1.0, 3.0))
    with pytest.raises(ValueError, match=r"freqs has shape \(1, 2\); expected \(2, 2\)"):
        DecayingMultiSine(amplitudes=np.ones((2, 2)), freqs=np.ones((1, 2)), phases=np.ones((2, 2)))
    with pytest.raises(ValueError, match="decay = -1 is outside"):
        DecayingMultiSine(
            amplitudes=np.ones((1, 1)), freqs=np.ones((1, 1)), phases=np.ones((1, 1)), decay=-1
        )


def test_zero_signal() -> None:
    z = ZeroSignal(3)
    assert (z.dim, z.bound) == (3, 0.0)
    np.testing.assert_array_equal(jax.jit(z.__call__)(2.0), np.zeros(3))
    assert z(0.0).dtype == jnp.float64
    with pytest.raises(ValueError, match="dim = 0 is outside"):
        ZeroSignal(0)


# --------------------------------------------------------------------------- load_signal

_USER_MODULE = """
import jax.numpy as jnp
import numpy as np

from ptirl.signals import ZeroSignal

ready = ZeroSignal(2)


def chirp(t):
    return jnp.array([jnp.sin(t * t), 0.5 * jnp.cos(3.0 * t)])


def matrix(t):
    return jnp.ones((2, 2)) * t


def untraceable(t):
    return np.array([np.sin(float(t))])


def nonfinite(t):
    return jnp.array([jnp.inf]) + t


number = 3.0
"""

_MOD = "ptirl_test_user_signals"


@pytest.fixture(scope="module")
def user_module(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    root: Path = tmp_path_factory.mktemp("user_signals")
    (root / f"{_MOD}.py").write_text(textwrap.dedent(_USER_MODULE))
    sys.path.insert(0, str(root))
    yield _MOD
    sys.path.remove(str(root))
    sys.modules.pop(_MOD, None)


def test_load_signal_function_and_instance(user_module: str) -> None:
    s = load_signal(f"{user_module}:chirp", bound=math.hypot(1.0, 0.5))
    assert isinstance(s, FunctionSignal)
    assert s.dim == 2
    np.testing.assert_allclose(
        jax.jit(s.__call__)(1.5), [np.sin(2.25), 0.5 * np.cos(4.5)], rtol=1e-14
    )
    assert load_signal(f"{user_module}:chirp").bound == math.inf  # unknown unless declared
    ready = load_signal(f"{user_module}:ready")
    assert isinstance(ready, ZeroSignal)


@pytest.mark.parametrize(
    ("attr", "match"),
    [
        ("matrix", r"matrix\(0\) has shape \(2, 2\); expected \(dim,\)"),
        ("untraceable", r"untraceable\(t\) is not a JAX-traceable function"),
        ("nonfinite", r"nonfinite\(0\) = \[inf\] is not finite"),
        ("number", "'number' is a float; allowed: a Signal or a function of t"),
        ("ZeroSignal", "'ZeroSignal' is a ABCMeta"),
        ("missing", "has no attribute 'missing'"),
    ],
)
def test_load_signal_errors(user_module: str, attr: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_signal(f"{user_module}:{attr}")


def test_load_signal_bad_paths_and_bound(user_module: str) -> None:
    with pytest.raises(ValueError, match="cannot import module 'no_such_signal_mod'"):
        load_signal("no_such_signal_mod:f")
    with pytest.raises(ValueError, match=r"allowed: 'package\.module:function'"):
        load_signal("justamodule")
    with pytest.raises(ValueError, match=r"bound = -1\.0 is outside"):
        load_signal(f"{user_module}:chirp", bound=-1.0)
