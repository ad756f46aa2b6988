"""Residual certificates: roots against polynomial roots, Young bounds, the mismatch chain."""

from __future__ import annotations

import itertools
import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ptirl.design import (
    Certificate,
    Delta_I,
    Delta_W,
    Delta_x,
    DesignParameters,
    Jbar,
    ResidualConstants,
    Vbar_c,
    Wbar_c,
    cbar_b,
    certify,
    closed_loop_coefficients,
    design,
    epsilon_Hm,
    mismatch_coefficients,
    r_W,
    r_x,
    replay_coefficients,
    two_power_root,
)


def positive_real_root_quartic_substitution(h1: float, h2: float, c: float) -> float:
    """Root of h1 V^0.75 + h2 V^1.5 = c via V = s^4: h2 s^6 + h1 s^3 - c = 0 (numpy.roots)."""
    roots = np.roots([h2, 0.0, 0.0, h1, 0.0, 0.0, -c])
    real = roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots)].real
    pos = real[real > 0]
    assert pos.size == 1  # Descartes: one sign change, one positive root
    return float(pos[0]) ** 4


ROOT_CASES = list(itertools.product((1e-3, 0.7, 40.0), (1e-2, 1.0, 90.0), (1e-6, 0.3, 5.0, 1e4)))


@pytest.mark.parametrize(("h1", "h2", "c"), ROOT_CASES)
def test_two_power_root_matches_polynomial_roots(h1, h2, c):
    v = two_power_root(h1, 0.75, h2, 1.5, c)
    assert h1 * v**0.75 + h2 * v**1.5 == pytest.approx(c, rel=1e-13)
    assert v == pytest.approx(positive_real_root_quartic_substitution(h1, h2, c), rel=1e-8)


@settings(max_examples=200, deadline=None)
@given(
    c1=st.floats(1e-6, 1e6),
    c2=st.floats(1e-6, 1e6),
    p=st.floats(0.2, 0.99),  # keeps every root inside the normal float64 range
    q=st.floats(1.01, 4.0),
    rhs=st.floats(1e-12, 1e12),
)
def test_two_power_root_substitutes_back(c1, c2, p, q, rhs):
    s = two_power_root(c1, p, c2, q, rhs)
    assert s > 0
    assert c1 * s**p + c2 * s**q == pytest.approx(rhs, rel=1e-12)


def test_two_power_root_is_monotone_in_the_right_side():
    rhs = np.geomspace(1e-10, 1e10, 300)
    roots = np.array([two_power_root(2.0, 0.75, 0.5, 1.5, x) for x in rhs])
    assert np.all(np.diff(roots) > 0)
    assert two_power_root(2.0, 0.75, 0.5, 1.5, 0.0) == 0.0


# --------------------------------------------------------------------------- critic ball


def test_Delta_W_and_epsilon_by_hand():
    eps = 0.01
    expected = 201 * ((1 + 2 * math.sqrt(3)) * eps**1.5 + (1 + 2 * 9) * eps**3)
    assert Delta_W(200, 0.5, 2.0, eps) == pytest.approx(expected, rel=1e-14)
    assert Delta_W(200, 0.5, 2.0, 0.0) == 0.0
    assert epsilon_Hm(0.1, 0.05, 2.0, 0.01) == pytest.approx(0.31, rel=1e-15)


PAPER_GAIN = design(DesignParameters(deadline=2.2))


@pytest.mark.parametrize("eps", [1e-6, 1e-3, 0.05, 0.3])
def test_Vbar_c_solves_its_equation(eps):
    a, s, k = PAPER_GAIN.alpha_c, PAPER_GAIN.sigma_min, PAPER_GAIN.k
    v = Vbar_c(a, s, k, 0.5, 2.0, 0.1, eps)
    c_low, c_high = replay_coefficients(s, k, 0.5, 2.0)
    h1, h2 = c_low * (2 * a) ** 0.75, c_high * (2 * a) ** 1.5
    rhs = Delta_W(k, 0.5, 2.0, eps) / 0.1
    assert h1 * v**0.75 + h2 * v**1.5 == pytest.approx(rhs, rel=1e-12)
    # μ = 0.75, ν = 1.5: an independent root from the degree-6 polynomial in V^(1/4).
    assert v == pytest.approx(positive_real_root_quartic_substitution(h1, h2, rhs), rel=1e-8)
    w = Wbar_c(a, v)
    assert w == pytest.approx(math.sqrt(2 * a * v), rel=1e-15)


