"""The sweep's per-run metrics (as ``ptirl run`` computes them on the cut trajectory) and
its statistics per (method, ū scale, deadline, radius)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ptirl.experiments.batch import (
    FAIL_KINDS,
    FAIL_LEFT_OMEGA,
    FAIL_NONE,
    FAIL_NONFINITE,
    FAIL_UNINFORMATIVE,
)
from ptirl.experiments.metrics import meets_deadline
from ptirl.experiments.scenario import Scenario

__all__ = ["metrics_table", "summarize"]


def metrics_table(
    out: dict[str, np.ndarray], *, dt: float, deadline: float, sc: Scenario, n_steps: int
) -> dict[str, np.ndarray]:
    """Per-run metrics from the batch outputs, as ``compute_metrics`` of ``ptirl run``
    computes them on the trajectory cut at the first bad sample."""
    n = len(out["n_good"])
    if n == 0:
        return {}
    fail = out["fail_index"]
    failed = fail >= 0
    length = np.where(failed, np.maximum(fail, 1), n_steps + 1)
    last = out["last_outside"]
    entry = np.where(last < 0, 0.0, (last + 1) * dt)
    entry = np.where(last == length - 1, np.nan, entry)
    kind = out["fail_kind"].copy()
    u_bar = np.asarray(sc.game.u_bar, dtype=float)
    sreq = sc.design.sigma_req
    if sc.learner.data == "online":
        uninformative = ~failed & ~(out["sigma_min_te"] >= sreq)
        kind = np.where(uninformative, FAIL_UNINFORMATIVE, kind)
    radius = sc.simulation.omega_radius
    reasons = []
    for i in range(n):
        if kind[i] == FAIL_NONFINITE:
            reasons.append(f"non-finite state or weights at t = {fail[i] * dt:.4g} s")
        elif kind[i] == FAIL_LEFT_OMEGA:
            reasons.append(
                f"state left Ω (‖x‖ = {out['fail_norm'][i]:.3g} > {radius:g}) at t = "
                f"{fail[i] * dt:.4g} s"
            )
        elif kind[i] == FAIL_UNINFORMATIVE:
            reasons.append(
                f"uninformative replay stack: σ_min = {out['sigma_min_te'][i]:.3g} < σ_req = "
                f"{sreq:g} at T_E = {sc.design.informativity_time:g} s"
            )
        else:
            reasons.append("")
    ok = kind == FAIL_NONE
    r_x = sc.simulation.r_x
    max_u = out["max_abs_u"]
    return {
        "status": np.where(ok, "ok", "failed"),
        "failure": np.array([FAIL_KINDS[int(k)] for k in kind]),
        "reason": np.array(reasons),
        "state_norm_at_deadline": out["norm_at_deadline"],
        "inside_at_deadline": ok & (out["norm_at_deadline"] <= r_x),
        "entry_time": entry,
        "entry_over_deadline": entry / deadline,
        "meets_deadline": meets_deadline(entry, deadline, ok),
        "max_abs_u": np.max(max_u, axis=1),
        "peak_u_over_bound": np.max(max_u / u_bar[None, :], axis=1),
        "u_bound_respected": np.all(max_u < u_bar[None, :], axis=1),
        "final_state_norm": out["final_norm"],
        "residual_at_deadline": out["residual_at_deadline"],
        "residual_final": out["residual_final"],
        "stack_residual": out["stack_residual"],
        "simulated_until": (length - 1) * dt,
    }


def _quantiles(v: np.ndarray) -> dict[str, float | None]:
    v = v[np.isfinite(v)]
    qs = {"min": 0.0, "p05": 5.0, "p25": 25.0, "median": 50.0, "p75": 75.0, "p95": 95.0}
    out: dict[str, float | None] = {
        k: (float(np.percentile(v, q)) if v.size else None) for k, q in qs.items()
    }
    out["max"] = float(np.max(v)) if v.size else None
    return out


def summarize(runs: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Statistics per (method, ū scale, deadline, radius), then over all radii.

    Per group: counts (ok / failed, by failure kind), the fraction inside ``r_x`` at ``T_p``,
    the fraction that meets the deadline, quantiles of ``entry_time / T_p`` (runs that never
    enter are counted apart), of peak ``|u|`` (and the fraction above 0.99 ū), of the
    residuals.
    """
    if not runs:
        return []
    keys = list(zip(runs["method"], runs["u_bar_scale"], runs["deadline"], strict=True))
    groups: dict[tuple[Any, ...], np.ndarray] = {}
    for key in dict.fromkeys(keys):
        sel = np.array([k == key for k in keys])
        for r in np.unique(runs["radius"][sel]) if _few(runs["radius"][sel]) else []:
            groups[(*key, float(r))] = sel & (runs["radius"] == r)
        groups[(*key, None)] = sel
    rows = []
    for (method, scale, deadline, radius), sel in groups.items():
        n = int(sel.sum())
        fail = runs["failure"][sel]
        entry = runs["entry_over_deadline"][sel]
        rows.append(
            {
                "method": str(method),
                "u_bar_scale": float(scale),
                "deadline": float(deadline),
                "radius": radius,
                "n_runs": n,
                "n_ok": int(np.sum(fail == "ok")),
                "n_failed": int(np.sum(fail != "ok")),
                "failures": {str(k): int(np.sum(fail == k)) for k in np.unique(fail) if k != "ok"},
                "fraction_inside_at_deadline": float(np.mean(runs["inside_at_deadline"][sel])),
                "fraction_meets_deadline": float(np.mean(runs["meets_deadline"][sel])),
                "fraction_never_entered": float(
                    np.mean(~np.isfinite(runs["entry_time"][sel]) & (fail == "ok"))
                ),
                "entry_over_deadline": _quantiles(entry),
                "state_norm_at_deadline": _quantiles(runs["state_norm_at_deadline"][sel]),
                "max_abs_u": _quantiles(runs["max_abs_u"][sel]),
                "fraction_u_above_99pct": float(np.mean(runs["peak_u_over_bound"][sel] >= 0.99)),
                "u_bound_always_respected": bool(np.all(runs["u_bound_respected"][sel])),
                "residual_final_abs": _quantiles(np.abs(runs["residual_final"][sel])),
                "stack_residual": _quantiles(runs["stack_residual"][sel]),
            }
        )
    return rows


def _few(v: np.ndarray) -> bool:
    """Group by radius only for shells (a handful of distinct radii)."""
    return 0 < len(np.unique(v)) <= 32
