"""Results directories: manifest, hashes, ``ptirl show``, exports, reproducibility, disk faults."""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.io import loadmat

import ptirl.experiments.runner as runner
import ptirl.results as results
from ptirl.cli import main
from ptirl.experiments.scenario import load_scenario
from ptirl.results import (
    DEPENDENCIES,
    ManifestStart,
    read_trajectory,
    sha256_file,
    sha256_json,
    verify_results,
    write_npz,
    write_results,
    write_trajectory,
)
from test_cli_run import SMALL


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """SMALL run twice from the command line (the second without figures); the first
    run's :class:`RunResult` is kept for the tests that only need to save one."""
    tmp = tmp_path_factory.mktemp("runs")
    scenario = tmp / "small.toml"
    scenario.write_text(SMALL, encoding="utf-8")
    kept: list[runner.RunResult] = []
    real = runner.run_scenario

    def spy(*args: Any, **kwargs: Any) -> runner.RunResult:
        kept.append(real(*args, **kwargs))
        return kept[-1]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "run_scenario", spy)
        codes = [
            main(["run", str(scenario), "--out", str(tmp / "a")]),
            main(["run", str(scenario), "--out", str(tmp / "b"), "--no-figures"]),
        ]
    return {"tmp": tmp, "scenario": scenario, "codes": codes, "result": kept[0]}


