"""The numbers behind the failing claims, computed from a reproduction.

Each function returns a dict of measured numbers (and verdicts computed from them) for one
question the report answers next to a failing claim; the report renders them, and
docs/results.md ("Reading the report: why the claims fail") explains what they mean. Nothing
here is prose: a new finding changes the docs, not this module.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ptirl.studies.paper.claims import or_inf
from ptirl.studies.paper.config import BASELINES, METHODS, PROTOCOLS
from ptirl.studies.paper.records import Reproduction

__all__ = [
    "attack_facts",
    "baseline_facts",
    "deadline_search_facts",
    "failing_claims",
    "frozen_facts",
    "lambda_facts",
    "reference_facts",
    "search_facts",
]

#: The interval before T_p = 2.2 s over which the attack's size is reported.
LATE_WINDOW = (1.7, 2.2)


def failing_claims(repro: Reproduction) -> set[int]:
    """The ids of the headline protocol's failing claims."""
    return {int(c["id"]) for c in repro.claims[repro.headline] if not c["pass"]}


def lambda_facts(repro: Reproduction) -> dict[float, float]:
    """λx of each deadline's design: claim 2 compares weights learned for these two costs."""
    return {d: float(r.lambda_x) for d, r in sorted(repro.designs.items())}


def attack_facts(repro: Reproduction) -> dict[str, Any] | None:
    """The attack along the headline run at T_p = 2.2 s: ``max_norm`` over the run and
    ``late_max_norm`` over :data:`LATE_WINDOW` (``None`` when the run stopped before it)."""
    rec = repro.record(repro.headline, "pt-irl", 2.2)
    if rec is None or len(rec.result.trajectory.t) <= 1:
        return None
    tr = rec.result.trajectory
    a_norm = np.linalg.norm(tr.a, axis=1)
    late = (tr.t >= LATE_WINDOW[0]) & (tr.t <= LATE_WINDOW[1])
    return {
        "max_norm": float(np.max(a_norm)),
        "late_max_norm": float(np.max(a_norm[late])) if late.any() else None,
        "late_window": LATE_WINDOW,
    }


def frozen_facts(repro: Reproduction) -> dict[str, Any]:
    """‖x(2.2)‖ of each protocol's starting policy with the critic frozen (``frozen``), the
    headline's online run (``online``) and whether online learning made it larger."""
    frozen = {
        v["name"].split(":")[0]: v.get("state_norm_at_2.2")
        for v in repro.variants
        if "frozen" in v["name"] and v["source"] == "this run"
    }
    rec = repro.record(repro.headline, "pt-irl", 2.2)
    online = None if rec is None else rec.row["state_norm_at_deadline"]
    start = frozen.get(repro.headline)
    worse = None if online is None or start is None else bool(online > start)
    return {"frozen": frozen, "online": online, "online_worse_than_frozen": worse}


def reference_facts(repro: Reproduction) -> dict[str, Any]:
    """The references by kind (rows with a ‖x(2.2)‖), whether an open-loop input meets r_x
    (``feasible``), and each learned policy's cost against the best weights of the same
    basis (``learned_excess``, relative)."""
    refs = [r for r in repro.references if r.get("state_norm_at_2.2") is not None]
    open_loop = [r for r in refs if r["objective"] in ("terminal", "cost")]
    policies = [r for r in refs if r["objective"] == "policy-cost"]
    learned = [r for r in refs if r["objective"] == "learned-policy-cost"]
    r_x = float(repro.settings["r_x"])
    feasible = min(float(r["state_norm_at_2.2"]) for r in open_loop) < r_x if open_loop else None
    excess: dict[str, float] | None = None
    if learned:
        same = [r for r in policies if r.get("basis_size") == learned[0]["basis_size"]]
        if same and same[0]["objective_value"]:
            best_j = float(same[0]["objective_value"])
            excess = {r["name"]: float(r["objective_value"]) / best_j - 1.0 for r in learned}
    return {
        "r_x": r_x,
        "open_loop": open_loop,
        "policies": policies,
        "learned": learned,
        "feasible": feasible,
        "learned_excess": excess,
    }