def test_Vbar_c_monotonicity():
    a, s, k = PAPER_GAIN.alpha_c, PAPER_GAIN.sigma_min, PAPER_GAIN.k
    assert Vbar_c(a, s, k, 0.5, 2.0, 0.1, 0.0) == 0.0
    eps = np.geomspace(1e-8, 1.0, 40)
    v = [Vbar_c(a, s, k, 0.5, 2.0, 0.1, e) for e in eps]
    assert np.all(np.diff(v) > 0)  # larger residuals, larger ball
    gains = np.geomspace(1e2, 1e6, 20)
    vg = [Vbar_c(g, s, k, 0.5, 2.0, 0.1, 0.01) for g in gains]
    assert np.all(np.diff(vg) < 0)  # a larger gain shrinks the V_c level
    thetas = np.linspace(0.05, 0.95, 10)
    vt = [Vbar_c(a, s, k, 0.5, 2.0, t, 0.01) for t in thetas]
    assert np.all(np.diff(vt) < 0)  # more dissipation kept for the residual, smaller ball


# --------------------------------------------------------------------------- mismatch


@settings(max_examples=300, deadline=None)
@given(
    c_W=st.floats(0.0, 100.0),
    c_0=st.floats(0.0, 10.0),
    Delta_H=st.floats(0.0, 10.0),
    b1=st.floats(1e-3, 100.0),
    b2=st.floats(1e-3, 100.0),
    g1=st.floats(0.05, 0.95),
    g2=st.floats(1.05, 4.0),
    s=st.floats(0.0, 1e3),
)
def test_Delta_x_dominates_the_mismatch(c_W, c_0, Delta_H, b1, b2, g1, g2, s):
    # eq:policy_mismatch: c_W s + c_0 + Δ_H <= b1 s^(γ1+1) + b2 s^(γ2+1) + Δ_x for all s >= 0.
    dx = Delta_x(Delta_H, c_0, c_W, b1, b2, g1, g2)
    lhs = c_W * s + c_0 + Delta_H
    rhs = b1 * s ** (g1 + 1) + b2 * s ** (g2 + 1) + dx
    assert lhs <= rhs * (1 + 1e-12) + 1e-300


@pytest.mark.parametrize(("b1", "b2"), [(1.0, 1.0), (0.1, 10.0), (5.0, 0.01)])
def test_Delta_x_is_sharp_for_each_half(b1, b2):
    # Each half of c_W s meets its own power at the Young maximiser s* = (c/(b p))^(1/(p-1)).
    c_W, g1, g2 = 3.0, 0.5, 2.0
    dx = Delta_x(0.0, 0.0, c_W, b1, b2, g1, g2)
    parts = []
    for g, b in ((g1, b1), (g2, b2)):
        p = g + 1
        s_star = (c_W / 2 / (b * p)) ** (1 / (p - 1))
        parts.append(c_W / 2 * s_star - b * s_star**p)
    assert dx == pytest.approx(sum(parts), rel=1e-13)


