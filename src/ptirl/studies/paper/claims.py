"""The paper's claims (SPEC §2, 1–8) as pure functions of a run table, and the measures
they use (settling time, weight path, σ_min growth).

:func:`claim_1` … :func:`claim_8` take rows of :func:`run_row` (or synthetic ones), so they
can be tested on tables made by hand. Each returns an entry ``{id, claim, paper, measured,
pass, values}`` whose ``claim`` states its pass criterion; nothing is tuned per claim.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ptirl.design import DesignResult
from ptirl.experiments.runner import RunResult
from ptirl.studies.paper.config import DESIGN_RTOL, METHODS, NEAR_BOUND, PAPER_DESIGN, SETTLE_TOL

__all__ = [
    "CLAIMS",
    "claim_1",
    "claim_2",
    "claim_3",
    "claim_4",
    "claim_5",
    "claim_6",
    "claim_7",
    "claim_8",
    "design_entries",
    "evaluate_claims",
    "finite",
    "fmt",
    "or_inf",
    "run_row",
    "select_row",
    "select_rows",
    "settling_time",
    "sigma_growth",
    "stopped_text",
    "weight_path_fraction",
]


def settling_time(t: np.ndarray, weights: np.ndarray, tol: float = SETTLE_TOL) -> float | None:
    """First time after which ``‖W(t) − W(end)‖ ≤ tol · ‖W(end)‖`` for the rest of the run."""
    if len(t) == 0:
        return None
    w_end = weights[-1]
    dev = np.linalg.norm(weights - w_end, axis=1)
    outside = np.nonzero(dev > tol * max(float(np.linalg.norm(w_end)), 1e-300))[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def weight_path_fraction(
    t: np.ndarray, weights: np.ndarray, w_initial: np.ndarray, until: float
) -> float:
    """Share of the weight path length ``∫‖Ẇ‖dt`` travelled by ``t = until``.

    The path starts at ``w_initial`` (the weights before the first update at ``t = 0``).
    Returns 1 when the weights never move.
    """
    path = np.vstack([np.asarray(w_initial, dtype=float)[None], weights])
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)  # steps[j]: the update at t[j]
    total = float(np.sum(steps))
    if total == 0.0:
        return 1.0
    return float(np.sum(steps[t <= until + 1e-12]) / total)


def sigma_growth(omega: np.ndarray, filled: np.ndarray) -> np.ndarray:
    """``σ_min`` of the first ``j`` filled stack rows, ``j = 1 … k`` (0 until N rows)."""
    rows = np.asarray(omega)[np.asarray(filled, dtype=bool)]
    n = rows.shape[1]
    gram = np.zeros((n, n))
    out = np.zeros(len(rows))
    for j, row in enumerate(rows):
        gram += np.outer(row, row)
        if j + 1 >= n:
            out[j] = math.sqrt(max(float(np.linalg.eigvalsh(gram)[0]), 0.0))
    return out


def finite(v: Any) -> float | None:
    """``v`` as a float, ``None`` when it is missing or not finite (JSON has no NaN)."""
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def run_row(
    result: RunResult,
    *,
    protocol: str,
    method: str,
    ic: str,
    x0: np.ndarray,
    u_bar: Sequence[float],
) -> dict[str, Any]:
    """One row of the run table (JSON-ready): what the claims are evaluated on."""
    m = result.metrics
    traj = result.trajectory
    deadline = float(result.design.T_p)
    near = None
    change = None
    if len(traj.t) > 1:
        dt = float(traj.t[1] - traj.t[0])
        ratio = np.max(np.abs(traj.u) / np.asarray(u_bar, dtype=float)[None, :], axis=1)
        near = float(np.sum((ratio >= NEAR_BOUND) & (traj.t <= deadline)) * dt)
        w0 = np.asarray(result.weights_initial, dtype=float)
        change = float(np.linalg.norm(traj.weights[-1] - w0)) / max(
            float(np.linalg.norm(w0)), 1e-300
        )
    return {
        "protocol": protocol,
        "method": method,
        "deadline": deadline,
        "ic": ic,
        "x0_norm": float(np.linalg.norm(x0)),
        "status": result.status,
        "reason": result.reason,
        "state_norm_at_deadline": finite(m.get("state_norm_at_deadline")),
        "entry_time": finite(m.get("entry_time")),
        "max_abs_u": finite(m.get("max_abs_u")),
        "u_bound_respected": bool(m.get("u_bound_respected", False)),
        "final_state_norm": finite(m.get("final_state_norm")),
        "time_near_bound": near,
        "weight_change": change,
    }


#: id -> (what the paper claims, the paper's number(s)); the pass criterion is added by the
#: claim function.
CLAIMS: dict[int, tuple[str, str]] = {
    1: (
        "σ_req is reached before T_E; σ_min of the stack then ≈ 1.24e-1.",
        "σ_req = 3e-2 reached at ≈ 0.13 s < T_E = 0.30 s; σ_min ≈ 1.24e-1",
    ),
    2: (
        "Most critic-weight motion happens in the first 0.05 s; both deadlines give nearly "
        "the same weights.",
        "most motion within 5e-2 s; weight solutions essentially identical",
    ),
    3: (
        "T_p = 2.2 s: the state is near the origin much faster than with 10 s; "
        "‖x(2.2)‖ ≈ 1e-2 < r_x = 0.04.",
        "‖x(2.2)‖ ≈ 1e-2",
    ),
    4: (
        "T_p = 2.2 s: one control channel reaches ≈ ū = 8 for a finite interval; |u_j| < 8 "
        "always (hard constraint).",
        "peak |u| ≈ 8, |u_j| < 8",
    ),
    5: (
        "T_p = 10 s: large actuator margin; all five initial conditions enter r_x well before "
        "10 s.",
        "all five ICs inside r_x well before 10 s",
    ),
    6: (
        "T_p = 2.2 s, multi-IC: closer ICs enter r_x by ≈ T_p; the farthest (‖x0‖ = 2.40) is "
        "slightly above r_x at T_p and enters shortly after.",
        "ICs with ‖x0‖ ≤ 1.94 inside r_x by ≈ 2.2 s; ‖x0‖ = 2.40 shortly after",
    ),
    7: (
        "At 2.2 s, Fixed-time IRL and ADP-IRL state norms are about one order larger than "
        "PT-IRL's; at 10 s all three are small.",
        "baselines ≈ 10× PT-IRL at T_p = 2.2; all small at T_p = 10",
    ),
    8: (
        "Peak |u|: PT-IRL ≈ 8 at T_p = 2.2; the baselines ≈ 6–6.5.",
        "PT-IRL ≈ 8; baselines ≈ 6–6.5",
    ),
}


def _entry(cid: int, criterion: str, measured: str, ok: bool, **values: Any) -> dict[str, Any]:
    claim, paper = CLAIMS[cid]
    return {
        "id": cid,
        "claim": f"{claim} Pass if {criterion}",
        "paper": paper,
        "measured": measured,
        "pass": bool(ok),
        "values": values,
    }


def select_rows(
    rows: Sequence[Mapping[str, Any]],
    *,
    method: str = "pt-irl",
    deadline: float | None = None,
    ic: str | None = None,
) -> list[Mapping[str, Any]]:
    """The rows of ``method`` (at ``deadline``, from ``ic``, where given)."""
    return [
        r
        for r in rows
        if r["method"] == method
        and (deadline is None or math.isclose(r["deadline"], deadline))
        and (ic is None or r["ic"] == ic)
    ]


def select_row(rows: Sequence[Mapping[str, Any]], **kw: Any) -> Mapping[str, Any] | None:
    """The first row :func:`select_rows` finds, or ``None``."""
    found = select_rows(rows, **kw)
    return found[0] if found else None


def fmt(v: Any, spec: str = ".3g") -> str:
    """A number of the report: ``format(v, spec)``, a dash when it is missing."""
    return "—" if v is None else format(v, spec)


def or_inf(v: Any) -> float:
    """``v`` as a float, ``+inf`` when missing (an entry time that never came)."""
    return math.inf if v is None else float(v)


def stopped_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """``"; the run ... stopped (reason)"`` for each of ``rows`` that did not finish its
    horizon (empty when all did): what a peak or a weight path over a partial run means."""
    return "".join(
        f"; the {METHODS.get(str(r['method']), r['method'])} run at T_p = {r['deadline']:g} s "
        f"stopped ({r['status']}: {r.get('reason')})"
        for r in rows
        if r["status"] != "ok"
    )


def claim_1(
    stacks: Mapping[float, Mapping[str, Any]], *, T_E: float, sigma_req: float
) -> dict[str, Any]:
    """Informativity. ``stacks``: deadline -> ``{sigma_min, cond, informativity_time,
    data_time}`` (the replay stack each deadline's runs used)."""
    ok = bool(stacks)
    parts = []
    for d, s in sorted(stacks.items()):
        t_inf = s.get("informativity_time")
        smin = s.get("sigma_min")
        good = t_inf is not None and t_inf <= T_E and smin is not None and smin >= sigma_req
        ok = ok and good
        parts.append(
            f"T_p = {d:g}: σ_min = {fmt(smin)} (cond {fmt(s.get('cond'))}) from t = "
            f"{fmt(t_inf, 'g')} s"
        )
    data_time = max((s.get("data_time") or 0.0) for s in stacks.values()) if stacks else 0.0
    measured = (
        "; ".join(parts) + f". The replay stack comes from a data bank collected before t = 0 "
        f"(up to {data_time:g} s of short experiments, not charged to the online clock; the "
        "design still books T_E)."
    )
    return _entry(
        1,
        f"σ_min(Ω̄) ≥ σ_req = {sigma_req:g} holds at some t ≤ T_E = {T_E:g} s for every "
        "deadline's stack.",
        measured,
        ok,
        stacks={str(k): dict(v) for k, v in stacks.items()},
    )


def claim_2(
    weights: Mapping[float, Mapping[str, Any]],
    *,
    window: float = 0.05,
    runs: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """Fast critic transient. ``weights``: deadline -> ``{path_fraction, w_final}`` of PT-IRL
    at the nominal x0 (``path_fraction``: share of ``∫‖Ẇ‖dt`` done by ``window``). ``runs``:
    those runs' rows; one that stopped before its horizon fails the claim (its weight path
    is partial)."""
    stopped = stopped_text(runs)
    fr = {d: float(v["path_fraction"]) for d, v in weights.items()}
    ok_fast = bool(fr) and all(f >= 0.5 for f in fr.values())
    rel = None
    if 2.2 in weights and 10.0 in weights:
        w_a = np.asarray(weights[2.2]["w_final"], dtype=float)
        w_b = np.asarray(weights[10.0]["w_final"], dtype=float)
        rel = float(np.linalg.norm(w_a - w_b)) / max(float(np.linalg.norm(w_b)), 1e-300)
    ok = ok_fast and rel is not None and rel < 0.1 and not stopped
    measured = (
        ", ".join(
            f"T_p = {d:g}: {100 * f:.1f} % of the path by {window:g} s" for d, f in fr.items()
        )
        + f"; ‖W_2.2 − W_10‖/‖W_10‖ = {fmt(rel)} (final weights)"
        + stopped
    )
    return _entry(
        2,
        f"for both deadlines at least 50 % of the weight path length ∫‖Ẇ‖dt is done by "
        f"{window:g} s, and ‖W_2.2(end) − W_10(end)‖/‖W_10(end)‖ < 0.1 (runs that complete "
        "their horizon).",
        measured,
        ok,
        path_fraction={str(k): v for k, v in fr.items()},
        relative_difference=rel,
    )


def claim_3(rows: Sequence[Mapping[str, Any]], *, r_x: float = 0.04) -> dict[str, Any]:
    """‖x(2.2)‖ < r_x for PT-IRL at T_p = 2.2 (nominal) and faster entry than at 10 s."""
    a = select_row(rows, deadline=2.2, ic="nominal")
    b = select_row(rows, deadline=10.0, ic="nominal")
    n = None if a is None else a["state_norm_at_deadline"]
    e_a = None if a is None else a["entry_time"]
    e_b = None if b is None else b["entry_time"]
    ok = (
        a is not None
        and a["status"] == "ok"
        and n is not None
        and n < r_x
        and or_inf(e_a) < or_inf(e_b)
    )
    measured = (
        f"‖x(2.2)‖ = {fmt(n)}; entry into r_x at {fmt(e_a, '.3g')} s (T_p = 2.2) vs "
        f"{fmt(e_b, '.3g')} s (T_p = 10)"
    )
    return _entry(
        3,
        f"PT-IRL at T_p = 2.2 s from the nominal x0 has ‖x(2.2)‖ < r_x = {r_x:g} and enters "
        "r_x earlier than at T_p = 10 s.",
        measured,
        ok,
        state_norm_at_deadline=n,
        entry_time_2_2=e_a,
        entry_time_10=e_b,
    )


def claim_4(rows: Sequence[Mapping[str, Any]], *, u_bar: float = 8.0) -> dict[str, Any]:
    """Peak |u| of PT-IRL at 2.2 s within 10 % of ū, and |u_j| < ū in every run."""
    a = select_row(rows, deadline=2.2, ic="nominal")
    peak = None if a is None else a["max_abs_u"]
    all_ok = bool(rows) and all(r["u_bound_respected"] for r in rows)
    near = None if a is None else a.get("time_near_bound")
    ok = (
        a is not None
        and a["status"] == "ok"
        and peak is not None
        and NEAR_BOUND * u_bar <= peak < u_bar
        and all_ok
    )
    measured = (
        f"peak |u| = {fmt(peak, '.6g')} (T_p = 2.2, nominal), {fmt(near, '.3g')} s with "
        f"max_j |u_j| ≥ {NEAR_BOUND:g} ū before T_p; |u_j| < ū in "
        f"{sum(bool(r['u_bound_respected']) for r in rows)} of {len(rows)} runs"
        + ("" if a is None else stopped_text([a]))
    )
    return _entry(
        4,
        f"PT-IRL's run at T_p = 2.2 s (nominal x0) completes its horizon with its peak |u| in "
        f"[{NEAR_BOUND:g} ū, ū) = [{NEAR_BOUND * u_bar:g}, {u_bar:g}), and |u_j(t)| < ū at "
        "every sample of every run.",
        measured,
        ok,
        max_abs_u=peak,
        time_near_bound=near,
        all_runs_respect_bound=all_ok,
    )


def claim_5(rows: Sequence[Mapping[str, Any]], *, deadline: float = 10.0) -> dict[str, Any]:
    """All ICs of PT-IRL at T_p = 10 inside r_x before 10 s (margin reported)."""
    ics = select_rows(rows, deadline=deadline)
    entries = {r["ic"]: r["entry_time"] for r in ics}
    ok = bool(ics) and all(r["status"] == "ok" and or_inf(r["entry_time"]) < deadline for r in ics)
    a = select_row(rows, deadline=deadline, ic="nominal")
    peak = None if a is None else a["max_abs_u"]
    near = None if a is None else a.get("time_near_bound")
    measured = (
        ", ".join(f"{k}: {fmt(v, '.3g')} s" for k, v in entries.items())
        + f" ({len(ics)} ICs); actuator margin (nominal): peak |u| = {fmt(peak, '.4g')}, "
        f"{fmt(near, '.3g')} s of [0, {deadline:g}] s with max_j |u_j| ≥ {NEAR_BOUND:g} ū"
    )
    return _entry(
        5,
        f"every initial condition of the multi-IC test enters r_x (and stays) before "
        f"{deadline:g} s with PT-IRL at T_p = {deadline:g} s (the margin is reported, not "
        "scored).",
        measured,
        ok,
        entry_times=entries,
        max_abs_u=peak,
        time_near_bound=near,
    )


def claim_6(rows: Sequence[Mapping[str, Any]], *, deadline: float = 2.2) -> dict[str, Any]:
    """Multi-IC at T_p = 2.2: closer ICs enter by ≈ T_p, the farthest shortly after."""
    ics = sorted(select_rows(rows, deadline=deadline), key=lambda r: r["x0_norm"])
    if not ics:
        return _entry(6, "(no runs)", "no multi-IC runs", False)
    far = ics[-1]
    near = ics[:-1]
    ok = (
        all(or_inf(r["entry_time"]) <= 1.1 * deadline for r in near)
        and or_inf(far["entry_time"]) <= 1.5 * deadline
    )
    measured = ", ".join(
        f"‖x0‖ = {r['x0_norm']:.2f}: ‖x(T_p)‖ = {fmt(r['state_norm_at_deadline'])}, entry "
        f"{fmt(r['entry_time'], '.3g')} s"
        for r in ics
    )
    return _entry(
        6,
        f"with PT-IRL at T_p = {deadline:g} s every IC but the farthest enters r_x by "
        f"1.1 T_p = {1.1 * deadline:.3g} s and the farthest by 1.5 T_p = {1.5 * deadline:.3g} s.",
        measured,
        ok,
        entry_times={f"{r['x0_norm']:.2f}": r["entry_time"] for r in ics},
    )


def claim_7(rows: Sequence[Mapping[str, Any]], *, r_x: float = 0.04) -> dict[str, Any]:
    """Baselines ≥ 5× PT-IRL's ‖x(2.2)‖ at T_p = 2.2; all three < r_x at T_p = 10."""
    pt = select_row(rows, deadline=2.2, ic="nominal")
    ratios: dict[str, float | None] = {}
    ok = pt is not None and pt["state_norm_at_deadline"] is not None
    for m in ("fixed-time-irl", "adp-irl"):
        b = select_row(rows, method=m, deadline=2.2, ic="nominal")
        if b is None or pt is None or pt["state_norm_at_deadline"] in (None, 0.0):
            ratios[m] = None
            ok = False
            continue
        ratio = or_inf(b["state_norm_at_deadline"]) / float(pt["state_norm_at_deadline"])
        ratios[m] = ratio if math.isfinite(ratio) else None
        ok = ok and ratio >= 5.0
    at10 = {m: select_row(rows, method=m, deadline=10.0, ic="nominal") for m in METHODS}
    small = {m: (None if r is None else r["state_norm_at_deadline"]) for m, r in at10.items()}
    ok = ok and all(v is not None and v < r_x for v in small.values())
    at22 = {m: select_row(rows, method=m, deadline=2.2, ic="nominal") for m in METHODS}
    norms22 = {m: (None if r is None else r["state_norm_at_deadline"]) for m, r in at22.items()}
    measured = (
        f"‖x(2.2)‖: PT-IRL {fmt(norms22['pt-irl'])}, "
        + ", ".join(f"{METHODS[m]} {fmt(norms22[m])} (ratio {fmt(ratios[m])})" for m in ratios)
        + "; ‖x(10)‖ at T_p = 10: "
        + ", ".join(f"{METHODS[m]} {fmt(v)}" for m, v in small.items())
    )
    return _entry(
        7,
        "at T_p = 2.2 s (nominal x0) both baselines' ‖x(2.2)‖ are at least 5× PT-IRL's, and at "
        f"T_p = 10 s all three ‖x(10)‖ < r_x = {r_x:g}.",
        measured,
        ok,
        ratios=ratios,
        state_norm_at_10=small,
    )


def claim_8(rows: Sequence[Mapping[str, Any]], *, u_bar: float = 8.0) -> dict[str, Any]:
    """Peak |u| at T_p = 2.2: PT-IRL within 10 % of ū; baselines in 6–6.5 ± 10 %."""
    lo, hi = 0.9 * 6.0, 1.1 * 6.5
    runs = {m: select_row(rows, method=m, deadline=2.2, ic="nominal") for m in METHODS}
    peaks = {m: (None if r is None else r["max_abs_u"]) for m, r in runs.items()}
    stopped = stopped_text([r for r in runs.values() if r is not None])
    pt = peaks.get("pt-irl")
    ok = pt is not None and pt >= NEAR_BOUND * u_bar and not stopped
    for m in ("fixed-time-irl", "adp-irl"):
        v = peaks.get(m)
        ok = ok and v is not None and lo <= v <= hi
    measured = ", ".join(f"{METHODS[m]} {fmt(v, '.6g')}" for m, v in peaks.items()) + stopped
    return _entry(
        8,
        f"at T_p = 2.2 s (nominal x0, runs that complete their horizon) PT-IRL's peak |u| ≥ "
        f"{NEAR_BOUND:g} ū = {NEAR_BOUND * u_bar:g} and each baseline's peak is in "
        f"[0.9·6, 1.1·6.5] = [{lo:.3g}, {hi:.3g}].",
        measured,
        ok,
        max_abs_u=peaks,
    )


def evaluate_claims(
    rows: Sequence[Mapping[str, Any]],
    *,
    stacks: Mapping[float, Mapping[str, Any]],
    weights: Mapping[float, Mapping[str, Any]],
    T_E: float = 0.3,
    sigma_req: float = 3e-2,
    window: float = 0.05,
    r_x: float = 0.04,
    u_bar: float = 8.0,
    multi_ic: bool = True,
) -> list[dict[str, Any]]:
    """Claims 1–8 on one protocol's run table (rows of :func:`run_row`); without the
    multi-initial-condition runs (``multi_ic = False``) claims 5 and 6 are left out."""
    entries = [
        claim_1(stacks, T_E=T_E, sigma_req=sigma_req),
        claim_2(
            weights,
            window=window,
            runs=[
                r for d in weights if (r := select_row(rows, deadline=d, ic="nominal")) is not None
            ],
        ),
        claim_3(rows, r_x=r_x),
        claim_4(rows, u_bar=u_bar),
        claim_5(rows),
        claim_6(rows),
        claim_7(rows, r_x=r_x),
        claim_8(rows, u_bar=u_bar),
    ]
    return [e for e in entries if multi_ic or e["id"] not in (5, 6)]


def design_entries(designs: Mapping[float, DesignResult]) -> list[dict[str, Any]]:
    """The design numbers against the paper's (SPEC §2), one entry per number."""
    names = {
        "T_W": "critic horizon T_W [s] (eq:deadline_allocation)",
        "T_X": "closed-loop horizon T_X [s] (eq:deadline_allocation)",
        "lambda_x": "state-penalty gain λx (eq:lambda_x)",
        "alpha_c": "critic gain α_c (eq:alpha_practical, eq:alpha_closed)",
        "alpha_binding": "binding α_c bound",
    }
    out = []
    for d, res in sorted(designs.items()):
        paper = PAPER_DESIGN.get(float(d))
        if paper is None:
            continue
        for key, text in names.items():
            value = getattr(res, key)
            ref = paper[key]
            if isinstance(ref, str):
                ok = value == ref
                crit = "the same bound binds"
                shown = str(value)
            else:
                ok = abs(float(value) - ref) <= DESIGN_RTOL * abs(ref)
                crit = f"|measured − paper| ≤ {DESIGN_RTOL:g}·|paper| (7 printed digits)"
                shown = f"{float(value):.7g}"
            out.append(
                {
                    "id": f"design.T_p={d:g}.{key}",
                    "claim": f"{text} at T_p = {d:g} s. Pass if {crit}.",
                    "paper": ref if isinstance(ref, str) else f"{ref:.7g}",
                    "measured": shown,
                    "pass": bool(ok),
                    "value": value if isinstance(value, str) else float(value),
                }
            )
    return out
