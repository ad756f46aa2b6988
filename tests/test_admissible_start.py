"""A start that does not stabilise is refused before policy iteration runs from it: the
schema default ``initial_weights = "zero"`` on an open-loop-unstable plant stops with one
line naming ``learner.initial_weights`` and the options (issue 23, item 13)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ptirl.cli import main
from test_cli_run import SMALL

UNSTABLE = (
    SMALL.replace('model = "vamvoudakis-lewis"', 'model = "linear"')
    .replace(
        "[signals]",
        "[plant.params]\nA = [[1.0, 0.0], [0.0, 0.5]]\nB = [[1.0], [1.0]]\n[signals]",
    )
    .replace("initial_weights = [0.3, 0.0, 1.5]", 'initial_weights = "zero"')
)


@pytest.mark.slow
def test_zero_weights_on_an_unstable_plant_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert 'model = "linear"' in UNSTABLE
    assert 'initial_weights = "zero"' in UNSTABLE
    path = tmp_path / "s.toml"
    path.write_text(UNSTABLE, encoding="utf-8")
    code = main(["run", str(path), "--out", str(tmp_path / "o"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2
    line = [x for x in err.strip().splitlines() if not x.startswith("[ptirl]")]
    assert len(line) == 1, err
    assert "learner.initial_weights = 'zero' is not a stabilising start" in line[0]
    assert '"damping"' in line[0]
    assert "warm start" in line[0]
