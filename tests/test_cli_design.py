"""``ptirl design``: the table, the JSON contract, configs, and one-line errors with exit code 2."""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from ptirl.cli import build_parser, main
from ptirl.design import DesignParameters, design, format_validation_error, load_design_parameters

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "design.toml"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# --------------------------------------------------------------------------- success


def test_table_for_the_paper_deadline(capsys):
    rc, out, err = run(capsys, "design", "--deadline", "2.2")
    assert rc == 0
    assert err == ""
    rows = {line.split()[0]: line for line in out.splitlines() if line.strip()}
    assert "0.555" in rows["T_W"]
    assert "eq:deadline_allocation" in rows["T_W"]
    assert "1.295" in rows["T_X"]
    assert "41.37109" in rows["lambda_x"]
    assert "eq:lambda_x" in rows["lambda_x"]
    assert "10648.97" in rows["alpha_c"]
    assert "10648.97" in rows["alpha[critic]"]
    assert "eq:alpha_practical" in rows["alpha[critic]"]
    assert "3032.782" in rows["alpha[closed_loop_low]"]
    assert "8652.947" in rows["alpha[closed_loop_high]"]
    bindings = [line for line in out.splitlines() if line.lstrip().startswith("binding")]
    assert any("critic" in line and "eq:alpha_practical" in line for line in bindings)
    assert any("low" in line and "Lambda_X/(c_x1 rho)" in line for line in bindings)
    # Aligned: every value column ends at the same place.
    body = [line for line in out.splitlines()[2:] if line.strip()]
    header = body[0]
    end = header.index("value") + len("value")
    for line in body[1:]:
        assert line[end - 1] != " ", line


def test_table_for_the_long_deadline(capsys):
    rc, out, _ = run(capsys, "design", "--deadline", "10")
    assert rc == 0
    for needle in ("2876.915", "closed_loop_high", "7.931245"):
        assert needle in out


@pytest.mark.parametrize(
    ("deadline", "expected"),
    [
        (
            "2.2",
            {"T_W": 0.555, "T_X": 1.295, "lambda_x": 41.37109, "alpha_c": 1.064897e4},
        ),
        (
            "10",
            {"T_W": 2.895, "T_X": 6.755, "lambda_x": 7.931245, "alpha_c": 2.876914e3},
        ),
    ],
)
def test_json_reproduces_the_paper(capsys, deadline, expected):
    rc, out, err = run(capsys, "design", "--deadline", deadline, "--json")
    assert rc == 0
    assert err == ""
    d = json.loads(out)  # exactly one JSON object
    assert isinstance(d, dict)
    for key, value in expected.items():
        assert d[key] == pytest.approx(value, rel=1e-6), key
    assert d["alpha_binding"] == ("critic" if deadline == "2.2" else "closed_loop_high")
    assert d == design(DesignParameters(deadline=float(deadline))).to_dict()
    for key in ("T_p", "T_E", "T", "Lambda_X", "rho_gamma1_T", "c_x1", "c_x2", "sigma_min", "k"):
        assert key in d
    assert set(d["alpha_bounds"]) == {"critic", "closed_loop_low", "closed_loop_high"}


def test_every_parameter_has_a_flag(capsys):
    commands = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    design_parser = commands.choices["design"]
    flags = {opt for action in design_parser._actions for opt in action.option_strings}
    for name, field in DesignParameters.model_fields.items():
        flag = "--" + name.replace("_", "-")
        assert flag in flags
        action = next(a for a in design_parser._actions if flag in a.option_strings)
        assert field.description
        assert field.description in (action.help or "")
    assert {"--stack-size", "--sigma-min", "--config", "--json"} <= flags


NON_DEFAULT = {
    "deadline": "3.5",
    "informativity_time": "0.2",
    "window": "0.04",
    "chi": "0.45",
    "gamma1": "0.6",
    "gamma2": "2.5",
    "kappa1": "1.1",
    "kappa2": "0.2",
    "theta_w": "0.2",
    "theta_j": "0.3",
    "v_bar": "2.0",
    "l_vdot": "5.0",
    "r_omega": "1.5",
    "sigma_min": "0.1",
    "sigma_req": "0.05",
    "stack_size": "150",
    "n_basis": "12",
}


@pytest.mark.parametrize("name", sorted(NON_DEFAULT))
def test_each_flag_reaches_the_design(capsys, name):
    flag = "--" + name.replace("_", "-")
    rc, out, err = run(capsys, "design", flag, NON_DEFAULT[name], "--json")
    assert rc == 0, err
    d = json.loads(out)
    expected = DesignParameters.model_validate({name: NON_DEFAULT[name]})
    assert d["parameters"] == expected.model_dump()
    assert d["parameters"][name] != DesignParameters().model_dump()[name]


