"""Deadline allocation, λx and α_c: paper numbers, independent settling checks, the window lemma."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from ptirl.design import (
    C_mu_nu,
    DesignParameters,
    DesignResult,
    Ibar_x,
    Lambda_X,
    alpha_closed,
    alpha_exact,
    alpha_practical,
    coercive_high_coefficient,
    coercive_low_coefficient,
    deadline_allocation,
    design,
    gamma_normalization,
    lambda_x,
    lambda_x_terms,
    replay_coefficients,
    rho_state_window,
    rho_state_window_terms,
    state_penalty_constants,
    two_power_time_bound,
)

# The paper's §VI numbers (sec:simulation) and the lead's hand computation (SPEC §2).
PAPER = {
    2.2: {"T_W": 0.555, "T_X": 1.295, "lambda_x": 4.137109e1, "alpha_c": 1.064897e4},
    10.0: {"T_W": 2.895, "T_X": 6.755, "lambda_x": 7.931245, "alpha_c": 2.876914e3},
}
LEAD = {
    2.2: {
        "Lambda_X": 4.149977,
        "rho_gamma1_T": 0.1671851,
        "critic": 10648.97,
        "closed_loop_low": 3032.78,
        "closed_loop_high": 8652.95,
        "binding": "critic",
    },
    10.0: {
        "critic": 2041.51,
        "closed_loop_low": 335.249,
        "closed_loop_high": 2876.915,
        "binding": "closed_loop_high",
    },
}


# --------------------------------------------------------------------------- paper numbers


@pytest.mark.parametrize("T_p", sorted(PAPER))
def test_reproduces_the_paper(T_p):
    r = design(DesignParameters(deadline=T_p))
    for key, value in PAPER[T_p].items():
        assert getattr(r, key) == pytest.approx(value, rel=1e-6), key
    lead = LEAD[T_p]
    for key in ("critic", "closed_loop_low", "closed_loop_high"):
        assert r.alpha_bounds[key] == pytest.approx(lead[key], rel=5e-6), key
    for key in ("Lambda_X", "rho_gamma1_T"):
        if key in lead:
            assert getattr(r, key) == pytest.approx(lead[key], rel=5e-7)
    assert r.alpha_binding == lead["binding"]
    assert r.alpha_c == max(r.alpha_bounds.values())
    # SPEC §2: the ρ minimum is its second (energy) term; λx binds on its low-power term.
    assert r.rho_binding == "energy"
    assert r.lambda_binding == "low"
    total = r.T_E + r.T_W + r.T + r.T_X
    assert total == pytest.approx(T_p, rel=1e-15)
    assert r.informative


def test_paper_critic_deadline_reached_in_time_by_the_ode():
    # With α_c from the design, V̇_c = -(1-θ_W)(h1 V^μ + h2 V^ν) from a huge V_c(0) must
    # reach (numerically) zero before T_W: the critic half of the deadline, integrated.
    for T_p in PAPER:
        r = design(DesignParameters(deadline=T_p))
        p = r.parameters
        c_low, c_high = replay_coefficients(r.sigma_min, r.k, p.gamma1, p.gamma2)
        h1 = (1 - p.theta_w) * c_low * (2 * r.alpha_c) ** r.mu
        h2 = (1 - p.theta_w) * c_high * (2 * r.alpha_c) ** r.nu

        def rhs(t, z, h1=h1, h2=h2, mu=r.mu, nu=r.nu):
            # z = log V keeps the huge initial value and the approach to 0 well scaled; the
            # clip only guards trial steps that overshoot far past the terminal event.
            zc = min(max(z[0], -200.0), 200.0)
            return [-(h1 * math.exp((mu - 1) * zc) + h2 * math.exp((nu - 1) * zc))]

        def small(t, z):
            return z[0] - math.log(1e-12)

        small.terminal = True  # type: ignore[attr-defined]
        sol = integrate.solve_ivp(
            rhs, (0.0, r.T_W), [math.log(1e12)], events=small, rtol=1e-10, atol=1e-12
        )
        assert sol.status == 1
        assert sol.t_events[0][0] < r.T_W


# --------------------------------------------------------------------------- allocation


@settings(max_examples=200, deadline=None)
@given(
    t_e=st.floats(0.0, 5.0),
    t=st.floats(1e-3, 1.0),
    slack=st.floats(1e-6, 50.0),
    chi=st.floats(1e-6, 1 - 1e-6),
)
def test_allocation_adds_up(t_e, t, slack, chi):
    t_p = t_e + t + slack
    t_w, t_x = deadline_allocation(t_p, t_e, t, chi)
    assert t_w > 0
    assert t_x > 0
    assert t_e + t_w + t + t_x == pytest.approx(t_p, rel=1e-12)
    assert t_w / (t_w + t_x) == pytest.approx(chi, rel=1e-9)


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        ((0.35, 0.3, 0.05, 0.3), r"T_p = 0\.35 must exceed T_E \+ T = 0\.35"),
        ((0.2, 0.3, 0.05, 0.3), r"T_p = 0\.2 must exceed T_E \+ T = 0\.35"),
        ((2.2, -0.1, 0.05, 0.3), r"T_E = -0\.1 .*\[0, inf\)"),
        ((2.2, 0.3, 0.0, 0.3), r"T = 0 .*\(0, inf\)"),
        ((2.2, 0.3, 0.05, 1.0), r"chi = 1 .*\(0, 1\)"),
        ((2.2, 0.3, 0.05, 0.0), r"chi = 0 .*\(0, 1\)"),
        ((math.nan, 0.3, 0.05, 0.3), r"T_p = nan"),
    ],
)
def test_allocation_rejects(args, pattern):
    with pytest.raises(ValueError, match=pattern):
        deadline_allocation(*args)


# --------------------------------------------------------------------------- closed-loop pieces


@pytest.mark.parametrize(("mu", "nu"), [(0.75, 1.5), (0.55, 1.1), (0.95, 3.0), (0.1, 1.05)])
def test_C_mu_nu_is_the_unit_two_power_integral(mu, nu):
    # ∫_0^1 ds/(s^μ + s^ν) and, with s = 1/u, ∫_1^∞ = ∫_0^1 u^(ν-2) du/(1 + u^(ν-μ)).
    tol = {"epsabs": 0.0, "epsrel": 1e-12, "limit": 200}

    def f(u):
        return 1 / (1 + u ** (nu - mu))

    ref = integrate.quad(f, 0, 1, weight="alg", wvar=(-mu, 0), **tol)[0]
    ref += integrate.quad(f, 0, 1, weight="alg", wvar=(nu - 2, 0), **tol)[0]
    assert C_mu_nu(mu, nu) == pytest.approx(ref, rel=1e-9)
    assert C_mu_nu(mu, nu) == pytest.approx(gamma_normalization(mu, nu, 1, 1, 1), rel=1e-13)


@pytest.mark.parametrize(("theta_J", "T_X"), [(0.1, 1.295), (0.5, 0.01), (0.9, 100.0)])
def test_Lambda_X_meets_T_X_exactly(theta_J, T_X):
    # With coefficients (1-θ_J)Λ_X on both powers the uniform bound is exactly T_X.
    lam = Lambda_X(0.75, 1.5, theta_J, T_X)
    c = (1 - theta_J) * lam
    assert gamma_normalization(0.75, 1.5, 1, c, c) == pytest.approx(T_X, rel=1e-13)
    assert two_power_time_bound(c, c, 0.5, 2.0) == pytest.approx(T_X, rel=1e-13)


def test_Ibar_x_and_penalty_constants():
    assert Ibar_x(0.05, 1.0, 2.0) == pytest.approx(0.2, rel=1e-15)
    assert Ibar_x(0.1, 3.0, 0.5) == pytest.approx(0.075, rel=1e-15)
    assert state_penalty_constants(0.6, 0.04, 0.5, 1.5, 1.0) == (0.6, 0.04)
    c1, c2 = state_penalty_constants(0.6, 0.04, 0.5, 1.5, 4.0)
    assert (c1, c2) == (pytest.approx(0.3), pytest.approx(0.005))


def _piecewise_linear_integrals(knots: np.ndarray, h: float, g: float) -> tuple[float, float]:
    """Exact ∫y and ∫y^g of the linear interpolant of ``knots`` (spacing h, all >= 0).

    On a segment from ya to yb, ∫ y^g = h m^g (1 - q^(g+1)) / ((g+1)(1 - q)) with
    m = max(ya, yb), q = min/m; written this way it neither underflows nor cancels.
    """
    ya, yb = knots[:-1], knots[1:]
    int_y = float(np.sum(h * (ya + yb) / 2))
    m = np.maximum(ya, yb)
    q = np.divide(np.minimum(ya, yb), m, out=np.ones_like(m), where=m > 0)
    near_flat = q > 1 - 1e-6
    ratio = np.where(
        near_flat,
        ((1 + q) / 2) ** g,  # the mean value, exact to O((1-q)^2)
        (1 - q ** (g + 1)) / ((g + 1) * np.where(near_flat, 0.5, 1 - q)),
    )
    return int_y, float(np.sum(h * m**g * ratio))


@settings(max_examples=400, deadline=None)
@given(
    g1=st.floats(0.05, 0.95),
    T=st.floats(1e-2, 5.0),
    L=st.floats(1e-2, 100.0),
    y0_frac=st.floats(0.0, 2.0),
    slopes=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=40),
    slack=st.floats(1.0, 100.0),
)
def test_low_window_lemma_on_lipschitz_signals(g1, T, L, y0_frac, slopes, slack):
    # lem:low_window (eq:low_integral_bound): ∫ y^γ1 >= ρ (∫ y)^μ for y >= 0, |ẏ| <= L,
    # ∫ y <= Ī. The knots follow slopes in [-L, L], clipped at 0 (clipping only flattens).
    h = T / len(slopes)
    knots = [y0_frac * L * T]
    for s in slopes:
        knots.append(max(0.0, knots[-1] + s * L * h))
    int_y, int_yg = _piecewise_linear_integrals(np.asarray(knots), h, g1)
    rho = rho_state_window(g1, T, L, max(int_y, 1e-300) * slack)
    mu = (g1 + 1) / 2
    assert int_yg >= rho * int_y**mu * (1 - 1e-9)


@pytest.mark.parametrize("g1", [0.2, 0.5, 0.8])
@pytest.mark.parametrize("height", [1e-3, 0.05, 0.3, 5.0])
def test_low_window_lemma_on_steepest_tents(g1, height):
    # The most concentrated admissible signal: a tent of slope ±L at the window centre.
    # Both branches of ρ are exercised (derivative-limited for low tents, energy for high).
    T, L = 1.0, 1.0
    n = 4001
    t = np.linspace(0, T, n)
    y = np.maximum(0.0, height * L - L * np.abs(t - T / 2))
    int_y, int_yg = _piecewise_linear_integrals(y, t[1] - t[0], g1)
    terms = rho_state_window_terms(g1, T, L, int_y)
    rho = rho_state_window(g1, T, L, int_y)
    assert rho == min(terms.values())
    assert int_yg >= rho * int_y ** ((g1 + 1) / 2)
    # ... and the constant is not vacuous: these tents come within a factor 4 of it.
    assert int_yg <= 4 * rho * int_y ** ((g1 + 1) / 2)
    if height <= 0.05:
        assert rho == terms["derivative"]
    if height >= 5.0:
        assert rho == terms["energy"]


def test_rho_branches():
    low = rho_state_window_terms(0.5, 0.05, 10.0, 0.2)
    assert low["derivative"] == pytest.approx(2**-0.5 * 10**-0.25, rel=1e-15)
    assert low["energy"] == pytest.approx(4**-0.5 * 0.05**0.5 * 0.2**-0.25, rel=1e-15)
    assert rho_state_window(0.5, 0.05, 10.0, 0.2) == low["energy"]
    # A long window with little energy makes the derivative term bind.
    terms = rho_state_window_terms(0.5, 10.0, 10.0, 0.01)
    assert rho_state_window(0.5, 10.0, 10.0, 0.01) == terms["derivative"] < terms["energy"]


@settings(max_examples=100, deadline=None)
@given(
    lam=st.floats(1e-2, 1e3),
    c1=st.floats(1e-3, 10.0),
    c2=st.floats(1e-3, 10.0),
    rho=st.floats(1e-3, 1.0),
    T=st.floats(1e-3, 1.0),
    nu=st.floats(1.01, 3.0),
)
def test_lambda_x_makes_both_state_rates_reach_Lambda_X(lam, c1, c2, rho, T, nu):
    lx = lambda_x(lam, c1, c2, rho, T, nu)
    terms = lambda_x_terms(lam, c1, c2, rho, T, nu)
    a_x = lx * c1 * rho
    b_x = lx * c2 * T ** (1 - nu)
    assert a_x >= lam * (1 - 1e-14)
    assert 2 ** (1 - nu) * b_x >= lam * (1 - 1e-14)
    binding = max(terms, key=terms.__getitem__)
    tight = a_x if binding == "low" else 2 ** (1 - nu) * b_x
    assert tight == pytest.approx(lam, rel=1e-13)


# --------------------------------------------------------------------------- critic gains

CRITIC_CASES = list(
    itertools.product(
        (0.555, 2.895, 0.01),  # T_W
        (0.066317, 0.124, 1.5),  # sigma_min
        (20, 200, 5000),  # k
        ((0.5, 2.0), (0.2, 1.3), (0.9, 4.0)),  # gamma1, gamma2
    )
)


@pytest.mark.parametrize(("T_W", "sigma", "k", "gammas"), CRITIC_CASES)
def test_alpha_practical_meets_T_W_exactly(T_W, sigma, k, gammas):
    g1, g2 = gammas
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    for theta in (0.1, 0.5):
        alpha = alpha_practical(T_W, sigma, k, g1, g2, theta)
        # h1, h2 of eq:h1_h2_recall, written out from eq:Vbar_root.
        h1 = 2 ** -(g1 + 1) * sigma ** (g1 + 1) * (2 * alpha) ** mu
        h2 = 2 ** -(g2 + 1) * k ** ((1 - g2) / 2) * sigma ** (g2 + 1) * (2 * alpha) ** nu
        bound = gamma_normalization(mu, nu, 1, (1 - theta) * h1, (1 - theta) * h2)
        assert bound == pytest.approx(T_W, rel=1e-12)


@pytest.mark.parametrize(("T_W", "sigma", "k", "gammas"), CRITIC_CASES)
def test_alpha_exact_meets_T_W_exactly(T_W, sigma, k, gammas):
    g1, g2 = gammas
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    alpha = alpha_exact(T_W, sigma, k, g1, g2)
    # Exact case: V̇_c <= -σ^(γ1+1)(2α)^μ V^μ - k^((1-γ2)/2) σ^(γ2+1)(2α)^ν V^ν.
    a = sigma ** (g1 + 1) * (2 * alpha) ** mu
    b = k ** ((1 - g2) / 2) * sigma ** (g2 + 1) * (2 * alpha) ** nu
    assert gamma_normalization(mu, nu, 1, a, b) == pytest.approx(T_W, rel=1e-12)
    assert two_power_time_bound(a, b, g1, g2) == pytest.approx(T_W, rel=1e-12)
    # The practical gain pays for the 2^-(γ+1) perturbation factors and θ_W: always larger.
    assert alpha_practical(T_W, sigma, k, g1, g2, 0.1) > alpha


@pytest.mark.parametrize("eta", [0.01, 0.5, 3.0, 1e3])
def test_alpha_scales_inversely_with_T_W(eta):
    # rem:two_power_quantitative: μA + νB = 1, so T_c ∝ 1/α_c.
    for g1, g2 in ((0.5, 2.0), (0.3, 1.7)):
        a = alpha_practical(0.555, 0.066317, 200, g1, g2, 0.1)
        assert alpha_practical(eta * 0.555, 0.066317, 200, g1, g2, 0.1) == pytest.approx(
            a / eta, rel=1e-13
        )
        e = alpha_exact(0.555, 0.066317, 200, g1, g2)
        assert alpha_exact(eta * 0.555, 0.066317, 200, g1, g2) == pytest.approx(e / eta, rel=1e-13)


def test_alpha_practical_decreases_with_sigma_min():
    sig = np.geomspace(1e-3, 10, 50)
    alphas = [alpha_practical(0.555, s, 200, 0.5, 2.0, 0.1) for s in sig]
    assert np.all(np.diff(alphas) < 0)


@pytest.mark.parametrize(("sigma", "k", "gammas"), [(c[1], c[2], c[3]) for c in CRITIC_CASES[::3]])
@pytest.mark.parametrize("lam", [0.05, 4.149977, 300.0])
def test_alpha_closed_makes_h1_h2_reach_their_targets(sigma, k, gammas, lam):
    g1, g2 = gammas
    mu, nu = (g1 + 1) / 2, (g2 + 1) / 2
    c_low, c_high = replay_coefficients(sigma, k, g1, g2)
    assert c_low == pytest.approx(2 ** -(g1 + 1) * coercive_low_coefficient(sigma, g1), rel=1e-15)
    assert c_high == pytest.approx(
        2 ** -(g2 + 1) * coercive_high_coefficient(sigma, k, g2), rel=1e-15
    )
    low, high = alpha_closed(lam, sigma, k, g1, g2)
    assert c_low * (2 * low) ** mu == pytest.approx(lam, rel=1e-12)
    assert c_high * (2 * high) ** nu == pytest.approx(2 ** (nu - 1) * lam, rel=1e-12)
    top = max(low, high)
    assert c_low * (2 * top) ** mu >= lam * (1 - 1e-12)
    assert c_high * (2 * top) ** nu >= 2 ** (nu - 1) * lam * (1 - 1e-12)


DESIGN_CASES = [
    {"deadline": 2.2},
    {"deadline": 10.0},
    {"deadline": 0.5, "informativity_time": 0.1, "window": 0.02},
    {"deadline": 60.0, "chi": 0.8},
    {"deadline": 3.0, "sigma_min": 0.5, "stack_size": 30},
    {"deadline": 3.0, "gamma1": 0.2, "gamma2": 1.4, "theta_w": 0.4, "theta_j": 0.6},
    {"deadline": 5.0, "l_vdot": 1e4, "window": 1.0},  # derivative-limited ρ
    {"deadline": 2.2, "kappa2": 10.0, "kappa1": 0.01},
]


@pytest.mark.parametrize("overrides", DESIGN_CASES)
def test_design_certifies_both_horizons(overrides):
    r = design(DesignParameters(**overrides))
    p = r.parameters
    assert r.alpha_c == max(r.alpha_bounds.values())
    assert r.lambda_x == max(r.lambda_x_bounds.values())
    assert r.rho_gamma1_T == min(r.rho_bounds.values())
    # eq:C1_C2 at the chosen gains: both composite rates reach Λ_X ...
    c_low, c_high = replay_coefficients(r.sigma_min, r.k, p.gamma1, p.gamma2)
    h1 = c_low * (2 * r.alpha_c) ** r.mu
    h2 = c_high * (2 * r.alpha_c) ** r.nu
    a_x = r.lambda_x * r.c_x1 * r.rho_gamma1_T
    b_x = r.lambda_x * r.c_x2 * r.T ** (1 - r.nu)
    c1 = min(a_x, h1)
    c2 = 2 ** (1 - r.nu) * min(b_x, h2)
    assert c1 == pytest.approx(r.C1, rel=1e-15)
    assert c2 == pytest.approx(r.C2, rel=1e-15)
    lam = r.Lambda_X
    assert c1 >= lam * (1 - 1e-12)
    assert c2 >= lam * (1 - 1e-12)
    # ... hence J settles within T_X, and the critic within T_W.
    closed = gamma_normalization(r.mu, r.nu, 1, (1 - p.theta_j) * c1, (1 - p.theta_j) * c2)
    assert closed <= r.T_X * (1 + 1e-12)
    assert r.closed_loop_time_bound == pytest.approx(closed, rel=1e-15)
    critic = gamma_normalization(r.mu, r.nu, 1, (1 - p.theta_w) * h1, (1 - p.theta_w) * h2)
    assert critic <= r.T_W * (1 + 1e-12)
    if r.alpha_binding == "critic":
        assert critic == pytest.approx(r.T_W, rel=1e-12)


def test_design_binding_of_rho_follows_the_terms():
    r = design(DesignParameters(deadline=5.0, l_vdot=1e4, window=1.0))
    assert r.rho_binding == "derivative"


def test_informative_flag():
    assert not design(DesignParameters(sigma_min=0.01, sigma_req=0.03)).informative
    assert design(DesignParameters(sigma_min=0.03, sigma_req=0.03)).informative


CONTRACT_KEYS = {
    "T_p",
    "T_E",
    "T",
    "T_W",
    "T_X",
    "Lambda_X",
    "rho_gamma1_T",
    "c_x1",
    "c_x2",
    "lambda_x",
    "alpha_c",
    "alpha_bounds",
    "alpha_binding",
    "sigma_min",
    "k",
}


def test_to_dict_is_plain_json_with_the_contract_keys():
    r = design()
    d = r.to_dict()
    assert set(d) >= CONTRACT_KEYS
    assert set(d["alpha_bounds"]) == {"critic", "closed_loop_low", "closed_loop_high"}
    assert set(d["lambda_x_bounds"]) == {"low", "high"}
    assert d["parameters"] == DesignParameters().model_dump()
    assert json.loads(json.dumps(d)) == d
    assert isinstance(d["k"], int)
    assert isinstance(d["informative"], bool)
    for key in CONTRACT_KEYS - {"alpha_bounds", "alpha_binding", "k"}:
        assert type(d[key]) is float, key
    assert isinstance(r, DesignResult)
    with pytest.raises(AttributeError):
        r.alpha_c = 1.0  # type: ignore[misc]


def test_float64_throughout():
    # The design is float64: a relative perturbation of 1e-12 in T_p is visible in α_c, far
    # below float32 resolution (≈ 6e-8).
    a = design(DesignParameters(deadline=2.2)).alpha_c
    b = design(DesignParameters(deadline=2.2 * (1 + 1e-12))).alpha_c
    assert a != b
    assert abs(b / a - 1) < 1e-10


@pytest.mark.parametrize(
    ("func", "args", "name"),
    [
        (C_mu_nu, (1.0, 1.5), "mu"),
        (C_mu_nu, (0.75, 1.0), "nu"),
        (Lambda_X, (0.75, 1.5, 1.0, 1.0), "theta_J"),
        (Lambda_X, (0.75, 1.5, 0.1, 0.0), "T_X"),
        (Ibar_x, (0.05, -1.0, 2.0), "v_bar"),
        (rho_state_window, (1.0, 0.05, 10.0, 0.2), "gamma1"),
        (rho_state_window, (0.5, 0.05, 0.0, 0.2), "L_Vdot"),
        (state_penalty_constants, (0.6, 0.04, 0.5, 1.5, 0.0), "c_bar"),
        (lambda_x, (4.0, 0.6, 0.04, 0.1, 0.05, 1.0), "nu"),
        (replay_coefficients, (0.0, 200, 0.5, 2.0), "sigma_min"),
        (replay_coefficients, (0.1, 0, 0.5, 2.0), "k"),
        (replay_coefficients, (0.1, 2.5, 0.5, 2.0), "k"),
        (alpha_exact, (0.555, 0.1, 200, 0.5, 0.9), "gamma2"),
        (alpha_practical, (0.555, 0.1, 200, 0.5, 2.0, 1.0), "theta_W"),
        (alpha_practical, (-1.0, 0.1, 200, 0.5, 2.0, 0.1), "T_W"),
        (alpha_closed, (0.0, 0.1, 200, 0.5, 2.0), "Lambda_X"),
    ],
)
def test_gain_functions_reject(func, args, name):
    with pytest.raises(ValueError, match=rf"^{name} = "):
        func(*args)
