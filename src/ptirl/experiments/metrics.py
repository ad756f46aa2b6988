"""What a run measured: the metrics of ``summary.json``, the entry time into ``‖x‖ <= r_x``,
the cut at the first bad sample, and the checks of Assumption ``ass:bounded_exogenous``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ptirl.design import DesignResult
from ptirl.experiments.scenario import Scenario
from ptirl.signals import PaperAttack, PaperDisturbance
from ptirl.simulate import Trajectory

__all__ = [
    "check_trajectory",
    "compute_metrics",
    "deadline_verdict",
    "describe_verdict",
    "entry_time",
    "exogenous_assumptions",
    "meets_deadline",
]


def entry_time(t: np.ndarray, norm: np.ndarray, r_x: float) -> float | None:
    """First time after which ``‖x‖ ≤ r_x`` for the rest of the run (``None`` if never)."""
    outside = np.nonzero(norm > r_x)[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def meets_deadline(entry: Any, deadline: Any, ok: Any = True) -> Any:
    """Whether a run meets its deadline: it ran to the end (``ok``) and ``‖x(t)‖ <= r_x`` on
    ``[T_p, end]``, i.e. its :func:`entry_time` is at most ``T_p``. Elementwise over arrays
    (the sweep's runs; an entry time of NaN, never entered, does not meet it)."""
    with np.errstate(invalid="ignore"):
        return np.logical_and(ok, np.less_equal(entry, deadline))


def deadline_verdict(
    t: np.ndarray, norm: np.ndarray, r_x: float, deadline: float, *, complete: bool
) -> dict[str, Any]:
    """The deadline verdict of one run (``summary.json``'s ``metrics.deadline_verdict``).

    ``verdict``: ``"met"`` (:func:`meets_deadline`), ``"missed"`` (complete and not met, or
    outside ``r_x`` at a sample after ``T_p`` before it stopped), ``"not reached"`` (stopped
    before ``T_p``) or ``"undetermined"`` (stopped after ``T_p``, inside ``r_x`` until then).
    ``entry_time``: as :func:`entry_time` (``None``: never entered, or not known for a run
    that stopped); ``late_by``: ``entry_time - T_p`` when it entered late; ``excess_at_deadline``:
    ``‖x(T_p)‖ - r_x`` (``None`` when ``T_p`` was not reached).
    """
    until = float(t[-1]) if len(t) else None
    reached = until is not None and deadline <= until + 1e-9 * max(1.0, abs(deadline))
    j = int(np.argmin(np.abs(t - deadline))) if reached else None
    at_deadline = float(norm[j]) if j is not None else None
    entry = entry_time(t, norm, r_x) if len(t) else None
    after = t >= deadline - 1e-9 * max(1.0, abs(deadline))
    outside_after = bool(np.any(norm[after] > r_x)) if len(t) else False
    if not reached:
        verdict = "not reached"
    elif complete:
        met = bool(meets_deadline(math.nan if entry is None else entry, deadline))
        verdict = "met" if met else "missed"
    else:
        verdict = "missed" if outside_after else "undetermined"
    known_entry = entry if complete else None
    return {
        "verdict": verdict,
        "deadline": deadline,
        "r_x": r_x,
        "entry_time": known_entry,
        "late_by": (
            known_entry - deadline if known_entry is not None and known_entry > deadline else None
        ),
        "state_norm_at_deadline": at_deadline,
        "excess_at_deadline": None if at_deadline is None else at_deadline - r_x,
        "simulated_until": until,
    }


def describe_verdict(v: dict[str, Any]) -> str:
    """The verdict of :func:`deadline_verdict` in one line (``ptirl run`` and ``ptirl show``)."""
    head = f"deadline T_p = {v['deadline']:g} s, r_x = {v['r_x']:g}: {v['verdict']}"
    if v["verdict"] == "not reached":
        until = v.get("simulated_until")
        return head + (f" (stopped at t = {until:.4g} s)" if until is not None else "")
    parts = []
    if v.get("state_norm_at_deadline") is not None:
        parts.append(f"‖x(T_p)‖ = {v['state_norm_at_deadline']:.4g}")
    if v["verdict"] == "missed":
        if v.get("late_by") is not None:
            parts.append(f"entered at t = {v['entry_time']:.4g} s, {v['late_by']:.4g} s late")
        elif v.get("entry_time") is None and v.get("excess_at_deadline") is not None:
            parts.append(
                f"still outside r_x at the end; ‖x(T_p)‖ - r_x = {v['excess_at_deadline']:.4g}"
            )
    elif v["verdict"] == "met" and v.get("entry_time") is not None:
        parts.append(f"entry time {v['entry_time']:.4g} s")
    return head + (f" ({', '.join(parts)})" if parts else "")


def _assumption(
    key: str, assumed: float, source: str, signal: Any, observed: np.ndarray | None
) -> dict[str, Any]:
    declared = float(getattr(signal, "bound", math.inf))
    peak = float(np.max(np.linalg.norm(observed, axis=1))) if observed is not None else None
    if observed is not None and not observed.size:
        peak = None
    # A relative slack of 1e-12 so that a signal exactly at its bound counts as within it.
    slack = 1e-12 * max(1.0, assumed)
    if peak is not None and peak > assumed + slack:
        status = "violated"
        message = f"max ‖·‖ over the run = {peak:.4g} > assumed {assumed:.4g} ({key})"
    elif declared > assumed + slack:
        status = "unverified"
        message = (
            f"the signal's declared bound {declared:.4g} exceeds the assumed {assumed:.4g} "
            f"({key}); the run stayed within it"
            if peak is not None
            else f"the signal's declared bound {declared:.4g} exceeds the assumed {assumed:.4g}"
        )
    else:
        status = "holds"
        message = f"declared bound {declared:.4g} <= assumed {assumed:.4g}"
    return {
        "key": key,
        "assumed": assumed,
        "assumed_from": source,
        "declared": declared if math.isfinite(declared) else None,
        "observed_max": peak,
        "status": status,
        "message": message,
    }


def assumed_bound(sc: Scenario, key: str) -> tuple[float | None, str | None]:
    """``(ā or d̄, where it comes from)`` for ``key`` = ``"attack_bound"`` or
    ``"disturbance_bound"``: ``signals.<key>``, else the paper signal's bound for ``"paper"``,
    0 for ``"zero"``, and ``(None, None)`` for a user's signal with no declared bound."""
    assumed = getattr(sc.signals, key)
    if assumed is not None:
        return float(assumed), f"signals.{key}"
    kind = getattr(sc.signals, key.removesuffix("_bound"))
    if kind == "paper":
        paper = PaperAttack if key == "attack_bound" else PaperDisturbance
        return float(paper().bound), "the paper signal's bound"
    if kind == "zero":
        return 0.0, "the zero signal"
    return None, None


def exogenous_assumptions(
    sc: Scenario, attack: Any, disturbance: Any, traj: Trajectory | None
) -> dict[str, Any]:
    """Check Assumption ``ass:bounded_exogenous``: ``‖a(t)‖ <= ā`` and ``‖d(t)‖ <= d̄``.

    The assumed bounds are ``signals.attack_bound`` / ``signals.disturbance_bound``, or the
    paper signals' own bounds when unset. Each entry has ``status``: ``"violated"`` (the run
    exceeded the bound), ``"unverified"`` (the signal's declared ``bound`` exceeds it, or is
    unknown, but the run stayed within it), ``"holds"``, or ``"undeclared"`` for a user's
    signal whose bound is unset (only a bound the user declares is checked; the paper's
    3.84 / 0.977 apply to the paper signals alone, 0 to ``"zero"``).
    """
    out = {}
    for key, signal, values in (
        ("attack_bound", attack, None if traj is None else traj.a),
        ("disturbance_bound", disturbance, None if traj is None else traj.d),
    ):
        assumed, source = assumed_bound(sc, key)
        if assumed is None or source is None:
            # A user's signal is checked only against the bound the user declares.
            out[key] = _undeclared(f"signals.{key}", signal, values)
            continue
        out[key] = _assumption(f"signals.{key}", assumed, source, signal, values)
    return out


def _undeclared(key: str, signal: Any, observed: np.ndarray | None) -> dict[str, Any]:
    """A user's signal with no assumed bound: nothing to check, the peak reported."""
    declared = float(getattr(signal, "bound", math.inf))
    peak = None
    if observed is not None and observed.size:
        peak = float(np.max(np.linalg.norm(observed, axis=1)))
    return {
        "key": key,
        "assumed": None,
        "assumed_from": None,
        "declared": declared if math.isfinite(declared) else None,
        "observed_max": peak,
        "status": "undeclared",
        "message": f"no bound assumed ({key} unset for a user's signal); nothing checked",
    }


def check_trajectory(traj: Trajectory, radius: float) -> tuple[str, str | None, Trajectory]:
    """Cut the trajectory at the first non-finite sample or exit from Ω."""
    norm = np.linalg.norm(traj.x, axis=1)
    finite = np.all(np.isfinite(traj.x), axis=1) & np.all(np.isfinite(traj.weights), axis=1)
    bad_nan = np.nonzero(~finite)[0]
    bad_out = np.nonzero(finite & (norm > radius))[0]
    first = min([int(b[0]) for b in (bad_nan, bad_out) if b.size] or [len(norm)])
    if first == len(norm):
        return "ok", None, traj
    if bad_nan.size and bad_nan[0] == first:
        reason = f"non-finite state or weights at t = {traj.t[first]:.4g} s"
    else:
        reason = f"state left Ω (‖x‖ = {norm[first]:.3g} > {radius:g}) at t = {traj.t[first]:.4g} s"
    keep = max(first, 1)
    cut = Trajectory(**{k: v[:keep] for k, v in traj.arrays().items()})
    return "failed", reason, cut


def compute_metrics(
    traj: Trajectory,
    res: DesignResult,
    r_x: float,
    sigma_req: float,
    *,
    bank: bool,
    stack_sigma: tuple[float, float],
    u_bar: np.ndarray,
    complete: bool = True,
) -> dict[str, Any]:
    """The ``metrics`` block of ``summary.json``. ``complete``: the run reached its horizon
    (else its deadline verdict is ``"not reached"``, ``"undetermined"`` or ``"missed"``)."""
    norm = np.linalg.norm(traj.x, axis=1)
    t = traj.t
    j_dead = round(res.T_p / (t[1] - t[0])) if len(t) > 1 else 0
    if len(t) and res.T_p > t[-1] + 1e-9 * max(1.0, res.T_p):
        j_dead = len(norm)  # T_p was never reached: no state at the deadline
    reached = np.nonzero(traj.sigma_min >= sigma_req)[0]
    informativity_time: float | None
    if bank:
        informativity_time = 0.0  # the bank is complete before online learning starts
        smin, cond = stack_sigma
    else:
        informativity_time = float(t[reached[0]]) if reached.size else None
        smin, cond = float(traj.sigma_min[-1]), float(traj.cond[-1])
    return {
        "state_norm_at_deadline": float(norm[j_dead]) if j_dead < len(norm) else None,
        "max_abs_u": float(np.max(np.abs(traj.u))),
        "u_bound_respected": bool(np.all(np.abs(traj.u) < u_bar[None, :])),
        "entry_time": entry_time(t, norm, r_x),
        "final_state_norm": float(norm[-1]),
        "sigma_min": smin,
        "cond": cond,
        "informativity_time": informativity_time,
        "r_x": r_x,
        "deadline": res.T_p,
        "simulated_until": float(t[-1]),
        "deadline_verdict": deadline_verdict(t, norm, r_x, res.T_p, complete=complete),
    }
