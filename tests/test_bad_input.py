"""Issue 23's bad inputs: each refused before any work, in one line naming the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ptirl.cli import main
from ptirl.experiments.metrics import exogenous_assumptions
from ptirl.experiments.scenario import BUILTIN, load_scenario, updated


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _file(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("text", ["", "# only a comment\n", "\n\n"])
def test_an_empty_scenario_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str
) -> None:
    path = _file(tmp_path, text)
    out_dir = str(tmp_path / "o")
    for argv in (
        ["scenario", "check", str(path)],
        ["run", str(path), "--out", out_dir],
        ["sweep", str(path), "--out", out_dir],
    ):
        code, _, err = _cli(capsys, *argv)
        assert code == 2, argv
        assert "sets no scenario key or table" in err
        assert len(err.splitlines()) == 1
        assert not (tmp_path / "o").exists()


def test_a_sweep_file_with_only_its_sweep_table_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _file(tmp_path, "[sweep]\nn_runs = 4\n")
    code, _, err = _cli(capsys, "sweep", str(path), "--out", str(tmp_path / "o"))
    assert code == 2
    assert "sets no scenario key or table" in err


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[simulation]\nx0 = [5.0, 0.0, 0.0, 0.0]\n", "simulation.x0"),
        ("[simulation]\nx0 = [1e308, 0.0]\n", "simulation.x0"),
        ("[simulation]\nx0 = [1e308, 1e308, 1e308, 1e308]\n", "simulation.x0"),
        ("[simulation]\nomega_radius = 1.0\n", "simulation.x0"),
        ("[game]\nQx = [1e308, 1e308, 1.0, 1.0]\n", "game.Qx"),
        ("[game]\nQx = [1e99, 1.0, 1.0, 1.0]\n", "game.Qx"),
    ],
)
def test_x0_outside_omega_and_a_huge_qx_are_refused_at_validation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, key: str
) -> None:
    path = _file(tmp_path, text)
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        load_scenario(path)
    code, _, err = _cli(capsys, "scenario", "check", str(path))
    assert code == 2
    assert key in err
    assert len(err.splitlines()) == 1


def test_x0_on_the_boundary_of_omega_and_the_paper_qx_are_accepted() -> None:
    sc = updated(BUILTIN["paper-tp2.2"], {"simulation": {"x0": [4.0, 0.0, 0.0, 0.0]}})
    assert sc.simulation.x0[0] == 4.0
    updated(BUILTIN["paper-tp2.2"], {"game": {"Qx": [1e98, 1.0, 1.0, 1.0]}})


class _UserAttack:
    """A user attack with a declared bound above the paper's 3.84 N·m."""

    bound = 5.0


@pytest.mark.parametrize("declared", [None, 4.5])
def test_a_user_attack_is_checked_only_against_the_declared_bound(
    declared: float | None,
) -> None:
    sc = updated(
        BUILTIN["paper-tp2.2"],
        {"signals": {"attack": "mymod:attack", "attack_bound": declared}},
    )
    observed = np.array([[4.0, 0.0], [0.0, 1.0]])  # above 3.84, below 4.5
    check = exogenous_assumptions(sc, _UserAttack(), None, None)["attack_bound"]
    run = exogenous_assumptions(sc, _UserAttack(), None, None)
    if declared is None:
        assert check["status"] == "undeclared"
        assert check["assumed"] is None
    else:
        assert check["assumed"] == declared

    class _Traj:
        a = observed
        d = np.zeros((2, 2))

    after = exogenous_assumptions(sc, _UserAttack(), None, _Traj())
    assert after["attack_bound"]["status"] != "violated"
    assert after["attack_bound"]["observed_max"] == pytest.approx(4.0)
    assert run["disturbance_bound"]["assumed"] == pytest.approx(0.977, abs=1e-3)


def test_the_paper_attack_keeps_the_paper_bound() -> None:
    sc = BUILTIN["paper-tp2.2"]

    class _Traj:
        a = np.array([[3.9, 0.0]])
        d = np.zeros((1, 2))

    checks = exogenous_assumptions(sc, object(), object(), _Traj())
    assert checks["attack_bound"]["status"] == "violated"
    assert checks["attack_bound"]["assumed"] == pytest.approx(3.84, abs=1e-2)


