"""``ptirl show`` says what each kind of result holds: null for what a run never reached,
a run's deadline verdict, a warm start's certificate and a sweep's compliance (issue 23,
item 9)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ptirl.cli import main
from ptirl.results import ManifestStart, write_json, write_results, write_run


def _show(directory: Path, capsys: pytest.CaptureFixture[str]) -> str:
    capsys.readouterr()
    assert main(["show", str(directory)]) == 0
    return capsys.readouterr().out


def test_a_run_stopped_at_t0_shows_null_at_the_deadline(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # As ptirl run wrote it for a run stopped at t = 0: ‖x‖ at the stop under the deadline key.
    summary: dict[str, Any] = {
        "scenario": "s",
        "status": "failed",
        "complete": False,
        "reason": "state left Ω at t = 0 s",
        "metrics": {
            "state_norm_at_deadline": 5.0,
            "entry_time": None,
            "final_state_norm": 5.0,
            "deadline": 1.0,
            "simulated_until": 0.0,
        },
        "trajectory": {"samples": 1, "simulated_until": 0.0},
    }
    arrays = {"t": np.zeros(1), "x": np.array([[3.0, 4.0]])}
    out = tmp_path / "run"
    write_run(out, force=False, manifest=ManifestStart("run", {}), summary=summary, arrays=arrays)
    text = _show(out, capsys)
    line = next(x for x in text.splitlines() if "state_norm_at_deadline" in x)
    assert "null (T_p not reached)" in line
    assert "not reached" in next(x for x in text.splitlines() if x.startswith("verdict"))


def test_a_missed_deadline_is_shown_with_its_verdict(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    verdict = {
        "verdict": "missed",
        "deadline": 2.2,
        "r_x": 0.04,
        "entry_time": 4.695,
        "late_by": 2.495,
        "state_norm_at_deadline": 0.3322,
        "excess_at_deadline": 0.2922,
        "simulated_until": 12.0,
    }
    summary = {
        "status": "ok",
        "complete": True,
        "metrics": {"deadline": 2.2, "simulated_until": 12.0, "deadline_verdict": verdict},
    }
    out = tmp_path / "run"
    arrays = {"t": np.zeros(2), "x": np.zeros((2, 2))}
    write_run(out, force=False, manifest=ManifestStart("run", {}), summary=summary, arrays=arrays)
    text = _show(out, capsys)
    line = next(x for x in text.splitlines() if x.startswith("verdict"))
    assert "missed" in line
    assert "2.495 s late" in line


def test_an_uncertified_warm_start_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record = {
        "scenario": "s",
        "omega_radius": 0.5,
        "summary": {"certificate_holds": False, "certificate_failures": ["c_K = 3 > 1"]},
    }
    out = tmp_path / "ws"
    write_results(
        out,
        force=False,
        writer=lambda tmp: write_json(tmp / "warmstart.json", record),
        manifest=ManifestStart("warmstart", {}),
    )
    text = _show(out, capsys)
    assert "certificate App. B does NOT hold" in text
    assert "failed: c_K = 3 > 1" in text


def test_a_sweep_shows_compliance_per_method_and_deadline(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row = {
        "method": "ptirl",
        "u_bar_scale": 1.0,
        "deadline": 0.5,
        "radius": None,
        "n_runs": 12,
        "n_failed": 1,
        "fraction_meets_deadline": 0.75,
        "fraction_inside_at_deadline": 0.8,
        "entry_over_deadline": {"median": 0.9},
    }
    summary = {"interrupted": False, "runs_planned": 12, "runs_done": 12, "statistics": [row]}
    summary["min_deadline"] = []
    out = tmp_path / "sweep"
    write_results(
        out,
        force=False,
        writer=lambda tmp: write_json(tmp / "summary.json", summary),
        manifest=ManifestStart("sweep", {}),
    )
    text = _show(out, capsys)
    assert "12 of 12 runs done" in text
    line = next(x for x in text.splitlines() if x.strip().startswith("ptirl "))
    assert line.split()[1:] == ["1", "0.5", "12", "1", "0.75", "0.8", "0.9"]
