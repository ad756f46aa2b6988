"""From the deadline ``T_p`` to the gains: allocation, state-penalty gain λx and critic gain α_c.

Section V of the paper splits the deadline as ``T_p = T_E + T_W + T + T_X``
(``eq:deadline_allocation``), asks the critic to settle within ``T_W`` (``eq:alpha_practical``)
and the composite functional ``J = I_x + V_c`` within ``T_X`` (``eq:alpha_closed``,
``eq:lambda_x``). :func:`design` chains all of it; every formula is also exposed on its own so
that it can be checked against quadrature, root finding or ODE integration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ptirl._checks import check_int, check_positive, check_real, check_unit_open
from ptirl.design.parameters import DesignParameters
from ptirl.design.settling import gamma_normalization

__all__ = [
    "C_mu_nu",
    "DesignResult",
    "Ibar_x",
    "Lambda_X",
    "alpha_closed",
    "alpha_exact",
    "alpha_practical",
    "deadline_allocation",
    "design",
    "lambda_x",
    "lambda_x_terms",
    "replay_coefficients",
    "rho_state_window",
    "rho_state_window_terms",
    "state_penalty_constants",
]


def _check_gammas(gamma1: float, gamma2: float) -> tuple[float, float]:
    return (
        check_real("gamma1", gamma1, low=0.0, high=1.0),
        check_real("gamma2", gamma2, low=1.0),
    )


def _gamma_exponents(gamma1: float, gamma2: float) -> tuple[float, float]:
    """``A_γ = (γ2-1)/(γ2-γ1)`` and ``B_γ = (1-γ1)/(γ2-γ1)``; ``A_γ + B_γ = 1``."""
    return (gamma2 - 1.0) / (gamma2 - gamma1), (1.0 - gamma1) / (gamma2 - gamma1)


# --------------------------------------------------------------------------- allocation


def deadline_allocation(T_p: float, T_E: float, T: float, chi: float) -> tuple[float, float]:
    r"""Split the deadline into the critic and closed-loop horizons.

    ``eq:deadline_allocation``: :math:`T_W = \chi (T_p - T_E - T)`,
    :math:`T_X = (1-\chi)(T_p - T_E - T)`, so that :math:`T_E + T_W + T + T_X = T_p`.

    Parameters
    ----------
    T_p : float
        Deadline in s; must exceed ``T_E + T``.
    T_E : float
        Data-informativity time in s, ``>= 0``.
    T : float
        Integral-reinforcement window in s, ``> 0``.
    chi : float
        Allocation factor in ``(0, 1)``.

    Returns
    -------
    tuple of float
        ``(T_W, T_X)`` in s.

    Examples
    --------
    >>> deadline_allocation(2.2, 0.3, 0.05, 0.3)
    (0.555, 1.295)
    """
    T_E = check_real("T_E", T_E, low=0.0, low_open=False)
    T = check_positive("T", T)
    chi = check_unit_open("chi", chi)
    T_p = check_real("T_p", T_p)
    if not T_p > T_E + T:
        raise ValueError(
            f"T_p = {T_p:g} must exceed T_E + T = {T_E + T:g}; allowed range ({T_E + T:g}, inf)"
        )
    slack = T_p - T_E - T
    return chi * slack, (1.0 - chi) * slack


# --------------------------------------------------------------------------- closed loop


def C_mu_nu(mu: float, nu: float) -> float:
    r"""Two-power integral constant of the closed loop.

    ``eq:C_mu_nu_closed_loop``:
    :math:`\mathfrak C_{\mu,\nu} = \Gamma\!\left(\frac{\nu-1}{\nu-\mu}\right)
    \Gamma\!\left(\frac{1-\mu}{\nu-\mu}\right) / (\nu-\mu)`, i.e.
    :math:`\int_0^\infty ds/(s^\mu + s^\nu)`.

    Parameters
    ----------
    mu, nu : float
        Exponents with ``0 < mu < 1 < nu``.

    Returns
    -------
    float
    """
    mu = check_real("mu", mu, low=0.0, high=1.0)
    nu = check_real("nu", nu, low=1.0)
    return math.exp(
        math.lgamma((nu - 1.0) / (nu - mu))
        + math.lgamma((1.0 - mu) / (nu - mu))
        - math.log(nu - mu)
    )


def Lambda_X(mu: float, nu: float, theta_J: float, T_X: float) -> float:
    r"""Required closed-loop dissipation rate.

    ``eq:Lambda_X``: :math:`\Lambda_X = \mathfrak C_{\mu,\nu} / ((1-\theta_J) T_X)`.

    Parameters
    ----------
    mu, nu : float
        Exponents with ``0 < mu < 1 < nu``.
    theta_J : float
        Fraction of the dissipation reserved for the residual, in ``(0, 1)``.
    T_X : float
        Closed-loop horizon in s, ``> 0``.

    Returns
    -------
    float
        :math:`\Lambda_X` in 1/s.
    """
    theta_J = check_unit_open("theta_J", theta_J)
    T_X = check_positive("T_X", T_X)
    return C_mu_nu(mu, nu) / ((1.0 - theta_J) * T_X)


def Ibar_x(T: float, v_bar: float, r_omega: float) -> float:
    r"""Bound of the moving-window state energy :math:`\mathcal I_x`.

    ``eq:Ibar_x``: :math:`\bar I_x = T \bar v r_\Omega^2`.

    Parameters
    ----------
    T : float
        Window in s, ``> 0``.
    v_bar : float
        Quadratic upper bound of the value, ``V* <= v_bar ||x||^2``, ``> 0``.
    r_omega : float
        ``max ||ξ||`` over the operating set, ``> 0``.

    Returns
    -------
    float
    """
    return (
        check_positive("T", T)
        * check_positive("v_bar", v_bar)
        * check_positive("r_omega", r_omega) ** 2
    )


def rho_state_window_terms(
    gamma1: float, T: float, L_Vdot: float, Ibar_x: float
) -> dict[str, float]:
    r"""The two candidates of the low-order window constant.

    ``eq:rho_state_window`` (``eq:rho_low`` with ``y = V*``):

    * ``"derivative"``: :math:`2^{\gamma_1-1} L_{\dot V}^{-(1-\gamma_1)/2}`,
    * ``"energy"``: :math:`4^{\gamma_1-1} T^{1-\gamma_1} \bar I_x^{(\gamma_1-1)/2}`.

    Parameters
    ----------
    gamma1 : float
        Low exponent in ``(0, 1)``.
    T : float
        Window in s, ``> 0``.
    L_Vdot : float
        Uniform bound of ``|d V*/dt|``, ``> 0``.
    Ibar_x : float
        Window-energy bound, ``> 0`` (``eq:Ibar_x``).

    Returns
    -------
    dict
        ``{"derivative": ..., "energy": ...}``; :math:`\rho_{\gamma_1,T}` is the smaller one.
    """
    g1 = check_unit_open("gamma1", gamma1)
    T = check_positive("T", T)
    L = check_positive("L_Vdot", L_Vdot)
    ib = check_positive("Ibar_x", Ibar_x)
    return {
        "derivative": 2.0 ** (g1 - 1.0) * L ** (-(1.0 - g1) / 2.0),
        "energy": 4.0 ** (g1 - 1.0) * T ** (1.0 - g1) * ib ** ((g1 - 1.0) / 2.0),
    }


def rho_state_window(gamma1: float, T: float, L_Vdot: float, Ibar_x: float) -> float:
    r"""Low-order window constant :math:`\rho_{\gamma_1,T}`.

    ``eq:rho_state_window``: the minimum of :func:`rho_state_window_terms`. With it,
    Lemma ``lem:low_window`` (``eq:low_integral_bound``) gives
    :math:`\int_{t-T}^t y^{\gamma_1} \ge \rho_{\gamma_1,T} (\int_{t-T}^t y)^\mu` for every
    absolutely continuous ``y >= 0`` with ``|ẏ| <= L_Vdot`` and ``∫ y <= Ibar_x``.

    Returns
    -------
    float
    """
    return min(rho_state_window_terms(gamma1, T, L_Vdot, Ibar_x).values())


def state_penalty_constants(
    kappa1: float, kappa2: float, gamma1: float, nu: float, c_bar: float
) -> tuple[float, float]:
    r"""State-to-value power constants of the HJI-shaped penalty.

    Remark ``rem:cost_induced_fixed_time`` (``eq:ideal_fixed_time_value_inequality``):
    :math:`c_{x1} = \kappa_1 \bar c^{-\gamma_1}`, :math:`c_{x2} = \kappa_2 \bar c^{-\nu}`.

    Parameters
    ----------
    kappa1, kappa2 : float
        Penalty weights, ``> 0``.
    gamma1 : float
        Low exponent in ``(0, 1)``.
    nu : float
        High exponent ``> 1``.
    c_bar : float
        Quadratic upper bound of ``V*``, ``> 0``.

    Returns
    -------
    tuple of float
        ``(c_x1, c_x2)``.
    """
    k1 = check_positive("kappa1", kappa1)
    k2 = check_positive("kappa2", kappa2)
    g1 = check_unit_open("gamma1", gamma1)
    nu = check_real("nu", nu, low=1.0)
    c = check_positive("c_bar", c_bar)
    return k1 * c ** (-g1), k2 * c ** (-nu)


def lambda_x_terms(
    Lambda_X: float, c_x1: float, c_x2: float, rho: float, T: float, nu: float
) -> dict[str, float]:
    r"""The two lower bounds of the state-penalty gain.

    ``eq:lambda_x``:

    * ``"low"``: :math:`\Lambda_X / (c_{x1} \rho_{\gamma_1,T})` (makes :math:`a_x \ge \Lambda_X`),
    * ``"high"``: :math:`2^{\nu-1}\Lambda_X / (c_{x2} T^{1-\nu})`
      (makes :math:`2^{1-\nu} b_x \ge \Lambda_X`).

    Returns
    -------
    dict
        ``{"low": ..., "high": ...}``; :math:`\lambda_x` is the larger one.
    """
    lam = check_positive("Lambda_X", Lambda_X)
    c1 = check_positive("c_x1", c_x1)
    c2 = check_positive("c_x2", c_x2)
    rho = check_positive("rho", rho)
    T = check_positive("T", T)
    nu = check_real("nu", nu, low=1.0)
    return {
        "low": lam / (c1 * rho),
        "high": 2.0 ** (nu - 1.0) * lam / (c2 * T ** (1.0 - nu)),
    }


def lambda_x(Lambda_X: float, c_x1: float, c_x2: float, rho: float, T: float, nu: float) -> float:
    r"""Smallest admissible state-penalty gain :math:`\lambda_x`.

    ``eq:lambda_x``: the maximum of :func:`lambda_x_terms`.

    Parameters
    ----------
    Lambda_X : float
        Required dissipation rate (``eq:Lambda_X``).
    c_x1, c_x2 : float
        Penalty constants (:func:`state_penalty_constants`).
    rho : float
        Window constant (``eq:rho_state_window``).
    T : float
        Window in s.
    nu : float
        High exponent ``> 1``.

    Returns
    -------
    float
    """
    return max(lambda_x_terms(Lambda_X, c_x1, c_x2, rho, T, nu).values())


# --------------------------------------------------------------------------- critic


def replay_coefficients(
    sigma_min: float, k: int, gamma1: float, gamma2: float
) -> tuple[float, float]:
    r"""Coefficients of the critic dissipation per unit ``(2α_c)^μ`` and ``(2α_c)^ν``.

    From ``eq:h1_h2_recall`` (Lemmas ``lem:replay_coercivity`` and ``lem:perturbed_power``):
    :math:`c_{low} = 2^{-(\gamma_1+1)} \sigma_{\min}^{\gamma_1+1}`,
    :math:`c_{high} = 2^{-(\gamma_2+1)} k^{(1-\gamma_2)/2} \sigma_{\min}^{\gamma_2+1}`, so that
    :math:`h_1 = c_{low}(2\alpha_c)^\mu` and :math:`h_2 = c_{high}(2\alpha_c)^\nu`.

    Parameters
    ----------
    sigma_min : float
        Smallest singular value of the replay matrix ``eq:Omega_bar``, ``> 0``.
    k : int
        Replay-stack size, ``>= 1``.
    gamma1, gamma2 : float
        Critic exponents with ``0 < gamma1 < 1 < gamma2``.

    Returns
    -------
    tuple of float
        ``(c_low, c_high)``.
    """
    s = check_positive("sigma_min", sigma_min)
    kk = check_int("k", k, low=1)
    g1, g2 = _check_gammas(gamma1, gamma2)
    c_low = 2.0 ** (-(g1 + 1.0)) * s ** (g1 + 1.0)
    c_high = 2.0 ** (-(g2 + 1.0)) * float(kk) ** ((1.0 - g2) / 2.0) * s ** (g2 + 1.0)
    return c_low, c_high


def alpha_exact(T_W: float, sigma_min: float, k: int, gamma1: float, gamma2: float) -> float:
    r"""Critic gain for the exact-residual case.

    ``eq:alpha_exact``:

    .. math::

        \alpha_c \ge \frac{\Gamma(A_\gamma)\Gamma(B_\gamma)}{T_W(\gamma_2-\gamma_1)
        \sigma_{\min}^2 k^{(1-\gamma_1)(1-\gamma_2)/(2(\gamma_2-\gamma_1))}},

    :math:`A_\gamma = (\gamma_2-1)/(\gamma_2-\gamma_1)`,
    :math:`B_\gamma = (1-\gamma_1)/(\gamma_2-\gamma_1)`.

    Parameters
    ----------
    T_W : float
        Critic horizon in s, ``> 0``.
    sigma_min : float
        Smallest singular value of the replay matrix, ``> 0``.
    k : int
        Replay-stack size, ``>= 1``.
    gamma1, gamma2 : float
        Critic exponents with ``0 < gamma1 < 1 < gamma2``.

    Returns
    -------
    float
        The smallest gain that makes ``W̃ = 0`` for ``t >= T_E + T_W``.
    """
    T_W = check_positive("T_W", T_W)
    s = check_positive("sigma_min", sigma_min)
    kk = check_int("k", k, low=1)
    g1, g2 = _check_gammas(gamma1, gamma2)
    a_exp, b_exp = _gamma_exponents(g1, g2)
    k_exp = (1.0 - g1) * (1.0 - g2) / (2.0 * (g2 - g1))
    return math.exp(
        math.lgamma(a_exp)
        + math.lgamma(b_exp)
        - math.log(T_W * (g2 - g1))
        - 2.0 * math.log(s)
        - k_exp * math.log(float(kk))
    )


def alpha_practical(
    T_W: float, sigma_min: float, k: int, gamma1: float, gamma2: float, theta_W: float
) -> float:
    r"""Critic gain for the nonzero-residual (practical) case.

    ``eq:alpha_practical``:

    .. math::

        \alpha_c \ge \frac{\Gamma(A_\gamma)\Gamma(B_\gamma)}{(1-\theta_W) T_W (\gamma_2-\gamma_1)}
        \, c_{low}^{-A_\gamma}\, c_{high}^{-B_\gamma},

    with :math:`c_{low}, c_{high}` from :func:`replay_coefficients`.

    Parameters
    ----------
    T_W : float
        Critic horizon in s, ``> 0``.
    sigma_min : float
        Smallest singular value of the replay matrix, ``> 0``.
    k : int
        Replay-stack size, ``>= 1``.
    gamma1, gamma2 : float
        Critic exponents with ``0 < gamma1 < 1 < gamma2``.
    theta_W : float
        Dissipation fraction reserved for the residual, in ``(0, 1)``.

    Returns
    -------
    float
        The smallest gain that brings ``V_c`` into ``B_W`` (``eq:B_W``) by ``T_E + T_W``.
    """
    T_W = check_positive("T_W", T_W)
    theta_W = check_unit_open("theta_W", theta_W)
    c_low, c_high = replay_coefficients(sigma_min, k, gamma1, gamma2)
    g1, g2 = float(gamma1), float(gamma2)
    a_exp, b_exp = _gamma_exponents(g1, g2)
    return math.exp(
        math.lgamma(a_exp)
        + math.lgamma(b_exp)
        - math.log((1.0 - theta_W) * T_W * (g2 - g1))
        - a_exp * math.log(c_low)
        - b_exp * math.log(c_high)
    )


def alpha_closed(
    Lambda_X: float, sigma_min: float, k: int, gamma1: float, gamma2: float
) -> tuple[float, float]:
    r"""The two closed-loop lower bounds of the critic gain.

    ``eq:alpha_closed``: :math:`\underline\alpha_{X,1} = \tfrac12 (\Lambda_X / c_{low})^{1/\mu}`
    (makes :math:`h_1 \ge \Lambda_X`) and
    :math:`\underline\alpha_{X,2} = \tfrac12 (2^{\nu-1}\Lambda_X / c_{high})^{1/\nu}`
    (makes :math:`h_2 \ge 2^{\nu-1}\Lambda_X`).

    Parameters
    ----------
    Lambda_X : float
        Required dissipation rate (``eq:Lambda_X``), ``> 0``.
    sigma_min : float
        Smallest singular value of the replay matrix, ``> 0``.
    k : int
        Replay-stack size, ``>= 1``.
    gamma1, gamma2 : float
        Critic exponents with ``0 < gamma1 < 1 < gamma2``.

    Returns
    -------
    tuple of float
        ``(low, high)``: the bounds from the low and the high power.
    """
    lam = check_positive("Lambda_X", Lambda_X)
    c_low, c_high = replay_coefficients(sigma_min, k, gamma1, gamma2)
    mu = 0.5 * (float(gamma1) + 1.0)
    nu = 0.5 * (float(gamma2) + 1.0)
    low = 0.5 * (lam / c_low) ** (1.0 / mu)
    high = 0.5 * (2.0 ** (nu - 1.0) * lam / c_high) ** (1.0 / nu)
    return low, high


# --------------------------------------------------------------------------- the chain


@dataclass(frozen=True)
class DesignResult:
    """Every number of the offline design, from ``T_p`` to ``λx`` and ``α_c``.

    Built by :func:`design`. Times in s, rates in 1/s. ``alpha_bounds`` holds the three lower
    bounds of the critic gain (``"critic"``: ``eq:alpha_practical``; ``"closed_loop_low"`` and
    ``"closed_loop_high"``: the two terms of ``eq:alpha_closed``); ``alpha_c`` is the largest and
    ``alpha_binding`` its key. ``lambda_x_bounds`` holds the two terms of ``eq:lambda_x``
    (``"low"``, ``"high"``); ``rho_bounds`` the two terms of ``eq:rho_state_window``
    (``"derivative"``, ``"energy"``). ``C1``, ``C2`` are ``eq:C1_C2`` at the chosen gains;
    ``critic_time_bound`` (``<= T_W``) and ``closed_loop_time_bound`` (``<= T_X``) are the
    uniform settling bounds (``eq:Gamma_time_bound``) those gains certify.
    """

    T_p: float
    T_E: float
    T: float
    T_W: float
    T_X: float
    mu: float
    nu: float
    C_mu_nu: float
    Lambda_X: float
    Ibar_x: float
    rho_gamma1_T: float
    rho_bounds: dict[str, float]
    rho_binding: str
    c_x1: float
    c_x2: float
    lambda_x: float
    lambda_x_bounds: dict[str, float]
    lambda_binding: str
    alpha_exact: float
    alpha_bounds: dict[str, float]
    alpha_c: float
    alpha_binding: str
    C1: float
    C2: float
    critic_time_bound: float
    closed_loop_time_bound: float
    sigma_min: float
    sigma_req: float
    informative: bool
    k: int
    N: int
    parameters: DesignParameters

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready plain Python types; the key names are the field names."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, DesignParameters):
                out[name] = value.model_dump()
            elif isinstance(value, dict):
                out[name] = {str(key): float(v) for key, v in value.items()}
            elif isinstance(value, bool):
                out[name] = bool(value)
            elif isinstance(value, int):
                out[name] = int(value)
            elif isinstance(value, float):
                out[name] = float(value)
            else:
                out[name] = value
        return out


def design(params: DesignParameters | None = None) -> DesignResult:
    r"""Run the whole offline design chain of Section V.

    ``eq:deadline_allocation`` → ``eq:C_mu_nu_closed_loop`` → ``eq:Lambda_X`` →
    ``eq:Ibar_x`` → ``eq:rho_state_window`` → Remark ``rem:cost_induced_fixed_time`` (with
    ``c̄ = v_bar``) → ``eq:lambda_x`` → ``eq:alpha_practical`` and ``eq:alpha_closed``
    (``α_c`` = the largest of the three bounds) → ``eq:C1_C2``.
    The exponents of the closed loop are ``μ = (γ1+1)/2`` and ``ν = (γ2+1)/2``
    (``eq:closed_loop_mu_nu``); the smallest
    admissible ``λx`` and ``α_c`` are chosen.

    Parameters
    ----------
    params : DesignParameters, optional
        The design inputs; the paper's values when omitted.

    Returns
    -------
    DesignResult

    Examples
    --------
    The paper's deadline of 2.2 s gives its gains (SPEC §2):

    >>> from ptirl.design import DesignParameters, design
    >>> res = design(DesignParameters(deadline=2.2))
    >>> round(res.lambda_x, 5), round(res.alpha_c, 2), res.alpha_binding
    (41.37109, 10648.97, 'critic')
    """
    p = DesignParameters() if params is None else params
    g1, g2 = p.gamma1, p.gamma2
    mu, nu = 0.5 * (g1 + 1.0), 0.5 * (g2 + 1.0)
    T_W, T_X = deadline_allocation(p.deadline, p.informativity_time, p.window, p.chi)
    c_mn = C_mu_nu(mu, nu)
    lam_X = Lambda_X(mu, nu, p.theta_j, T_X)
    ib = Ibar_x(p.window, p.v_bar, p.r_omega)
    rho_terms = rho_state_window_terms(g1, p.window, p.l_vdot, ib)
    rho_binding = min(rho_terms, key=rho_terms.__getitem__)
    rho = rho_terms[rho_binding]
    c_x1, c_x2 = state_penalty_constants(p.kappa1, p.kappa2, g1, nu, p.v_bar)
    lam_terms = lambda_x_terms(lam_X, c_x1, c_x2, rho, p.window, nu)
    lam_binding = max(lam_terms, key=lam_terms.__getitem__)
    lam_x = lam_terms[lam_binding]
    k = p.stack_size
    a_W = alpha_practical(T_W, p.sigma_min, k, g1, g2, p.theta_w)
    a_low, a_high = alpha_closed(lam_X, p.sigma_min, k, g1, g2)
    bounds = {"critic": a_W, "closed_loop_low": a_low, "closed_loop_high": a_high}
    a_binding = max(bounds, key=bounds.__getitem__)
    a_c = bounds[a_binding]
    c_low, c_high = replay_coefficients(p.sigma_min, k, g1, g2)
    h1 = c_low * (2.0 * a_c) ** mu
    h2 = c_high * (2.0 * a_c) ** nu
    a_x = lam_x * c_x1 * rho
    b_x = lam_x * c_x2 * p.window ** (1.0 - nu)
    C1 = min(a_x, h1)
    C2 = 2.0 ** (1.0 - nu) * min(b_x, h2)
    return DesignResult(
        T_p=p.deadline,
        T_E=p.informativity_time,
        T=p.window,
        T_W=T_W,
        T_X=T_X,
        mu=mu,
        nu=nu,
        C_mu_nu=c_mn,
        Lambda_X=lam_X,
        Ibar_x=ib,
        rho_gamma1_T=rho,
        rho_bounds=rho_terms,
        rho_binding=rho_binding,
        c_x1=c_x1,
        c_x2=c_x2,
        lambda_x=lam_x,
        lambda_x_bounds=lam_terms,
        lambda_binding=lam_binding,
        alpha_exact=alpha_exact(T_W, p.sigma_min, k, g1, g2),
        alpha_bounds=bounds,
        alpha_c=a_c,
        alpha_binding=a_binding,
        C1=C1,
        C2=C2,
        critic_time_bound=gamma_normalization(
            mu, nu, 1.0, (1.0 - p.theta_w) * h1, (1.0 - p.theta_w) * h2
        ),
        closed_loop_time_bound=gamma_normalization(
            mu, nu, 1.0, (1.0 - p.theta_j) * C1, (1.0 - p.theta_j) * C2
        ),
        sigma_min=p.sigma_min,
        sigma_req=p.sigma_req,
        informative=p.sigma_min >= p.sigma_req,
        k=k,
        N=p.n_basis,
        parameters=p,
    )
