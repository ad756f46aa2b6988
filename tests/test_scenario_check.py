"""``ptirl scenario show|check``: every problem before any work, in one line; and fuzzing of
the loader and the command line (accepted, or exit code 2 with one line; never a traceback)."""

from __future__ import annotations

import copy
import string
import tempfile
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

import ptirl.experiments.runner as runner
from ptirl.cli import main
from ptirl.design import DesignParameters
from ptirl.experiments.scenario import BUILTIN, Scenario, load_scenario
from test_cli_run import SMALL


def _check(capsys: pytest.CaptureFixture[str], path: Path | str) -> tuple[int, str, str]:
    code = main(["scenario", "check", str(path)])
    out, err = capsys.readouterr()
    return code, out, err


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- show / check


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_show_prints_a_complete_toml_that_loads_back(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["scenario", "show", name]) == 0
    text = capsys.readouterr().out
    for section in ("[plant]", "[signals]", "[game]", "[design]", "[basis]", "[learner]"):
        assert section in text
    assert "# state weight Q_x" in text  # descriptions with units and ranges
    assert load_scenario(_write(tmp_path, text)) == BUILTIN[name]
    code, out, _ = _check(capsys, tmp_path / "s.toml")
    assert (code, out) == (0, f"ok: {name}\n")


def test_show_and_list(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["scenario", "list"]) == 0
    assert "paper-tp10" in capsys.readouterr().out
    path = _write(tmp_path, SMALL)
    assert main(["scenario", "show", str(path), "--no-comments"]) == 0
    text = capsys.readouterr().out
    assert "#" not in text.replace("# ", "#").split("[plant]")[1].split("\n")[1]
    assert tomllib.loads(text)["plant"]["model"] == "vamvoudakis-lewis"
    assert main(["scenario", "show", "no-such"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "paper-tp2.2" in err


def test_check_reports_every_dimension_problem_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (
        SMALL.replace("x0 = [0.5, -0.5]", "x0 = [0.5, -0.5, 1.0]")
        .replace("R = [1.0]", "R = [1.0, 2.0]")
        .replace("Qx = [1.0, 1.0]", "Qx = [1.0, 1.0, 1.0]")
        .replace("T = [1.0]", "T = [[1.0, 0.0], [0.0, 1.0]]")
        .replace("initial_weights = [0.3, 0.0, 1.5]", "initial_weights = [0.3]")
    )
    code, out, err = _check(capsys, _write(tmp_path, text))
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1
    assert "Traceback" not in err
    for key in (
        "simulation.x0",
        "game.R",
        "game.Qx",
        "game.T",
        "learner.initial_weights",
        "n_state = 2",
    ):
        assert key in err, key


@pytest.mark.parametrize(
    ("patch", "fragments"),
    [
        (("T = [1.0]", "T = [-1.0]"), ["game.T", "> 0"]),
        (("S = [1.0]", "S = [0.0]"), ["game.S", "> 0"]),
        (("R = [1.0]", "R = [-0.5]"), ["game.R.0", "greater than 0"]),
        (
            ("Qx = [1.0, 1.0]", "Qx = [[1.0, 2.0], [2.0, 1.0]]"),
            ["game.Qx", "not positive definite", "-1"],
        ),
        (("Qx = [1.0, 1.0]", "Qx = [[1.0, 0.5], [0.4, 1.0]]"), ["game.Qx", "not symmetric"]),
        (("Qx = [1.0, 1.0]", "Qx = [[1.0, 0.5]]"), ["game.Qx", "not square"]),
        (("Qx = [1.0, 1.0]", "Qx = [1.0, [1.0]]"), ["game.Qx", "mixes numbers and lists"]),
        (("horizon = 1.0", 'horizon = "1.0"'), ["simulation.horizon", "valid number"]),
        (("stack_size = 20", "stack_size = true"), ["design.stack_size"]),
        (("deadline = 1.0", "deadline = 0.3"), ["design", "deadline"]),
        (("deadline = 1.0", "deadline = 1.0\ngamma2 = 0.5"), ["design.gamma2", "(1, inf)"]),
        (("horizon = 1.0", "horizon = 1e9"), ["simulation.horizon / simulation.dt", "at most"]),
        (("[basis]", "[basis]"), []),
    ],
)
def test_check_rejects_bad_weights_types_and_ranges(
    patch: tuple[str, str],
    fragments: list[str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    text = SMALL.replace(*patch) if patch[0] in SMALL else SMALL
    code, out, err = _check(capsys, _write(tmp_path, text))
    if not fragments:
        assert (code, out) == (0, "ok: vl-small\n")
        return
    assert code == 2, out
    assert err.count("\n") == 1
    assert err.startswith("ptirl scenario: error: invalid scenario")
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def test_check_accepts_spd_matrices(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = SMALL.replace("Qx = [1.0, 1.0]", "Qx = [[2.0, 0.5], [0.5, 1.0]]").replace(
        "T = [1.0]", "T = [[3.0]]"
    )
    assert _check(capsys, _write(tmp_path, text))[:2] == (0, "ok: vl-small\n")


def test_unknown_keys_list_the_allowed_ones(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"game\.Q_x") as info:
        load_scenario(_write(tmp_path, "[game]\nQ_x = [1.0]\n"))
    assert "allowed keys here: Qx, R, T, S" in str(info.value)


def test_attack_bounds_are_in_the_schema(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path, "[signals]\nattack_bound = 5.0\n"))
    assert sc.signals.attack_bound == 5.0
    assert Scenario().signals.attack_bound is None  # the paper signal's own bound
    with pytest.raises(ValueError, match=r"signals\.disturbance_bound"):
        load_scenario(_write(tmp_path, "[signals]\ndisturbance_bound = -1.0\n"))


# --------------------------------------------------------------------------- fuzzing

_SECTIONS: dict[str, type[BaseModel]] = {
    name: info.annotation
    for name, info in Scenario.model_fields.items()
    if isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel)
}
_TOP = [name for name in Scenario.model_fields if name not in _SECTIONS]

# No ':' in free text: a 'module:attr' string would import whatever module it names.
_words = st.text(alphabet=string.ascii_letters + string.digits + "_-. ", max_size=10)
_names = st.sampled_from(
    [
        "paper",
        "zero",
        "manipulator",
        "linear",
        "vamvoudakis-lewis",
        "polynomial",
        "rbf",
        "bank",
        "online",
        "design",
        "fixed_time",
        "gradient",
        "predefined_time",
        "none",
        "quadratic-pi",
        "stack",
        "no_such_pkg.mod:Plant",
        "ptirl.signals:PaperAttack",
        "ptirl.plants:LinearPlant",
    ]
)
# Positive numbers of every magnitude: valid for the schema, extreme for the formulas.
_magnitudes = st.builds(
    lambda m, e: m * 10.0**e, st.floats(1.0, 9.99), st.integers(min_value=-300, max_value=300)
)
_numbers = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    _magnitudes,
    st.sampled_from([0, 1, -1, 2, 20, 1e-3, 0.05, 1e308, -1e308, 5e-324, 1e9]),
)
_scalars = st.one_of(_numbers, st.booleans(), _words, _names, st.dates())
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_words, inner, max_size=3),
    max_leaves=10,
)


