"""The persistent compilation cache of the commands (``ptirl.compile_cache``, ``--no-cache``):
where it lives, that it is switched on and off around a command, and that it changes no
number."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.experimental.compilation_cache import compilation_cache as cc

from ptirl.cli import main
from ptirl.compile_cache import compilation_cache, user_cache_dir
from ptirl.experiments.scenario import scenario_to_toml, validate_scenario
from tests_support import linear_scenario_dict


@pytest.fixture(autouse=True)
def _without_the_tests_cache() -> Iterator[None]:
    """These tests see JAX as a user without a configured cache does: the test process's
    cache (``tests/conftest.py``) is off while they run."""
    configured = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    cc.reset_cache()
    yield
    jax.config.update("jax_compilation_cache_dir", configured)
    cc.reset_cache()


def _small_toml() -> str:
    """The tests' small linear scenario as a TOML file's text."""
    return scenario_to_toml(validate_scenario(linear_scenario_dict()))


def test_the_cache_directory_follows_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PTIRL_CACHE_DIR", str(tmp_path / "own"))
    assert user_cache_dir() == tmp_path / "own"
    monkeypatch.delenv("PTIRL_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache_dir() == tmp_path / "xdg" / "ptirl" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache_dir() == tmp_path / "home" / ".cache" / "ptirl" / "jax"


def test_the_cache_is_on_inside_the_block_and_off_after(tmp_path: Path) -> None:
    assert not jax.config.jax_compilation_cache_dir
    with compilation_cache(tmp_path / "c") as path:
        assert path == str(tmp_path / "c")
        assert jax.config.jax_compilation_cache_dir == path
        # a program compiled inside is written to the cache
        jax.jit(lambda x: jnp.sin(x) * 3.0 + x**2)(jnp.arange(5.0)).block_until_ready()
        with compilation_cache(tmp_path / "other") as inner:  # a cache set already is kept
            assert inner == path
    assert not jax.config.jax_compilation_cache_dir
    assert any((tmp_path / "c").iterdir())
    assert not (tmp_path / "other").exists()


def _run(tmp_path: Path, out: str, *flags: str) -> np.ndarray:
    scenario = tmp_path / "s.toml"
    scenario.write_text(_small_toml(), encoding="utf-8")
    code = main(["run", str(scenario), "--out", str(tmp_path / out), "--no-figures", *flags])
    assert code == 0
    with np.load(tmp_path / out / "trajectory.npz") as data:
        return np.concatenate([data[key].ravel() for key in sorted(data.files)])


@pytest.mark.slow
def test_run_fills_the_users_cache_unless_told_not_to_and_the_numbers_agree(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("PTIRL_CACHE_DIR", str(cache))
    fresh = _run(tmp_path, "fresh", "--no-cache")
    assert not cache.exists()
    first = _run(tmp_path, "first")
    entries = set(cache.iterdir())
    assert entries  # the run's programs were written
    again = _run(tmp_path, "again")  # read back from the cache
    assert set(cache.iterdir()) == entries  # nothing new to compile
    assert not jax.config.jax_compilation_cache_dir  # the command switched it off again
    np.testing.assert_array_equal(first, fresh)
    np.testing.assert_array_equal(again, fresh)


def test_an_unusable_cache_directory_is_a_warning_not_a_failure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory\n", encoding="utf-8")
    monkeypatch.setenv("PTIRL_CACHE_DIR", str(blocker / "cache"))
    code = main(["design", "--deadline", "2.2"])  # a command that does not compile: no cache
    assert code == 0
    assert "warning" not in capsys.readouterr().err
    scenario = tmp_path / "s.toml"
    text = _small_toml()
    assert "x0 = [0.5, -0.5]" in text
    scenario.write_text(text.replace("x0 = [0.5, -0.5]", "x0 = [99.0, 0.0]"), "utf-8")
    code = main(["run", str(scenario), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert "compilation cache" in err
    assert "compiling afresh" in err
    assert code == 2  # and the start outside Ω is refused, as it is without a cache
    assert "simulation.x0" in err