def test_mismatch_coefficients_by_hand():
    c_W, c_0 = mismatch_coefficients(
        p_V=2.0,
        g_bar=1.5,
        k_bar=0.5,
        phi_g=3.0,
        eps_g=0.1,
        u_bar=[8.0, 8.0],
        R=[0.06, 0.06],
        T_mat=0.8 * np.eye(2),
        S_mat=np.eye(4),
        gamma_a=3.5,
        gamma_d=4.5,
        a_r=0.2,
        d_r=0.3,
    )
    u = 0.5 * 8.0 * (1 / (0.06 * 8.0)) * 1.5  # ½‖Ū‖‖R⁻¹Ū⁻¹‖ ḡ
    a = 1.25 * 1.5 / (2 * 3.5**2)  # ‖T⁻¹‖ ḡ / (2γa²)
    d = 1.0 * 0.5 / (2 * 4.5**2)  # ‖S⁻¹‖ k̄ / (2γd²)
    assert c_W == pytest.approx(2.0 * (1.5 * (u + a) * 3.0 + 0.5 * d * 3.0), rel=1e-14)
    assert c_0 == pytest.approx(
        2.0 * (1.5 * ((u + a) * 0.1 + 0.2) + 0.5 * (d * 0.1 + 0.3)), rel=1e-14
    )


def test_mismatch_coefficients_use_spectral_norms_of_inverses():
    T_mat = np.array([[2.0, 1.0], [0.0, 0.5]])
    base: dict[str, Any] = {
        "p_V": 1.0,
        "g_bar": 1.0,
        "k_bar": 0.0,
        "phi_g": 1.0,
        "eps_g": 0.0,
        "u_bar": [1.0],
        "R": [1.0],
        "S_mat": 1.0,
        "gamma_a": 1.0,
        "gamma_d": 1.0,
        "a_r": 0.0,
        "d_r": 0.0,
    }
    c_W, c_0 = mismatch_coefficients(T_mat=T_mat, **base)
    assert c_W == pytest.approx(0.5 + np.linalg.norm(np.linalg.inv(T_mat), 2) / 2, rel=1e-13)
    assert c_0 == 0.0


def test_mismatch_bound_holds_for_sampled_policies():
    # The statement the coefficients certify: |∇V*ᵀ[g(û-u*) + g(a-a*) + k(d-d*)]|
    # <= c_W ||W̃|| + c_0, for saddle policies built from any gradients within the bounds.
    rng = np.random.default_rng(20240613)
    n, m, q, N = 4, 2, 3, 6
    u_bar, R = np.array([8.0, 5.0]), np.array([0.06, 0.2])
    T_mat = np.array([[0.8, 0.1], [0.0, 1.1]])
    S_mat = np.diag([1.0, 2.0, 0.5])
    ga, gd = 3.5, 4.5
    worst = 0.0
    for _ in range(300):
        grad_star = rng.normal(size=n) * rng.uniform(0.1, 3)
        g = rng.normal(size=(n, m))
        k = rng.normal(size=(n, q))
        dphi = rng.normal(size=(N, n))  # ∇φ, N x n
        W_err = rng.normal(size=N) * rng.uniform(0, 2)
        eps_vec = rng.normal(size=n) * rng.uniform(0, 0.5)
        da = rng.normal(size=m) * rng.uniform(0, 0.3)
        dd = rng.normal(size=q) * rng.uniform(0, 0.3)
        # ∇V* - ∇V̂ = ∇φᵀ W̃ + ε_g
        grad_hat = grad_star - dphi.T @ W_err - eps_vec

        def policies(p, g=g, k=k):
            u = -u_bar * np.tanh(0.5 * (g.T @ p) / (R * u_bar))
            a = np.linalg.solve(T_mat, g.T @ p) / (2 * ga**2)
            d = np.linalg.solve(S_mat, k.T @ p) / (2 * gd**2)
            return u, a, d

        u_s, a_s, d_s = policies(grad_star)
        u_h, a_h, d_h = policies(grad_hat)
        lhs = abs(grad_star @ (g @ (u_h - u_s) + g @ (a_h + da - a_s) + k @ (d_h + dd - d_s)))
        c_W, c_0 = mismatch_coefficients(
            p_V=float(np.linalg.norm(grad_star)),
            g_bar=float(np.linalg.norm(g, 2)),
            k_bar=float(np.linalg.norm(k, 2)),
            phi_g=float(np.linalg.norm(dphi, 2)),
            eps_g=float(np.linalg.norm(eps_vec)),
            u_bar=u_bar,
            R=R,
            T_mat=T_mat,
            S_mat=S_mat,
            gamma_a=ga,
            gamma_d=gd,
            a_r=float(np.linalg.norm(da)),
            d_r=float(np.linalg.norm(dd)),
        )
        rhs = c_W * np.linalg.norm(W_err) + c_0
        assert lhs <= rhs * (1 + 1e-12)
        worst = max(worst, lhs / rhs)
    assert worst > 0.05  # the bound is exercised, not vacuous


