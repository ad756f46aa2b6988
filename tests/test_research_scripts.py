"""The research scripts behind docs/results.md still import and parse their options.

They are not shipped, but docs/results.md tells readers to rerun them, and they reach into
the experiments layer (``runner``, ``protocol``, ``reproduce``). ``--help`` runs every import
and the argument parser, then exits before any work, so an API change that breaks a script
fails here instead of in a reader's hands.
"""

import runpy
import sys
from pathlib import Path

import pytest

RESEARCH = Path(__file__).resolve().parents[1] / "research"
SCRIPTS = sorted(RESEARCH.glob("*.py"))


def test_the_research_scripts_are_found():
    names = {p.name for p in SCRIPTS}
    assert {
        "deadline_search.py",
        "search_selection.py",
        "policy_search_seeds.py",
        "sliding_search.py",
    } <= names


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_research_script_imports_and_parses(script, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [str(script), "--help"])
    with pytest.raises(SystemExit) as stop:
        runpy.run_path(str(script), run_name="__main__")
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage:"), out[:200]
    # each script documents its command line in its docstring, as docs/results.md quotes it
    doc = script.read_text(encoding="utf-8").split('"""')[1]
    assert f"python research/{script.name}" in doc


def _report(seed, pt_norm, baseline_norms, passes, status="ok"):
    """A minimal report.json of ``ptirl reproduce`` for research/seed_tables.py."""
    runs = [
        {
            "protocol": p,
            "method": "pt-irl",
            "deadline": 2.2,
            "ic": "nominal",
            "status": status if p == "warm-start" else "ok",
            "reason": "state left Ω (‖x‖ = 4.02 > 4) at t = 0.158 s" if status != "ok" else None,
            "state_norm_at_deadline": None if status != "ok" and p == "warm-start" else pt_norm,
        }
        for p in ("warm-start", "deadline-search")
    ]
    for method, norm in zip(("fixed-time-irl", "adp-irl"), baseline_norms, strict=True):
        runs.append(
            {
                "protocol": "deadline-search",
                "method": method,
                "deadline": 2.2,
                "ic": "nominal",
                "status": "ok",
                "reason": None,
                "state_norm_at_deadline": norm,
            }
        )
    claims = {
        p: [{"id": i, "pass": i in passes[p]} for i in range(1, 9)]
        for p in ("warm-start", "deadline-search")
    }
    return {"settings": {"seed": seed}, "runs": runs, "claims_by_protocol": claims}


def test_seed_tables_reads_the_reports(tmp_path, monkeypatch, capsys):
    import json

    reports = {
        "b": _report(1, 0.03, (0.12, 0.2), {"warm-start": {1}, "deadline-search": {3, 4, 5}}),
        "a": _report(
            0,
            0.02,
            (0.15, 0.2),
            {"warm-start": {1, 4}, "deadline-search": {3, 4, 5, 7}},
            status="failed",
        ),
    }
    dirs = []
    for name, rep in reports.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "report.json").write_text(json.dumps(rep), encoding="utf-8")
        dirs.append(str(tmp_path / name))
    script = RESEARCH / "seed_tables.py"
    monkeypatch.setattr(sys, "argv", [str(script), *dirs])
    runpy.run_path(str(script), run_name="__main__")
    out = capsys.readouterr().out
    # sorted by seed, whatever the order of the folders
    assert out.index("| 0 | 1, 4 (of 8) | 3, 4, 5, 7 (of 8) |") < out.index(
        "| 1 | 1 (of 8) | 3, 4, 5 (of 8) |"
    )
    # a stopped run shows its stop; ratios ≥ 5 for both baselines are bold
    assert "| 0 | left Ω at 0.16 s | 0.02 | 0.15 / 0.2 | **7.50, 10.00** |" in out
    assert "| 1 | 0.03 | 0.03 | 0.12 / 0.2 | 4.00, 6.67 |" in out
    assert "deadline-search: claim 1 at 0, " in out
    assert "claim 7 at 1, claim 8 at 0 of 2 seeds; claims 3, 4, 5 and 7 together at 1" in out