@pytest.fixture
def saved(runs: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> runner.RunResult:
    """``ptirl run`` answers with the stored result instead of simulating again."""
    result: runner.RunResult = runs["result"]
    monkeypatch.setattr(runner, "run_scenario", lambda *a, **k: result)
    return result


def _siblings(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith("."))


# --------------------------------------------------------------------------- reproducibility


@pytest.mark.slow
def test_same_scenario_and_seed_give_a_bit_identical_trajectory(runs: dict[str, Any]) -> None:
    assert runs["codes"] == [0, 0]
    a, b = runs["tmp"] / "a", runs["tmp"] / "b"
    with np.load(a / "trajectory.npz") as da, np.load(b / "trajectory.npz") as db:
        assert da.files == db.files
        for name in da.files:
            assert np.array_equal(da[name], db[name], equal_nan=True), name
            assert da[name].dtype == db[name].dtype
    ma = json.loads((a / "manifest.json").read_text())
    mb = json.loads((b / "manifest.json").read_text())
    assert ma["files"]["trajectory.npz"] == mb["files"]["trajectory.npz"]
    assert (a / "trajectory.npz").read_bytes() == (b / "trajectory.npz").read_bytes()
    assert ma["scenario_sha256"] == mb["scenario_sha256"]
    assert ma["files"]["summary.json"] != ""


def test_npz_bytes_do_not_depend_on_the_clock(tmp_path: Path, monkeypatch) -> None:
    arrays = {"t": np.arange(3.0), "x": np.ones((3, 2))}
    write_npz(tmp_path / "a.npz", arrays)
    # numpy.savez stamps members with the current time: make the clock jump by a day.
    import time as _time

    real = _time.time
    monkeypatch.setattr(_time, "time", lambda: real() + 86400.0)
    write_npz(tmp_path / "b.npz", arrays)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    with np.load(tmp_path / "b.npz") as data:
        assert data.files == ["t", "x"]


# --------------------------------------------------------------------------- manifest


def test_manifest_describes_the_run(runs: dict[str, Any]) -> None:
    out = runs["tmp"] / "a"
    m = json.loads((out / "manifest.json").read_text())
    scenario = load_scenario(runs["scenario"])
    assert m["command"] == "run"
    assert m["ptirl_version"]
    assert set(m["dependencies"]) == set(DEPENDENCIES)
    assert all(m["dependencies"][name] for name in DEPENDENCIES)
    assert m["python"]["version"].count(".") == 2
    assert m["platform"]["system"]
    assert m["scenario"] == scenario.model_dump(mode="json")
    assert m["scenario_sha256"] == sha256_json(scenario.model_dump(mode="json"))
    assert len(m["scenario_sha256"]) == 64
    assert m["seed"] == scenario.seed
    started = datetime.fromisoformat(m["started"].replace("Z", "+00:00"))
    finished = datetime.fromisoformat(m["finished"].replace("Z", "+00:00"))
    offset = started.utcoffset()
    assert offset is not None
    assert offset.total_seconds() == 0
    assert finished > started
    assert 0 < m["wall_time_s"] <= (finished - started).total_seconds() + 1e-3
    assert m["status"] == "complete"
    assert m["reason"] is None
    listed = set(m["files"])
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert listed == on_disk - {"manifest.json"}
    assert {"summary.json", "trajectory.npz", "scenario.json", "scenario.toml"} <= listed
    assert {"states.png", "controls.png", "weights.png", "sigma_min.png"} <= listed
    for name, digest in m["files"].items():
        assert sha256_file(out / name) == digest
    # The stored scenario.toml reruns the same experiment.
    assert load_scenario(out / "scenario.toml") == scenario
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    assert summary["outputs"]["trajectory"] == ["trajectory.npz"]
    assert summary["violated_assumptions"] == []
    assert summary["assumptions"]["attack_bound"]["status"] == "holds"
    assert _siblings(runs["tmp"]) == []  # no temporary directories left


@pytest.mark.slow
def test_show_summarises_verifies_and_redraws(
    runs: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = runs["tmp"] / "b"
    assert main(["show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "vl-small" in text
    assert "complete" in text
    assert "state_norm_at_deadline" in text
    n = len(json.loads((out / "manifest.json").read_text())["files"])
    assert f"{n} of {n} verified" in text
    figs = tmp_path / "figs"
    assert main(["show", str(out), "--figures", "--figures-dir", str(figs)]) == 0
    capsys.readouterr()
    for name in ("states.png", "controls.png", "weights.png", "sigma_min.png"):
        assert (figs / name).stat().st_size > 1000


def test_show_names_changed_and_missing_files(
    runs: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    copy = tmp_path / "copy"
    shutil.copytree(runs["tmp"] / "a", copy)
    summary = copy / "summary.json"
    summary.write_text(summary.read_text().replace('"ok"', '"OK"', 1))
    (copy / "weights.png").unlink()
    (copy / "notes.txt").write_text("added later")
    check = verify_results(copy)
    assert check.mismatched == ["summary.json"]
    assert check.missing == ["weights.png"]
    assert check.unlisted == ["notes.txt"]
    assert main(["show", str(copy)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "summary.json" in err
    assert "weights.png" in err
    assert "Traceback" not in err


def test_show_rejects_a_directory_without_manifest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["show", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no manifest.json" in err
    assert err.count("\n") == 1
    assert main(["show", str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_design_out_writes_a_verified_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "design"
    assert main(["design", "--deadline", "3", "--json", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    d = json.loads(stdout)  # --json still prints exactly one object
    assert json.loads((out / "design.json").read_text()) == d
    m = json.loads((out / "manifest.json").read_text())
    assert m["command"] == "design"
    assert m["design_parameters"]["deadline"] == 3.0
    assert m["design_parameters_sha256"] == sha256_json(m["design_parameters"])
    assert m["seed"] is None
    assert set(m["files"]) == {"design.json", "design.txt"}
    assert verify_results(out).ok
    assert main(["show", str(out)]) == 0
    assert "alpha_c" in capsys.readouterr().out
    assert main(["design", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["design", "--deadline", "10", "--out", str(out), "--force"]) == 0
    assert json.loads((out / "design.json").read_text())["T_p"] == 10.0


# --------------------------------------------------------------------------- exports


@pytest.mark.parametrize("fmt", ["npz", "mat", "csv"])
def test_exports_read_back_equal_to_the_run(fmt: str, runs: dict[str, Any], tmp_path: Path) -> None:
    arrays = runs["result"].trajectory.arrays()
    written = write_trajectory(tmp_path, arrays, fmt)
    back = read_trajectory(tmp_path)
    assert set(back) == set(arrays)
    for name, value in arrays.items():
        assert back[name].shape == value.shape, name
        assert back[name].dtype == np.float64, name
        # %.17g round-trips every float64, so the CSV is exact too.
        assert np.array_equal(back[name], value, equal_nan=True), name
    if fmt == "mat":
        raw = loadmat(tmp_path / "trajectory.mat")  # what MATLAB would see
        assert raw["x"].shape == arrays["x"].shape
        assert raw["t"].shape == (len(arrays["t"]), 1)
        assert np.array_equal(raw["weights"], arrays["weights"])
    if fmt == "csv":
        assert "trajectory/x.csv" in written
        headers = {
            p.stem: p.read_text().splitlines()[0] for p in (tmp_path / "trajectory").glob("*.csv")
        }
        assert headers["x"] == "t,x1,x2"
        assert headers["weights"] == "t,w1,w2,w3"
        assert headers["u_learned"] == "t,u_learned1"
        assert headers["residual"] == "t,residual"
        assert "t" not in headers


@pytest.mark.slow
@pytest.mark.parametrize(("fmt", "name"), [("mat", "trajectory.mat"), ("csv", "trajectory/x.csv")])
def test_run_format_flag(
    fmt: str,
    name: str,
    saved: runner.RunResult,
    runs: dict[str, Any],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / fmt
    assert main(["run", str(runs["scenario"]), "--out", str(out), "--format", fmt]) == 0
    capsys.readouterr()
    m = json.loads((out / "manifest.json").read_text())
    assert name in m["files"]
    assert "trajectory.npz" not in m["files"]
    back = read_trajectory(out)
    assert np.array_equal(back["x"], saved.trajectory.x)
    # show redraws from whichever format was written
    assert main(["show", str(out), "--figures", "--figures-dir", str(tmp_path / "f")]) == 0


def test_unknown_format_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["run", "paper-tp2.2", "--format", "xlsx"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "invalid choice" in err


# --------------------------------------------------------------------------- disk faults


def test_disk_full_leaves_nothing_half_written(
    saved: runner.RunResult,
    runs: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    def full(path: Path, arrays: Any) -> None:
        Path(path).write_bytes(b"partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(results, "write_npz", full)
    out = tmp_path / "out"
    assert main(["run", str(runs["scenario"]), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert last.startswith("ptirl run: error: cannot write results to")
    assert "no space left" in last
    assert "Traceback" not in err
    assert not out.exists()
    assert _siblings(tmp_path) == []


def test_failed_overwrite_keeps_the_old_directory(
    saved: runner.RunResult,
    runs: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out"
    assert main(["run", str(runs["scenario"]), "--out", str(out), "--no-figures"]) == 0
    before = json.loads((out / "manifest.json").read_text())

    def full(path: Path, arrays: Any) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(results, "write_npz", full)
    assert main(["run", str(runs["scenario"]), "--out", str(out), "--force"]) == 2
    capsys.readouterr()
    assert json.loads((out / "manifest.json").read_text()) == before
    assert verify_results(out).ok
    assert _siblings(tmp_path) == []


def test_read_only_output_directory_fails_before_any_work(
    runs: dict[str, Any],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(stat.S_IRUSR | stat.S_IXUSR)
    real_mkdir = os.mkdir

    def mkdir(path: Any, *args: Any, **kwargs: Any) -> None:
        # root ignores the mode bits: make the kernel's answer explicit for every user.
        if Path(path).parent == locked:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        real_mkdir(path, *args, **kwargs)

    def no_run(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the run started although its output cannot be written")

    monkeypatch.setattr(os, "mkdir", mkdir)
    monkeypatch.setattr(runner, "run_scenario", no_run)
    try:
        code = main(["run", str(runs["scenario"]), "--out", str(locked / "out")])
        err = capsys.readouterr().err
        assert code == 2
        assert err.count("\n") == 1
        assert "cannot create output directory" in err
        assert "Permission denied" in err
        assert list(locked.iterdir()) == []
        assert main(["design", "--out", str(locked / "d")]) == 2
        assert "Permission denied" in capsys.readouterr().err
    finally:
        locked.chmod(stat.S_IRWXU)


def test_interrupt_while_writing_removes_the_temporary_directory(tmp_path: Path) -> None:
    def writer(tmp: Path) -> None:
        (tmp / "a.txt").write_text("x")
        raise KeyboardInterrupt

    start = ManifestStart("test", {"inputs": {"a": 1}})
    with pytest.raises(KeyboardInterrupt):
        write_results(tmp_path / "out", force=False, writer=writer, manifest=start)
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------- --force never loses a file


def _users_directory(tmp_path: Path) -> Path:
    d = tmp_path / "d"
    d.mkdir()
    (d / "thesis.tex").write_text("x\n")
    return d


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "--deadline", "2.2"],
        ["reproduce", "--quick"],
        ["warmstart", "paper-tp2.2"],
        ["run", "paper-tp2.2"],
        ["sweep", "paper-tp2.2"],
    ],
    ids=lambda a: a[0],
)
def test_force_never_replaces_a_directory_ptirl_did_not_write(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _users_directory(tmp_path)
    assert main([*argv, "--out", str(d), "--force"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "not a ptirl results directory" in err[0]
    assert "Traceback" not in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
    assert [p.name for p in d.iterdir()] == ["thesis.tex"]
    assert (d / "thesis.tex").read_text() == "x\n"


def test_force_never_replaces_a_results_directory_holding_other_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "design"
    assert main(["design", "--deadline", "3", "--out", str(out)]) == 0
    (out / "notes.txt").write_text("mine\n")
    capsys.readouterr()
    assert main(["design", "--deadline", "10", "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert "notes.txt" in err
    assert "does not list" in err
    assert (out / "notes.txt").read_text() == "mine\n"
    assert json.loads((out / "design.json").read_text())["T_p"] == 3.0


def test_a_file_at_out_is_refused_with_the_real_reason_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "afile"
    f.write_text("keep\n")
    for extra in ([], ["--force"]):
        assert main(["design", "--deadline", "2.2", "--out", str(f), *extra]) == 2
        err = capsys.readouterr().err
        assert "is not a directory" in err
        assert "pass --force" not in err
    assert f.read_text() == "keep\n"


def test_check_replaceable_accepts_only_what_it_may_replace(tmp_path: Path) -> None:
    results.check_replaceable(tmp_path / "new", force=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    results.check_replaceable(empty, force=True)
    with pytest.raises(ValueError, match="pass --force"):
        results.check_replaceable(empty, force=False)
    link = tmp_path / "link"
    link.symlink_to(empty)
    with pytest.raises(ValueError, match="symbolic link"):
        results.check_replaceable(link, force=True)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "manifest.json").write_text("not json")
    with pytest.raises(ValueError, match="not a ptirl results directory"):
        results.check_replaceable(bad, force=True)
