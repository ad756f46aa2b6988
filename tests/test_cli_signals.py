"""Signals from outside: SIGTERM (``timeout``, ``kill``, a scheduler) stops ``ptirl run``
and ``ptirl sweep`` as Ctrl-C does, keeping what was computed, marked incomplete; Ctrl-C
during the compiled simulation stops it and keeps the partial trajectory (issue 23,
items 2 and 3). Each test runs ``ptirl`` in a subprocess and signals it once a progress
line shows that it is working."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ptirl.results import read_trajectory, verify_results
from test_cli_run import SMALL

# A shell runs background jobs with SIGINT ignored (CI started with &) and a child inherits
# that: the command gets the handler a terminal gives it, as its first statement.
MAIN = (
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "from ptirl.cli import main; sys.exit(main())"
)


def _signal_after(args: list[str], marker: str, sig: int, delay: float = 0.0) -> tuple[int, str]:
    """Run ``ptirl ARGS``, send ``sig`` ``delay`` s after a stderr line holding ``marker``."""
    proc = subprocess.Popen(
        [sys.executable, "-c", MAIN, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if marker in line:
            time.sleep(delay)
            proc.send_signal(sig)
            break
    out, err = proc.communicate(timeout=120)
    return proc.returncode, "".join(seen) + err + out


def _incomplete(out: Path) -> tuple[dict, dict]:
    manifest = json.loads((out / "manifest.json").read_text())
    summary = json.loads((out / "summary.json").read_text())
    assert manifest["status"] == "incomplete"
    assert verify_results(out).ok
    return manifest, summary


@pytest.mark.slow
def test_sigterm_during_the_data_bank_keeps_the_run_incomplete(tmp_path: Path) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text(SMALL, encoding="utf-8")
    out = tmp_path / "out"
    args = ["run", str(scenario), "--out", str(out), "--no-figures"]
    code, err = _signal_after(args, "collecting a data bank", signal.SIGTERM)
    assert code == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    assert "interrupted (SIGTERM)" in err
    manifest, summary = _incomplete(out)
    assert "SIGTERM" in manifest["reason"]
    assert summary["status"] == "interrupted"
    assert summary["metrics"]["deadline_verdict"]["verdict"] == "not reached"


@pytest.mark.slow
def test_sigterm_during_a_sweep_keeps_the_chunks_done(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(
        SMALL + "\n[sweep]\nn_runs = 64\nchunk_size = 4\n[sweep.attack]\nbound = 0.5\n"
        "[sweep.disturbance]\nkind = 'zero'\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--radii", "0.3", "--deadlines", "1.0"]
    args += ["--no-figures", "--workers", "1"]
    code, err = _signal_after(args, "] 4/", signal.SIGTERM)
    assert code == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "incomplete"
    assert "SIGTERM" in manifest["reason"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    assert 4 <= summary["runs_done"] < 64


LONG = SMALL.replace("horizon = 1.0", "horizon = 200.0")


@pytest.mark.slow
def test_ctrl_c_during_the_simulation_keeps_the_partial_trajectory(tmp_path: Path) -> None:
    assert LONG != SMALL
    scenario = tmp_path / "s.toml"
    scenario.write_text(LONG, encoding="utf-8")
    out = tmp_path / "out"
    args = ["run", str(scenario), "--out", str(out), "--no-figures"]
    code, err = _signal_after(args, "simulating", signal.SIGINT, delay=1.5)
    assert code == 128 + signal.SIGINT, err
    assert "Traceback" not in err
    manifest, summary = _incomplete(out)
    assert "interrupted (Ctrl-C) during the simulation at t = " in manifest["reason"]
    samples = summary["trajectory"]["samples"]
    assert 0 < samples < 200_001
    arrays = read_trajectory(out)
    assert len(arrays["t"]) == samples
    assert np.all(np.isfinite(arrays["x"]))
    assert summary["trajectory"]["simulated_until"] == arrays["t"][-1] < 200.0
    assert summary["metrics"]["simulated_until"] == arrays["t"][-1]
    assert summary["metrics"]["deadline_verdict"]["verdict"] != "met"
    assert "entry_time               null (not reached)" in err
