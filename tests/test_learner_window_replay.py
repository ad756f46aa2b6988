"""Window integrals and the replay stack against direct computations."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ptirl.learner import (
    ReplayStack,
    informativity,
    normalize,
    select_informative,
    window_init,
    window_push,
)
from ptirl.learner.replay import best_swap, cannot_improve, record, ritz_bounds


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


@pytest.mark.slow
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


# --------------------------------------------------------------------------- the screen


def _scan(step, stack: ReplayStack, rows: np.ndarray) -> ReplayStack:
    """``step(stack, ω, c)`` over the rows (targets = row index, to see which row sits where)."""

    def body(st: ReplayStack, row: tuple[jnp.ndarray, jnp.ndarray]) -> tuple[ReplayStack, None]:
        return step(st, row[0], row[1]), None

    targets = jnp.arange(len(rows), dtype=jnp.float64)
    return jax.jit(lambda st: jax.lax.scan(body, st, (jnp.asarray(rows), targets))[0])(stack)


def _banks() -> list[np.ndarray]:
    """Banks that make near-ties: ill-conditioned, repeated windows, an offer equal to a
    stored window, and a low-rank bank (σ_min = 0 throughout)."""
    rng = np.random.default_rng(11)
    scaled = rng.normal(size=(400, 6)) * np.array([1.0, 0.8, 0.3, 0.1, 0.05, 0.02])
    repeated = np.repeat(rng.normal(size=(80, 6)), 5, axis=0)
    rng.shuffle(repeated)
    low_rank = rng.normal(size=(300, 3)) @ rng.normal(size=(3, 6))
    return [0.1 * scaled, 0.1 * repeated, 0.1 * low_rank]


@pytest.mark.parametrize(
    ("bank", "skip_range"),
    list(zip(_banks(), [(0.2, 1.0), (0.05, 1.0), (0.0, 0.0)], strict=True)),
    ids=["ill-conditioned", "repeated", "low-rank"],
)
def test_the_screened_maximize_policy_keeps_exactly_the_unscreened_stack(
    bank: np.ndarray, skip_range: tuple[float, float]
) -> None:
    """Two passes of the shipped ``"maximize"`` policy give, bit for bit, the stack of the
    policy without the screen, and the screen does skip offers (it is not vacuous). On the
    low-rank bank σ_min = 0 and every candidate ties with it: the margin keeps every offer."""
    k = 20
    start = ReplayStack(
        jnp.asarray(bank[:k]), -jnp.arange(1, k + 1, dtype=jnp.float64), jnp.ones(k, dtype=bool)
    )
    rows = np.concatenate([bank[k:], bank])
    shipped = _scan(lambda st, w, c: record(st, w, c, jnp.asarray(True), "maximize"), start, rows)
    plain = _scan(lambda st, w, c: best_swap(st, w, c), start, rows)
    np.testing.assert_array_equal(np.asarray(shipped.omega), np.asarray(plain.omega))
    np.testing.assert_array_equal(np.asarray(shipped.target), np.asarray(plain.target))

    # count the offers the screen skips on the unscreened path's stacks, and check that each
    # skipped offer is one the unscreened policy also declines
    def step(st: ReplayStack, row: tuple[jnp.ndarray, jnp.ndarray]) -> Any:
        nxt = best_swap(st, row[0], row[1])
        kept = jnp.all(nxt.omega == st.omega)
        return nxt, (cannot_improve(st, row[0]), kept)

    _, (skipped, kept) = jax.jit(
        lambda st: jax.lax.scan(step, st, (jnp.asarray(rows), jnp.zeros(len(rows))))
    )(start)
    skipped, kept = np.asarray(skipped), np.asarray(kept)
    assert np.all(kept[skipped])
    low, high = skip_range
    share = float(skipped.mean())
    assert (low < share <= high) if high > 0 else share == 0.0, share


def test_the_screen_works_for_a_one_function_basis() -> None:
    """N = 1: the compression is the candidate itself; the stack is the unscreened one."""
    rows = 0.1 * np.random.default_rng(5).normal(size=(120, 1))
    start = ReplayStack(jnp.asarray(rows[:8]), jnp.zeros(8), jnp.ones(8, dtype=bool))
    shipped = _scan(lambda s, w, c: record(s, w, c, jnp.asarray(True), "maximize"), start, rows)
    plain = _scan(lambda s, w, c: best_swap(s, w, c), start, rows)
    np.testing.assert_array_equal(np.asarray(shipped.omega), np.asarray(plain.omega))
    assert not np.array_equal(np.asarray(shipped.omega), rows[:8])  # offers were taken
    stack = select_informative(jnp.asarray(rows), jnp.zeros(120), 8)
    assert float(informativity(stack)[0]) > float(informativity(start)[0])


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(
    st.integers(min_value=0, max_value=2**31 - 1),
    st.integers(min_value=6, max_value=14),
    st.floats(min_value=1e-3, max_value=1.0),
)
def test_the_screen_s_bound_is_an_upper_bound_on_every_candidate(
    seed: int, k: int, spread: float
) -> None:
    """Rayleigh-Ritz: the 2×2 bound of each candidate is at least its smallest eigenvalue
    (NumPy's, computed independently), and a skipped offer has no candidate above σ_min²."""
    rng = np.random.default_rng(seed)
    n = 5
    scale = spread ** np.arange(n)  # from well- to ill-conditioned
    omega = rng.normal(size=(k, n)) * scale
    new = rng.normal(size=n) * scale
    stack = ReplayStack(jnp.asarray(omega), jnp.zeros(k), jnp.ones(k, dtype=bool))
    bound, lam_g = (np.asarray(v) for v in ritz_bounds(stack, jnp.asarray(new)))
    gram = omega.T @ omega
    cands = gram[None] - np.einsum("ki,kj->kij", omega, omega) + np.outer(new, new)[None]
    lam = np.linalg.eigvalsh(cands)[:, 0]
    tol = 1e-12 * np.abs(lam_g[-1])
    assert np.all(bound >= lam - tol)
    np.testing.assert_allclose(lam_g, np.linalg.eigvalsh(gram), rtol=1e-10, atol=tol)
    if bool(cannot_improve(stack, jnp.asarray(new))):
        assert np.all(lam < np.linalg.eigvalsh(gram)[0])
