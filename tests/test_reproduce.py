"""``ptirl reproduce``: claim evaluation on synthetic run tables, helpers, and one quick run."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from ptirl.cli import main
from ptirl.design import DesignParameters, design
from ptirl.experiments.runner import deadline_term_acts, run_key, warm_start_key
from ptirl.experiments.scenario import PAPER_X0
from ptirl.studies import paper
from ptirl.studies.paper import diagnostics, tasks
from ptirl.studies.paper.claims import (
    claim_1,
    claim_2,
    claim_3,
    claim_4,
    claim_5,
    claim_6,
    claim_7,
    claim_8,
    design_entries,
    evaluate_claims,
    settling_time,
    sigma_growth,
    weight_path_fraction,
)
from ptirl.studies.paper.config import (
    BASELINE_DEADLINE,
    BASELINES,
    DEADLINE_WEIGHT,
    DEADLINES,
    FIXED_TIME_LAMBDA_X,
    IC_LEVELS,
    METHODS,
    PROTOCOLS,
    SEPARATE_SOURCE,
    baseline_scenario,
    initial_states,
    scenario_for,
    variant_scenario,
)
from ptirl.studies.paper.records import Reproduction, RunRecord
from ptirl.studies.paper.report import converged_text

ENTRY_KEYS = {"id", "claim", "paper", "measured", "pass"}
FIGURES = (
    "critic_weights",
    "states",
    "controls",
    "attack_disturbance",
    "multi_ic_norms",
    "methods_norms",
    "methods_controls",
    "sigma_min",
    "references_norms",
)


# --------------------------------------------------------------------------- synthetic tables


def _row(
    method: str,
    deadline: float,
    ic: str,
    x0_norm: float,
    norm: float | None,
    entry: float | None,
    peak: float,
    *,
    status: str = "ok",
    respected: bool = True,
) -> dict[str, Any]:
    return {
        "protocol": "test",
        "method": method,
        "deadline": deadline,
        "ic": ic,
        "x0_norm": x0_norm,
        "status": status,
        "reason": None,
        "state_norm_at_deadline": norm,
        "entry_time": entry,
        "max_abs_u": peak,
        "u_bound_respected": respected,
        "final_state_norm": 1e-3,
        "time_near_bound": 0.3,
        "weight_change": 0.1,
    }


def _ics(
    method: str, deadline: float, entries: list[float], norms: list[float]
) -> list[dict[str, Any]]:
    labels = ["|x0|=0.55", "|x0|=1.02", "|x0|=1.48", "nominal", "|x0|=2.40"]
    return [
        _row(method, deadline, lab, lev, n, e, 7.0)
        for lab, lev, e, n in zip(labels, IC_LEVELS, entries, norms, strict=True)
    ]


def _paper_like() -> list[dict[str, Any]]:
    """A run table that behaves the way the paper reports (every claim should pass)."""
    rows = _ics("pt-irl", 2.2, [1.2, 1.5, 1.8, 2.1, 2.6], [0.001, 0.003, 0.006, 0.01, 0.05])
    rows += _ics("pt-irl", 10.0, [3.0, 3.5, 4.0, 4.5, 5.0], [1e-4] * 5)
    for r in rows:  # PT-IRL at 2.2 s peaks near ū
        if r["deadline"] == 2.2 and r["ic"] == "nominal":
            r["max_abs_u"] = 7.95
    for m in ("fixed-time-irl", "adp-irl"):
        rows.append(_row(m, 2.2, "nominal", 1.94, 0.1, 6.0, 6.2))
        rows.append(_row(m, 10.0, "nominal", 1.94, 0.002, 7.0, 5.0))
    return rows


def _modify(rows: list[dict[str, Any]], method: str, deadline: float, ic: str, **kw: Any) -> None:
    for r in rows:
        if r["method"] == method and math.isclose(r["deadline"], deadline) and r["ic"] == ic:
            r.update(kw)


def test_paper_like_table_passes_claims_3_to_8() -> None:
    rows = _paper_like()
    for fn in (claim_3, claim_4, claim_5, claim_6, claim_7, claim_8):
        entry = fn(rows)
        assert entry["pass"], (fn.__name__, entry["measured"])
        assert set(entry) >= ENTRY_KEYS
        assert "Pass if" in entry["claim"]


def test_claim_3_fails_above_r_x_and_when_not_faster() -> None:
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "nominal", state_norm_at_deadline=0.354)
    assert not claim_3(rows)["pass"]
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "nominal", entry_time=9.0)  # slower than at 10 s
    assert not claim_3(rows)["pass"]


def test_claim_4_needs_the_peak_near_the_bound_and_the_bound_everywhere() -> None:
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "nominal", max_abs_u=6.0)
    assert not claim_4(rows)["pass"]
    rows = _paper_like()
    _modify(rows, "adp-irl", 10.0, "nominal", u_bound_respected=False)
    assert not claim_4(rows)["pass"]
    # a run that left Ω at 0.16 s had its peak at the bound, but it is not the claim's run
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "nominal", status="failed", reason="state left Ω")
    entry = claim_4(rows)
    assert not entry["pass"]
    assert "PT-IRL run at T_p = 2.2 s stopped (failed: state left Ω)" in entry["measured"]


def test_claim_5_fails_when_one_ic_never_enters() -> None:
    rows = _paper_like()
    _modify(rows, "pt-irl", 10.0, "|x0|=2.40", entry_time=None)
    assert not claim_5(rows)["pass"]
    rows = _paper_like()
    _modify(rows, "pt-irl", 10.0, "|x0|=0.55", entry_time=10.5)
    assert not claim_5(rows)["pass"]


def test_claim_6_fails_when_a_close_ic_is_late() -> None:
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "|x0|=1.02", entry_time=4.73)
    assert not claim_6(rows)["pass"]
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "|x0|=2.40", entry_time=3.5)  # > 1.5 T_p
    assert not claim_6(rows)["pass"]


def test_claim_7_needs_a_fivefold_gap_and_small_norms_at_10() -> None:
    rows = _paper_like()
    _modify(rows, "adp-irl", 2.2, "nominal", state_norm_at_deadline=0.04)  # only 4x
    entry = claim_7(rows)
    assert not entry["pass"]
    assert entry["values"]["ratios"]["adp-irl"] == pytest.approx(4.0)
    rows = _paper_like()
    _modify(rows, "fixed-time-irl", 10.0, "nominal", state_norm_at_deadline=0.05)
    assert not claim_7(rows)["pass"]
    rows = [r for r in _paper_like() if r["method"] != "adp-irl"]  # a missing baseline
    assert not claim_7(rows)["pass"]


def test_claim_8_needs_baseline_peaks_near_6() -> None:
    rows = _paper_like()
    _modify(rows, "fixed-time-irl", 2.2, "nominal", max_abs_u=7.99)
    assert not claim_8(rows)["pass"]
    for method in METHODS:  # the peaks of a stopped run are not the claim's
        rows = _paper_like()
        _modify(rows, method, 2.2, "nominal", status="failed", reason="state left Ω")
        entry = claim_8(rows)
        assert not entry["pass"], method
        assert "stopped (failed: state left Ω)" in entry["measured"]


def test_claims_1_and_2() -> None:
    good = {2.2: {"sigma_min": 0.12, "cond": 30.0, "informativity_time": 0.13, "data_time": 0.3}}
    assert claim_1(good, T_E=0.3, sigma_req=0.03)["pass"]
    late = {2.2: dict(good[2.2], informativity_time=0.5)}
    assert not claim_1(late, T_E=0.3, sigma_req=0.03)["pass"]
    poor = {2.2: dict(good[2.2], sigma_min=0.01)}
    assert not claim_1(poor, T_E=0.3, sigma_req=0.03)["pass"]
    w = np.arange(1.0, 11.0)
    same = {
        2.2: {"path_fraction": 0.9, "w_final": w},
        10.0: {"path_fraction": 0.8, "w_final": w * 1.01},
    }
    assert claim_2(same)["pass"]
    slow = {2.2: dict(same[2.2], path_fraction=0.3), 10.0: same[10.0]}
    assert not claim_2(slow)["pass"]
    # the same weights from a run that stopped early: a partial path is not the claim's
    runs = [_row("pt-irl", d, "nominal", 1.94, 0.01, 1.0, 7.9) for d in (2.2, 10.0)]
    assert claim_2(same, runs=runs)["pass"]
    runs[1]["status"] = "failed"
    entry = claim_2(same, runs=runs)
    assert not entry["pass"]
    assert "run at T_p = 10 s stopped" in entry["measured"]
    apart = {2.2: same[2.2], 10.0: dict(same[10.0], w_final=w * 2.0)}
    assert not claim_2(apart)["pass"]


def test_evaluate_claims_gives_eight_entries_in_order() -> None:
    stacks = {d: {"sigma_min": 0.1, "cond": 9.0, "informativity_time": 0.0} for d in DEADLINES}
    weights = {d: {"path_fraction": 0.9, "w_final": np.ones(10)} for d in DEADLINES}
    entries = evaluate_claims(_paper_like(), stacks=stacks, weights=weights)
    assert [e["id"] for e in entries] == list(range(1, 9))
    assert all(e["pass"] for e in entries)
    assert all(set(e) >= ENTRY_KEYS for e in entries)
    nominal_only = evaluate_claims(_paper_like(), stacks=stacks, weights=weights, multi_ic=False)
    assert [e["id"] for e in nominal_only] == [1, 2, 3, 4, 7, 8]


# --------------------------------------------------------------------------- helpers


def test_baseline_scenarios_change_only_the_law_and_the_cost() -> None:
    assert BASELINES["adp-irl"]["game"]["lambda_x"] == 0.0
    assert BASELINES["fixed-time-irl"]["game"]["lambda_x"] == FIXED_TIME_LAMBDA_X
    for protocol in PROTOCOLS:
        pt = scenario_for(BASELINE_DEADLINE, protocol).model_dump()
        for method, update in BASELINES.items():
            sc = baseline_scenario(method, protocol)
            b = sc.model_dump()
            changed = {
                (section, key)
                for section in pt
                if isinstance(pt[section], dict)
                for key in pt[section]
                if pt[section][key] != b[section][key]
            }
            expected = set()
            for sec, vals in update.items():
                for key, val in vals.items():
                    if key == "search" and pt[sec][key]["kind"] == "none":
                        continue  # no search: no deadline term to switch off
                    new = {**pt[sec][key], **val} if isinstance(val, dict) else val
                    if pt[sec][key] != new:
                        expected.add((sec, key))
            assert changed == expected
            # no deadline: no term
            assert sc.learner.search.kind == "none" or sc.learner.search.deadline_weight == 0.0
            assert sc.game.lambda_x == update["game"]["lambda_x"]
            assert sc.learner.law == update["learner"]["law"]
            # so it can start from PT-IRL's warm start
            assert warm_start_key(sc) == warm_start_key(scenario_for(BASELINE_DEADLINE, protocol))
    with pytest.raises(ValueError, match="the baselines are"):
        baseline_scenario("pt-irl", "warm-start")


def test_deadline_search_differs_from_policy_search_only_where_its_term_acts() -> None:
    plain, dl = (scenario_for(2.2, p) for p in ("policy-search", "deadline-search"))
    assert dl.learner.search.deadline_weight == DEADLINE_WEIGHT > 0
    assert deadline_term_acts(dl)
    assert not deadline_term_acts(plain)
    assert run_key(dl) != run_key(plain)
    # T_p = 10 s after the experiments' 4 s: the term is empty, the runs are the same
    late = scenario_for(10, "deadline-search")
    assert not deadline_term_acts(late)
    assert run_key(late) == run_key(scenario_for(10, "policy-search"))
    for method in BASELINES:  # the baselines have no deadline term under either protocol
        a, b = (baseline_scenario(method, p) for p in ("policy-search", "deadline-search"))
        assert a.name != b.name
        assert run_key(a) == run_key(b)
    # everything else of the scenario counts
    other = dl.model_copy(update={"seed": 1})
    assert run_key(other) != run_key(dl)


def test_initial_states_scale_the_nominal_direction() -> None:
    ics = initial_states(PAPER_X0)
    norms = [float(np.linalg.norm(x)) for _, x in ics]
    assert norms == pytest.approx(
        [0.55, 1.02, 1.48, float(np.linalg.norm(PAPER_X0)), 2.40], abs=1e-12
    )
    labels = [lab for lab, _ in ics]
    assert labels[3] == "nominal"
    np.testing.assert_array_equal(ics[3][1], np.asarray(PAPER_X0))
    x_nom = np.asarray(PAPER_X0) / np.linalg.norm(PAPER_X0)
    for _, x in ics:
        np.testing.assert_allclose(x / np.linalg.norm(x), x_nom, rtol=1e-12)


def test_settling_time_and_path_fraction() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    w = np.ones((t.size, 2))
    w[t < 0.3] = 2.0  # moves once, at t = 0.3
    assert settling_time(t, w) == pytest.approx(0.3)
    assert settling_time(t, np.ones((t.size, 2))) == 0.0
    # all the motion happens at the first update (t = 0), from w_initial = 0
    assert weight_path_fraction(t, np.ones((t.size, 2)), np.zeros(2), 0.05) == 1.0
    half = weight_path_fraction(t, w, np.ones(2) * 3.0, 0.05)  # 3 -> 2 at t=0, 2 -> 1 at 0.3
    assert half == pytest.approx(0.5)


def test_sigma_growth_is_monotone_and_matches_the_full_stack() -> None:
    rng = np.random.default_rng(0)
    omega = rng.normal(size=(30, 4))
    filled = np.ones(30, dtype=bool)
    g = sigma_growth(omega, filled)
    assert np.all(g[:3] == 0.0)
    assert np.all(np.diff(g[3:]) >= -1e-12)
    assert g[-1] == pytest.approx(np.linalg.svd(omega, compute_uv=False)[-1])


def test_design_entries_match_the_paper() -> None:
    designs = {d: design(DesignParameters(deadline=d, n_basis=10)) for d in DEADLINES}
    entries = design_entries(designs)
    assert len(entries) == 10
    assert all(e["pass"] for e in entries), [e for e in entries if not e["pass"]]
    assert all(set(e) >= ENTRY_KEYS for e in entries)


def test_optimiser_verdicts_read_as_words() -> None:
    assert converged_text({"converged": True, "message": "CONVERGENCE: ..."}) == "yes"
    assert converged_text({"converged": False, "message": "ABNORMAL: "}).startswith(
        "no (the line search found no decrease"
    )
    assert (
        converged_text(
            {"converged": False, "message": "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT"}
        )
        == "no (stop: total no. of iterations reached limit)"
    )


def test_refuses_an_existing_directory_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["reproduce", "--quick", "--out", str(tmp_path)]) == 2
    assert "--force" in capsys.readouterr().err


# --------------------------------------------------------------------------- one quick run


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    out = tmp_path_factory.mktemp("reproduce") / "results"
    code = main(["reproduce", "--quick", "--model-based", "--out", str(out)])
    assert code == 0
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    return out, report, (out / "report.md").read_text(encoding="utf-8")


@pytest.mark.slow
def test_quick_report_has_every_claim_and_design_number(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    _, report, md = quick_run
    assert [c["id"] for c in report["claims"]] == list(range(1, 9))
    for entry in report["claims"] + report["design_numbers"]:
        assert set(entry) >= ENTRY_KEYS, entry
        assert isinstance(entry["pass"], bool)
    assert len(report["design_numbers"]) == 10
    assert all(e["pass"] for e in report["design_numbers"])
    assert set(report["claims_by_protocol"]) == {
        "warm-start",
        "offline-pi",
        "policy-search",
        "deadline-search",
        "model-based",
    }
    assert report["quick"] is True
    assert report["wall_time_s"] > 0
    for c in report["claims"]:
        assert f"| {c['id']} |" in md
    assert _run_table_rows(md) == len(report["runs"])


def _run_table_rows(md: str) -> int:
    """The data rows of report.md's run table."""
    section = md.split("## Run table\n", 1)[1].split("\n## ", 1)[0]
    return sum(1 for li in section.splitlines() if li.startswith("| ")) - 1  # the header


