"""Γ-normalised settling times against quadrature and ODE integration."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from ptirl.design import gamma_normalization, two_power_integral, two_power_time_bound

QUAD = {"epsabs": 0.0, "epsrel": 1e-12, "limit": 200}


def quad_normalization(p: float, q: float, r: float, alpha: float, beta: float) -> float:
    """∫_0^∞ (α s^p + β s^q)^(-r) ds by quadrature, split at the balance point.

    Below the balance point s_x = (α/β)^(1/(q-p)) the integrand is s^(-pr) times a smooth
    factor; above it, after s = s_x/u, it is u^(qr-2) times a smooth factor on (0, 1]. Both
    algebraic end-point singularities go to QUADPACK's 'alg' weight.
    """
    s_x = (alpha / beta) ** (1.0 / (q - p))
    low, _ = integrate.quad(
        lambda s: (alpha + beta * s ** (q - p)) ** (-r),
        0.0,
        s_x,
        weight="alg",
        wvar=(-p * r, 0.0),
        **QUAD,
    )
    high, _ = integrate.quad(
        lambda u: s_x ** (1.0 - q * r) * (alpha * s_x ** (p - q) * u ** (q - p) + beta) ** (-r),
        0.0,
        1.0,
        weight="alg",
        wvar=(q * r - 2.0, 0.0),
        **QUAD,
    )
    return low + high


def _normalization_cases() -> list[tuple[float, float, float, float, float]]:
    cases = []
    for p, q in [
        (0.2, 1.5),
        (0.5, 2.0),
        (0.75, 1.5),
        (0.9, 1.1),
        (0.3, 4.0),
        (1.2, 3.0),
        (0.05, 0.4),
    ]:
        lo, hi = 1.0 / q, 1.0 / p  # r must satisfy p r < 1 < q r
        for frac in (0.1, 0.5, 0.9):
            r = lo + frac * (hi - lo)
            for alpha, beta in itertools.product((0.05, 1.0, 30.0), (0.2, 1.0, 400.0)):
                cases.append((p, q, r, alpha, beta))
    return cases


@pytest.mark.parametrize(("p", "q", "r", "alpha", "beta"), _normalization_cases())
def test_gamma_normalization_equals_the_integral(p, q, r, alpha, beta):
    assert gamma_normalization(p, q, r, alpha, beta) == pytest.approx(
        quad_normalization(p, q, r, alpha, beta), rel=1e-9
    )


@settings(max_examples=100, deadline=None)
@given(
    p=st.floats(0.05, 0.95),
    dq=st.floats(0.1, 3.0),
    frac=st.floats(0.05, 0.95),
    alpha=st.floats(1e-3, 1e3),
    beta=st.floats(1e-3, 1e3),
    c=st.floats(1e-3, 1e3),
)
def test_gamma_normalization_common_scaling(p, dq, frac, alpha, beta, c):
    # rem:normalized_comparison_interpretation: (α, β) -> (cα, cβ) gives γ -> c^(-r) γ.
    q = max(p + dq, 1.0 + dq)
    r = 1.0 / q + frac * (1.0 / p - 1.0 / q)
    base = gamma_normalization(p, q, r, alpha, beta)
    assert gamma_normalization(p, q, r, c * alpha, c * beta) == pytest.approx(
        c ** (-r) * base, rel=1e-12
    )


TWO_POWER = list(
    itertools.product(
        (0.1, 0.5, 0.9),  # gamma1
        (1.2, 2.0, 4.0),  # gamma2
        (0.3, 1.0, 25.0),  # a
        (0.05, 1.0, 60.0),  # b
    )
)


@pytest.mark.parametrize(("g1", "g2", "a", "b"), TWO_POWER)
def test_time_bound_is_the_r1_normalization(g1, g2, a, b):
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    assert two_power_time_bound(a, b, g1, g2) == pytest.approx(
        gamma_normalization(mu, nu, 1.0, a, b), rel=1e-13
    )
    assert two_power_integral(a, b, g1, g2, math.inf) == pytest.approx(
        two_power_time_bound(a, b, g1, g2), rel=1e-13
    )


@pytest.mark.parametrize(("g1", "g2", "a", "b"), TWO_POWER)
@pytest.mark.parametrize("y_factor", [1e-3, 0.5, 1.0, 3.0, 1e3])
def test_finite_integral_against_quadrature(g1, g2, a, b, y_factor):
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    y_x = (a / b) ** (1.0 / (nu - mu))  # where the two powers balance
    y0 = y_factor * y_x
    # [0, min(y0, y_x)]: s^(-μ) times a smooth factor; beyond y_x, smooth in t = log s.
    y_mid = min(y0, y_x)
    ref, _ = integrate.quad(
        lambda s: 1.0 / (a + b * s ** (nu - mu)), 0.0, y_mid, weight="alg", wvar=(-mu, 0.0), **QUAD
    )
    if y0 > y_x:
        tail, _ = integrate.quad(
            lambda t: math.exp(t) / (a * math.exp(mu * t) + b * math.exp(nu * t)),
            math.log(y_x),
            math.log(y0),
            **QUAD,
        )
        ref += tail
    assert two_power_integral(a, b, g1, g2, y0) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize(("g1", "g2", "a", "b"), TWO_POWER[::4])
def test_finite_integral_increases_to_the_uniform_bound(g1, g2, a, b):
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    bound = two_power_time_bound(a, b, g1, g2)
    y0 = np.geomspace(1e-8, 1e14, 200)
    values = np.array([two_power_integral(a, b, g1, g2, y) for y in y0])
    gap = bound - values
    steps = np.diff(values)
    assert np.all(steps >= 0.0)
    assert np.all(steps[gap[1:] > 1e-10 * bound] > 0.0)  # strictly, until rounding saturates
    assert np.all(values < bound * (1 + 1e-14))
    # Exact tails: the missing part ∫_{y0}^∞ is below ∫_{y0}^∞ ds/(b s^ν), and the whole
    # integral up to y0 is below ∫_0^{y0} ds/(a s^μ). The gap is a difference of two numbers
    # close to the bound, so it carries an absolute rounding error of a few ulp of the bound.
    assert np.all(gap <= y0 ** (1 - nu) / (b * (nu - 1)) * (1 + 1e-9) + 1e-12 * bound)
    assert np.all(values <= y0 ** (1 - mu) / (a * (1 - mu)) * (1 + 1e-9))
    # Convergence: far enough out, the exact tail bound forces the gap below 1e-9 of the bound.
    y_far = (0.5e-9 * bound * b * (nu - 1)) ** (1 / (1 - nu))
    assert 0.0 <= bound - two_power_integral(a, b, g1, g2, y_far) <= 1e-9 * bound
    assert two_power_integral(a, b, g1, g2, 0.0) == 0.0


@pytest.mark.parametrize(
    ("a", "b", "g1", "g2", "y0"),
    [
        (1.0, 1.0, 0.5, 2.0, 3.0),
        (2.5, 0.1, 0.2, 1.5, 40.0),
        (0.3, 4.0, 0.8, 3.0, 0.7),
        (5.0, 5.0, 0.5, 2.0, 1e3),
    ],
)
def test_hitting_time_of_the_ode(a, b, g1, g2, y0):
    # ẏ = -a y^μ - b y^ν reaches y_end at t = ∫_{y_end}^{y0} ds/(a s^μ + b s^ν).
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    y_end = 1e-6 * min(y0, 1.0)

    def hit(t, y):
        return y[0] - y_end

    hit.terminal = True  # type: ignore[attr-defined]
    sol = integrate.solve_ivp(
        lambda t, y: [-a * max(y[0], 0.0) ** mu - b * max(y[0], 0.0) ** nu],
        (0.0, 10.0 * two_power_time_bound(a, b, g1, g2)),
        [y0],
        method="LSODA",
        events=hit,
        rtol=1e-11,
        atol=1e-14 * y_end,
    )
    assert sol.status == 1, "the event y = y_end was not reached"
    t_hit = sol.t_events[0][0]
    expected = two_power_integral(a, b, g1, g2, y0) - two_power_integral(a, b, g1, g2, y_end)
    assert t_hit == pytest.approx(expected, rel=1e-6)
    assert t_hit < two_power_time_bound(a, b, g1, g2)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"p": 0.0}, "p"),
        ({"q": 0.4}, "q"),  # q <= p
        ({"r": 3.0}, "p*r"),  # p r >= 1
        ({"r": 0.1}, "q*r"),  # q r <= 1
        ({"alpha": -1.0}, "alpha"),
        ({"beta": math.nan}, "beta"),
    ],
)
def test_gamma_normalization_rejects(kwargs, name):
    args = {"p": 0.5, "q": 2.0, "r": 1.0, "alpha": 1.0, "beta": 1.0} | kwargs
    with pytest.raises(ValueError, match=rf"^{re_escape(name)} = "):
        gamma_normalization(**args)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"gamma1": 1.0}, "gamma1"),
        ({"gamma1": 0.0}, "gamma1"),
        ({"gamma2": 1.0}, "gamma2"),
        ({"a": 0.0}, "a"),
        ({"b": math.inf}, "b"),
        ({"y0": -1.0}, "y0"),
        ({"y0": math.nan}, "y0"),
    ],
)
def test_two_power_integral_rejects(kwargs, name):
    args = {"a": 1.0, "b": 1.0, "gamma1": 0.5, "gamma2": 2.0, "y0": 1.0} | kwargs
    with pytest.raises(ValueError, match=rf"^{name} = "):
        two_power_integral(**args)


def re_escape(text: str) -> str:
    import re

    return re.escape(text)
