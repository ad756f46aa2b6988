"""``ptirl warmstart``: the App. B construction from the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from ptirl.cli import main

LINEAR = """
name = "linear-small"
[plant]
model = "linear"
params = {A = [[0.0, 1.0], [-1.0, -0.5]], B = [[0.0], [1.0]], E = [[0.0], [0.5]]}
[signals]
attack = "zero"
disturbance = "zero"
[game]
Qx = [1.0, 1.0]
R = [1.0]
T = [1.0]
S = [1.0]
u_bar = [50.0]
lambda_x = 0.0
[design]
deadline = 1.0
stack_size = 20
[learner]
policy_iterations = 0
[learner.warm_start]
kind = "none"
radius = 1.0
[learner.bank]
windows = 60
[simulation]
x0 = [0.5, -0.5]
horizon = 1.0
"""


@pytest.mark.slow
def test_linear_plant_certificate_holds_and_weights_are_the_lqr_value(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(LINEAR, encoding="utf-8")
    out = tmp_path / "ws"
    assert main(["warmstart", str(path), "--out", str(out), "--n-traj", "10"]) == 0
    rec = json.loads((out / "warmstart.json").read_text())
    assert rec["summary"]["certificate_holds"] is True
    assert main(["show", str(out)]) == 0  # manifest present and every hash verifies
    assert rec["basis_labels"] == ["x1^2", "x1*x2", "x2^2"]
    # With the identity lifting the critic weights are xᵀPx of the lifted loop's cost-to-go:
    # positive definite, and the applied gain is stabilising on the true (A, B).
    w = np.asarray(rec["initial_weights"])
    P = np.array([[w[0], w[1] / 2], [w[1] / 2, w[2]]])
    assert np.all(np.linalg.eigvalsh(P) > 0)
    P_lqr = sla.solve_continuous_are(
        np.array([[0.0, 1.0], [-1.0, -0.5]]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1)
    )
    assert np.linalg.norm(P - P_lqr) < 0.5 * np.linalg.norm(P_lqr)


@pytest.mark.slow
def test_failing_certificate_is_refused_unless_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ws"
    assert main(["warmstart", "paper-tp2.2", "--out", str(out), "--n-traj", "20"]) == 2
    err = capsys.readouterr().err
    assert "certificate does not hold" in err
    assert "--proceed-without-certificate" in err
    assert not out.exists()
    assert (
        main(
            [
                "warmstart",
                "paper-tp2.2",
                "--out",
                str(out),
                "--n-traj",
                "20",
                "--proceed-without-certificate",
            ]
        )
        == 0
    )
    rec = json.loads((out / "warmstart.json").read_text())
    assert rec["summary"]["certificate_holds"] is False
    assert rec["summary"]["data_time"] > 0
