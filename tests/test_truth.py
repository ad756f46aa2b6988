"""Saying the truth: a run's deadline verdict (met / missed by how much / not reached), the
one definition of meeting a deadline the sweep and ``ptirl run`` share, and ``ptirl show``
reporting null for what was never reached (issue 23, items 9 and 14)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ptirl.experiments.metrics import deadline_verdict, describe_verdict, meets_deadline

T = np.linspace(0.0, 2.0, 201)


def test_meets_deadline_is_entry_before_deadline_of_a_complete_run() -> None:
    entry = np.array([0.5, 1.0, 1.5, np.nan])
    assert meets_deadline(entry, 1.0).tolist() == [True, True, False, False]
    ok = np.array([True, False, True, True])
    assert meets_deadline(entry, 1.0, ok).tolist() == [True, False, False, False]


def test_verdict_met_missed_late_and_never() -> None:
    decay = np.exp(-5.0 * T)
    met = deadline_verdict(T, decay, 0.04, 1.0, complete=True)
    assert met["verdict"] == "met"
    assert met["entry_time"] <= 1.0
    assert met["late_by"] is None
    slow = np.exp(-2.0 * T)
    late = deadline_verdict(T, slow, 0.04, 1.0, complete=True)
    assert late["verdict"] == "missed"
    assert late["late_by"] == late["entry_time"] - 1.0 > 0.5
    flat = np.full_like(T, 0.33)
    never = deadline_verdict(T, flat, 0.04, 1.0, complete=True)
    assert never["verdict"] == "missed"
    assert never["entry_time"] is None
    assert np.isclose(never["excess_at_deadline"], 0.29)
    assert "missed" in describe_verdict(never)
    assert "0.29" in describe_verdict(never)


def test_verdict_of_a_stopped_run_claims_nothing_it_did_not_see() -> None:
    early = deadline_verdict(T[:1], np.array([5.0]), 0.04, 1.0, complete=False)
    assert early["verdict"] == "not reached"
    assert early["state_norm_at_deadline"] is None
    assert early["entry_time"] is None
    inside = deadline_verdict(T[:150], np.full(150, 0.01), 0.04, 1.0, complete=False)
    assert inside["verdict"] == "undetermined"
    assert inside["entry_time"] is None
    outside = deadline_verdict(T[:150], np.full(150, 0.5), 0.04, 1.0, complete=False)
    assert outside["verdict"] == "missed"
    none = deadline_verdict(np.empty(0), np.empty(0), 0.04, 1.0, complete=False)
    assert none["verdict"] == "not reached"
    assert none["simulated_until"] is None


@pytest.mark.slow
def test_run_summary_has_the_deadline_verdict(tmp_path: Path) -> None:
    from ptirl.cli import main
    from test_cli_run import SMALL

    scenario = tmp_path / "s.toml"
    scenario.write_text(SMALL, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--no-figures"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    verdict = summary["metrics"]["deadline_verdict"]
    m = summary["metrics"]
    assert verdict["verdict"] == ("met" if m["state_norm_at_deadline"] <= 0.04 else "missed")
    assert verdict["state_norm_at_deadline"] == m["state_norm_at_deadline"]
