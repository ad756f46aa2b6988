"""Window integrals and the replay stack against direct computations."""

from __future__ import annotations

import numpy as np
import pytest

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl.learner import (
    ReplayStack,
    informativity,
    normalize,
    select_informative,
    window_init,
    window_push,
)
from ptirl.learner.replay import record


def _run_window(phis: np.ndarray, costs: np.ndarray, dt: float, n_window: int):
    state = window_init(phis.shape[1], n_window)
    outs = []
    zero = jnp.zeros(phis.shape[1])
    for phi, c in zip(phis, costs, strict=True):
        state, dphi, rho, valid = window_push(
            state, jnp.asarray(phi), jnp.asarray(c), zero, zero, dt
        )
        outs.append((np.asarray(dphi), float(rho), bool(valid)))
    return outs


def test_window_differences_and_trapezoid_integral() -> None:
    dt, n_window = 1e-3, 50
    t = np.arange(200) * dt
    phis = np.stack([np.sin(3 * t), t**2, np.exp(-t)], axis=1)
    costs = np.cos(5 * t) + 2.0
    outs = _run_window(phis, costs, dt, n_window)
    for j, (dphi, rho, valid) in enumerate(outs):
        assert valid == (j >= n_window)
        if not valid:
            continue
        np.testing.assert_allclose(dphi, phis[j] - phis[j - n_window], rtol=0, atol=1e-14)
        exact = (np.sin(5 * t[j]) - np.sin(5 * t[j - n_window])) / 5 + 2.0 * n_window * dt
        # trapezoid rule: error <= T dt^2 max|f''| / 12 = 0.05 * 1e-6 * 25 / 12
        assert abs(rho - exact) < 0.05 * dt**2 * 25 / 12 * 1.01


def test_window_integral_is_second_order() -> None:
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        n_window = round(0.05 / dt)
        t = np.arange(3 * n_window) * dt
        outs = _run_window(np.zeros((len(t), 1)), np.exp(3 * t), dt, n_window)
        j = len(t) - 1
        exact = (np.exp(3 * t[j]) - np.exp(3 * t[j - n_window])) / 3
        errs.append(abs(outs[j][1] - exact))
    slopes = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(slopes > 1.9), slopes


def test_normalization_matches_paper_definition() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        dphi = rng.normal(size=7) * rng.uniform(0.01, 10)
        rho = rng.normal()
        omega, c = normalize(jnp.asarray(dphi), jnp.asarray(rho))
        m = 1.0 + dphi @ dphi
        np.testing.assert_allclose(omega, dphi / m, rtol=1e-15)
        np.testing.assert_allclose(c, rho / m, rtol=1e-15)
        assert np.linalg.norm(omega) <= 0.5 + 1e-15  # eq:normalized_regressor_bound


def test_informativity_matches_svd() -> None:
    rng = np.random.default_rng(1)
    omega = rng.normal(size=(30, 6))
    filled = np.ones(30, dtype=bool)
    filled[25:] = False
    stack = ReplayStack(jnp.asarray(omega), jnp.zeros(30), jnp.asarray(filled))
    smin, cond = informativity(stack)
    sv = np.linalg.svd(omega[:25].T, compute_uv=False)
    np.testing.assert_allclose(float(smin), sv[-1], rtol=1e-10)
    np.testing.assert_allclose(float(cond), sv[0] / sv[-1], rtol=1e-10)
    empty = ReplayStack.empty(5, 6)
    assert float(informativity(empty)[0]) == 0.0
    assert np.isinf(float(informativity(empty)[1]))


def test_fill_policy_stops_at_k_and_maximize_never_lowers_sigma() -> None:
    rng = np.random.default_rng(2)
    k, n = 12, 4
    rows = rng.normal(size=(60, n))
    stack = ReplayStack.empty(k, n)
    rec = jax.jit(record, static_argnames="policy")
    for r in rows:
        stack = rec(stack, jnp.asarray(r), jnp.asarray(1.0), jnp.asarray(True), policy="fill")
    np.testing.assert_array_equal(np.asarray(stack.omega), rows[:k])
    stack = ReplayStack.empty(k, n)
    sig = []
    for r in rows:
        stack = rec(stack, jnp.asarray(r), jnp.asarray(1.0), jnp.asarray(True), policy="maximize")
        sig.append(float(informativity(stack)[0]))
    assert np.all(np.diff(sig[k:]) >= -1e-14)
    assert sig[-1] > sig[k - 1]
    with pytest.raises(ValueError, match="recording policy"):
        record(stack, jnp.zeros(n), jnp.asarray(0.0), jnp.asarray(True), "sometimes")


def test_select_informative_beats_random_subsets() -> None:
    rng = np.random.default_rng(3)
    # An ill-conditioned bank: most windows excite only two directions.
    bank = rng.normal(size=(300, 5)) * np.array([1.0, 1.0, 0.05, 0.05, 0.02])
    stack = select_informative(jnp.asarray(bank), jnp.zeros(300), 40)
    chosen = float(informativity(stack)[0])
    for _ in range(20):
        idx = rng.choice(300, 40, replace=False)
        assert chosen > np.linalg.svd(bank[idx], compute_uv=False)[-1]
    with pytest.raises(ValueError, match="data bank size"):
        select_informative(jnp.asarray(bank[:10]), jnp.zeros(10), 40)
