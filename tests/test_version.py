"""One version everywhere: ``ptirl --version``, the package metadata, CITATION.cff, CHANGELOG."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import ptirl
from ptirl.cli import main

ROOT = Path(__file__).parent.parent


def _pyproject_version() -> str:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"][
        "version"
    ]


def test_version_flag_prints_the_package_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"ptirl {ptirl.__version__}"
    assert ptirl.__version__ == _pyproject_version()


def test_version_flag_of_the_installed_command() -> None:
    command = Path(sys.executable).with_name("ptirl")  # the console script of the install
    if not command.exists():
        pytest.skip(f"no ptirl command next to {sys.executable}")
    out = subprocess.run([str(command), "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"ptirl {_pyproject_version()}"


def test_citation_and_changelog_name_the_version() -> None:
    version = _pyproject_version()
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(rf"^version: {re.escape(version)}$", cff, re.M)
    assert "preferred-citation:" in cff
    assert "Predefined-Time Resilient Integral Reinforcement Learning" in cff
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert re.search(rf"^## \[{re.escape(version)}\]", changelog, re.M)
