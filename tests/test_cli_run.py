"""``ptirl run``: results written, bad input rejected with one line and exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ptirl.cli import main

SMALL = """
name = "vl-small"
[plant]
model = "vamvoudakis-lewis"
[signals]
attack = "zero"
disturbance = "zero"
[game]
Qx = [1.0, 1.0]
R = [1.0]
T = [1.0]
S = [1.0]
gamma_a = 1e6
gamma_d = 1e6
u_bar = [1000.0]
lambda_x = 0.0
[design]
deadline = 1.0
stack_size = 20
[learner]
policy_iterations = 0
probe_amplitude = 3.0
initial_weights = [0.3, 0.0, 1.5]
[learner.warm_start]
kind = "none"
[learner.bank]
windows = 60
radius = 1.0
[simulation]
x0 = [0.5, -0.5]
horizon = 1.0
omega_radius = 10.0
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scenario.toml"
    p.write_text(text, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    tmp = tmp_path_factory.mktemp("run")
    out = tmp / "out"
    code = main(["run", str(_write(tmp, SMALL)), "--out", str(out)])
    return code, out


@pytest.mark.slow
def test_run_writes_summary_trajectory_and_figures(small_run: tuple[int, Path]) -> None:
    code, out = small_run
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"
    for key in (
        "state_norm_at_deadline",
        "max_abs_u",
        "entry_time",
        "final_state_norm",
        "sigma_min",
        "cond",
        "informativity_time",
    ):
        assert key in summary["metrics"]
    assert summary["design"]["T_p"] == 1.0
    assert summary["critic"]["basis_labels"] == ["x1^2", "x1*x2", "x2^2"]
    assert summary["critic"]["weights_initial"] == [0.3, 0.0, 1.5]
    data = np.load(out / "trajectory.npz")
    assert data["x"].shape == (1001, 2)
    assert data["x"].dtype == np.float64
    np.testing.assert_allclose(summary["critic"]["weights_final"], data["weights"][-1])
    # the learned weights moved towards the known value W* = [0.5, 0, 1]
    w = np.asarray(summary["critic"]["weights_final"])
    assert np.linalg.norm(w - [0.5, 0, 1]) < 0.5 * np.linalg.norm(
        np.array([0.3, 0, 1.5]) - [0.5, 0, 1]
    )
    for fig in ("states.png", "controls.png", "weights.png", "sigma_min.png"):
        assert (out / fig).stat().st_size > 1000


def test_existing_output_needs_force(
    small_run: tuple[int, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    _, out = small_run
    assert main(["run", "paper-tp2.2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--force" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize(
    ("patch", "fragment"),
    [
        (('model = "vamvoudakis-lewis"', 'model = "no_such_pkg.mod:Plant"'), "no_such_pkg"),
        (("x0 = [0.5, -0.5]", "x0 = [0.5, -0.5, 1.0]"), "simulation.x0"),
        (
            ("windows = 60\nradius = 1.0", "windows = 60\nradius = 1e-4"),
            "uninformative replay stack",
        ),
        (("initial_weights = [0.3, 0.0, 1.5]", "initial_weights = [0.3]"), "initial_weights"),
        (("R = [1.0]", "R = [1.0, 2.0]"), "game.R"),
    ],
)
def test_bad_scenarios_exit_2_with_one_line(
    patch: tuple[str, str], fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = SMALL.replace(*patch)
    assert text != SMALL
    code = main(["run", str(_write(tmp_path, text)), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert fragment in err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_run_that_fails_part_way_saves_what_it_computed(tmp_path: Path) -> None:
    # W = 0 is not admissible for this plant (it is open-loop unstable): the state leaves Ω.
    # Online data: no bank, so no check of the start refuses it before the run.
    text = (
        SMALL.replace("initial_weights = [0.3, 0.0, 1.5]", 'initial_weights = "zero"')
        .replace("[learner]", '[learner]\ndata = "online"')
        .replace("omega_radius = 10.0", "omega_radius = 0.8")
        .replace("probe_amplitude = 3.0", "probe_amplitude = 0.0")
        .replace("[learner]", "[learner]\nlearn_from = 0.9")
    )
    out = tmp_path / "o"
    code = main(["run", str(_write(tmp_path, text)), "--out", str(out), "--no-figures"])
    assert code == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed"
    assert "left Ω" in summary["reason"]
    data = np.load(out / "trajectory.npz")
    assert 1 < len(data["t"]) < 1001
    assert np.all(np.linalg.norm(data["x"], axis=1) <= 0.8)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "incomplete"
    assert "left Ω" in manifest["reason"]
    assert summary["complete"] is False


USER_PLANT = '''
import jax.numpy as jnp
from ptirl.plants import VamvoudakisLewis2010


class NanBeyond(VamvoudakisLewis2010):
    """The benchmark plant, but its drift is NaN once |x2| > 0.8 (a broken user model)."""

    def drift(self, x):
        return jnp.where(jnp.abs(x[1]) > 0.8, jnp.nan, super().drift(x))


class WrongShape(VamvoudakisLewis2010):
    def input_map(self, x):
        return jnp.zeros((3, 1))
'''


@pytest.fixture
def user_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "my_user_plants.py").write_text(USER_PLANT, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_user_plants"


@pytest.mark.slow
def test_user_plant_returning_nan_fails_with_reason(user_module: str, tmp_path: Path) -> None:
    text = (
        SMALL.replace('model = "vamvoudakis-lewis"', f'model = "{user_module}:NanBeyond"')
        .replace("x0 = [0.5, -0.5]", "x0 = [0.0, 0.75]")
        .replace("initial_weights = [0.3, 0.0, 1.5]", 'initial_weights = "zero"')
        .replace("windows = 60\nradius = 1.0", "windows = 60\nradius = 0.5")
        .replace("[learner]", '[learner]\ndata = "online"\nlearn_from = 0.99')
    )
    out = tmp_path / "o"
    code = main(["run", str(_write(tmp_path, text)), "--out", str(out), "--no-figures"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 2
    assert summary["status"] == "failed"
    assert "non-finite" in summary["reason"]
    data = np.load(out / "trajectory.npz")
    assert np.all(np.isfinite(data["x"]))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "incomplete"
    assert manifest["reason"] == summary["reason"]


@pytest.mark.slow
def test_user_plant_nan_inside_the_bank_is_named(
    user_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = SMALL.replace('model = "vamvoudakis-lewis"', f'model = "{user_module}:NanBeyond"')
    code = main(["run", str(_write(tmp_path, text)), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "non-finite values in" in err
    assert "data-bank windows" in err
    # What was computed is kept, marked incomplete.
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert manifest["status"] == "incomplete"
    assert "the data bank stopped" in manifest["reason"]


def test_user_plant_with_wrong_shapes_is_rejected(
    user_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = SMALL.replace('model = "vamvoudakis-lewis"', f'model = "{user_module}:WrongShape"')
    code = main(["run", str(_write(tmp_path, text)), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert "input_map" in err
    assert "(3, 1)" in err