def test_example_config_lists_every_default(capsys):
    text = EXAMPLE.read_text()
    for name in DesignParameters.model_fields:
        assert f"\n{name} = " in text, name
    assert load_design_parameters(EXAMPLE) == DesignParameters()
    rc, out, _ = run(capsys, "design", "--config", str(EXAMPLE), "--json")
    assert rc == 0
    assert json.loads(out) == design().to_dict()


def test_config_precedence_and_layouts(tmp_path, capsys):
    top = tmp_path / "top.toml"
    top.write_text("deadline = 10.0\nchi = 0.5\n")
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(
        'name = "paper"\n[plant]\nmodel = "manipulator"\n[design]\ndeadline = 10.0\nchi = 0.5\n'
    )
    for path in (top, scenario):
        p = load_design_parameters(path)
        assert (p.deadline, p.chi) == (10.0, 0.5)
        assert p.gamma1 == DesignParameters().gamma1  # defaults fill the rest
        # defaults < file < overrides
        assert load_design_parameters(path, chi=0.25).chi == 0.25
        rc, out, _ = run(capsys, "design", "--config", str(path), "--chi", "0.25", "--json")
        assert rc == 0
        d = json.loads(out)
        assert d["parameters"]["deadline"] == 10.0
        assert d["parameters"]["chi"] == 0.25
    assert load_design_parameters(None, deadline=4.0) == DesignParameters(deadline=4.0)


