"""A plain NumPy implementation of the paper's closed loop, for two purposes:

* a *baseline* for the benchmark (``bench_simulate.py``): the same run as ptirl's compiled
  JAX loop, one Python iteration per sample;
* an *independent* cross-check (``tests/test_numpy_reference.py``): the manipulator is
  written again from the paper's formulas (§VI), and the learner from the paper's
  equations, without importing any of ptirl's numerics. The two must agree to rounding.

Supports the quadratic (degree-2) monomial basis only, which keeps the Jacobian explicit.
"""

from __future__ import annotations

import itertools

import numpy as np


def manipulator_maps(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f(x)`` and ``g(x) = k(x) = [0; M⁻¹]`` of the paper's two-link manipulator."""
    q1, q2, qd1, qd2 = x
    c2, s2 = np.cos(q2), np.sin(q2)
    m11, m12, m22 = 2.70 + 0.70 * c2, 0.80 + 0.35 * c2, 0.80
    minv = np.array([[m22, -m12], [-m12, m11]]) / (m11 * m22 - m12 * m12)
    cmat = np.array([[-0.35 * qd2 * s2, -0.35 * (qd1 + qd2) * s2], [0.35 * qd1 * s2, 0.0]])
    qd = np.array([qd1, qd2])
    grav = np.array([8.5 * np.sin(q1) + 2.6 * np.sin(q1 + q2), 2.6 * np.sin(q1 + q2)])
    acc = -minv @ (cmat @ qd + np.array([0.12, 0.08]) * qd + grav)
    g = np.vstack([np.zeros((2, 2)), minv])
    return np.concatenate([qd, acc]), g


def paper_attack(t: float) -> np.ndarray:
    e = np.exp(-0.26 * t)
    return e * np.array(
        [
            1.45 * np.sin(5.6 * t + 0.20)
            + 0.95 * np.sin(11.8 * t - 0.10)
            + 0.48 * np.cos(17.4 * t + 0.35),
            -1.30 * np.cos(6.2 * t - 0.25)
            + 0.82 * np.sin(12.5 * t + 0.40)
            - 0.42 * np.cos(18.6 * t - 0.15),
        ]
    )


def paper_disturbance(t: float) -> np.ndarray:
    e = np.exp(-0.31 * t)
    return e * np.array(
        [
            0.40 * np.sin(6.8 * t + 0.15)
            + 0.22 * np.cos(13.2 * t + 0.25)
            + 0.11 * np.sin(19.5 * t - 0.30),
            -0.35 * np.cos(6.1 * t - 0.50)
            + 0.20 * np.sin(12.6 * t + 0.05)
            - 0.10 * np.cos(18.8 * t + 0.38),
        ]
    )


PAIRS = list(itertools.combinations_with_replacement(range(4), 2))


def phi(x: np.ndarray) -> np.ndarray:
    return np.array([x[i] * x[j] for i, j in PAIRS])


def dphi(x: np.ndarray) -> np.ndarray:
    jac = np.zeros((len(PAIRS), 4))
    for r, (i, j) in enumerate(PAIRS):
        jac[r, i] += x[j]
        jac[r, j] += x[i]
    return jac


def prox(w0, omega, target, step, ex=(0.5, 2.0), max_iter=40, xtol=1e-12):
    """Backward-Euler step of the two-power critic flow, damped Newton + Armijo."""

    def obj(w):
        e = np.abs(omega @ w + target)
        return sum(np.sum(e ** (q + 1) / (q + 1)) for q in ex) + np.sum((w - w0) ** 2) / (2 * step)

    w = w0.copy()
    for _ in range(max_iter):
        e = omega @ w + target
        ae = np.abs(e)
        grad = omega.T @ sum(np.sign(e) * ae**q for q in ex) + (w - w0) / step
        curv = sum(q * np.maximum(ae, 1e-12) ** (q - 1) for q in ex)
        hess = (omega * curv[:, None]).T @ omega + np.eye(len(w)) / step
        d = np.linalg.solve(hess, grad)
        f0, slope, t = obj(w), grad @ d, 1.0
        for _ in range(50):
            if obj(w - t * d) <= f0 - 1e-4 * t * slope:
                break
            t *= 0.5
        w = w - t * d
        if np.max(np.abs(t * d)) <= xtol * (1 + np.max(np.abs(w))):
            break
    return w


def run(
    x0: np.ndarray,
    w0: np.ndarray,
    stack_omega: np.ndarray,
    stack_target: np.ndarray,
    *,
    lambda_x: float,
    alpha: float,
    n_steps: int,
    dt: float = 1e-3,
    window_steps: int = 50,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The learning closed loop (no probing, stack frozen, online term on): ``(x, u, W)``."""
    qx, r, tmat, smat = np.diag([7.0, 6.0, 1.5, 1.2]), 0.06, 0.8, 1.0
    ga, gd, ubar, k1, k2 = 3.5, 4.5, 8.0, 0.60, 0.04
    x, w = np.asarray(x0, float), np.asarray(w0, float)
    phis, costs = [], [0.0]
    xs, us, ws = [], [], []
    last_cost = 0.0
    for n in range(n_steps + 1):
        t = n * dt
        _, g = manipulator_maps(x)
        grad_v = dphi(x).T @ w
        s = np.clip(0.5 * (g.T @ grad_v) / (r * ubar), -18.0, 18.0)
        u = -ubar * np.tanh(s)
        a_hat = (g.T @ grad_v) / (2 * ga**2 * tmat)
        d_hat = (g.T @ grad_v) / (2 * gd**2 * smat)
        nx = np.linalg.norm(x)
        ln_cosh = np.abs(s) + np.log1p(np.exp(-2 * np.abs(s))) - np.log(2.0)
        cost = (
            x @ qx @ x
            + lambda_x * (k1 * nx + k2 * nx**3)
            + np.sum(2 * ubar**2 * r * (s * np.tanh(s) - ln_cosh))
            - ga**2 * tmat * a_hat @ a_hat
            - gd**2 * smat * d_hat @ d_hat
        )
        if n > 0:
            costs.append(costs[-1] + 0.5 * dt * (last_cost + cost))
        last_cost = cost
        phis.append(phi(x))
        om_all, tg_all = stack_omega, stack_target
        if n >= window_steps:
            dp = phis[-1] - phis[-1 - window_steps]
            rho = costs[-1] - costs[-1 - window_steps]
            m = 1 + dp @ dp
            om_all = np.vstack([stack_omega, dp / m])
            tg_all = np.append(stack_target, rho / m)
        w = prox(w, om_all, tg_all, alpha * dt)
        xs.append(x.copy())
        us.append(u)
        ws.append(w.copy())

        def rhs(tau: float, z: np.ndarray, u: np.ndarray = u) -> np.ndarray:
            fz, gz = manipulator_maps(z)
            return fz + gz @ (u + paper_attack(tau)) + gz @ paper_disturbance(tau)

        k_1 = rhs(t, x)
        k_2 = rhs(t + dt / 2, x + dt / 2 * k_1)
        k_3 = rhs(t + dt / 2, x + dt / 2 * k_2)
        k_4 = rhs(t + dt, x + dt * k_3)
        x = x + dt / 6 * (k_1 + 2 * k_2 + 2 * k_3 + k_4)
    return np.array(xs), np.array(us), np.array(ws)
