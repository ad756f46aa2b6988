"""Residual certificates: the balls the critic and the closed loop are guaranteed to enter.

Given bounds on the HJI residual and on the policy mismatch (constants a user derives from
the plant, the basis and the data, :class:`ResidualConstants`), these functions give the
critic residual level ``V̄_c`` (``eq:Vbar_root``) and radius ``W̄_c`` (``eq:weight_ball``),
the composite level ``J̄`` (``eq:Jbar_root``) and the terminal radii ``r_x``
(``eq:pointwise_x``) and ``r_W`` (``eq:pointwise_W``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from ptirl._checks import check_int, check_positive, check_real, check_unit_open
from ptirl.design.gains import DesignResult, replay_coefficients

__all__ = [
    "Certificate",
    "Delta_I",
    "Delta_W",
    "Delta_x",
    "Jbar",
    "ResidualConstants",
    "Vbar_c",
    "Wbar_c",
    "cbar_b",
    "certify",
    "closed_loop_coefficients",
    "epsilon_Hm",
    "mismatch_coefficients",
    "r_W",
    "r_x",
    "two_power_root",
]


def _nonneg(name: str, value: Any) -> float:
    return check_real(name, value, low=0.0, low_open=False)


def two_power_root(c1: float, p: float, c2: float, q: float, rhs: float) -> float:
    r"""Unique nonnegative root of :math:`c_1 s^p + c_2 s^q = \mathrm{rhs}`.

    The left side is zero at ``s = 0`` and strictly increasing to infinity, so the root
    exists and is unique (the form of ``eq:Vbar_root`` and ``eq:Jbar_root``). It is
    bracketed in closed form (each single-term root bounds it from above; the single-term
    roots for ``rhs/2`` bound it from below), widened by doubling against rounding, and
    refined with Brent's method to relative tolerance ``4 eps``.

    Parameters
    ----------
    c1, c2 : float
        Positive coefficients.
    p, q : float
        Positive exponents.
    rhs : float
        Right-hand side ``>= 0``; ``0`` gives ``0``.

    Returns
    -------
    float
        The root; one below the smallest normal float64 (≈ 2.2e-308) is returned as a
        number not above that bound.

    Raises
    ------
    ValueError
        For invalid inputs, or a root beyond ``e^700``.

    Examples
    --------
    ``s^0.5 + s^2 = 2`` has the root ``s = 1``:

    >>> two_power_root(1.0, 0.5, 1.0, 2.0, 2.0)
    1.0
    """
    c1 = check_positive("c1", c1)
    c2 = check_positive("c2", c2)
    p = check_positive("p", p)
    q = check_positive("q", q)
    rhs = _nonneg("rhs", rhs)
    if rhs == 0.0:
        return 0.0

    def residual(s: float) -> float:
        return c1 * s**p + c2 * s**q - rhs

    # Each single-term root over-estimates the root of the sum, so the smaller one is an upper
    # end; for rhs/2 each term is at most rhs/2, so the smaller one is a lower end. Formed in
    # log space: a power of a large ratio would overflow a Python float.
    log_hi = min((math.log(rhs) - math.log(c1)) / p, (math.log(rhs) - math.log(c2)) / q)
    log_lo = min((math.log(0.5 * rhs) - math.log(c1)) / p, (math.log(0.5 * rhs) - math.log(c2)) / q)
    if log_hi > 700.0:
        raise ValueError(
            f"rhs = {rhs:g}: the root of c1 s^p + c2 s^q = rhs exceeds the float64 range "
            f"(c1 = {c1:g}, c2 = {c2:g})"
        )
    tiny = float(np.finfo(np.float64).tiny)
    hi = max(math.exp(log_hi), tiny)
    while residual(hi) < 0.0:  # guards rounding in the estimate above
        hi *= 2.0
    lo = min(math.exp(log_lo), hi)
    while lo > tiny and residual(lo) > 0.0:
        lo /= 2.0
    if residual(lo) >= 0.0:
        return lo
    root = optimize.brentq(
        residual, lo, hi, xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=500
    )
    return float(root)


# --------------------------------------------------------------------------- critic


def epsilon_Hm(eps_bar: float, T: float, ell_Delta: float, eta_tr: float) -> float:
    r"""Uniform bound of the normalised HJI residual.

    ``eq:online_residual_bound_proof``:
    :math:`\epsilon_{Hm} = 2\bar\varepsilon + T\bar\ell_\Delta + \bar\eta_{tr}`.

    Parameters
    ----------
    eps_bar : float
        Basis approximation error bound ``>= 0``.
    T : float
        Window in s, ``> 0``.
    ell_Delta : float
        Running-cost mismatch bound ``>= 0`` (``eq:running_cost_mismatch_bound``).
    eta_tr : float
        Truncation/integration error bound ``>= 0``.

    Returns
    -------
    float
    """
    return (
        2.0 * _nonneg("eps_bar", eps_bar)
        + check_positive("T", T) * _nonneg("ell_Delta", ell_Delta)
        + _nonneg("eta_tr", eta_tr)
    )


def Delta_W(k: int, gamma1: float, gamma2: float, eps_Hm: float) -> float:
    r"""Residual term of the critic Lyapunov inequality.

    ``eq:Delta_W``: :math:`\Delta_W = (k+1)[(1+2\cdot3^{\gamma_1})\epsilon_{Hm}^{\gamma_1+1}
    + (1+2\cdot3^{\gamma_2})\epsilon_{Hm}^{\gamma_2+1}]`.

    Parameters
    ----------
    k : int
        Replay-stack size ``>= 1``.
    gamma1, gamma2 : float
        Critic exponents, ``0 < gamma1 < 1 < gamma2``.
    eps_Hm : float
        Residual bound ``>= 0``.

    Returns
    -------
    float
    """
    kk = check_int("k", k, low=1)
    g1 = check_unit_open("gamma1", gamma1)
    g2 = check_real("gamma2", gamma2, low=1.0)
    e = _nonneg("eps_Hm", eps_Hm)
    return (kk + 1.0) * (
        (1.0 + 2.0 * 3.0**g1) * e ** (g1 + 1.0) + (1.0 + 2.0 * 3.0**g2) * e ** (g2 + 1.0)
    )


def Vbar_c(
    alpha_c: float,
    sigma_min: float,
    k: int,
    gamma1: float,
    gamma2: float,
    theta_W: float,
    eps_Hm: float,
) -> float:
    r"""Critic residual level :math:`\bar V_c`.

    ``eq:Vbar_root``: the unique nonnegative root of
    :math:`h_1 \bar V_c^\mu + h_2 \bar V_c^\nu = \Delta_W/\theta_W`, with ``h1, h2`` of
    ``eq:h1_h2_recall`` and ``Delta_W`` of ``eq:Delta_W``.

    Parameters
    ----------
    alpha_c : float
        Critic gain ``> 0``.
    sigma_min : float
        Smallest singular value of the replay matrix ``> 0``.
    k : int
        Replay-stack size ``>= 1``.
    gamma1, gamma2 : float
        Critic exponents, ``0 < gamma1 < 1 < gamma2``.
    theta_W : float
        In ``(0, 1)``.
    eps_Hm : float
        Residual bound ``>= 0``; ``0`` gives ``0``.

    Returns
    -------
    float
    """
    a = check_positive("alpha_c", alpha_c)
    th = check_unit_open("theta_W", theta_W)
    c_low, c_high = replay_coefficients(sigma_min, k, gamma1, gamma2)
    mu, nu = 0.5 * (float(gamma1) + 1.0), 0.5 * (float(gamma2) + 1.0)
    rhs = Delta_W(k, gamma1, gamma2, eps_Hm) / th
    return two_power_root(c_low * (2.0 * a) ** mu, mu, c_high * (2.0 * a) ** nu, nu, rhs)


def Wbar_c(alpha_c: float, Vbar_c: float) -> float:
    r"""Post-learning critic-weight radius.

    ``eq:weight_ball``: :math:`\bar W_c = \sqrt{2\alpha_c \bar V_c}`.

    Parameters
    ----------
    alpha_c : float
        Critic gain ``> 0``.
    Vbar_c : float
        Critic residual level ``>= 0``.

    Returns
    -------
    float
    """
    return math.sqrt(2.0 * check_positive("alpha_c", alpha_c) * _nonneg("Vbar_c", Vbar_c))


# --------------------------------------------------------------------------- mismatch


def _spectral_inv_norm(name: str, matrix: ArrayLike) -> float:
    m = np.atleast_2d(np.asarray(matrix, dtype=np.float64))
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ValueError(f"{name} has shape {m.shape}; allowed: a square matrix")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} contains non-finite entries; allowed: finite entries")
    s = np.linalg.svd(m, compute_uv=False)
    if s[-1] <= 0.0:
        raise ValueError(
            f"{name} is singular (smallest singular value {s[-1]:g}); allowed: invertible"
        )
    return float(1.0 / s[-1])


def _positive_vector(name: str, values: ArrayLike) -> np.ndarray:
    v = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"{name} has shape {v.shape}; allowed: a nonempty vector")
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"{name} = {v.tolist()}: every entry must be in (0, inf)")
    return v


def mismatch_coefficients(
    p_V: float,
    g_bar: float,
    k_bar: float,
    phi_g: float,
    eps_g: float,
    u_bar: ArrayLike,
    R: ArrayLike,
    T_mat: ArrayLike,
    S_mat: ArrayLike,
    gamma_a: float,
    gamma_d: float,
    a_r: float,
    d_r: float,
) -> tuple[float, float]:
    r"""Critic-dependent and critic-independent policy-mismatch coefficients.

    Defined just before Lemma ``lem:optimized_young``:

    .. math::

        c_W = \bar p_V\Big\{\bar g\Big[\tfrac12\|\bar U\|\|R^{-1}\bar U^{-1}\|\bar g\bar\phi_g
        + \frac{\|T^{-1}\|\bar g\bar\phi_g}{2\gamma_a^2}\Big]
        + \bar k\frac{\|S^{-1}\|\bar k\bar\phi_g}{2\gamma_d^2}\Big\},

        c_0 = \bar p_V\Big\{\bar g\Big[
        \tfrac12\|\bar U\|\|R^{-1}\bar U^{-1}\|\bar g\bar\varepsilon_g
        + \frac{\|T^{-1}\|\bar g\bar\varepsilon_g}{2\gamma_a^2} + \bar a_r\Big]
        + \bar k\Big[\frac{\|S^{-1}\|\bar k\bar\varepsilon_g}{2\gamma_d^2} + \bar d_r\Big]\Big\},

    so that
    :math:`|\nabla V^{*\top}[g(\hat u-u^*) + g(a-a^*) + k(d-d^*)]| \le c_W\|\tilde W\| + c_0`.
    All norms are spectral; ``Ū = diag(u_bar)`` and ``R = diag(R)``.

    Parameters
    ----------
    p_V : float
        Gradient bound :math:`\bar p_V = c_{\nabla V} r_{\Omega^r}` ``>= 0``.
    g_bar, k_bar : float
        ``max ||g(x)||``, ``max ||k(x)||`` on the operating set, ``>= 0``.
    phi_g : float
        ``max ||∇φ(x)||`` ``>= 0``.
    eps_g : float
        Bound of the basis gradient error ``>= 0``.
    u_bar : array_like
        Actuator bounds, positive vector.
    R : array_like
        Diagonal of the input weight, positive vector of the same length.
    T_mat, S_mat : array_like
        Attack and disturbance weights (square, invertible; scalars allowed).
    gamma_a, gamma_d : float
        Attenuation levels ``> 0``.
    a_r, d_r : float
        Adversarial reconstruction bounds ``>= 0`` (Assumption ``ass:adversarial_mismatch``).

    Returns
    -------
    tuple of float
        ``(c_W, c_0)``.
    """
    pV = _nonneg("p_V", p_V)
    g = _nonneg("g_bar", g_bar)
    kb = _nonneg("k_bar", k_bar)
    ph = _nonneg("phi_g", phi_g)
    eg = _nonneg("eps_g", eps_g)
    ub = _positive_vector("u_bar", u_bar)
    r = _positive_vector("R", R)
    if r.shape != ub.shape:
        raise ValueError(f"R has {r.size} entries; allowed: one per input, as u_bar ({ub.size})")
    ga = check_positive("gamma_a", gamma_a)
    gd = check_positive("gamma_d", gamma_d)
    ar = _nonneg("a_r", a_r)
    dr = _nonneg("d_r", d_r)
    norm_u = float(np.max(ub))
    norm_ru = float(np.max(1.0 / (r * ub)))
    t_inv = _spectral_inv_norm("T_mat", T_mat)
    s_inv = _spectral_inv_norm("S_mat", S_mat)
    u_gain = 0.5 * norm_u * norm_ru * g
    a_gain = t_inv * g / (2.0 * ga**2)
    d_gain = s_inv * kb / (2.0 * gd**2)
    c_W = pV * (g * (u_gain * ph + a_gain * ph) + kb * d_gain * ph)
    c_0 = pV * (g * (u_gain * eg + a_gain * eg + ar) + kb * (d_gain * eg + dr))
    return c_W, c_0


def Delta_x(
    Delta_H: float, c_0: float, c_W: float, b1: float, b2: float, gamma1: float, gamma2: float
) -> float:
    r"""Residual of the learned value inequality after the optimised Young split.

    ``eq:Delta_x``:

    .. math::

        \Delta_x = \Delta_H + c_0
        + \gamma_1(\gamma_1+1)^{-\frac{\gamma_1+1}{\gamma_1}} b_1^{-\frac1{\gamma_1}}
          (c_W/2)^{\frac{\gamma_1+1}{\gamma_1}}
        + \gamma_2(\gamma_2+1)^{-\frac{\gamma_2+1}{\gamma_2}} b_2^{-\frac1{\gamma_2}}
          (c_W/2)^{\frac{\gamma_2+1}{\gamma_2}},

    so that :math:`c_W s + c_0 + \Delta_H \le b_1 s^{\gamma_1+1} + b_2 s^{\gamma_2+1} + \Delta_x`
    for all ``s >= 0`` (``eq:policy_mismatch``).

    Parameters
    ----------
    Delta_H : float
        Bound of the attack/disturbance supply (Remark ``rem:cost_induced_fixed_time``), ``>= 0``.
    c_0, c_W : float
        Mismatch coefficients ``>= 0`` (:func:`mismatch_coefficients`).
    b1, b2 : float
        Free positive splitting weights.
    gamma1, gamma2 : float
        ``0 < gamma1 < 1 < gamma2``.

    Returns
    -------
    float
    """
    dH = _nonneg("Delta_H", Delta_H)
    c0 = _nonneg("c_0", c_0)
    cW = _nonneg("c_W", c_W)
    b1 = check_positive("b1", b1)
    b2 = check_positive("b2", b2)
    g1 = check_unit_open("gamma1", gamma1)
    g2 = check_real("gamma2", gamma2, low=1.0)
    half = 0.5 * cW

    def young(g: float, b: float) -> float:
        return g * (g + 1.0) ** (-(g + 1.0) / g) * b ** (-1.0 / g) * half ** ((g + 1.0) / g)

    return dH + c0 + young(g1, b1) + young(g2, b2)


def Delta_I(
    T: float, b1: float, b2: float, Wbar_c: float, Delta_x: float, gamma1: float, gamma2: float
) -> float:
    r"""Residual of the moving-window state-energy inequality.

    Defined before ``eq:Ix_comparison``:
    :math:`\Delta_I = T[b_1\bar W_c^{\gamma_1+1} + b_2\bar W_c^{\gamma_2+1} + \Delta_x]`.

    Returns
    -------
    float
    """
    T = check_positive("T", T)
    b1 = check_positive("b1", b1)
    b2 = check_positive("b2", b2)
    w = _nonneg("Wbar_c", Wbar_c)
    dx = _nonneg("Delta_x", Delta_x)
    g1 = check_unit_open("gamma1", gamma1)
    g2 = check_real("gamma2", gamma2, low=1.0)
    return T * (b1 * w ** (g1 + 1.0) + b2 * w ** (g2 + 1.0) + dx)


# --------------------------------------------------------------------------- closed loop


def closed_loop_coefficients(
    lambda_x: float,
    c_x1: float,
    c_x2: float,
    rho: float,
    T: float,
    alpha_c: float,
    sigma_min: float,
    k: int,
    gamma1: float,
    gamma2: float,
) -> tuple[float, float]:
    r"""Dissipation coefficients of the composite functional :math:`\mathcal J`.

    ``eq:C1_C2``: :math:`C_1 = \min\{a_x, h_1\}`, :math:`C_2 = 2^{1-\nu}\min\{b_x, h_2\}` with
    :math:`a_x = \lambda_x c_{x1}\rho_{\gamma_1,T}`, :math:`b_x = \lambda_x c_{x2}T^{1-\nu}`
    and ``h1, h2`` of ``eq:h1_h2_recall``.

    Returns
    -------
    tuple of float
        ``(C1, C2)``.
    """
    lam = check_positive("lambda_x", lambda_x)
    c1 = check_positive("c_x1", c_x1)
    c2 = check_positive("c_x2", c_x2)
    rho = check_positive("rho", rho)
    T = check_positive("T", T)
    a = check_positive("alpha_c", alpha_c)
    c_low, c_high = replay_coefficients(sigma_min, k, gamma1, gamma2)
    mu, nu = 0.5 * (float(gamma1) + 1.0), 0.5 * (float(gamma2) + 1.0)
    h1 = c_low * (2.0 * a) ** mu
    h2 = c_high * (2.0 * a) ** nu
    a_x = lam * c1 * rho
    b_x = lam * c2 * T ** (1.0 - nu)
    return min(a_x, h1), 2.0 ** (1.0 - nu) * min(b_x, h2)


def Jbar(C1: float, C2: float, mu: float, nu: float, Delta_J: float, theta_J: float) -> float:
    r"""Composite residual level :math:`\bar{\mathcal J}`.

    ``eq:Jbar_root``: the unique nonnegative root of
    :math:`C_1\bar{\mathcal J}^\mu + C_2\bar{\mathcal J}^\nu = \Delta_J/\theta_J`.

    Parameters
    ----------
    C1, C2 : float
        Positive coefficients (``eq:C1_C2``).
    mu, nu : float
        ``0 < mu < 1 < nu``.
    Delta_J : float
        ``Delta_I + Delta_W >= 0``.
    theta_J : float
        In ``(0, 1)``.

    Returns
    -------
    float
    """
    mu = check_unit_open("mu", mu)
    nu = check_real("nu", nu, low=1.0)
    th = check_unit_open("theta_J", theta_J)
    return two_power_root(C1, mu, C2, nu, _nonneg("Delta_J", Delta_J) / th)


def r_x(v_lower: float, L_Vdot: float, T: float, Jbar: float) -> float:
    r"""Terminal state radius.

    ``eq:pointwise_x``: :math:`r_x = \sqrt{\max\{2L_{\dot V}T, 2\bar{\mathcal J}/T\}/\underline v}`.

    Parameters
    ----------
    v_lower : float
        Quadratic lower bound ``V*(x) >= v_lower ||x||^2``, ``> 0``.
    L_Vdot : float
        ``> 0`` (``eq:Vdot_uniform_bound``).
    T : float
        Window in s, ``> 0``.
    Jbar : float
        Composite residual level ``>= 0``.

    Returns
    -------
    float
    """
    v = check_positive("v_lower", v_lower)
    L = check_positive("L_Vdot", L_Vdot)
    T = check_positive("T", T)
    j = _nonneg("Jbar", Jbar)
    return math.sqrt(max(2.0 * L * T, 2.0 * j / T) / v)


def r_W(Wbar_c: float, alpha_c: float, Jbar: float) -> float:
    r"""Terminal critic-weight radius.

    ``eq:pointwise_W``: :math:`r_W = \min\{\bar W_c, \sqrt{2\alpha_c\bar{\mathcal J}}\}`.

    Returns
    -------
    float
    """
    w = _nonneg("Wbar_c", Wbar_c)
    a = check_positive("alpha_c", alpha_c)
    j = _nonneg("Jbar", Jbar)
    return min(w, math.sqrt(2.0 * a * j))


def cbar_b(Jbar_b: float, r_minus: float) -> float:
    r"""Computable quadratic upper bound of ``V*`` from a certified policy.

    Remark ``rem:computable_cbar``: :math:`\bar c_b = \bar J_b / r_-^2 \ge \bar c`.

    Parameters
    ----------
    Jbar_b : float
        Worst-case cost certificate of an admissible secure policy, ``> 0``.
    r_minus : float
        Inner radius of the operating set, ``> 0``.

    Returns
    -------
    float
    """
    return check_positive("Jbar_b", Jbar_b) / check_positive("r_minus", r_minus) ** 2


# --------------------------------------------------------------------------- chain


@dataclass(frozen=True)
class ResidualConstants:
    """Residual and mismatch bounds the certificates need (Section V).

    Attributes
    ----------
    eps_Hm : float
        HJI residual bound (``eq:online_residual_bound_proof``), ``>= 0``.
    Delta_H : float
        Attack/disturbance supply bound (Remark ``rem:cost_induced_fixed_time``), ``>= 0``.
    c_W, c_0 : float
        Mismatch coefficients (:func:`mismatch_coefficients`), ``>= 0``.
    b1, b2 : float
        Young splitting weights (``eq:Delta_x``), ``> 0``.
    v_lower : float
        Quadratic lower bound of ``V*`` (``eq:pointwise_x``), ``> 0``.
    """

    eps_Hm: float
    Delta_H: float
    c_W: float
    c_0: float
    b1: float
    b2: float
    v_lower: float

    def __post_init__(self) -> None:
        for name in ("eps_Hm", "Delta_H", "c_W", "c_0"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))
        for name in ("b1", "b2", "v_lower"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))

    def to_dict(self) -> dict[str, float]:
        """Plain floats keyed by field name."""
        return {key: float(value) for key, value in asdict(self).items()}


@dataclass(frozen=True)
class Certificate:
    """The certified residual levels and terminal radii of a design (:func:`certify`)."""

    residuals: ResidualConstants
    Delta_W: float
    Vbar_c: float
    Wbar_c: float
    Delta_x: float
    Delta_I: float
    Delta_J: float
    C1: float
    C2: float
    Jbar: float
    r_x: float
    r_W: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready plain Python types keyed by field name."""
        out: dict[str, Any] = {"residuals": self.residuals.to_dict()}
        for name in self.__dataclass_fields__:
            if name != "residuals":
                out[name] = float(getattr(self, name))
        return out


