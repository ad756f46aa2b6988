"""A scripted fuzz of bad inputs (issue 23, "Done when"): scenario files, command-line
flags, signals and output directories. Each case must end with exit code 2 and exactly one
error line on stderr (no progress line before it), no traceback, before any data is
collected or simulated, with every file of the working directory as it was (nothing
written, nothing removed)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from ptirl.cli import main
from ptirl.experiments.build import build_scenario
from ptirl.experiments.scenario import MOVED_LEARNER_KEYS

# --------------------------------------------------------------------------- the table

#: Scenario files that must be refused: (label, TOML text).
BAD_SCENARIOS: list[tuple[str, str]] = [
    # empty files
    ("empty", ""),
    ("only-comments", "# nothing\n# at all\n"),
    ("blank-lines", "\n\n\n"),
    # malformed TOML
    ("unclosed-table", "[game\nQx = [1.0]\n"),
    ("unclosed-array", "[game]\nQx = [1.0, 2.0\n"),
    ("no-value", "[game]\nQx =\n"),
    ("duplicate-key", "[game]\ngamma_a = 3.5\ngamma_a = 3.5\n"),
    ("duplicate-table", "[game]\n[game]\n"),
    ("bare-word", "[game]\ngamma_a = three\n"),
    ("unterminated-string", '[plant]\nmodel = "manipulator\n'),
    ("garbage", "\x00\x01\x02"),
    ("not-utf8", "[game]\n# \udcff\n"),
    ("table-as-value", "game = 3\n"),
    ("array-of-tables", "[[game]]\nQx = [1.0]\n"),
    # unknown keys
    ("unknown-top", "colour = 'red'\n"),
    ("unknown-table", "[sweeps]\nn_runs = 3\n"),
    ("typo-game", "[game]\ngama_a = 3.5\n"),
    ("typo-design", "[design]\ndeadlin = 2.2\n"),
    ("typo-sim", "[simulation]\nhorizn = 12.0\n"),
    ("typo-basis", "[basis]\ndegree = [2]\n"),
    ("typo-bank", "[learner.bank]\nwindow = 600\n"),
    ("typo-warm", "[learner.warm_start]\nkind = 'quadratic-pi'\nround = 3\n"),
    ("typo-search", "[learner.search]\nkind = 'finite-difference'\niterations = 2\nstart = 3\n"),
    ("typo-signals", "[signals]\nattak = 'zero'\n"),
    ("bad-kind", "[learner.warm_start]\nkind = 'magic'\n"),
    ("search-no-iterations", "[learner.search]\nkind = 'finite-difference'\n"),
    # wrong types
    ("str-gamma", "[game]\ngamma_a = '3.5'\n"),
    ("bool-gamma", "[game]\ngamma_a = true\n"),
    ("list-gamma", "[game]\ngamma_a = [3.5]\n"),
    ("str-qx", "[game]\nQx = 'diag'\n"),
    ("mixed-qx", "[game]\nQx = [1.0, [1.0]]\n"),
    ("str-r", "[game]\nR = ['a', 'b']\n"),
    ("str-deadline", "[design]\ndeadline = 'soon'\n"),
    ("bool-deadline", "[design]\ndeadline = true\n"),
    ("float-stack", "[design]\nstack_size = 200.5\n"),
    ("str-x0", "[simulation]\nx0 = 'origin'\n"),
    ("str-x0-entry", "[simulation]\nx0 = [1.0, 'a', 0.0, 0.0]\n"),
    ("bool-seed", "seed = true\n"),
    ("float-seed", "seed = 1.5\n"),
    ("str-law", "[learner]\nlaw = 3\n"),
    ("table-learner", "learner = 'fast'\n"),
    ("str-windows", "[learner.bank]\nwindows = 'many'\n"),
    ("str-degrees", "[basis]\ndegrees = 'two'\n"),
    ("dict-params", "[plant]\nparams = 3\n"),
    ("int-model", "[plant]\nmodel = 3\n"),
    ("date-horizon", "[simulation]\nhorizon = 1979-05-27\n"),
    # out-of-range values
    ("neg-gamma", "[game]\ngamma_a = -1.0\n"),
    ("zero-gamma", "[game]\ngamma_d = 0.0\n"),
    ("nan-gamma", "[game]\ngamma_a = nan\n"),
    ("inf-gamma", "[game]\ngamma_a = inf\n"),
    ("neg-qx", "[game]\nQx = [-1.0, 1.0, 1.0, 1.0]\n"),
    ("zero-qx", "[game]\nQx = [0.0, 1.0, 1.0, 1.0]\n"),
    ("nonsym-qx", "[game]\nQx = [[1.0, 2.0], [0.0, 1.0]]\n"),
    ("indef-qx", "[game]\nQx = [[1.0, 2.0], [2.0, 1.0]]\n"),
    ("nonsquare-qx", "[game]\nQx = [[1.0, 0.0], [0.0]]\n"),
    ("huge-qx", "[game]\nQx = [1e308, 1e308, 1.0, 1.0]\n"),
    ("large-qx", "[game]\nQx = [1e99, 1.0, 1.0, 1.0]\n"),
    ("short-qx", "[game]\nQx = [1.0, 1.0, 1.0]\n"),
    ("short-r", "[game]\nR = [0.06]\n"),
    ("short-ubar", "[game]\nu_bar = [8.0]\n"),
    ("neg-ubar", "[game]\nu_bar = [-8.0, 8.0]\n"),
    ("neg-lambda", "[game]\nlambda_x = -1.0\n"),
    ("str-lambda", "[game]\nlambda_x = 'auto'\n"),
    ("neg-deadline", "[design]\ndeadline = -2.2\n"),
    ("tight-deadline", "[design]\ndeadline = 0.3\n"),
    ("chi-1", "[design]\nchi = 1.0\n"),
    ("gamma1-1", "[design]\ngamma1 = 1.0\n"),
    ("gamma2-1", "[design]\ngamma2 = 1.0\n"),
    ("zero-sigma", "[design]\nsigma_min = 0.0\n"),
    ("small-stack", "[design]\nstack_size = 5\n"),
    ("huge-stack", "[design]\nstack_size = 1000000\n[learner.bank]\nwindows = 100000\n"),
    ("wrong-n-basis", "[design]\nn_basis = 20\n"),
    ("zero-dt", "[simulation]\ndt = 0.0\n"),
    ("coarse-dt", "[simulation]\ndt = 0.1\n"),
    ("tiny-dt", "[simulation]\ndt = 1e-7\n"),
    ("short-horizon", "[simulation]\nhorizon = 1.0\n"),
    ("neg-horizon", "[simulation]\nhorizon = -1.0\n"),
    ("steps", "[simulation]\nhorizon = 100000.0\ndt = 1e-6\n"),
    ("window-dt", "[design]\nwindow = 0.0505\n"),
    ("x0-outside", "[simulation]\nx0 = [5.0, 0.0, 0.0, 0.0]\n"),
    ("x0-huge", "[simulation]\nx0 = [1e308, 0.0]\n"),
    ("x0-huge-4", "[simulation]\nx0 = [1e308, 1e308, 1e308, 1e308]\n"),
    ("omega-small", "[simulation]\nomega_radius = 1.0\n"),
    ("x0-short", "[simulation]\nx0 = [0.1, 0.0]\n"),
    ("x0-empty", "[simulation]\nx0 = []\n"),
    ("neg-rx", "[simulation]\nr_x = -0.04\n"),
    ("neg-seed", "seed = -1\n"),
    ("bank-small", "[learner.bank]\nwindows = 10\n"),
    ("bank-zero", "[learner.bank]\nwindows = 0\n"),
    ("degree-13", "[basis]\ndegrees = [13]\n"),
    ("degree-0", "[basis]\ndegrees = [0]\n"),
    ("no-degrees", "[basis]\ndegrees = []\n"),
    (
        "basis-too-big",
        "[basis]\nfamily = 'rbf'\nn_rbf = 6000\n[design]\nstack_size = 6000\n"
        "[learner.bank]\nwindows = 6000\n",
    ),
    ("rbf-zero", "[basis]\nfamily = 'rbf'\nn_rbf = 0\n"),
    ("dup-powers", "[basis]\nnorm_powers = [1.0, 1.0]\n"),
    ("neg-probe", "[learner]\nprobe_amplitude = -0.5\n"),
    ("gain-missing", "[learner]\nlaw = 'gradient'\n"),
    ("neg-gain", "[learner]\nlaw = 'gradient'\ngain = -1.0\n"),
    ("weights-short", "[learner]\ninitial_weights = [1.0, 2.0]\n"),
    ("weights-str", "[learner]\ninitial_weights = 'random'\n"),
    ("pi-101", "[learner]\npolicy_iterations = 101\n"),
    ("rounds-0", "[learner.warm_start]\nkind = 'quadratic-pi'\nrounds = 0\n"),
    (
        "search-online",
        "[learner]\ndata = 'online'\n[learner.search]\n"
        "kind = 'finite-difference'\niterations = 2\n",
    ),
    ("bad-plant", "[plant]\nmodel = 'nosuch.module:Plant'\n"),
    ("bad-plant-params", "[plant]\nparams = {mass = 1.0}\n"),
    ("linear-no-params", "[plant]\nmodel = 'linear'\n"),
    (
        "linear-bad-shapes",
        "[plant]\nmodel = 'linear'\nparams = {A = [[1.0]], B = [[1.0, 2.0]], E = [[1.0]]}\n",
    ),
    # signals
    ("attack-module", "[signals]\nattack = 'nosuch.module:attack'\n"),
    ("attack-function", "[signals]\nattack = 'math:nosuchfunction'\n"),
    ("attack-no-colon", "[signals]\nattack = 'random'\n"),
    ("attack-not-signal", "[signals]\nattack = 'os:getcwd'\n"),
    ("attack-int", "[signals]\nattack = 3\n"),
    ("attack-neg-bound", "[signals]\nattack_bound = -1.0\n"),
    ("attack-nan-bound", "[signals]\nattack_bound = nan\n"),
    ("attack-str-bound", "[signals]\nattack_bound = 'big'\n"),
    ("dist-module", "[signals]\ndisturbance = 'nosuch:d'\n"),
    ("dist-inf-bound", "[signals]\ndisturbance_bound = inf\n"),
    ("dist-list", "[signals]\ndisturbance = ['zero']\n"),
]
# the flat learner keys before the sub-tables: each names its new place
BAD_SCENARIOS += [(f"moved-{key}", f"[learner]\n{key} = 1\n") for key in sorted(MOVED_LEARNER_KEYS)]
BAD_SCENARIOS += [
    ("moved-warm-start-str", "[learner]\nwarm_start = 'koopman'\n"),
    ("moved-search-str", "[learner]\nsearch = 'finite-difference'\n"),
]

#: Flags that must be refused, per command (the scenario is the valid paper-tp2.2).
BAD_FLAGS: list[tuple[str, list[str]]] = [
    ("design", ["--deadline", "abc"]),
    ("design", ["--deadline", "-1"]),
    ("design", ["--deadline", "0"]),
    ("design", ["--deadline", "nan"]),
    ("design", ["--deadline", "inf"]),
    ("design", ["--deadline", "0.2"]),
    ("design", ["--chi", "1.5"]),
    ("design", ["--gamma1", "2"]),
    ("design", ["--gamma2", "0.5"]),
    ("design", ["--window", "-0.05"]),
    ("design", ["--kappa1", "0"]),
    ("design", ["--config", "missing.toml"]),
    ("design", ["--bogus"]),
    ("design", ["--deadline"]),
    ("run", ["--bogus"]),
    ("run", ["--format", "xls"]),
    ("run", ["--out"]),
    ("run", ["no-such-scenario"]),
    ("run", ["missing.toml"]),
    ("run", []),
    ("sweep", ["--n-runs", "0"]),
    ("sweep", ["--n-runs", "-1"]),
    ("sweep", ["--n-runs", "abc"]),
    ("sweep", ["--n-runs", "1.5"]),
    ("sweep", ["--deadlines", "0.1"]),
    ("sweep", ["--deadlines", "0"]),
    ("sweep", ["--deadlines", "-2.2"]),
    ("sweep", ["--deadlines", "nan"]),
    ("sweep", ["--deadlines", "inf"]),
    ("sweep", ["--deadlines", "abc"]),
    ("sweep", ["--deadlines", "100"]),
    ("sweep", ["--deadlines", "2.2", "0.3"]),
    ("sweep", ["--deadlines"]),
    ("sweep", ["--radii", "0"]),
    ("sweep", ["--radii", "-1"]),
    ("sweep", ["--radii", "5"]),
    ("sweep", ["--radii", "nan"]),
    ("sweep", ["--radii", "inf"]),
    ("sweep", ["--radii", "x"]),
    ("sweep", ["--radii", "1.0", "4.5"]),
    ("sweep", ["--chunk-size", "0"]),
    ("sweep", ["--chunk-size", "-4"]),
    ("sweep", ["--seed", "-1"]),
    ("sweep", ["--seed", "x"]),
    ("sweep", ["--workers", "0"]),
    ("sweep", ["--workers", "-2"]),
    ("sweep", ["--fraction", "2", "--min-deadline"]),
    ("sweep", ["--fraction", "-0.5", "--min-deadline"]),
    ("sweep", ["--fraction", "nan", "--min-deadline"]),
    ("sweep", ["--u-bar-scales", "0", "--min-deadline"]),
    ("sweep", ["--u-bar-scales", "-1", "--min-deadline"]),
    ("sweep", ["--protocol", "sometimes"]),
    ("sweep", ["--method", "magic"]),
    ("sweep", ["--method", "gradient"]),
    ("sweep", ["--method", "fixed_time:abc"]),
    ("sweep", ["--method", "gradient:-5"]),
    ("sweep", ["--method", "gradient:1", "--method", "gradient:1"]),
    ("sweep", ["--bogus"]),
    ("sweep", ["--trajectories", "--n-runs", "100000"]),
    ("scenario", ["show", "no-such-scenario"]),
    ("scenario", ["check", "missing.toml"]),
    ("scenario", ["frobnicate"]),
    ("scenario", []),
    ("show", ["missing-dir"]),
    ("warmstart", ["--bogus"]),
    ("warmstart", ["--radius", "-1"]),
    ("warmstart", ["--n-traj", "abc"]),
    ("bogus-command", []),
]

_SCENARIO_COMMANDS = ("scenario check", "run", "sweep")

# --------------------------------------------------------------------------- the cases


def _scenario_case(text: str, command: str) -> Callable[[Path], list[str]]:
    def setup(root: Path) -> list[str]:
        path = root / "bad.toml"
        path.write_bytes(text.encode("utf-8", errors="surrogateescape"))
        if command == "scenario check":
            return ["scenario", "check", str(path)]
        return [command, str(path), "--out", str(root / "out")]

    return setup


def _flag_case(command: str, flags: list[str]) -> Callable[[Path], list[str]]:
    def setup(root: Path) -> list[str]:
        if command in ("run", "sweep", "warmstart") and flags and flags[0].startswith("-"):
            return [command, "paper-tp2.2", "--out", str(root / "out"), *flags]
        return [command, *flags]

    return setup


def _out_case(command: str, kind: str, force: bool) -> Callable[[Path], list[str]]:
    """A user's file, or a user's directory holding a file, at ``--out``."""

    def setup(root: Path) -> list[str]:
        target = root / "mine"
        if kind == "file":
            target.write_text("my notes\n", encoding="utf-8")
        elif kind == "dir":
            target.mkdir()
            (target / "thesis.tex").write_text("\\documentclass{article}\n", encoding="utf-8")
        else:  # an empty directory that is not a ptirl results directory, with --force
            target.mkdir()
            (target / "data.csv").write_text("1,2\n", encoding="utf-8")
            (target / "sub").mkdir()
        argv = [command] if command == "design" else [command, "paper-tp2.2"]
        return [*argv, "--out", str(target), *(["--force"] if force else [])]

    return setup


CASES: list[tuple[str, Callable[[Path], list[str]]]] = []
CASES += [
    (f"scenario:{label}:{cmd.replace(' ', '-')}", _scenario_case(text, cmd))
    for label, text in BAD_SCENARIOS
    for cmd in _SCENARIO_COMMANDS
]
CASES += [(f"flags:{cmd}:{' '.join(f)}", _flag_case(cmd, f)) for cmd, f in BAD_FLAGS]
CASES += [
    (f"out:{cmd}:{kind}:{'force' if force else 'plain'}", _out_case(cmd, kind, force))
    for cmd in ("design", "run", "sweep", "warmstart")
    for kind in ("file", "dir", "dir-nested")
    for force in (False, True)
]


def test_the_fuzz_has_at_least_200_bad_inputs() -> None:
    assert len(CASES) >= 200
    assert len({label for label, _ in CASES}) == len(CASES)


# --------------------------------------------------------------------------- the check


class _HeavyWork(Exception):
    """Raised where a command would start collecting data or simulating."""


def _stop(*args: Any, **kwargs: Any) -> None:
    raise _HeavyWork


def _stop_after_build(sc: Any, *args: Any, **kwargs: Any) -> None:
    build_scenario(sc)  # what run_scenario does first, before any data
    raise _HeavyWork


def _snapshot(root: Path) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root)] = None
        for name in filenames:
            path = os.path.join(dirpath, name)
            out[os.path.relpath(path, root)] = Path(path).read_bytes()
    return out


@pytest.fixture
def no_heavy_work(monkeypatch: pytest.MonkeyPatch) -> None:
    import ptirl.experiments.runner as runner
    import ptirl.experiments.sweep as sweep

    monkeypatch.setattr(runner, "run_scenario", _stop_after_build)
    monkeypatch.setattr(runner, "koopman_for_scenario", _stop)
    monkeypatch.setattr(sweep, "run_sweep", _stop)


@pytest.mark.parametrize(("label", "setup"), CASES, ids=[label for label, _ in CASES])
def test_a_bad_input_is_refused_in_one_line_before_any_work(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    no_heavy_work: None,
    label: str,
    setup: Callable[[Path], list[str]],
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = setup(tmp_path)
    before = _snapshot(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    except _HeavyWork:
        pytest.fail(f"accepted bad input {argv}: reached data collection or simulation")
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert code == 2, (argv, out, err)
    # one line of error and nothing else: no progress line announced work before it
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "error" in lines[0], err
    assert _snapshot(tmp_path) == before, "files written or removed"
