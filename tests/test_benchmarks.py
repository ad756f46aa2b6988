"""The benchmarks run (each at its smallest size, in a fresh interpreter): a benchmark broken
by a change of the public API is a defect found here, not on the day it is needed. Their
timings are measured by running them, never here."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SMALL = {
    "bench_critic_step.py": ["--steps", "20", "--repeat", "1"],
    "bench_external_step.py": ["--steps", "20", "--repeat", "1"],
    "bench_model_based.py": ["--starts", "2", "3", "--repeat", "1", "--tail", "0.1"],
    "bench_simulate.py": ["--repeat", "1", "--numpy-seconds", "0.02"],
    "bench_search.py": ["--repeat", "1"],
    "bench_replay.py": ["--repeat", "1"],
    "bench_sweep.py": [
        "--sizes",
        "1",
        "2",
        "--seconds",
        "0.02",
        "--repeat",
        "1",
        "--sweep-runs",
        "0",
    ],
}


def _run(script: str, args: list[str], tmp_path: Path) -> dict:
    out = tmp_path / "out.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args, "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text(encoding="utf-8"))


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SMALL))
def test_the_benchmark_runs_and_writes_its_numbers(script: str, tmp_path: Path) -> None:
    numbers = _run(script, SMALL[script], tmp_path)
    assert numbers  # the benchmark wrote what it measured


@pytest.mark.slow
def test_the_external_step_benchmark_runs_with_jaxs_default_dispatch(tmp_path: Path) -> None:
    # inline (the default, above) and async runs give the same inputs (the script checks)
    script = "bench_external_step.py"
    numbers = _run(script, [*SMALL[script], "--dispatch", "async"], tmp_path)
    assert numbers["dispatch"] == "async"
