"""The research scripts behind docs/results.md: studies with ``main()`` on the public API.

They are not shipped, but docs/results.md tells readers to rerun them. ``--help`` runs every
import and the argument parser, then exits before any work, so an API change that breaks a
script's imports fails here at once; a smoke test per script runs its ``main()`` at a tiny
size (fewest seeds, starts, iterations) and checks what it prints, so a change that breaks
a study's run (a moved scenario field, a pipeline function it replaces) fails here too,
instead of in a reader's hands.
"""

import math
import re
import runpy
import sys
from dataclasses import dataclass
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
    # every script is a study with a smoke test below
    assert names == set(SMOKE) | {"seed_tables.py"}


def _main(name):
    """The ``main`` of research/NAME, its file imported without running it."""
    return runpy.run_path(str(RESEARCH / name), run_name="not_main")["main"]


NORM = r"‖x\(2\.2\)‖ = ([0-9.e+-]+)"


@dataclass(frozen=True)
class Smoke:
    """A study's tiny run: its options, the numbers its output must show (a pattern with one
    group -> how many finite matches, ``None``: at least one) and lines it must contain."""

    options: list[str]
    numbers: dict[str, int | None]
    texts: tuple[str, ...] = ()


#: research/NAME -> its smoke run.
SMOKE = {
    "claim3_sliding.py": Smoke(
        ["--pi", "1", "--ws", "1", "--relative", "0.05", "--logfrac", "0.5", "--onpolicy", "0.2"],
        {r"slope = ([0-9.]+)": 1, r"\|x\(Tp\)\|=([0-9.e+-]+)": 1},
        ("status=ok", "labels ('s1^1', 's2^1')"),
    ),
    "deadline_delivered.py": Smoke(
        [
            "--deadlines",
            "2.2",
            "--n-runs",
            "2",
            "--set",
            "iterations=1",
            "--set",
            "starts=2",
            "--set",
            "nominal_draws=1",
            "--set",
            "rollouts=1",
            "--set",
            "excitation_trajectories=4",
            "--set",
            "rounds=1",
        ],
        {
            r"compliance ([0-9.]+)% of 2": 1,
            r"ceiling \(true f\) ([0-9.]+)%": 1,
            r"plant time of the protocol ([0-9.e+]+) s": 1,
        },
    ),
    "search_sensitivity.py": Smoke(
        ["--iterations", "3", "--starts", "2"],
        {r"best objective ([0-9.e+]+)": 3, r"best iterates ([0-9.e+-]+) apart": 2},
    ),
    "deadline_search.py": Smoke(
        ["--seeds", "0", "--starts", "1", "--iterations", "1", "--form", "log"],
        {NORM: 1, r"starts inside r_x at T_p: ([0-9]+)%": 1},
        ("seed 0 (pt-irl, beta 10, log, quad, 1 starts)",),
    ),
    "omega_best.py": Smoke(
        ["--starts", "2", "--maxiter", "1", "--horizon", "2.2", "--search"],
        {r"J over Ω = ([0-9.e+-]+)": 3, NORM: 3},
        ("search: 1 iterations",),
    ),
    "policy_class.py": Smoke(
        ["--maxiter", "1", "--check-horizon", "2.2", "--dt", "0.004"],
        {NORM: 2},
        ("L-BFGS-B: 1 iterations",),
    ),
    "policy_search_seeds.py": Smoke(
        ["--seeds", "0", "--starts", "1", "--iterations", "1"],
        {NORM: 1},
        ("in 1 iterations",),
    ),
    "search_selection.py": Smoke(
        ["--seeds", "0", "--quadratic", "--starts", "1", "--iterations", "1", "--validation", "2"],
        {r"share inside r_x at T_p ([0-9.]+)%": 1, NORM: 3},  # the seed's, the selections'
        ("seeds [0]: largest share -> seed 0",),
    ),
    "sliding_search.py": Smoke(
        ["--seeds", "0", "--starts", "1", "--iterations", "1"],
        {r"slope c = ([0-9.]+)": 1, NORM: 1},
        ("status ok", "in 1 iterations"),
    ),
    "warm_start_guard.py": Smoke(
        ["--seeds", "0", "--starts", "2", "--horizon", "1"],
        {NORM: 1, r"worst ‖x\(H\)‖/‖x0‖ ([0-9.e+-]+)": None},
        ("  warm start: round ",),
    ),
    "warm_start_rounds.py": Smoke(
        ["--seeds", "0", "--rounds", "1"],
        {r"([0-9.]+)/[0-9.]+(?:, |$)": 5},  # max‖x‖/‖x(2.2)‖ from the 5 multi-IC starts
        ("round 1: W = [",),
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SMOKE))
def test_research_study_runs_at_a_tiny_size(name, capsys):
    smoke = SMOKE[name]
    assert _main(name)(smoke.options) == 0
    out = capsys.readouterr().out
    for pattern, count in smoke.numbers.items():
        values = [float(v) for v in re.findall(pattern, out, flags=re.MULTILINE)]
        assert values, f"{pattern!r} not in:\n{out}"
        assert all(math.isfinite(v) for v in values), (pattern, values)
        if count is not None:
            assert len(values) == count, (pattern, values, out)
    for text in smoke.texts:
        assert text in out, (text, out)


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


