"""The signed power and the scalar inequalities the convergence proofs use (vectorised NumPy).

Each function returns the quantity a lemma bounds, or the bound itself, so that the lemma can
be checked numerically: Lemma ``lem:perturbed_power``, Lemma ``lem:replay_coercivity``,
Lemma ``lem:power_sum`` and Lemma ``lem:optimized_young``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ptirl._checks import check_positive, check_real

__all__ = [
    "ReplayCoercivity",
    "coercive_high_coefficient",
    "coercive_low_coefficient",
    "optimized_young_constant",
    "perturbed_power_bound",
    "power_sum_bounds",
    "replay_coercivity_bounds",
    "replay_sigma_min",
    "signed_power",
]

FloatArray = NDArray[np.float64]


def signed_power(x: ArrayLike, gamma: float) -> FloatArray:
    r"""Signed power :math:`\lceil x\rfloor^\gamma = \operatorname{sign}(x)|x|^\gamma`.

    The nonlinearity of the critic flow ``eq:critic_update``; odd, and continuous for
    ``gamma > 0`` (``⌈0⌋^γ = 0``).

    Parameters
    ----------
    x : array_like
        Real input.
    gamma : float
        Exponent ``> 0``.

    Returns
    -------
    numpy.ndarray
        float64, the shape of ``x``.

    Examples
    --------
    >>> signed_power([-4.0, 0.0, 9.0], 0.5)
    array([-2.,  0.,  3.])
    """
    g = check_positive("gamma", gamma)
    xa = np.asarray(x, dtype=np.float64)
    return np.sign(xa) * np.abs(xa) ** g


def perturbed_power_bound(z: ArrayLike, eps: ArrayLike, gamma: float) -> FloatArray:
    r"""Right-hand side of the perturbed signed-power inequality.

    ``eq:perturbed_power``: for every ``gamma > 0`` and real ``z, ε``,

    .. math::

        z\lceil -z+\epsilon\rfloor^\gamma \le -2^{-(\gamma+1)}|z|^{\gamma+1}
        + (1 + 2\cdot3^\gamma)|\epsilon|^{\gamma+1};

    at ``ε = 0`` the left side equals ``-|z|^{γ+1}`` (``eq:exact_signed_power_identity``).

    Parameters
    ----------
    z, eps : array_like
        Broadcastable real arrays.
    gamma : float
        Exponent ``> 0``.

    Returns
    -------
    numpy.ndarray
        The bound, float64.
    """
    g = check_positive("gamma", gamma)
    za = np.asarray(z, dtype=np.float64)
    ea = np.asarray(eps, dtype=np.float64)
    return -(2.0 ** (-(g + 1.0))) * np.abs(za) ** (g + 1.0) + (1.0 + 2.0 * 3.0**g) * np.abs(ea) ** (
        g + 1.0
    )


def replay_sigma_min(Omega_bar: ArrayLike) -> float:
    r"""Smallest singular value of the replay matrix ``eq:Omega_bar``.

    Parameters
    ----------
    Omega_bar : array_like
        ``N × k`` matrix of normalised regressors, ``k >= N``.

    Returns
    -------
    float
        :math:`\sigma_N(\bar\Omega)`, positive exactly when ``rank = N`` (``eq:richness``).
    """
    om = np.asarray(Omega_bar, dtype=np.float64)
    if om.ndim != 2 or om.shape[0] > om.shape[1] or om.shape[0] == 0:
        raise ValueError(
            f"Omega_bar has shape {om.shape}; allowed: N x k with 1 <= N <= k (eq:Omega_bar)"
        )
    if not np.all(np.isfinite(om)):
        raise ValueError("Omega_bar contains non-finite entries; allowed: finite entries")
    return float(np.linalg.svd(om, compute_uv=False)[-1])


def coercive_low_coefficient(sigma_min: float, gamma1: float) -> float:
    r"""Coefficient of ``eq:coercive_low``: :math:`\sigma_{\min}^{\gamma_1+1}`.

    Parameters
    ----------
    sigma_min : float
        Smallest singular value of the replay matrix, ``> 0``.
    gamma1 : float
        Low exponent in ``(0, 1)``.

    Returns
    -------
    float
    """
    s = check_positive("sigma_min", sigma_min)
    g1 = check_real("gamma1", gamma1, low=0.0, high=1.0)
    return s ** (g1 + 1.0)


def coercive_high_coefficient(sigma_min: float, k: int, gamma2: float) -> float:
    r"""Coefficient of ``eq:coercive_high``.

    :math:`k^{(1-\gamma_2)/2}\sigma_{\min}^{\gamma_2+1}`.

    Parameters
    ----------
    sigma_min : float
        Smallest singular value of the replay matrix, ``> 0``.
    k : int
        Replay-stack size, ``>= 1``.
    gamma2 : float
        High exponent, ``>= 1``.

    Returns
    -------
    float
    """
    s = check_positive("sigma_min", sigma_min)
    kk = check_real("k", k, low=1.0, low_open=False)
    g2 = check_real("gamma2", gamma2, low=1.0, low_open=False)
    return kk ** ((1.0 - g2) / 2.0) * s ** (g2 + 1.0)


class ReplayCoercivity(NamedTuple):
    """Both sides of Lemma ``lem:replay_coercivity`` for one weight error (``lhs >= rhs``)."""

    low_sum: float
    low_bound: float
    high_sum: float
    high_bound: float


def replay_coercivity_bounds(
    Omega_bar: ArrayLike, W: ArrayLike, gamma1: float, gamma2: float
) -> ReplayCoercivity:
    r"""Evaluate both sides of the replay-stack coercivity inequalities.

    ``eq:coercive_low``: :math:`\sum_i |\tilde W^\top\omega_i|^{\gamma_1+1} \ge
    \sigma_{\min}^{\gamma_1+1}\|\tilde W\|^{\gamma_1+1}`;
    ``eq:coercive_high``: :math:`\sum_i |\tilde W^\top\omega_i|^{\gamma_2+1} \ge
    k^{(1-\gamma_2)/2}\sigma_{\min}^{\gamma_2+1}\|\tilde W\|^{\gamma_2+1}`.

    Parameters
    ----------
    Omega_bar : array_like
        ``N × k`` replay matrix (columns ``ω_i``), full row rank.
    W : array_like
        Weight error of length ``N``.
    gamma1, gamma2 : float
        ``0 < gamma1 < 1 <= gamma2``.

    Returns
    -------
    ReplayCoercivity
        ``(low_sum, low_bound, high_sum, high_bound)``.
    """
    om = np.asarray(Omega_bar, dtype=np.float64)
    s = replay_sigma_min(om)
    w = np.asarray(W, dtype=np.float64)
    if w.shape != (om.shape[0],):
        raise ValueError(f"W has shape {w.shape}; allowed: ({om.shape[0]},) to match Omega_bar")
    g1 = check_real("gamma1", gamma1, low=0.0, high=1.0)
    g2 = check_real("gamma2", gamma2, low=1.0, low_open=False)
    proj = np.abs(om.T @ w)
    norm = float(np.linalg.norm(w))
    k = om.shape[1]
    return ReplayCoercivity(
        low_sum=float(np.sum(proj ** (g1 + 1.0))),
        low_bound=coercive_low_coefficient(s, g1) * norm ** (g1 + 1.0) if s > 0 else 0.0,
        high_sum=float(np.sum(proj ** (g2 + 1.0))),
        high_bound=coercive_high_coefficient(s, k, g2) * norm ** (g2 + 1.0) if s > 0 else 0.0,
    )


def power_sum_bounds(
    a: ArrayLike, b: ArrayLike, mu: float, nu: float
) -> tuple[FloatArray, FloatArray]:
    r"""Lower bounds of Lemma ``lem:power_sum``.

    For ``a, b >= 0``: :math:`a^\mu + b^\mu \ge (a+b)^\mu` when ``0 < mu < 1`` and
    :math:`a^\nu + b^\nu \ge 2^{1-\nu}(a+b)^\nu` when ``nu > 1`` (used to reach
    ``eq:J_comparison``).

    Parameters
    ----------
    a, b : array_like
        Nonnegative, broadcastable.
    mu : float
        In ``(0, 1)``.
    nu : float
        In ``(1, inf)``.

    Returns
    -------
    tuple of numpy.ndarray
        ``((a+b)^mu, 2^(1-nu) (a+b)^nu)``.
    """
    m = check_real("mu", mu, low=0.0, high=1.0)
    n = check_real("nu", nu, low=1.0)
    aa = np.asarray(a, dtype=np.float64)
    bb = np.asarray(b, dtype=np.float64)
    if np.any(aa < 0.0) or np.any(bb < 0.0):
        raise ValueError("a and b must be in [0, inf) (lem:power_sum)")
    total = aa + bb
    return total**m, 2.0 ** (1.0 - n) * total**n


def optimized_young_constant(p: float, b: float, c: ArrayLike) -> FloatArray:
    r"""Smallest constant of the optimised Young inequality.

    ``eq:optimized_Young``: for ``p > 1``, ``b > 0``, ``c >= 0`` and all ``s >= 0``,
    :math:`cs \le bs^p + (p-1)p^{-p/(p-1)} b^{-1/(p-1)} c^{p/(p-1)}`; the constant equals
    :math:`\max_{s\ge0}(cs - bs^p)`, attained at :math:`s^\star = (c/(bp))^{1/(p-1)}`.

    Parameters
    ----------
    p : float
        Exponent ``> 1``.
    b : float
        Coefficient ``> 0``.
    c : array_like
        Nonnegative.

    Returns
    -------
    numpy.ndarray
        float64; ``inf`` where the constant exceeds the float64 range.
    """
    pp = check_real("p", p, low=1.0)
    bb = check_positive("b", b)
    cc = np.asarray(c, dtype=np.float64)
    if np.any(cc < 0.0) or not np.all(np.isfinite(cc)):
        raise ValueError("c must be in [0, inf) (eq:optimized_Young)")
    # In log space: for p near 1 the factors b^(-1/(p-1)) and c^(p/(p-1)) overflow separately
    # even when their product does not. A constant beyond float64 is returned as inf.
    e = pp / (pp - 1.0)
    log_const = math.log(pp - 1.0) - e * math.log(pp) - math.log(bb) / (pp - 1.0)
    positive = cc > 0.0
    with np.errstate(over="ignore"):
        logs = log_const + e * np.log(np.where(positive, cc, 1.0))
        return np.where(positive, np.exp(logs), 0.0)
