"""Γ-normalised settling-time integrals of two-power dissipation inequalities.

The paper's deadline design rests on one closed form: for ``0 < p < 1 < q`` the time a
solution of ``ẏ = -(a y^p + b y^q)`` needs to reach zero from any initial value is bounded
by a product of Euler Γ values (Theorem ``thm:normalized_predefined_time``, Lemma
``lem:Gamma_comparison``). Everything is computed in float64; the Γ products are formed in
log space so that extreme coefficients neither overflow nor underflow prematurely.
"""

from __future__ import annotations

import math

from scipy import special

from ptirl._checks import check_positive, check_real

__all__ = [
    "gamma_normalization",
    "two_power_integral",
    "two_power_time_bound",
]


def _check_exponent_pair(gamma1: float, gamma2: float) -> tuple[float, float]:
    g1 = check_real("gamma1", gamma1, low=0.0, high=1.0)
    g2 = check_real("gamma2", gamma2, low=1.0)
    return g1, g2


def gamma_normalization(p: float, q: float, r: float, alpha: float, beta: float) -> float:
    r"""Normalising constant :math:`\gamma_{p,q,r}` of the predefined-time comparison.

    Implements ``eq:gamma_normalization``:

    .. math::

        \gamma_{p,q,r} = \frac{\Gamma\!\left(\frac{1-pr}{q-p}\right)
        \Gamma\!\left(\frac{qr-1}{q-p}\right)}{\alpha^r\,\Gamma(r)\,(q-p)}
        \left(\frac{\alpha}{\beta}\right)^{\frac{1-pr}{q-p}},

    which equals :math:`\int_0^\infty (\alpha s^p + \beta s^q)^{-r}\,ds`, the largest time
    ``ẏ = -(α y^p + β y^q)^r`` can take to reach zero (``eq:normalized_exponent_conditions``).

    Parameters
    ----------
    p, q : float
        Exponents with ``0 < p < q``.
    r : float
        Outer exponent with ``p r < 1 < q r``.
    alpha, beta : float
        Positive coefficients of the low and high powers.

    Returns
    -------
    float
        :math:`\gamma_{p,q,r}` (a time, in the units of ``1/alpha^r``).

    Raises
    ------
    ValueError
        If a parameter is not finite or violates ``0 < p < q``, ``p r < 1 < q r``,
        ``alpha > 0``, ``beta > 0``.
    """
    p = check_positive("p", p)
    q = check_real("q", q, low=p)
    r = check_positive("r", r)
    alpha = check_positive("alpha", alpha)
    beta = check_positive("beta", beta)
    if not p * r < 1.0:
        raise ValueError(
            f"p*r = {p * r:g} is outside its allowed range (0, 1) (p = {p:g}, r = {r:g})"
        )
    if not q * r > 1.0:
        raise ValueError(
            f"q*r = {q * r:g} is outside its allowed range (1, inf) (q = {q:g}, r = {r:g})"
        )
    a_exp = (1.0 - p * r) / (q - p)
    b_exp = (q * r - 1.0) / (q - p)
    log_value = (
        math.lgamma(a_exp)
        + math.lgamma(b_exp)
        - r * math.log(alpha)
        - math.lgamma(r)
        - math.log(q - p)
        + a_exp * (math.log(alpha) - math.log(beta))
    )
    return math.exp(log_value)


