"""Starting ``ptirl`` imports no JAX, and ``import ptirl`` still means float64.

``ptirl --version``, ``--help``, ``COMMAND --help`` and argument errors only parse arguments:
they must not import JAX (its import takes seconds). How long they take is measured by
``benchmarks/bench_startup.py``, never here. Each check runs in a fresh interpreter, since
JAX's configuration and ``sys.modules`` are per process.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys

import pytest

from ptirl.cli import build_parser

#: Runs ``ptirl ARGS`` as the console script does and prints, as the last line of stderr,
#: which heavy modules were imported.
DRIVER = """
import json, sys
from ptirl.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exc:
    code = exc.code
heavy = ("jax", "matplotlib", "ptirl.experiments.runner", "ptirl.simulate")
print(json.dumps({"code": code, "imported": [m for m in heavy if m in sys.modules]}),
      file=sys.stderr)
"""


def _python(
    code: str, *args: str, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=300,
    )


@pytest.mark.parametrize(
    ("args", "code"),
    [
        (["--version"], 0),
        (["--help"], 0),
        ([], 2),
        (["no-such-command"], 2),
        (["run", "--help"], 0),
        (["design", "--help"], 0),
        (["sweep", "--help"], 0),
        (["reproduce", "--help"], 0),
        (["warmstart", "--help"], 0),
        (["scenario", "--help"], 0),
        (["show", "--help"], 0),
        (["run"], 2),
        (["run", "paper-tp2.2", "--no-such-flag"], 2),
        (["sweep", "paper-tp2.2", "--n-runs", "many"], 2),
        (["design", "--deadline", "-1"], 2),
    ],
)
def test_parsing_arguments_imports_no_jax(args: list[str], code: int) -> None:
    proc = _python(DRIVER, *args)
    report = json.loads(proc.stderr.strip().splitlines()[-1])
    assert report == {"code": code, "imported": []}, (args, proc.stdout, proc.stderr)


def test_version_and_help_say_what_they_should() -> None:
    version = _python("import ptirl; print(ptirl.__version__)").stdout.strip()
    proc = _python(DRIVER, "--version")
    assert proc.stdout.strip() == f"ptirl {version}"
    listing = _python(DRIVER, "--help").stdout
    for name in ("design", "run", "reproduce", "sweep", "warmstart", "scenario", "show"):
        assert re.search(rf"^    {name}\b", listing, re.M), name


def test_the_command_list_is_the_one_the_modules_register() -> None:
    """``ptirl --help`` lists the commands from a table; it must match the full parser."""
    full = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    alone = next(
        a for a in build_parser(only="")._actions if isinstance(a, argparse._SubParsersAction)
    )
    registered = [(a.dest, a.help) for a in full._choices_actions]
    listed = [(a.dest, a.help) for a in alone._choices_actions]
    assert listed == registered
    assert build_parser(only="").format_help() == build_parser().format_help()


def test_each_command_alone_parses_as_in_the_full_parser() -> None:
    argv = ["design", "--deadline", "3", "--json"]
    assert vars(build_parser(only="design").parse_args(argv)) == vars(
        build_parser().parse_args(argv)
    )


FLOAT64 = """
import sys
{before}
import ptirl
lazy = "jax" in sys.modules
sc = ptirl.Scenario  # a lazy name resolves
import jax.numpy as jnp
print(lazy, sc.__name__, jnp.zeros(1).dtype, (jnp.ones(3) / 3).dtype)
"""


@pytest.mark.slow
@pytest.mark.parametrize(
    ("before", "env", "jax_first"),
    [
        ("", {}, False),  # ptirl first: JAX_ENABLE_X64 before JAX's import
        ("import jax, jax.numpy; jax.numpy.zeros(1)", {}, True),  # JAX first: jax.config
        ("", {"JAX_ENABLE_X64": "0"}, False),  # a user's setting does not win
    ],
)
def test_import_ptirl_is_lazy_and_means_float64(
    before: str, env: dict[str, str], jax_first: bool
) -> None:
    proc = _python(FLOAT64.format(before=before), env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [str(jax_first), "Scenario", "float64", "float64"]


@pytest.mark.slow
def test_a_module_that_uses_jax_computes_in_float64() -> None:
    code = "import ptirl, numpy as np\n"
    code += "print(ptirl.PolynomialBasis(2, degrees=(2,))(np.ones(2, dtype=np.float32)).dtype)"
    proc = _python(code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[-1] == "float64"