def certify(result: DesignResult, residuals: ResidualConstants) -> Certificate:
    r"""Chain the certificates of Theorems ``thm:critic`` and ``thm:closed_loop``.

    ``eq:Delta_W`` → ``eq:Vbar_root`` → ``eq:weight_ball`` → ``eq:Delta_x`` → ``Δ_I`` →
    ``Δ_J = Δ_I + Δ_W`` → ``eq:C1_C2`` → ``eq:Jbar_root`` → ``eq:pointwise_x`` and
    ``eq:pointwise_W``, at the gains ``result.lambda_x`` and ``result.alpha_c``.

    Parameters
    ----------
    result : DesignResult
        From :func:`ptirl.design.design`.
    residuals : ResidualConstants
        The residual bounds.

    Returns
    -------
    Certificate
    """
    p = result.parameters
    g1, g2, k = p.gamma1, p.gamma2, result.k
    dW = Delta_W(k, g1, g2, residuals.eps_Hm)
    vbar = Vbar_c(result.alpha_c, result.sigma_min, k, g1, g2, p.theta_w, residuals.eps_Hm)
    wbar = Wbar_c(result.alpha_c, vbar)
    dx = Delta_x(
        residuals.Delta_H, residuals.c_0, residuals.c_W, residuals.b1, residuals.b2, g1, g2
    )
    dI = Delta_I(result.T, residuals.b1, residuals.b2, wbar, dx, g1, g2)
    dJ = dI + dW
    C1, C2 = closed_loop_coefficients(
        result.lambda_x,
        result.c_x1,
        result.c_x2,
        result.rho_gamma1_T,
        result.T,
        result.alpha_c,
        result.sigma_min,
        k,
        g1,
        g2,
    )
    jbar = Jbar(C1, C2, result.mu, result.nu, dJ, p.theta_j)
    return Certificate(
        residuals=residuals,
        Delta_W=dW,
        Vbar_c=vbar,
        Wbar_c=wbar,
        Delta_x=dx,
        Delta_I=dI,
        Delta_J=dJ,
        C1=C1,
        C2=C2,
        Jbar=jbar,
        r_x=r_x(residuals.v_lower, p.l_vdot, result.T, jbar),
        r_W=r_W(wbar, result.alpha_c, jbar),
    )
