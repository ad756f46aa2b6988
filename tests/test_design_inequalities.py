"""The scalar lemmas of the proofs, checked by hypothesis, and their sharpness."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import optimize

from ptirl.design import (
    coercive_high_coefficient,
    coercive_low_coefficient,
    optimized_young_constant,
    perturbed_power_bound,
    power_sum_bounds,
    replay_coercivity_bounds,
    replay_sigma_min,
    signed_power,
    two_power_root,
)

reals = st.floats(-1e3, 1e3, allow_nan=False, allow_subnormal=False)
gammas = st.floats(0.05, 5.0)


def test_signed_power_values():
    x = np.array([-8.0, -1.0, -0.25, 0.0, 0.25, 1.0, 8.0])
    out = signed_power(x, 1 / 3)
    assert out.dtype == np.float64
    np.testing.assert_allclose(out, np.cbrt(x), rtol=1e-15)
    np.testing.assert_array_equal(signed_power(x, 1.0), x)
    np.testing.assert_allclose(signed_power(x, 2.0), x * np.abs(x), rtol=1e-15)
    assert signed_power(0.0, 0.5) == 0.0
    assert signed_power(np.float32(2.0), 0.5).dtype == np.float64


@settings(max_examples=300, deadline=None)
@given(x=reals, g=gammas)
def test_signed_power_is_odd_and_sign_preserving(x, g):
    assert signed_power(-x, g) == -signed_power(x, g)
    assert x * signed_power(x, g) >= 0.0
    assert abs(signed_power(x, g)) == pytest.approx(abs(x) ** g, rel=1e-15)


@settings(max_examples=1000, deadline=None)
@given(z=reals, eps=reals, g=gammas)
def test_perturbed_power_inequality(z, eps, g):
    # eq:perturbed_power: z ⌈-z+ε⌋^γ <= -2^-(γ+1)|z|^(γ+1) + (1 + 2·3^γ)|ε|^(γ+1).
    lhs = z * signed_power(-z + eps, g)
    rhs = perturbed_power_bound(z, eps, g)
    scale = abs(z) ** (g + 1) + abs(eps) ** (g + 1)
    assert lhs <= rhs + 1e-12 * scale


@settings(max_examples=300, deadline=None)
@given(z=reals, g=gammas)
def test_exact_signed_power_identity(z, g):
    # eq:exact_signed_power_identity: z ⌈-z⌋^γ = -|z|^(γ+1).
    assert z * signed_power(-z, g) == pytest.approx(-(abs(z) ** (g + 1)), rel=1e-14)


def test_perturbed_power_bound_vectorised():
    z = np.linspace(-3, 3, 61)[:, None]
    eps = np.linspace(-1, 1, 21)[None, :]
    lhs = z * signed_power(-z + eps, 0.5)
    rhs = perturbed_power_bound(z, eps, 0.5)
    assert rhs.shape == (61, 21)
    assert np.all(lhs <= rhs + 1e-12)


@st.composite
def replay_stacks(draw):
    n = draw(st.integers(1, 6))
    k = draw(st.integers(n, 4 * n + 6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    scale = draw(st.floats(1e-3, 10.0))
    omega = rng.normal(size=(n, k)) * scale
    w = rng.normal(size=n) * draw(st.floats(1e-3, 1e3))
    return omega, w


@settings(max_examples=300, deadline=None)
@given(stack=replay_stacks(), g1=st.floats(0.01, 0.99), g2=st.floats(1.0, 5.0))
def test_replay_coercivity(stack, g1, g2):
    omega, w = stack
    s_min = replay_sigma_min(omega)
    assume(s_min > 1e-8 * np.linalg.norm(omega))  # full row rank, numerically
    # Independent σ_min: the square root of the smallest eigenvalue of Ω Ωᵀ.
    assert s_min == pytest.approx(math.sqrt(np.linalg.eigvalsh(omega @ omega.T)[0]), rel=1e-6)
    b = replay_coercivity_bounds(omega, w, g1, g2)
    assert b.low_sum >= b.low_bound * (1 - 1e-12)  # eq:coercive_low
    assert b.high_sum >= b.high_bound * (1 - 1e-12)  # eq:coercive_high


@pytest.mark.parametrize(("g1", "g2"), [(0.5, 2.0), (0.1, 3.5)])
def test_replay_coercivity_constants_are_sharp(g1, g2):
    # eq:coercive_low is an equality for Ω = σ I and W along an axis; eq:coercive_high is
    # an equality when all k projections are equal (Ω = σ/√k · 1ᵀ, N = 1).
    sigma, n = 0.3, 4
    b = replay_coercivity_bounds(sigma * np.eye(n), np.array([2.0, 0, 0, 0]), g1, g2)
    assert b.low_sum == pytest.approx(b.low_bound, rel=1e-14)
    k = 50
    b = replay_coercivity_bounds(np.full((1, k), sigma / math.sqrt(k)), np.array([1.7]), g1, g2)
    assert b.high_sum == pytest.approx(b.high_bound, rel=1e-13)
    assert coercive_high_coefficient(sigma, k, g2) == pytest.approx(
        k ** ((1 - g2) / 2) * sigma ** (g2 + 1), rel=1e-15
    )
    assert coercive_low_coefficient(sigma, g1) == pytest.approx(sigma ** (g1 + 1), rel=1e-15)


def test_replay_sigma_min_rejects_wide_or_bad_stacks():
    with pytest.raises(ValueError, match="Omega_bar has shape"):
        replay_sigma_min(np.ones((5, 3)))  # k < N
    with pytest.raises(ValueError, match="non-finite"):
        replay_sigma_min(np.array([[1.0, np.nan]]))
    with pytest.raises(ValueError, match="W has shape"):
        replay_coercivity_bounds(np.eye(3), np.ones(2), 0.5, 2.0)


@settings(max_examples=500, deadline=None)
@given(
    # Subnormal inputs are excluded: their powers lose relative precision, so the equality
    # case a = b would be decided by rounding (hypothesis found a = b = 2.2e-311).
    a=st.floats(0.0, 1e4, allow_subnormal=False),
    b=st.floats(0.0, 1e4, allow_subnormal=False),
    mu=st.floats(0.01, 0.99),
    nu=st.floats(1.01, 5.0),
)
def test_power_sum(a, b, mu, nu):
    low_mu, low_nu = power_sum_bounds(a, b, mu, nu)
    scale_mu = (a + b) ** mu
    scale_nu = (a + b) ** nu
    assert a**mu + b**mu >= low_mu - 1e-13 * scale_mu
    assert a**nu + b**nu >= low_nu - 1e-13 * scale_nu


def test_power_sum_equality_cases():
    low_mu, low_nu = power_sum_bounds(np.array([3.0, 2.0]), np.array([0.0, 2.0]), 0.75, 1.5)
    assert low_mu[0] == pytest.approx(3.0**0.75, rel=1e-15)  # b = 0: subadditivity is tight
    assert low_nu[1] == pytest.approx(2 * 2.0**1.5, rel=1e-15)  # a = b: Jensen is tight
    with pytest.raises(ValueError, match=r"a and b must be in \[0, inf\)"):
        power_sum_bounds(-1.0, 1.0, 0.75, 1.5)


@pytest.mark.parametrize("p", [1.05, 1.5, 2.0, 3.0, 6.0])
@pytest.mark.parametrize("b", [0.01, 1.0, 50.0])
@pytest.mark.parametrize("c", [0.0, 0.3, 7.0])
def test_optimized_young_constant_is_the_maximum(p, b, c):
    # max_{s>=0} (c s - b s^p): cs - bs^p < 0 beyond s = (c/b)^(1/(p-1)), so that is a bracket.
    const = float(optimized_young_constant(p, b, c))
    if c == 0.0:
        assert const == 0.0
        return
    top = (c / b) ** (1 / (p - 1))
    res = optimize.minimize_scalar(
        lambda s: -(c * s - b * s**p), bounds=(0.0, top), method="bounded", options={"xatol": 1e-12}
    )
    assert const == pytest.approx(-res.fun, rel=1e-9)


@settings(max_examples=500, deadline=None)
@given(
    p=st.floats(1.01, 6.0),
    b=st.floats(1e-3, 1e3),
    c=st.floats(0.0, 1e3),
    s=st.floats(0.0, 1e3),
)
def test_optimized_young_inequality(p, b, c, s):
    # eq:optimized_Young: c s <= b s^p + constant, for all s >= 0.
    const = float(optimized_young_constant(p, b, c))
    assert c * s <= (b * s**p + const) * (1 + 1e-12)


def test_optimized_young_cannot_be_smaller():
    # 0.9 × the constant fails at the maximiser s* = (c/(b p))^(1/(p-1)).
    p, b, c = 2.5, 0.7, 3.0
    s_star = (c / (b * p)) ** (1 / (p - 1))
    const = float(optimized_young_constant(p, b, c))
    assert c * s_star == pytest.approx(b * s_star**p + const, rel=1e-14)
    assert c * s_star > b * s_star**p + 0.9 * const


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: signed_power(1.0, 0.0), "gamma"),
        (lambda: perturbed_power_bound(1.0, 1.0, -1.0), "gamma"),
        (lambda: optimized_young_constant(1.0, 1.0, 1.0), "p"),
        (lambda: optimized_young_constant(2.0, 0.0, 1.0), "b"),
        (lambda: power_sum_bounds(1.0, 1.0, 1.0, 1.5), "mu"),
        (lambda: power_sum_bounds(1.0, 1.0, 0.5, 1.0), "nu"),
        (lambda: coercive_low_coefficient(0.0, 0.5), "sigma_min"),
        (lambda: two_power_root(1e-6, 0.01, 1e-6, 0.02, 1e12), "rhs"),  # root beyond float64
    ],
)
def test_rejects(call, name):
    with pytest.raises(ValueError, match=rf"^{name} = "):
        call()


def test_two_power_root_underflow_is_bounded():
    # A root below the smallest normal float64 comes back as a number not above it.
    s = two_power_root(1e6, 0.05, 1.0, 2.0, 1e-12)
    assert 0.0 <= s <= np.finfo(np.float64).tiny
