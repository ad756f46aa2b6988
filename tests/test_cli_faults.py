"""Injected faults: each ends with one clear message and a results directory that says
what it holds (never an incomplete one presented as complete)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import ptirl.experiments.runner as runner
from ptirl.cli import main
from ptirl.experiments import run, stages
from ptirl.results import verify_results
from test_cli_run import SMALL

# A user module: a plant whose host-side model raises past a state, and an attack far above
# the bound the design assumes.
USER_MODULE = '''
import numpy as np
import jax
import jax.numpy as jnp
from ptirl.plants import VamvoudakisLewis2010
from ptirl.signals import DecayingMultiSine


def _guard(x):
    x = np.asarray(x)
    if np.any(np.abs(x[..., 1]) > 0.8):
        raise RuntimeError("sensor model diverged")
    return np.zeros(x.shape, dtype=np.float64)


class RaisesBeyond(VamvoudakisLewis2010):
    """The benchmark plant, but its (host, NumPy) model raises once |x2| > 0.8."""

    def drift(self, x):
        spec = jax.ShapeDtypeStruct(x.shape, jnp.float64)
        extra = jax.pure_callback(_guard, spec, x, vmap_method="sequential")
        return super().drift(x) + extra


BIG_ATTACK = DecayingMultiSine(amplitudes=[[2.0]], freqs=[[3.0]], phases=[[0.0]])
'''

ONLINE = SMALL.replace("[learner]", '[learner]\ndata = "online"')


@pytest.fixture
def user_module(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "fault_user_module.py").write_text(USER_MODULE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "fault_user_module"


def _run(tmp_path: Path, text: str, *extra: str) -> tuple[int, Path]:
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    return main(["run", str(scenario), "--out", str(out), "--no-figures", *extra]), out


def _last_line(err: str) -> str:
    assert "Traceback" not in err
    messages = [line for line in err.strip().splitlines() if not line.startswith("[ptirl]")]
    assert len(messages) == 1, err
    return messages[0]


def _incomplete(out: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    manifest = json.loads((out / "manifest.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert manifest["status"] == "incomplete"
    assert manifest["reason"] == summary["reason"]
    assert summary["complete"] is False
    assert verify_results(out).ok
    assert (out / "scenario.json").is_file()
    assert summary["design"]["T_p"] == 1.0
    return manifest, summary


@pytest.mark.slow
def test_plant_that_raises_during_the_run(
    user_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (
        ONLINE.replace('model = "vamvoudakis-lewis"', f'model = "{user_module}:RaisesBeyond"')
        .replace("x0 = [0.5, -0.5]", "x0 = [0.0, 0.75]")
        .replace("initial_weights = [0.3, 0.0, 1.5]", 'initial_weights = "zero"')
    )
    code, out = _run(tmp_path, text)
    line = _last_line(capsys.readouterr().err)
    assert code == 2
    assert line.startswith("ptirl run: error: run incomplete: the simulation stopped")
    assert "RuntimeError: sensor model diverged" in line
    assert str(out) in line
    _, summary = _incomplete(out)
    assert summary["status"] == "failed"
    assert summary["metrics"]["stopped_during"] == "the simulation"
    assert "sensor model diverged" in "".join(summary["error"]["traceback"])
    # The compiled loop returned nothing: no trajectory file, and the summary says so.
    assert summary["outputs"]["trajectory"] == []
    assert "no trajectory" in summary["outputs"]["note"]
    assert not (out / "trajectory.npz").exists()
    assert main(["show", str(out)]) == 0
    assert "incomplete" in capsys.readouterr().out


@pytest.mark.slow
def test_plant_that_raises_during_the_data_bank(
    user_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = SMALL.replace('model = "vamvoudakis-lewis"', f'model = "{user_module}:RaisesBeyond"')
    code, out = _run(tmp_path, text)
    line = _last_line(capsys.readouterr().err)
    assert code == 2
    assert "the data bank stopped" in line
    assert "sensor model diverged" in line
    _, summary = _incomplete(out)
    assert summary["metrics"]["stopped_during"] == "the data bank"
    assert summary["critic"]["weights_initial"] == [0.3, 0.0, 1.5]


@pytest.mark.slow
def test_attack_far_above_the_assumed_bound_is_flagged(
    user_module: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = SMALL.replace(
        'attack = "zero"', f'attack = "{user_module}:BIG_ATTACK"\nattack_bound = 0.02'
    )
    code, out = _run(tmp_path, text)
    err = capsys.readouterr().err
    assert code == 0  # the run proceeds
    assert "warning: assumption violated" in err
    assert "signals.attack_bound" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"
    assert summary["violated_assumptions"] == ["attack_bound"]
    check = summary["assumptions"]["attack_bound"]
    assert check["status"] == "violated"
    assert check["assumed"] == 0.02
    assert check["declared"] == pytest.approx(2.0)
    assert 1.5 < check["observed_max"] <= 2.0 + 1e-12
    assert summary["assumptions"]["disturbance_bound"]["status"] == "holds"
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


def test_ctrl_c_during_the_simulation_saves_what_exists(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "simulate", interrupted)
    code, out = _run(tmp_path, ONLINE)
    line = _last_line(capsys.readouterr().err)
    assert code == 130
    assert line == f"ptirl run: interrupted (Ctrl-C): partial results in {out} (marked incomplete)"
    manifest, summary = _incomplete(out)
    assert summary["status"] == "interrupted"
    assert "interrupted (Ctrl-C) during the simulation" in manifest["reason"]
    assert "no partial arrays" in manifest["reason"]
    assert summary["trajectory"]["samples"] == 0
    assert summary["critic"]["basis_labels"] == ["x1^2", "x1*x2", "x2^2"]


@pytest.mark.slow
def test_ctrl_c_during_the_data_bank_saves_what_exists(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(stages, "build_stack", interrupted)
    code, out = _run(tmp_path, SMALL)
    capsys.readouterr()
    assert code == 130
    manifest, summary = _incomplete(out)
    assert "during the data bank" in manifest["reason"]
    assert summary["metrics"]["stopped_during"] == "the data bank"


def test_ctrl_c_raises_a_keyboard_interrupt_for_library_callers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tomllib

    from ptirl.experiments.scenario import validate_scenario

    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "simulate", interrupted)
    with pytest.raises(KeyboardInterrupt) as info:
        runner.run_scenario(validate_scenario(tomllib.loads(ONLINE)))
    assert isinstance(info.value, runner.RunInterrupted)
    assert info.value.partial.status == "interrupted"


@pytest.mark.slow
def test_online_stack_that_never_becomes_informative(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = ONLINE.replace("probe_amplitude = 3.0", "probe_amplitude = 0.0")
    code, out = _run(tmp_path, text)
    line = _last_line(capsys.readouterr().err)
    assert code == 2
    assert "uninformative replay stack" in line
    _, summary = _incomplete(out)
    assert summary["status"] == "failed"
    assert (out / "trajectory.npz").is_file()  # the whole run is there, only not learned from