def test_Delta_I_by_hand():
    assert Delta_I(0.05, 2.0, 3.0, 0.5, 0.1, 0.5, 2.0) == pytest.approx(
        0.05 * (2 * 0.5**1.5 + 3 * 0.5**3 + 0.1), rel=1e-15
    )


# --------------------------------------------------------------------------- closed loop


def test_closed_loop_coefficients_match_the_design():
    r = PAPER_GAIN
    p = r.parameters
    c1, c2 = closed_loop_coefficients(
        r.lambda_x, r.c_x1, r.c_x2, r.rho_gamma1_T, r.T, r.alpha_c, r.sigma_min, r.k, 0.5, 2.0
    )
    assert (c1, c2) == (r.C1, r.C2)
    # At T_p = 2.2 the λx low term binds: C1 = a_x = Λ_X exactly.
    lam = r.Lambda_X
    assert c1 == pytest.approx(lam, rel=1e-13)
    assert c2 >= lam
    assert p.gamma1 == 0.5


@pytest.mark.parametrize(
    ("C1", "C2", "DJ"), list(itertools.product((0.3, 4.15), (0.8, 5.2), (1e-4, 2.0)))
)
def test_Jbar_solves_its_equation(C1, C2, DJ):
    j = Jbar(C1, C2, 0.75, 1.5, DJ, 0.1)
    assert C1 * j**0.75 + C2 * j**1.5 == pytest.approx(DJ / 0.1, rel=1e-12)
    assert j == pytest.approx(positive_real_root_quartic_substitution(C1, C2, DJ / 0.1), rel=1e-8)
    assert Jbar(C1, C2, 0.75, 1.5, 0.0, 0.1) == 0.0
    assert Jbar(C1, C2, 0.75, 1.5, 2 * DJ, 0.1) > j


def test_radii_by_hand():
    # r_x = sqrt(max{2 L T, 2 J/T} / v).
    assert r_x(2.0, 10.0, 0.05, 0.01) == pytest.approx(math.sqrt(0.5), rel=1e-15)  # 2LT wins
    assert r_x(2.0, 10.0, 0.05, 1.0) == pytest.approx(math.sqrt(20.0), rel=1e-15)  # 2J/T wins
    # r_W = min{W̄c, sqrt(2 α J)}.
    assert r_W(3.0, 100.0, 0.01) == pytest.approx(math.sqrt(2.0), rel=1e-15)
    assert r_W(3.0, 100.0, 1.0) == 3.0
    assert cbar_b(2.0, 0.5) == 8.0


def test_certify_chains_the_pieces():
    res = ResidualConstants(
        eps_Hm=1e-3, Delta_H=0.02, c_W=0.5, c_0=0.01, b1=1.0, b2=1.0, v_lower=0.5
    )
    cert = certify(PAPER_GAIN, res)
    assert isinstance(cert, Certificate)
    r, p = PAPER_GAIN, PAPER_GAIN.parameters
    assert cert.Vbar_c == Vbar_c(r.alpha_c, r.sigma_min, r.k, 0.5, 2.0, p.theta_w, 1e-3)
    assert cert.Wbar_c == pytest.approx(math.sqrt(2 * r.alpha_c * cert.Vbar_c), rel=1e-15)
    assert cert.Delta_J == pytest.approx(cert.Delta_I + cert.Delta_W, rel=1e-15)
    assert cert.C1 * cert.Jbar**0.75 + cert.C2 * cert.Jbar**1.5 == pytest.approx(
        cert.Delta_J / p.theta_j, rel=1e-12
    )
    assert cert.r_W <= cert.Wbar_c
    assert cert.r_x == r_x(0.5, p.l_vdot, r.T, cert.Jbar)
    d = cert.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["residuals"]["eps_Hm"] == 1e-3


