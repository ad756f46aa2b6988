"""``import ptirl`` is the public API, and nothing outside ``src/`` uses a private name.

* every name of ``ptirl.__all__`` resolves, lazily, to the object of the module it comes
  from; the typed imports under ``TYPE_CHECKING`` list the same names;
* no file outside ``src/`` (tests, docs, benchmarks, examples, research, …) imports a
  private ptirl module or name, or reaches one as an attribute of a ptirl module, except the
  (file, name) pairs of :data:`ALLOWLIST`, which belong to restructurings in progress.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

import ptirl

ROOT = Path(__file__).parent.parent
INIT = Path(ptirl.__file__)

# ---------------------------------------------------------------------------- the API


def typed_imports(path: Path) -> dict[str, tuple[str, str]]:
    """``{bound name: (module, attribute)}`` of the imports under ``if TYPE_CHECKING:``."""
    out: dict[str, tuple[str, str]] = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.module:
                    out.update({a.asname or a.name: (stmt.module, a.name) for a in stmt.names})
    return out


def test_every_public_name_is_the_object_its_typed_import_names() -> None:
    typed = typed_imports(INIT)
    submodules = {name for name, (module, _) in typed.items() if module == "ptirl"}
    assert sorted(ptirl.__all__) == sorted({"__version__", *typed} - submodules)
    assert isinstance(ptirl.__version__, str)
    assert ptirl.__version__
    for name, (module, attribute) in typed.items():
        if module == "ptirl":  # a subpackage, reachable as an attribute
            expected = importlib.import_module(f"ptirl.{attribute}")
        else:
            expected = getattr(importlib.import_module(module), attribute)
        assert getattr(ptirl, name) is expected, name


def test_the_design_package_is_lazy_and_typed_alike() -> None:
    design = importlib.import_module("ptirl.design")
    typed = typed_imports(Path(design.__file__))
    assert sorted(typed) == sorted(design.__all__)
    for name, (module, attribute) in typed.items():
        assert getattr(design, name) is getattr(importlib.import_module(module), attribute)


def test_the_aliases_are_the_pipeline_functions() -> None:
    assert ptirl.prepare is ptirl.prepare_scenario
    assert ptirl.run is ptirl.run_scenario


def test_subpackages_are_attributes_and_unknown_names_raise() -> None:
    for name in ("design", "simulate", "learner", "results"):
        assert getattr(ptirl, name) is importlib.import_module(f"ptirl.{name}")
    assert callable(ptirl.design.design)
    assert callable(ptirl.simulate.simulate)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        _ = ptirl.no_such_name  # type: ignore[attr-defined]
    assert set(ptirl.__all__) <= set(dir(ptirl))
    assert {"design", "simulate"} <= set(dir(ptirl))


# ----------------------------------------------------------------------- the boundary

#: Private names allowed outside ``src/``, as (file, private name): none. The test fails on
#: a hit not listed here, and on an entry that no longer matches a hit.
ALLOWLIST: frozenset[tuple[str, str]] = frozenset()

#: Top-level folders that are not the project's Python outside ``src/``.
SKIP_DIRS = {"src", "site", "build", "dist", "__pycache__"}
#: A dotted ptirl path with a private component, in a string (``monkeypatch.setattr``).
PRIVATE_PATH = re.compile(r"^ptirl(\.[A-Za-z]\w*)*\.(_[A-Za-z]\w*)")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _first_private(dotted: str) -> str | None:
    """The dotted path up to its first private component, or ``None``."""
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if _private(part):
            return ".".join(parts[: i + 1])
    return None


def _is_module(dotted: str) -> bool:
    try:
        return importlib.util.find_spec(dotted) is not None
    except (ImportError, ValueError):
        return False


def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def private_uses(tree: ast.Module) -> Iterator[str]:
    """Every private ptirl name a module uses, spelled from ``ptirl`` (``ptirl._jax``,
    ``ptirl.experiments.runner._build``, …)."""
    modules: dict[str, str] = {}  # local name -> the ptirl module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] != "ptirl":
                    continue
                hit = _first_private(alias.name)
                if hit:
                    yield hit
                if alias.asname:
                    modules[alias.asname] = alias.name
                else:
                    modules["ptirl"] = "ptirl"
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] != "ptirl":
                continue
            hit = _first_private(node.module)
            if hit:
                yield hit
                continue
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                if _private(alias.name):
                    yield full
                elif _is_module(full):
                    modules[alias.asname or alias.name] = full
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and not isinstance(node.ctx, ast.Del):
            dotted = _dotted(node)
            if dotted is None or not _private(node.attr):
                continue
            root, _, rest = dotted.partition(".")
            if root in modules:
                hit = _first_private(f"{modules[root]}.{rest}")
                if hit and hit.count(".") == f"{modules[root]}.{rest}".count("."):
                    yield hit  # reported once, at the attribute that is private
        elif isinstance(node, ast.Call):
            func = _dotted(node.func) or ""
            args = node.args
            if func.split(".")[-1] in {"getattr", "setattr", "delattr", "hasattr"} and (
                len(args) >= 2
                and isinstance(args[0], ast.Name)
                and args[0].id in modules
                and isinstance(args[1], ast.Constant)
                and isinstance(args[1].value, str)
                and _private(args[1].value)
            ):
                yield f"{modules[args[0].id]}.{args[1].value}"
            for arg in args:
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    match = PRIVATE_PATH.match(arg.value)
                    if match:
                        yield match.group(0)


def python_files_outside_src() -> list[Path]:
    files = []
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT).parts
        if parts[0] in SKIP_DIRS or any(p.startswith(".") for p in parts[:-1]):
            continue
        if any((ROOT / Path(*parts[:i]) / "pyvenv.cfg").exists() for i in range(1, len(parts))):
            continue  # a virtual environment inside the checkout
        files.append(path)
    return files


def private_hits() -> set[tuple[str, str]]:
    hits = set()
    for path in python_files_outside_src():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        rel = path.relative_to(ROOT).as_posix()
        hits.update((rel, name) for name in private_uses(tree))
    return hits


def test_the_files_outside_src_are_found() -> None:
    rels = {p.relative_to(ROOT).as_posix() for p in python_files_outside_src()}
    for expected in ("tests/test_public_api.py", "benchmarks/bench_startup.py"):
        assert expected in rels
    assert not [r for r in rels if r.startswith("src/")]


def test_nothing_outside_src_uses_a_private_name() -> None:
    hits = private_hits()
    new = sorted(hits - ALLOWLIST)
    gone = sorted(ALLOWLIST - hits)
    assert not new, "private ptirl names used outside src/ (use a public name):\n  " + "\n  ".join(
        f"{f}: {n}" for f, n in new
    )
    assert not gone, "ALLOWLIST entries that no longer occur (remove them):\n  " + "\n  ".join(
        f"{f}: {n}" for f, n in gone
    )


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("import ptirl._jax", {"ptirl._jax"}),
        ("import ptirl._jax as j", {"ptirl._jax"}),
        ("from ptirl._jax import enable_x64", {"ptirl._jax"}),
        (
            "from ptirl.experiments.runner import _build, run_scenario",
            {"ptirl.experiments.runner._build"},
        ),
        (
            "from ptirl.experiments import runner as R\nR._design(1)",
            {"ptirl.experiments.runner._design"},
        ),
        (
            "import ptirl.experiments.runner as runner\nx = runner._PLANTS",
            {"ptirl.experiments.runner._PLANTS"},
        ),
        ("import ptirl.learner\nptirl.learner.critic._E_FLOOR", {"ptirl.learner.critic._E_FLOOR"}),
        ("import ptirl\nptirl._LAZY", {"ptirl._LAZY"}),
        ("from ptirl import simulate\nsimulate._rk4", {"ptirl.simulate._rk4"}),
        (
            "from ptirl.experiments import protocol\nsetattr(protocol, '_zero', 1)",
            {"ptirl.experiments.protocol._zero"},
        ),
        ("mp.setattr('ptirl.experiments.runner._design', f)", {"ptirl.experiments.runner._design"}),
        # public names, dunders, other packages' privates, and methods of objects: no hit
        ("import ptirl\nptirl.__version__, ptirl.run", set()),
        ("from ptirl import Game\nGame.paper()._private", set()),
        ("import numpy as np\nnp._core", set()),
        ("from ptirl.cli import main", set()),
    ],
)
def test_the_boundary_check_finds_what_it_should(source: str, expected: set[str]) -> None:
    assert set(private_uses(ast.parse(source))) == expected