def test_n_basis_is_the_size_of_the_scenario_basis(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the paper's quadratic basis on 4 states has 10 monomials, the N the run uses
    assert BUILTIN["paper-tp2.2"].design.n_basis == 10
    code, out, _ = _cli(capsys, "scenario", "show", "paper-tp2.2")
    assert code == 0
    assert "\nn_basis = 10\n" in out
    # a 3-function basis (quadratic on 2 states) with a stack of 10 is accepted
    path = _file(
        tmp_path,
        '[plant]\nmodel = "linear"\nparams = {A = [[0.0, 1.0], [-1.0, -1.0]], B = [[0.0], [1.0]],'
        " E = [[0.0], [1.0]]}\n[game]\nQx = [1.0, 1.0]\nR = [1.0]\nT = [1.0]\nS = [1.0]\n"
        "u_bar = [5.0]\n[design]\nstack_size = 10\n[simulation]\nx0 = [0.5, 0.0]\n"
        '[signals]\nattack = "zero"\ndisturbance = "zero"\n',
    )
    sc = load_scenario(path)
    assert sc.design.n_basis == 3
    code, out, err = _cli(capsys, "scenario", "check", str(path))
    assert (code, err) == (0, "")
    assert updated(sc, {"basis": {"degrees": [2, 4]}}).design.n_basis == 3 + 5


def test_a_given_n_basis_must_be_the_basis_size(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _file(tmp_path, "[design]\nn_basis = 20\n")
    code, _, err = _cli(capsys, "scenario", "check", str(path))
    assert code == 2
    assert "design.n_basis = 20" in err
    assert "N = 10" in err
    assert (
        load_scenario(_file(tmp_path, "[design]\nn_basis = 10\n", "ok.toml")).design.n_basis == 10
    )


class _HeavyWork(Exception):
    """Raised where a command would start collecting data or simulating."""


@pytest.fixture
def no_heavy_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """``ptirl run`` / ``ptirl sweep`` stop where the heavy work would start."""
    import ptirl.experiments.runner as runner
    import ptirl.experiments.sweep as sweep

    def stop(*args: object, **kwargs: object) -> None:
        raise _HeavyWork

    monkeypatch.setattr(runner, "run_scenario", stop)
    monkeypatch.setattr(sweep, "run_sweep", stop)


def test_default_sweep_radii_are_scaled_to_omega(tmp_path: Path) -> None:
    from ptirl.experiments.sweep import PAPER_RADII, load_sweep

    assert load_sweep("paper-tp2.2").initial_states.radii == list(PAPER_RADII)
    path = _file(tmp_path, "[simulation]\nomega_radius = 2.0\nx0 = [1.0, 0.0, 0.0, 0.0]\n")
    radii = load_sweep(str(path)).initial_states.radii
    assert radii == pytest.approx([r / 2 for r in PAPER_RADII])
    larger = _file(tmp_path, "[simulation]\nomega_radius = 10.0\n", "large.toml")
    assert load_sweep(str(larger)).initial_states.radii == list(PAPER_RADII)


@pytest.mark.parametrize(
    ("flags", "needle"),
    [
        (["--n-runs", "0"], "n_runs = 0"),
        (["--n-runs", "-3"], "n_runs = -3"),
        (["--deadlines", "0.1"], "deadline 0.1 s (--deadlines): deadline = 0.1: must exceed"),
        (["--deadlines", "2.2", "0.2"], "--deadlines"),
        (["--radii", "5"], "--radii"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_bad_sweep_flags_are_refused_before_any_work(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_heavy_work: None,
    flags: list[str],
    needle: str,
) -> None:
    out = tmp_path / "o"
    code, _, err = _cli(capsys, "sweep", "paper-tp2.2", "--out", str(out), *flags)
    assert code == 2
    assert needle in err
    assert len(err.splitlines()) == 1
    assert "pydantic" not in err
    assert not out.exists()


def test_a_sweep_on_a_small_omega_runs_with_the_defaults(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_heavy_work: None
) -> None:
    path = _file(tmp_path, "[simulation]\nomega_radius = 2.0\nx0 = [1.0, 0.0, 0.0, 0.0]\n")
    for flags in ([], ["--quick"]):
        with pytest.raises(_HeavyWork):
            main(["sweep", str(path), "--out", str(tmp_path / "o"), *flags])


def test_the_probe_is_stated_in_input_units() -> None:
    from ptirl.experiments.build import probe, probe_pre_activation

    paper = BUILTIN["paper-tp2.2"]
    assert paper.learner.probe_amplitude == 4.0  # N·m
    assert probe_pre_activation(paper) == 0.5  # exactly the pre-activation of before
    strong = updated(paper, {"game": {"u_bar": [100.0, 100.0]}})
    sine = probe(strong, 2)
    assert sine is not None
    assert sine.amplitude == pytest.approx(0.04)  # the same ±4 N·m of input, not ±50
    assert probe(updated(paper, {"learner": {"probe_amplitude": 0.0}}), 2) is None


@pytest.mark.parametrize("scale", [0.75, 1.0, 1.5])
def test_the_sweep_keeps_the_probe_pre_activation_at_each_u_bar(scale: float) -> None:
    from ptirl.experiments.build import probe_pre_activation
    from ptirl.experiments.sweep import MethodSpec, apply_method

    sc = apply_method(BUILTIN["paper-tp2.2"], MethodSpec(), scale)
    assert sc.game.u_bar == [8.0 * scale, 8.0 * scale]
    assert probe_pre_activation(sc) == 0.5