def test_certify_with_zero_residuals():
    res = ResidualConstants(eps_Hm=0.0, Delta_H=0.0, c_W=0.0, c_0=0.0, b1=1.0, b2=1.0, v_lower=0.5)
    cert = certify(PAPER_GAIN, res)
    assert cert.Vbar_c == cert.Wbar_c == cert.Jbar == cert.r_W == 0.0
    # Only the derivative-window floor remains: r_x = sqrt(2 L T / v).
    assert cert.r_x == pytest.approx(math.sqrt(2 * 10.0 * 0.05 / 0.5), rel=1e-15)


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: two_power_root(0.0, 0.75, 1.0, 1.5, 1.0), "c1"),
        (lambda: two_power_root(1.0, 0.75, 1.0, 1.5, -1.0), "rhs"),
        (lambda: Delta_W(200, 0.5, 2.0, -0.1), "eps_Hm"),
        (lambda: Delta_W(200, 1.5, 2.0, 0.1), "gamma1"),
        (lambda: Vbar_c(1e4, 0.066, 200, 0.5, 2.0, 1.0, 0.01), "theta_W"),
        (lambda: Vbar_c(-1.0, 0.066, 200, 0.5, 2.0, 0.1, 0.01), "alpha_c"),
        (lambda: Jbar(1.0, 1.0, 0.75, 1.5, 1.0, 0.0), "theta_J"),
        (lambda: Jbar(1.0, 1.0, 1.2, 1.5, 1.0, 0.1), "mu"),
        (lambda: r_x(0.0, 10.0, 0.05, 1.0), "v_lower"),
        (lambda: r_W(1.0, 1.0, -1.0), "Jbar"),
        (lambda: cbar_b(1.0, 0.0), "r_minus"),
        (lambda: Delta_x(0.0, 0.0, 1.0, 0.0, 1.0, 0.5, 2.0), "b1"),
        (lambda: epsilon_Hm(-1.0, 0.05, 0.0, 0.0), "eps_bar"),
        (
            lambda: ResidualConstants(
                eps_Hm=0.0, Delta_H=0.0, c_W=0.0, c_0=0.0, b1=1.0, b2=1.0, v_lower=math.nan
            ),
            "v_lower",
        ),
    ],
)
def test_certificate_functions_reject(call, name):
    with pytest.raises(ValueError, match=rf"^{name} = "):
        call()


def test_mismatch_rejects_bad_matrices():
    base: dict[str, Any] = {
        "p_V": 1.0,
        "g_bar": 1.0,
        "k_bar": 1.0,
        "phi_g": 1.0,
        "eps_g": 0.0,
        "u_bar": [8.0, 8.0],
        "R": [0.06, 0.06],
        "T_mat": np.eye(2),
        "S_mat": np.eye(2),
        "gamma_a": 1.0,
        "gamma_d": 1.0,
        "a_r": 0.0,
        "d_r": 0.0,
    }
    with pytest.raises(ValueError, match="T_mat is singular"):
        mismatch_coefficients(**(base | {"T_mat": np.zeros((2, 2))}))
    with pytest.raises(ValueError, match="S_mat has shape"):
        mismatch_coefficients(**(base | {"S_mat": np.ones((2, 3))}))
    with pytest.raises(ValueError, match="R has 1 entries"):
        mismatch_coefficients(**(base | {"R": [0.06]}))
    with pytest.raises(ValueError, match="u_bar"):
        mismatch_coefficients(**(base | {"u_bar": [8.0, -1.0]}))