def two_power_integral(a: float, b: float, gamma1: float, gamma2: float, y0: float) -> float:
    r"""Exact settling-time integral from a finite initial value.

    The first bound of ``eq:Gamma_time_bound``:

    .. math::

        T(Y_0) \le \int_0^{Y_0} \frac{ds}{a s^{\mu} + b s^{\nu}}
        = \gamma_{\mu,\nu,1}\; I_{w/(1+w)}(A, B),

    with :math:`\mu = (\gamma_1+1)/2`, :math:`\nu = (\gamma_2+1)/2`,
    :math:`A = (1-\mu)/(\nu-\mu)`, :math:`B = (\nu-1)/(\nu-\mu)`,
    :math:`w = (b/a) Y_0^{\nu-\mu}` and :math:`I_x` the regularised incomplete beta
    function. It increases to :func:`two_power_time_bound` as ``y0 → ∞``.

    Parameters
    ----------
    a, b : float
        Positive low- and high-power coefficients of ``eq:two_power_exact``.
    gamma1, gamma2 : float
        Exponents with ``0 < gamma1 < 1 < gamma2``.
    y0 : float
        Initial value ``Y(t0) >= 0``; ``inf`` gives the uniform bound.

    Returns
    -------
    float
        The integral, a time in the units of ``1/a``.
    """
    a = check_positive("a", a)
    b = check_positive("b", b)
    g1, g2 = _check_exponent_pair(gamma1, gamma2)
    try:
        y0f = float(y0)
    except (TypeError, ValueError):
        raise ValueError(f"y0 = {y0!r} is not a real number; allowed range [0, inf]") from None
    if math.isnan(y0f) or y0f < 0.0:
        raise ValueError(f"y0 = {y0f:g} is outside its allowed range [0, inf]")
    mu = 0.5 * (g1 + 1.0)
    nu = 0.5 * (g2 + 1.0)
    total = gamma_normalization(mu, nu, 1.0, a, b)
    if y0f == 0.0:
        return 0.0
    if math.isinf(y0f):
        return total
    a_exp = (1.0 - mu) / (nu - mu)
    b_exp = (nu - 1.0) / (nu - mu)
    log_w = math.log(b) - math.log(a) + (nu - mu) * math.log(y0f)
    # I_x(A, B) at x = w/(1+w). Its slope blows up as x -> 1 (B < 1), so for w > 1 use the
    # complement I_x(A, B) = 1 - I_{1-x}(B, A) with 1 - x = 1/(1+w) formed without rounding x.
    if log_w <= 0.0:
        w = math.exp(log_w)
        fraction = float(special.betainc(a_exp, b_exp, w / (1.0 + w)))
    else:
        inv_w = math.exp(-log_w)
        fraction = 1.0 - float(special.betainc(b_exp, a_exp, inv_w / (1.0 + inv_w)))
    return total * fraction


def two_power_time_bound(a: float, b: float, gamma1: float, gamma2: float) -> float:
    r"""Uniform settling-time bound of the two-power inequality.

    The last term of ``eq:Gamma_time_bound``:

    .. math::

        T < \frac{2\,\Gamma\!\left(\frac{\gamma_2-1}{\gamma_2-\gamma_1}\right)
        \Gamma\!\left(\frac{1-\gamma_1}{\gamma_2-\gamma_1}\right)}{(\gamma_2-\gamma_1)\,
        a^{\frac{\gamma_2-1}{\gamma_2-\gamma_1}}\, b^{\frac{1-\gamma_1}{\gamma_2-\gamma_1}}},

    valid for every initial value of ``Ẏ <= -a Y^μ - b Y^ν``. It equals
    ``gamma_normalization(mu, nu, 1, a, b)``.

    Parameters
    ----------
    a, b : float
        Positive low- and high-power coefficients.
    gamma1, gamma2 : float
        Exponents with ``0 < gamma1 < 1 < gamma2``.

    Returns
    -------
    float
        The bound, a time in the units of ``1/a``.

    Examples
    --------
    >>> round(two_power_time_bound(1.0, 1.0, 0.5, 2.0), 6)
    4.836798
    """
    a = check_positive("a", a)
    b = check_positive("b", b)
    g1, g2 = _check_exponent_pair(gamma1, gamma2)
    a_exp = (g2 - 1.0) / (g2 - g1)
    b_exp = (1.0 - g1) / (g2 - g1)
    log_value = (
        math.log(2.0)
        + math.lgamma(a_exp)
        + math.lgamma(b_exp)
        - math.log(g2 - g1)
        - a_exp * math.log(a)
        - b_exp * math.log(b)
    )
    return math.exp(log_value)