def _table(model: type[BaseModel]) -> st.SearchStrategy[dict[str, Any]]:
    return st.dictionaries(st.sampled_from(list(model.model_fields)) | _words, _values, max_size=5)


_documents = st.fixed_dictionaries(
    {},
    optional={
        **{name: _table(model) | _values for name, model in _SECTIONS.items()},
        **{name: _values for name in _TOP},
        "unknown": _values,
    },
)

_SMALL = tomllib.loads(SMALL)
_paths = st.sampled_from(
    [(name, key) for name, model in _SECTIONS.items() for key in model.model_fields]
    + [(name,) for name in _TOP]
)
_mutations = st.lists(st.tuples(_paths, st.none() | _values), min_size=1, max_size=4)


def _mutated(mutations: list[tuple[tuple[str, ...], Any]]) -> dict[str, Any]:
    doc = copy.deepcopy(_SMALL)
    for path, value in mutations:
        table = doc
        for part in path[:-1]:
            table = table.setdefault(part, {})
        if value is None:
            table.pop(path[-1], None)
        else:
            table[path[-1]] = value
    return doc


@contextmanager
def _file(text: str) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_text(text, encoding="utf-8")
        yield path


def _accepted_or_one_line(code: int, out: str, err: str) -> None:
    assert "Traceback" not in err
    if code == 0:
        assert out.startswith("ok: ")
    else:
        assert code == 2, (code, err)
        assert err.count("\n") == 1, err
        assert err.startswith("ptirl scenario: error: ")