def _report(seed, pt_norm, baseline_norms, passes, status="ok", entry=2.1):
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
            "entry_time": None if status != "ok" and p == "warm-start" else entry,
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
                "entry_time": 5.0,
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
        "b": _report(
            1, 0.03, (0.12, 0.2), {"warm-start": {1}, "deadline-search": {3, 4, 5, 7}}, entry=2.5
        ),
        "a": _report(
            0,
            0.02,
            (0.15, 0.2),
            {"warm-start": {1, 4}, "deadline-search": {3, 4, 5, 7}},
            status="failed",
            entry=2.13,
        ),
    }
    dirs = []
    for name, rep in reports.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "report.json").write_text(json.dumps(rep), encoding="utf-8")
        dirs.append(str(tmp_path / name))
    assert _main("seed_tables.py")(dirs) == 0
    out = capsys.readouterr().out
    # sorted by seed, whatever the order of the folders
    assert out.index("| 0 | 1, 4 (of 8) | 3, 4, 5, 7 (of 8) |") < out.index(
        "| 1 | 1 (of 8) | 3, 4, 5, 7 (of 8) |"
    )
    # a stopped run shows its stop; ratios ≥ 5 for both baselines are bold; the entry time
    # says whether the pointwise promise held (at seed 1 it enters after T_p)
    assert "| 0 | left Ω at 0.16 s | 0.02 | 0.15 / 0.2 | **7.50, 10.00** | 2.130 s |" in out
    assert "| 1 | 0.03 | 0.03 | 0.12 / 0.2 | 4.00, 6.67 | 2.500 s |" in out
    assert "deadline-search: claim 1 at 0, " in out
    assert "claim 7 at 2, claim 8 at 0 of 2 seeds; claims 3, 4, 5 and 7 together at 2" in out
    assert "deadline-search: claims 3 and 7 and the pointwise promise together at 1 of 2" in out
    # another protocol's columns (no baselines ran under it here), and one not in the reports
    assert _main("seed_tables.py")(["--protocol", "warm-start", *dirs]) == 0
    out = capsys.readouterr().out
    assert "| 1 | 0.03 | 0.03 | — / — | — | 2.500 s |" in out
    assert "warm-start: claims 3 and 7 and the pointwise promise together at 0 of 2" in out
    with pytest.raises(SystemExit, match="'model-based' is not in the reports"):
        _main("seed_tables.py")(["--protocol", "model-based", *dirs])
    assert capsys.readouterr().out == ""  # refused before any table
    # a report from before entry times were recorded: no entry, so not the promise (seed 0
    # met it above)
    old = reports["a"]
    for row in old["runs"]:
        row.pop("entry_time")
    (tmp_path / "a" / "report.json").write_text(json.dumps(old), encoding="utf-8")
    assert _main("seed_tables.py")(dirs) == 0
    out = capsys.readouterr().out
    assert "| 0 | left Ω at 0.16 s | 0.02 | 0.15 / 0.2 | **7.50, 10.00** | — |" in out
    assert "deadline-search: claims 3 and 7 and the pointwise promise together at 0 of 2" in out