@pytest.mark.slow
def test_quick_runs_respect_the_bound_and_cover_the_table(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    _, report, _ = quick_run
    runs = report["runs"]
    assert report["all_runs_respect_u_bound"]
    for r in runs:
        assert r["u_bound_respected"], r
        assert r["max_abs_u"] is not None
        assert r["max_abs_u"] < 8.0
    head = [r for r in runs if r["protocol"] == report["headline_protocol"]]
    assert {(r["method"], r["deadline"]) for r in head} == {
        (m, d) for m in METHODS for d in DEADLINES
    }
    assert {r["ic"] for r in head} == {"nominal", "|x0|=2.40"}
    # the multi-IC test runs under the headline, deadline-search and the deadline protocol;
    # the others start at x0
    assert report["settings"]["multi_ic_protocols"] == [
        "warm-start",
        "deadline-search",
        "model-based",
    ]
    for protocol, claims in report["claims_by_protocol"].items():
        multi = protocol in report["settings"]["multi_ic_protocols"]
        assert [c["id"] for c in claims] == (
            [1, 2, 3, 4, 5, 6, 7, 8] if multi else [1, 2, 3, 4, 7, 8]
        )
        pt = [r for r in runs if r["protocol"] == protocol and r["method"] == "pt-irl"]
        assert {(r["ic"], r["deadline"]) for r in pt} == {
            (ic, d)
            for ic in (("nominal", "|x0|=2.40") if multi else ("nominal",))
            for d in DEADLINES
        }
    cert = report["certificates"]
    assert set(cert) == {"2.2", "10.0"}
    # the headline's certificates, and the deadline protocol's beside them
    by_protocol = report["certificates_by_protocol"]
    assert set(by_protocol) == {"warm-start", "model-based"}
    assert by_protocol["warm-start"] == cert
    for c in [*cert.values(), *by_protocol["model-based"].values()]:
        assert "critic" in c
        assert "estimates" in c
        assert c["estimates"]["eps_Hm"] >= 0.0
    assert set(by_protocol["model-based"]) == {"2.2", "10.0"}


@pytest.mark.slow
def test_quick_report_shows_the_model_based_references(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    _, report, md = quick_run
    rows = report["references"]
    assert [r["objective"] for r in rows] == [
        "terminal",
        "cost",
        "policy-cost",
        "policy-cost",
        "learned-policy-cost",
        "learned-policy-cost",
        "learned-policy-cost",
        "learned-policy-cost",
        "learned-policy-cost",
    ]
    # the critic's basis, + 2 norms; the learned policies of the five protocols (the
    # model-based one on its basis with the norms and the sliding cones)
    assert [r["basis_size"] for r in rows[2:]] == [10, 12, 10, 10, 10, 10, 16]
    # the open-loop optimum of ‖x(2.2)‖ converges within the quick iteration budget and shows
    # that the deadline is physically feasible with |u| < ū
    assert rows[0]["converged"]
    assert rows[0]["state_norm_at_2.2"] < report["settings"]["r_x"]
    for r in rows:
        assert 0.0 < r["max_abs_u"] < 8.0
        assert r["objective_value"] >= 0.0
    for r in rows:  # every reference has its row in the report
        assert f"| {r['name']} |" in md, r["name"]


@pytest.mark.slow
def test_quick_policy_search_protocol_applies_the_searched_policy(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    _, report, md = quick_run
    stacks = report["stacks"]
    for d in DEADLINES:
        # every closed-loop experiment of the search is charged (8 iterations × 16 × 4 s)
        searched = stacks["policy-search"][str(float(d))]["data_time"]
        assert searched > 8 * 16 * 4.0
        assert searched > 100 * stacks["warm-start"][str(float(d))]["data_time"]
    # each baseline searches on its own cost, and its experiments are charged to it
    for info in report["settings"]["baselines"].values():
        own = info["by_protocol"]["policy-search"]
        assert own["policy_search"]["plant_time_s"] > 8 * 16 * 4.0
        assert own["data_time"] > own["policy_search"]["plant_time_s"]
    _assert_verdicts_rendered(report, md, "policy-search")
    claim_3 = next(c for c in report["claims"] if c["id"] == 3)
    if not claim_3["pass"]:  # the failing claims' numbers: the searches' ‖x(2.2)‖
        for protocol in ("policy-search", "deadline-search"):
            pt = _run(report["runs"], protocol, "pt-irl", 2.2)["state_norm_at_deadline"]
            if pt is not None:
                (line,) = [
                    li for li in md.splitlines() if li.startswith(f"- Claim 3 under `{protocol}`")
                ]
                assert f"‖x(2.2)‖ = {pt:.3g}" in line


@pytest.mark.slow
def test_quick_deadline_search_reuses_what_its_deadline_term_cannot_change(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    _, report, md = quick_run
    runs = report["runs"]
    keys = ("state_norm_at_deadline", "entry_time", "max_abs_u")
    # the baselines have no deadline term, and at T_p = 10 s the 4 s experiments end before
    # the deadline: those runs are the plain search's, bit for bit
    for method, d in [(m, d) for m in BASELINES for d in DEADLINES] + [("pt-irl", 10.0)]:
        plain, dl = (_run(runs, p, method, d) for p in ("policy-search", "deadline-search"))
        assert [dl[k] for k in keys] == [plain[k] for k in keys], (method, d)
    # at T_p = 2.2 s PT-IRL's search is charged the term: another objective, another policy
    stacks = report["stacks"]
    assert stacks["deadline-search"]["2.2"]["data_time"] > 8 * 16 * 4.0
    plain, dl = (_run(runs, p, "pt-irl", 2.2) for p in ("policy-search", "deadline-search"))
    assert [dl[k] for k in keys] != [plain[k] for k in keys]
    _assert_verdicts_rendered(report, md, "deadline-search")


def _assert_verdicts_rendered(report: dict[str, Any], md: str, protocol: str) -> None:
    """The report has a section of ``protocol``'s claims with every claim's verdict."""
    claims = report["claims_by_protocol"][protocol]
    n_pass = sum(c["pass"] for c in claims)
    start = f"### The same claims under `{protocol}` ("
    (heading,) = [li for li in md.splitlines() if li.startswith(start)]
    assert f"({n_pass} of {len(claims)} pass" in heading
    section = md.split(heading, 1)[1].split("\n#", 1)[0]
    for c in claims:
        verdict = "**pass**" if c["pass"] else "FAIL"
        (line,) = [li for li in section.splitlines() if li.startswith(f"| {c['id']} |")]
        assert line.endswith(f"| {verdict} |"), line


def _run(runs: list[dict[str, Any]], protocol: str, method: str, d: float) -> dict[str, Any]:
    (row,) = [
        r
        for r in runs
        if r["protocol"] == protocol
        and r["method"] == method
        and r["ic"] == "nominal"
        and math.isclose(r["deadline"], d)
    ]
    return row


@pytest.mark.slow
def test_quick_baselines_are_methods_with_their_own_cost(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    _, report, md = quick_run
    base = report["settings"]["baselines"]
    assert set(base) == set(BASELINES)
    runs = report["runs"]
    for method, info in base.items():
        assert info["lambda_x"] == BASELINES[method]["game"]["lambda_x"]
        # the same warm start as PT-IRL's at T_p = 2.2, bit for bit
        assert info["warm_start_max_abs_difference_to_pt_irl"] == 0.0
        assert set(info["by_protocol"]) == set(report["protocols"])
        for protocol in report["protocols"]:
            r22, r10 = (_run(runs, protocol, method, d) for d in DEADLINES)
            # one run gives the rows of both deadlines
            assert (r22["deadline"], r10["deadline"]) == (2.2, 10.0)
            for key in ("entry_time", "max_abs_u", "final_state_norm"):
                assert r22[key] == r10[key]
            assert r22["state_norm_at_deadline"] > r10["state_norm_at_deadline"]
            # its own cost gives its own closed loop
            pt = _run(runs, protocol, "pt-irl", 2.2)
            assert r22["state_norm_at_deadline"] != pt["state_norm_at_deadline"]
    # the baselines' table: one row per method and protocol
    for method, info in base.items():
        for protocol in info["by_protocol"]:
            assert f"| {METHODS[method]} | {protocol} |" in md, (method, protocol)
    # the failing claims' numbers compare the three closed loops of every protocol
    if not all(c["pass"] for c in report["claims"] if c["id"] in (7, 8)):
        lines = md.splitlines()
        assert any(line.startswith("- Claims 7 and 8:") for line in lines)
        for protocol in report["protocols"]:
            pt = _run(runs, protocol, "pt-irl", 2.2)["state_norm_at_deadline"]
            # a run that stopped (e.g. a --quick search that left Ω) shows as a dash
            assert f"  - {protocol}: PT-IRL {'—' if pt is None else f'{pt:.3g}'} " in md


@pytest.mark.slow
def test_quick_writes_every_figure_as_png_and_pdf(
    quick_run: tuple[Path, dict[str, Any], str],
) -> None:
    out, report, _ = quick_run
    others = [p for p in report["claims_by_protocol"] if p != report["headline_protocol"]]
    multi = ["multi_ic_norms_deadline-search", "multi_ic_norms_model-based"]
    apart = [f"methods_{kind}_{p}" for p in others for kind in ("norms", "controls")]
    for stem in (*FIGURES, *multi, *apart):
        for ext in ("png", "pdf"):
            path = out / f"{stem}.{ext}"
            assert path.is_file(), path
            assert path.stat().st_size > 1000, path
            assert f"{stem}.{ext}" in report["figures"]
    # the CLI draws the other protocols' comparisons in a second process: they come back
    # in figure order, each once
    stems = [*FIGURES[:5], *multi, *FIGURES[5:7], *apart, "references_norms", "sigma_min"]
    assert report["figures"] == [f"{stem}.{ext}" for stem in stems for ext in ("png", "pdf")]


@pytest.mark.slow
def test_quick_directory_has_a_manifest_that_ptirl_show_verifies(
    quick_run: tuple[Path, dict[str, Any], str],
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
) -> None:
    out, report, _ = quick_run
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["command"] == "reproduce"
    assert manifest["status"] == "complete"
    assert manifest["reproduce"]["quick"] is True
    # every scenario the reproduction ran, with its hash: PT-IRL's one per protocol and
    # deadline, each baseline's one per protocol
    protocols = report["claims_by_protocol"]
    assert set(manifest["scenarios"]) == {f"{p}@{d:g}" for p in protocols for d in DEADLINES} | {
        f"{p}@{m}" for p in protocols for m in BASELINES
    }
    assert len(manifest["scenarios_sha256"]) == 64
    assert {"report.json", "report.md"} <= set(manifest["files"])
    assert all(f in manifest["files"] for f in report["figures"])
    capsys.readouterr()
    assert main(["show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "command     reproduce" in shown
    assert f"{len(manifest['files'])} of {len(manifest['files'])} verified" in shown
    # a changed file is caught (in a copy: the fixture's directory is shared)
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "report.md").write_text("edited\n", encoding="utf-8")
    assert main(["show", str(copy)]) == 2
    assert "report.md" in capsys.readouterr().err


def test_the_seed_reaches_every_scenario_and_the_default_is_the_built_in_one() -> None:
    from ptirl.experiments.scenario import BUILTIN

    # the default reproduction keeps the built-in scenarios' seed, so its numbers stay
    for d in DEADLINES:
        assert scenario_for(d, "warm-start").seed == BUILTIN[f"paper-tp{d:g}"].seed == 0
    for p in PROTOCOLS:
        assert scenario_for(2.2, p, seed=7).seed == 7
        assert all(baseline_scenario(m, p, seed=7).seed == 7 for m in BASELINES)
    assert variant_scenario({"learner": {"bank": {"windows": 300}}}, quick=True, seed=7).seed == 7
    # ... and the manifest's scenarios carry the reproduction's seed
    repro = Reproduction(
        quick=True,
        headline="warm-start",
        protocols=tuple(PROTOCOLS),
        designs={},
        records=[],
        stacks={},
        weights={},
        claims={},
        design_numbers=[],
        certificates={},
        variants=[],
        settings={},
        wall_time_s=0.0,
        seed=7,
    )
    inputs = paper.reproduction_inputs(repro)
    assert inputs["reproduce"]["seed"] == 7
    assert {sc["seed"] for sc in inputs["scenarios"].values()} == {7}


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_a_bad_seed_is_refused_before_any_work(seed: Any) -> None:
    with pytest.raises(ValueError, match="seed"):
        paper.reproduce(quick=True, jobs=1, seed=seed)


def test_the_cli_refuses_a_negative_seed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "results"
    assert main(["reproduce", "--quick", "--seed", "-1", "--out", str(out)]) == 2
    assert "--seed = -1" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
def test_a_quick_run_at_another_seed_changes_the_data_and_nothing_else(
    quick_run: tuple[Path, dict[str, Any], str], tmp_path: Path
) -> None:
    _, report0, _ = quick_run
    out = tmp_path / "results"
    assert main(["reproduce", "--quick", "--seed", "1", "--jobs", "1", "--out", str(out)]) == 0
    report1 = json.loads((out / "report.json").read_text(encoding="utf-8"))
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert report1["settings"]["seed"] == 1
    assert report0["settings"]["seed"] == 0
    assert manifest["reproduce"]["seed"] == 1
    assert {sc["seed"] for sc in manifest["scenarios"].values()} == {1}
    assert "`ptirl reproduce --quick --seed 1`" in (out / "report.md").read_text(encoding="utf-8")
    # the same table of runs, with other data: the seed draws the banks, the probing signal
    # and the searches' starts
    key = ("protocol", "method", "deadline", "ic")
    # (the fixture's run has the --model-based protocol as well; this one has not)
    runs0 = {tuple(r[k] for k in key): r for r in report0["runs"] if r["protocol"] != "model-based"}
    runs1 = {tuple(r[k] for k in key): r for r in report1["runs"]}
    assert set(runs0) == set(runs1)
    moved = [k for k in runs0 if runs0[k]["weight_change"] != runs1[k]["weight_change"]]
    assert len(moved) > len(runs0) // 2, moved
    assert {s["sigma_min"] for s in report0["stacks"]["warm-start"].values()} != {
        s["sigma_min"] for s in report1["stacks"]["warm-start"].values()
    }
    # what does not depend on the seed is equal: the design, and the model-based references
    assert report1["design_numbers"] == report0["design_numbers"]
    refs0 = {r["name"]: r for r in report0["references"] if "learned" not in r["objective"]}
    refs1 = {r["name"]: r for r in report1["references"] if "learned" not in r["objective"]}
    assert refs0
    assert set(refs0) == set(refs1)
    for name, r in refs0.items():
        assert refs1[name]["state_norm_at_2.2"] == r["state_norm_at_2.2"], name
    assert report1["all_runs_respect_u_bound"]
    # the rows measured separately at seed 0 are not shown next to another seed's runs
    assert any(v["source"] == SEPARATE_SOURCE for v in report0["variants"])
    assert all(v["source"] != SEPARATE_SOURCE for v in report1["variants"])


def test_a_baseline_whose_protocol_stops_is_reported_not_fatal(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from ptirl.experiments.runner import ScenarioError

    def stop(sc: Any, **_: Any) -> Any:
        raise ScenarioError("uninformative replay stack: σ_min = 0.01 < σ_req = 0.03")

    monkeypatch.setattr(tasks, "prepare_scenario", stop)
    lines: list[str] = []
    out = tasks.baselines_task(("adp-irl",), True, 0, ("warm-start",), progress=lines.append)
    adp = out["adp-irl"]
    assert adp["records"] == []
    assert adp["info"] == {
        "warm-start": {"stopped": "uninformative replay stack: σ_min = 0.01 < σ_req = 0.03"}
    }
    assert any("stopped before the run" in line for line in lines)


# --------------------------------------------------------------------------- failing claims


def _synthetic(records: list[Any], protocols: tuple[str, ...], **kw: Any) -> Reproduction:
    fields: dict[str, Any] = {
        "quick": True,
        "headline": "warm-start",
        "protocols": protocols,
        "designs": {2.2: design(DesignParameters(deadline=2.2))},
        "records": records,
        "stacks": {},
        "weights": {},
        "claims": {},
        "design_numbers": [],
        "certificates": {},
        "variants": [],
        "settings": {"r_x": 0.04, "ic_rule": "nominal direction scaled"},
        "wall_time_s": 0.0,
    }
    return Reproduction(**(fields | kw))


def test_the_baseline_facts_are_the_numbers_of_the_three_closed_loops() -> None:
    def rec(protocol: str, method: str, norm: float, peak: float) -> Any:
        row = {"deadline": 2.2, "state_norm_at_deadline": norm, "max_abs_u": peak}
        return RunRecord(protocol, method, "nominal", np.zeros(4), None, row)  # type: ignore[arg-type]

    def facts(norms: dict[str, tuple[float, float, float]]) -> dict[str, Any]:
        records = [
            rec(p, m, n, 7.0 + i / 10)
            for p, ns in norms.items()
            for i, (m, n) in enumerate(zip(METHODS, ns, strict=True))
        ]
        return diagnostics.baseline_facts(_synthetic(records, tuple(norms)))

    b = facts({"warm-start": (0.5, 0.1, 0.2), "policy-search": (0.05, 0.1, 0.15)})
    assert b["behind_policy_iteration"] == ["warm-start"]
    assert b["behind_searched"] == []
    assert list(b["ahead"]) == ["policy-search"]
    assert b["ahead"]["policy-search"] == pytest.approx([2.0, 3.0])
    assert b["ratios"]["warm-start"] == pytest.approx([0.2, 0.4])
    assert not b["fivefold"]
    assert b["baseline_peaks"] == pytest.approx((7.1, 7.2))
    assert b["by_protocol"]["warm-start"]["adp-irl"] == {"state_norm_at_2.2": 0.2, "max_abs_u": 7.2}
    assert b["lambda_x"] == {"fixed-time-irl": FIXED_TIME_LAMBDA_X, "adp-irl": 0.0}
    b = facts({"policy-search": (0.01, 0.1, 0.06)})
    assert b["ahead"]["policy-search"] == pytest.approx([10.0, 6.0])
    assert b["fivefold"]
    assert b["behind_policy_iteration"] == b["behind_searched"] == []
    # behind under the search: no Bellman fixed point to blame
    b = facts({"policy-search": (0.2, 0.1, 0.15)})
    assert b["behind_searched"] == ["policy-search"]
    assert b["behind_policy_iteration"] == []
    assert b["ahead"] == {}


def test_the_deadline_search_facts_say_whether_the_state_stays_inside() -> None:
    t = np.linspace(0.0, 12.0, 1201)

    def facts(
        norm_path: np.ndarray, entry: float | None, passed: bool, protocols: tuple[str, ...]
    ) -> dict[str, Any] | None:
        x = np.zeros((t.size, 4))
        x[:, 0] = norm_path
        result = SimpleNamespace(trajectory=SimpleNamespace(t=t, x=x))
        row = {
            "deadline": 2.2,
            "state_norm_at_deadline": float(norm_path[220]),
            "entry_time": entry,
        }
        rec = RunRecord("deadline-search", "pt-irl", "nominal", x[0], result, row)  # type: ignore[arg-type]
        claims = {"deadline-search": [{"id": 3, "pass": passed}]}
        return diagnostics.deadline_search_facts(_synthetic([rec], protocols, claims=claims))

    both = ("warm-start", "deadline-search")
    # inside at T_p, out again to 0.09, in for good at 4.6 s
    path = np.where(t < 2.2, 1.0 - t / 2.3, np.where(t < 4.6, 0.09, 0.01))
    path[220] = 0.03
    f = facts(path, 4.6, True, both)
    assert f is not None
    assert f["state_norm_at_2.2"] == pytest.approx(0.03)
    assert f["claim_3_pass"] is True
    assert f["max_state_norm_after_T_p"] == pytest.approx(0.09)
    assert f["r_x"] == 0.04
    assert f["stays_inside"] is False
    assert f["entry_time"] == 4.6
    assert f["deadline_weight"] == DEADLINE_WEIGHT
    # inside from T_p on, with the claim's verdict as it is
    calm = np.where(t < 2.2, 1.0, 0.02)
    f = facts(calm, 2.2, False, both)
    assert f is not None
    assert f["claim_3_pass"] is False
    assert f["stays_inside"] is True
    assert f["max_state_norm_after_T_p"] == pytest.approx(0.02)
    # never in for good
    f = facts(np.where(t < 2.2, 1.0, 0.5), None, False, both)
    assert f is not None
    assert f["entry_time"] is None
    assert not f["stays_inside"]
    # no deadline-search run: no facts
    assert facts(calm, 2.2, True, ("warm-start",)) is None


def test_the_report_renders_the_numbers_of_the_failing_claims() -> None:
    rows = _paper_like()
    _modify(rows, "pt-irl", 2.2, "nominal", state_norm_at_deadline=0.466)  # claims 3, 7 fail
    claims = evaluate_claims(
        rows,
        stacks={d: {"sigma_min": 0.1, "cond": 9.0, "informativity_time": 0.0} for d in DEADLINES},
        weights={d: {"path_fraction": 0.9, "w_final": np.ones(10)} for d in DEADLINES},
    )
    failing = [c["id"] for c in claims if not c["pass"]]
    assert failing == [3, 7]
    stub = SimpleNamespace(trajectory=SimpleNamespace(t=np.zeros(1)))  # no trajectory kept
    records = [RunRecord("warm-start", r["method"], r["ic"], np.zeros(4), stub, r) for r in rows]  # type: ignore[arg-type]
    repro = _synthetic(records, ("warm-start",), claims={"warm-start": claims})
    md = paper.report_markdown(repro)
    assert diagnostics.failing_claims(repro) == {3, 7}
    for c in claims:  # every claim with its verdict
        verdict = "**pass**" if c["pass"] else "FAIL"
        (line,) = [li for li in md.splitlines() if li.startswith(f"| {c['id']} | ")]
        assert line.endswith(f"| {verdict} |"), line
    assert "headline protocol `warm-start`: 6 of 8 pass" in md
    assert _run_table_rows(md) == len(rows)
    # the numbers behind claims 7 and 8: PT-IRL's and the baselines' ‖x(2.2)‖ and peaks
    assert "  - warm-start: PT-IRL 0.466 (peak |u| 7.95), Fixed-time IRL 0.1 (peak |u| 6.2)" in md
    assert "PT-IRL behind both: warm-start" in md
    assert "the baselines' peaks |u|: 6.2–6.2" in md
