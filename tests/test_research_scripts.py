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