@pytest.mark.slow
def test_installed_executable(tmp_path):
    exe = shutil.which("ptirl", path=str(Path(sys.executable).parent)) or shutil.which("ptirl")
    assert exe is not None, "the ptirl console script is not installed (pip install -e .)"
    ok = subprocess.run(
        [exe, "design", "--deadline", "10", "--json"], capture_output=True, text=True, timeout=60
    )
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["alpha_c"] == pytest.approx(2.876914e3, rel=1e-6)
    bad = subprocess.run(
        [exe, "design", "--gamma1", "1.5"], capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2
    assert bad.stdout == ""
    assert bad.stderr.count("\n") == 1
    assert "Traceback" not in bad.stderr
    assert "gamma1 = 1.5" in bad.stderr


# --------------------------------------------------------------------------- failures

BAD_FLAGS = [
    (["--gamma1", "1"], ["gamma1 = 1", "(0, 1)"]),
    (["--gamma1", "1.5"], ["gamma1 = 1.5", "(0, 1)"]),
    (["--gamma1", "0"], ["gamma1 = 0", "(0, 1)"]),
    (["--gamma2", "1"], ["gamma2 = 1", "(1, inf)"]),
    (["--gamma2", "0.5"], ["gamma2 = 0.5", "(1, inf)"]),
    (["--theta-w", "0"], ["theta_w = 0", "(0, 1)"]),
    (["--theta-w", "1"], ["theta_w = 1", "(0, 1)"]),
    (["--theta-j", "1.5"], ["theta_j = 1.5", "(0, 1)"]),
    (["--theta-j", "-0.1"], ["theta_j = -0.1", "(0, 1)"]),
    (["--chi", "0"], ["chi = 0", "(0, 1)"]),
    (["--chi", "1"], ["chi = 1", "(0, 1)"]),
    (["--deadline", "0.35"], ["deadline = 0.35", "informativity_time + window = 0.35"]),
    (["--deadline", "0.2"], ["deadline = 0.2", "(0.35, inf)"]),
    (["--deadline", "-1"], ["deadline = -1", "(0, inf)"]),
    (["--sigma-min", "0"], ["sigma_min = 0", "(0, inf)"]),
    (["--sigma-min", "-0.1"], ["sigma_min = -0.1", "(0, inf)"]),
    (["--sigma-req", "0"], ["sigma_req = 0", "(0, inf)"]),
    (["--stack-size", "10"], ["stack_size = 10", "n_basis = 20", "[20, inf)"]),
    (["--stack-size", "12.5"], ["stack_size = 12.5", "integer"]),
    (["--n-basis", "0"], ["n_basis = 0", "[1, inf)"]),
    (["--window", "-0.05"], ["window = -0.05", "(0, inf)"]),
    (["--window", "0"], ["window = 0", "(0, inf)"]),
    (["--informativity-time", "-0.1"], ["informativity_time = -0.1", "[0, inf)"]),
    (["--chi", "nan"], ["chi = nan", "finite", "(0, 1)"]),
    (["--deadline", "inf"], ["deadline = inf", "finite"]),
    (["--kappa1", "abc"], ["kappa1 = abc", "number"]),
    (["--l-vdot", "0"], ["l_vdot = 0", "(0, inf)"]),
    (["--r-omega", "-2"], ["r_omega = -2", "(0, inf)"]),
    (["--v-bar", "0"], ["v_bar = 0", "(0, inf)"]),
    (["--gamma1", "2", "--chi", "3"], ["gamma1 = 2", "chi = 3"]),  # every problem listed
]


def _assert_one_line_error(rc: int, out: str, err: str, needles: list[str]) -> None:
    assert rc == 2
    assert out == ""
    assert err.endswith("\n"), err
    assert err.count("\n") == 1, err
    assert err.startswith("ptirl design: error: ")
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


@pytest.mark.parametrize(("argv", "needles"), BAD_FLAGS)
def test_bad_flags(capsys, argv, needles):
    _assert_one_line_error(*run(capsys, "design", *argv), needles)


@pytest.mark.parametrize(
    "argv", [["--no-such-flag"], ["--deadline"], ["--stack-size", "1", "extra"]]
)
def test_bad_usage_is_one_line(capsys, argv):
    with pytest.raises(SystemExit) as info:
        main(["design", *argv])
    out, err = capsys.readouterr()
    assert info.value.code == 2
    assert out == ""
    assert err.count("\n") == 1, err
    assert re.match(r"ptirl( design)?: error: ", err), err
    assert "usage:" not in err


BAD_FILES = [
    ("unknown.toml", "[design]\ndeadline = 2.2\nfoo = 1\n", ["foo = 1", "unknown parameter"]),
    ("toplevel_unknown.toml", "deadline = 2.2\nbar = 3\n", ["bar = 3", "unknown parameter"]),
    ("malformed.toml", "[design\ndeadline = 2.2\n", ["malformed TOML", "malformed.toml"]),
    ("bool.toml", "[design]\nchi = true\n", ["chi = True", "number", "(0, 1)"]),
    ("range.toml", "[design]\ngamma2 = 0.9\n", ["gamma2 = 0.9", "(1, inf)"]),
    ("nested.toml", "design = 3\n", ["design = 3", "table"]),
    ("clash.toml", "chi = 0.4\n[design]\nchi = 0.3\n", ["chi = 0.4", "[design]"]),
    ("string.toml", '[design]\nstack_size = "lots"\n', ["stack_size = lots", "integer"]),
]


@pytest.mark.parametrize(("filename", "content", "needles"), BAD_FILES)
def test_bad_config_files(tmp_path, capsys, filename, content, needles):
    path = tmp_path / filename
    path.write_text(content)
    _assert_one_line_error(*run(capsys, "design", "--config", str(path)), needles)
    # From Python the same problems raise ValueError (pydantic's ValidationError for values).
    with pytest.raises(ValueError, match=r"\S") as info:
        load_design_parameters(path)
    exc = info.value
    message = format_validation_error(exc) if isinstance(exc, ValidationError) else str(exc)
    assert needles[0] in message


def test_missing_config_file(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    _assert_one_line_error(
        *run(capsys, "design", "--config", str(missing)), ["file not found", "nope.toml"]
    )
    with pytest.raises(ValueError, match="file not found"):
        load_design_parameters(missing)


BAD_MODELS = [
    ({"gamma1": 1.0}, "gamma1"),
    ({"gamma2": 1.0}, "gamma2"),
    ({"theta_w": 0.0}, "theta_w"),
    ({"theta_j": 1.0}, "theta_j"),
    ({"chi": 1.0}, "chi"),
    ({"deadline": 0.35}, "deadline"),
    ({"sigma_min": 0.0}, "sigma_min"),
    ({"stack_size": 19}, "stack_size"),
    ({"window": -1.0}, "window"),
    ({"informativity_time": -1e-9}, "informativity_time"),
    ({"chi": math.nan}, "chi"),
    ({"kappa2": math.inf}, "kappa2"),
    ({"stack_size": True}, "stack_size"),
    ({"unknown": 1.0}, "unknown"),
]


@pytest.mark.parametrize(("kwargs", "name"), BAD_MODELS)
def test_model_raises_value_error(kwargs, name):
    with pytest.raises(ValueError, match=name) as info:
        DesignParameters(**kwargs)
    assert isinstance(info.value, ValidationError)
    line = format_validation_error(info.value)
    assert "\n" not in line
    assert line.startswith(f"{name} = ")


def test_model_is_frozen_and_defaults_are_the_papers():
    p = DesignParameters()
    with pytest.raises(ValueError, match="frozen"):
        p.deadline = 3.0
    assert (p.deadline, p.informativity_time, p.window, p.chi) == (2.2, 0.30, 0.05, 0.30)
    assert (p.gamma1, p.gamma2, p.kappa1, p.kappa2) == (0.5, 2.0, 0.60, 0.04)
    assert (p.theta_w, p.theta_j, p.v_bar, p.l_vdot, p.r_omega) == (0.10, 0.10, 1.0, 10.0, 2.0)
    assert (p.sigma_min, p.sigma_req, p.stack_size, p.n_basis) == (0.066317, 3e-2, 200, 20)