def search_facts(repro: Reproduction) -> dict[str, Any] | None:
    """Claim 3 under ``policy-search``: its online run at T_p = 2.2 s, the plant time of the
    search's experiments, and the ``--variants`` searches on the richer basis."""
    search = next(
        (v for v in repro.variants if v["name"].startswith("policy-search: PT-IRL online")), None
    )
    if search is None or search.get("state_norm_at_2.2") is None:
        return None
    r_x = float(repro.settings["r_x"])
    plant_time = repro.stacks.get("policy-search", {}).get(2.2, {}).get("data_time")
    rich = [
        {"name": v["name"], "state_norm_at_2.2": v["state_norm_at_2.2"]}
        for v in repro.variants
        if v["name"].startswith("policy-search, ") and v.get("state_norm_at_2.2") is not None
    ]
    return {
        "state_norm_at_2.2": float(search["state_norm_at_2.2"]),
        "entry_time": search["entry_time"],
        "below_r_x": float(search["state_norm_at_2.2"]) < r_x,
        "plant_time_h": None if not plant_time else float(plant_time) / 3600.0,
        "variants": rich,
    }


def deadline_search_facts(repro: Reproduction) -> dict[str, Any] | None:
    """Claim 3 under ``deadline-search``: ‖x(2.2)‖, the claim's verdict there, the largest
    ‖x‖ after T_p against r_x (``stays_inside``: the design's ‖x(t)‖ ≤ r_x for t ≥ T_p,
    eq:pointwise_x) and when the state enters r_x for good."""
    if "deadline-search" not in repro.protocols:
        return None
    rec = repro.record("deadline-search", "pt-irl", 2.2)
    if rec is None or rec.row["state_norm_at_deadline"] is None:
        return None
    r_x = float(repro.settings["r_x"])
    verdict = next(
        (c["pass"] for c in repro.claims.get("deadline-search", []) if c["id"] == 3), None
    )
    tr = rec.result.trajectory
    after = np.linalg.norm(tr.x, axis=1)[tr.t >= 2.2]
    peak = float(np.max(after)) if after.size else float("nan")
    return {
        "deadline_weight": PROTOCOLS["deadline-search"].learner["search"]["deadline_weight"],
        "state_norm_at_2.2": float(rec.row["state_norm_at_deadline"]),
        "claim_3_pass": verdict,
        "max_state_norm_after_T_p": peak,
        "r_x": r_x,
        "stays_inside": not peak > r_x,
        "entry_time": rec.row["entry_time"],
    }


def baseline_facts(repro: Reproduction) -> dict[str, Any]:
    """Claims 7 and 8: each protocol's three closed loops at T_p = 2.2 s (‖x(2.2)‖ and peak
    |u|), the baselines' ‖x(2.2)‖ over PT-IRL's (``ratios``), the protocols where PT-IRL is
    ahead of both (with the ratios) or behind both (split into the policy-iteration ones and
    the searched ones), whether any is fivefold, and the baselines' range of peaks."""
    by_protocol: dict[str, dict[str, Mapping[str, Any]]] = {}
    ratios: dict[str, list[float]] = {}
    ahead: dict[str, list[float]] = {}
    behind: list[str] = []
    peaks: list[float] = []
    for protocol in repro.protocols:
        recs = {m: repro.record(protocol, m, 2.2) for m in METHODS}
        if any(r is None for r in recs.values()):
            continue
        rows = {m: r.row for m, r in recs.items() if r is not None}
        by_protocol[protocol] = {
            m: {"state_norm_at_2.2": row["state_norm_at_deadline"], "max_abs_u": row["max_abs_u"]}
            for m, row in rows.items()
        }
        peaks += [
            float(rows[b]["max_abs_u"]) for b in BASELINES if rows[b]["max_abs_u"] is not None
        ]
        pt = rows["pt-irl"]["state_norm_at_deadline"]
        r = [or_inf(rows[b]["state_norm_at_deadline"]) / pt for b in BASELINES] if pt else []
        ratios[protocol] = r
        if r and min(r) > 1.0:
            ahead[protocol] = r
        elif r and max(r) < 1.0:
            behind.append(protocol)
    searched = [p for p in behind if "search" in PROTOCOLS[p].learner]
    return {
        "lambda_x_pt_irl": float(repro.designs[2.2].lambda_x),
        "lambda_x": {b: BASELINES[b]["game"]["lambda_x"] for b in BASELINES},
        "by_protocol": by_protocol,
        "ratios": ratios,
        "ahead": ahead,
        "fivefold": any(min(r) >= 5.0 for r in ahead.values()),
        "behind_policy_iteration": [p for p in behind if p not in searched],
        "behind_searched": searched,
        "baseline_peaks": (min(peaks), max(peaks)) if peaks else None,
    }