_FUZZ = settings(
    max_examples=40,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.mark.slow
@_FUZZ
@given(doc=_documents)
def test_fuzz_random_documents(doc: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    with _file(tomli_w.dumps(doc)) as path:
        _accepted_or_one_line(*_check(capsys, path))


@pytest.mark.slow
@_FUZZ
@given(mutations=_mutations)
def test_fuzz_mutations_of_a_valid_scenario(
    mutations: list[tuple[tuple[str, ...], Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    with _file(tomli_w.dumps(_mutated(mutations))) as path:
        _accepted_or_one_line(*_check(capsys, path))


_design_keys = st.sampled_from(list(DesignParameters.model_fields))


@pytest.mark.slow
@_FUZZ
@given(values=st.dictionaries(_design_keys, _magnitudes | st.floats(0.0, 1.0), max_size=4))
def test_fuzz_extreme_design_parameters(
    values: dict[str, float], capsys: pytest.CaptureFixture[str]
) -> None:
    doc = copy.deepcopy(_SMALL)
    doc["design"].update(values)
    with _file(tomli_w.dumps(doc)) as path:
        _accepted_or_one_line(*_check(capsys, path))
    argv = ["design"]
    for key, value in values.items():
        argv += ["--" + key.replace("_", "-"), repr(value)]
    code = main(argv)
    _, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code == 0 or (code == 2 and err.count("\n") == 1), (argv, err)


@pytest.mark.slow
@settings(max_examples=30, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=80))
def test_fuzz_arbitrary_text(text: str, capsys: pytest.CaptureFixture[str]) -> None:
    with _file(text) as path:
        _accepted_or_one_line(*_check(capsys, path))


_TOKENS = st.sampled_from(
    [
        "design",
        "run",
        "scenario",
        "show",
        "check",
        "list",
        "--deadline",
        "--gamma1",
        "--stack-size",
        "--json",
        "--config",
        "--out",
        "--force",
        "--format",
        "--figures",
        "--figures-dir",
        "--no-figures",
        "--no-comments",
        "npz",
        "mat",
        "csv",
        "xlsx",
        "paper-tp2.2",
        "paper-tp10",
        "0.5",
        "-1",
        "nan",
        "1e400",
        "2.2",
        "out",
        ".",
        "missing.toml",
        "-",
        "--",
        "--help",
        "--version",
    ]
)


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(argv=st.lists(_TOKENS | _words, max_size=6))
def test_fuzz_command_lines(
    argv: list[str], capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_simulation(*args: Any, **kwargs: Any) -> None:
        raise ValueError("fuzz: not running the simulation")

    monkeypatch.setattr(runner, "run_scenario", no_simulation)
    with tempfile.TemporaryDirectory() as tmp:
        monkeypatch.chdir(tmp)
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: --help/--version (0) or bad usage (2)
            code = exc.code if isinstance(exc.code, int) else 2
        _, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        messages = [line for line in err.splitlines() if not line.startswith("[ptirl]")]
        assert len(messages) == 1, (argv, err)
        assert messages[0].startswith("ptirl"), (argv, err)
