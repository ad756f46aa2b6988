"""The design's certificates next to what a run did: residual constants estimated from the
run, fed to :func:`ptirl.design.certify`, and the certified radii against the measured ones."""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.design import ResidualConstants, certify, mismatch_coefficients
from ptirl.experiments.runner import PreparedScenario, RunResult
from ptirl.studies.paper.claims import settling_time
from ptirl.studies.paper.config import SETTLE_TOL

__all__ = ["certificate_check", "certificate_verdict"]


def certificate_check(
    prep: PreparedScenario, result: RunResult, *, tol: float = SETTLE_TOL
) -> dict[str, Any]:
    """The certificates of the design next to what the run did.

    Residual constants are estimated from the run (after ``T_E``) and fed to
    :func:`ptirl.design.certify`; every estimate is named in ``estimates``.
    """
    res = prep.design
    traj = result.trajectory
    out: dict[str, Any] = {"deadline": float(res.T_p), "tolerance": tol}
    if result.status != "ok" or len(traj.t) < 2:
        out["note"] = f"run {result.status}: {result.reason}"
        return out
    t, w, x = traj.t, traj.weights, traj.x
    w_end = w[-1]
    settle = settling_time(t, w, tol)
    out["critic"] = {
        "settling_time": settle,
        "T_W": float(res.T_W),
        "T_E_plus_T_W": float(res.T_E + res.T_W),
        "critic_time_bound": float(res.critic_time_bound),
        "within_T_E_plus_T_W": settle is not None and settle <= res.T_E + res.T_W,
    }
    after = t >= res.T_E
    stack = prep.stack
    filled = np.asarray(stack.filled, dtype=bool)
    om = np.asarray(stack.omega)[filled]
    c = np.asarray(stack.target)[filled]
    e_stack = float(np.max(np.abs(w[after] @ om.T + c[None, :])))
    e_online = float(np.max(np.abs(traj.residual[after])))
    ctrl = prep.controller
    game = ctrl.game
    pol = jax.jit(jax.vmap(ctrl.policy))(jnp.asarray(w[after]), jnp.asarray(x[after]))
    _, a_hat, d_hat, _, _, jac, g, k = (np.asarray(v) for v in pol)
    T_mat, S_mat = np.asarray(game.T), np.asarray(game.S)
    ga, gd = float(game.gamma_a), float(game.gamma_d)
    supply = ga**2 * np.einsum("ti,ij,tj->t", a_hat, T_mat, a_hat) + gd**2 * np.einsum(
        "ti,ij,tj->t", d_hat, S_mat, d_hat
    )
    grad_v = np.einsum("tnk,tn->tk", jac, w[after])
    phi = np.asarray(prep.basis(jnp.asarray(x)))
    xn = np.linalg.norm(x, axis=1)
    sel = xn > 1e-3 * max(float(np.max(xn)), 1e-300)
    v_ratio = float(np.min((phi[sel] @ w_end) / xn[sel] ** 2)) if np.any(sel) else float("nan")
    est = {
        "eps_Hm": max(e_stack, e_online),
        "eps_Hm_stack": e_stack,
        "eps_Hm_online": e_online,
        "Delta_H": float(np.max(supply)),
        "p_V": float(np.max(np.linalg.norm(grad_v, axis=1))),
        "g_bar": float(np.max(np.linalg.norm(g, ord=2, axis=(1, 2)))),
        "k_bar": float(np.max(np.linalg.norm(k, ord=2, axis=(1, 2)))),
        "phi_g": float(np.max(np.linalg.norm(jac, ord=2, axis=(1, 2)))),
        "eps_g": 0.0,
        "a_r": float(np.max(np.linalg.norm(traj.a[after] - a_hat, axis=1))),
        "d_r": float(np.max(np.linalg.norm(traj.d[after] - d_hat, axis=1))),
        "b1": 1.0,
        "b2": 1.0,
        "v_lower": v_ratio,
    }
    out["estimates"] = est
    out["estimate_notes"] = {
        "eps_Hm": "max |normalised residual| over the stack and the online windows after T_E",
        "Delta_H": "max γa²âᵀTâ + γd²d̂ᵀSd̂ along the run after T_E (learned â, d̂)",
        "p_V": "max ‖∇V̂(x)‖ along the run (stands in for c_∇V r_Ω)",
        "g_bar, k_bar, phi_g": "max spectral norms along the run",
        "eps_g": "basis gradient error: not measurable without V*; 0 (optimistic)",
        "a_r, d_r": "max ‖a − â‖, ‖d − d̂‖ along the run after T_E",
        "b1, b2": "Young splitting weights, free: 1",
        "v_lower": "min V̂(x)/‖x‖² over the visited states with the final weights",
    }
    x_after = float(np.max(xn[t >= res.T_p]))
    w_after = float(np.max(np.linalg.norm(w[t >= res.T_p] - w_end, axis=1)))
    out["measured_after_T_p"] = {"max_state_norm": x_after, "max_weight_deviation": w_after}
    if not v_ratio > 0.0:
        out["note"] = "V̂ is not positive on the visited states: no r_x certificate"
        return out
    try:
        u_bar = np.asarray(game.u_bar)
        c_w, c_0 = mismatch_coefficients(
            est["p_V"],
            est["g_bar"],
            est["k_bar"],
            est["phi_g"],
            est["eps_g"],
            u_bar,
            np.asarray(game.r),
            T_mat,
            S_mat,
            ga,
            gd,
            est["a_r"],
            est["d_r"],
        )
        cert = certify(
            res,
            ResidualConstants(
                eps_Hm=est["eps_Hm"],
                Delta_H=est["Delta_H"],
                c_W=c_w,
                c_0=c_0,
                b1=1.0,
                b2=1.0,
                v_lower=v_ratio,
            ),
        )
    except ValueError as exc:
        out["note"] = f"certificate not computable: {exc}"
        return out
    out["certificate"] = cert.to_dict()
    x0n = float(xn[0])
    floor = math.sqrt(2.0 * res.parameters.l_vdot * res.T / v_ratio)
    out["r_x"] = {
        "certified": cert.r_x,
        "floor_sqrt_2LT_over_v": floor,
        "measured": x_after,
        "x0_norm": x0n,
        "verdict": certificate_verdict(cert.r_x, x_after, x0n),
    }
    out["r_W"] = {
        "certified": cert.r_W,
        "measured": w_after,
        "W_end_norm": float(np.linalg.norm(w_end)),
        "verdict": certificate_verdict(cert.r_W, w_after, float(np.linalg.norm(w_end))),
    }
    return out


def certificate_verdict(certified: float, measured: float, scale: float) -> str:
    """``"violated"`` when the run leaves the certified radius, ``"vacuous"`` when the radius
    is at least the scale it should shrink, else ``"holds"``."""
    if measured > certified:
        return "violated"
    if certified >= scale:
        return "vacuous"
    return "holds"
