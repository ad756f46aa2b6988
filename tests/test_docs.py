"""The documentation's generated parts: labels, the theory-to-code table, the references.

The site itself is built by ``python docs/gen_pages.py && mkdocs build --strict`` (in CI);
these tests check the generator's inputs and outputs without running the tutorials.
"""

from __future__ import annotations

import ast
import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
SPEC = importlib.util.spec_from_file_location("gen_pages", ROOT / "docs" / "gen_pages.py")
assert SPEC is not None
assert SPEC.loader is not None
gen_pages = importlib.util.module_from_spec(SPEC)
sys.modules["gen_pages"] = gen_pages
SPEC.loader.exec_module(gen_pages)


@pytest.fixture(scope="module")
def rows() -> list:
    found, unknown = gen_pages.theory_rows()
    assert not unknown, f"labels cited in docstrings but not in the paper: {unknown}"
    return found


def test_paper_labels_file_lists_the_papers_labels_once() -> None:
    labels = gen_pages.paper_labels()
    assert len(labels) == 178
    assert list(labels)[:2] == ["sec:problem", "thm:normalized_predefined_time"]
    for label in ("eq:alpha_practical", "eq:lambda_x", "eq:critic_update", "eq:pointwise_x"):
        assert labels[label], label


@pytest.mark.slow
def test_every_cited_label_is_a_label_of_the_paper(rows: list) -> None:
    assert rows  # the fixture asserts that no cited label is unknown


def test_the_design_formulas_are_in_the_table_with_their_tests(rows: list) -> None:
    by_target = {(r[0], r[2].target): r[3] for r in rows}
    for label, target in (
        ("eq:alpha_practical", "ptirl.design.gains.alpha_practical"),
        ("eq:lambda_x", "ptirl.design.gains.lambda_x"),
        ("eq:deadline_allocation", "ptirl.design.gains.deadline_allocation"),
        ("eq:nonquadratic_cost", "ptirl.game.control_penalty"),
        ("eq:critic_update", "ptirl.learner.critic.PredefinedTimeCritic"),
        ("eq:Vbar_root", "ptirl.design.certificates.Vbar_c"),
    ):
        assert (label, target) in by_target, (label, target)
        assert by_target[(label, target)], f"no test found for {target} ({label})"
    tests = by_target[("eq:alpha_practical", "ptirl.design.gains.alpha_practical")]
    assert any(t.startswith("tests/test_design_gains.py::") for t in tests)


def test_a_method_is_found_through_its_class(rows: list) -> None:
    by_target = {r[2].target: r[3] for r in rows}
    assert any("test_game.py" in t for t in by_target["ptirl.game.Game.paper"])


def test_theory_page_is_one_greppable_line_per_pair() -> None:
    page = gen_pages.theory_to_code()
    lines = [line for line in page.splitlines() if line.startswith("| `eq:alpha_practical`")]
    assert lines
    for line in lines:
        cells = line.split(" | ")
        assert len(cells) == 4, line
    assert "## Labels of the paper that no docstring cites" in page
    assert re.search(r"^\| `fig:attack` \|", page, re.M)


def test_cli_reference_has_every_command() -> None:
    from ptirl.cli import COMMANDS

    page = gen_pages.cli_reference()
    assert page.startswith("# Command-line reference")
    for command in COMMANDS:
        name = command.__name__.rsplit("._", 1)[-1]
        assert f"## `ptirl {name}`" in page or f"### `ptirl {name}`" in page, name
    assert "`--deadline`" in page


def test_api_pages_cover_every_public_module_and_are_in_the_nav() -> None:
    pages = gen_pages.api_pages()
    text = "\n".join(pages.values())
    for module in gen_pages.all_modules(private=False):
        if gen_pages.available(module):
            assert f"::: {module}\n" in text, module
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    for rel in pages:
        assert rel in nav, f"{rel} is generated but not in mkdocs.yml's nav"


def test_the_api_page_of_ptirl_lists_every_public_name() -> None:
    import ptirl

    page = gen_pages.api_pages()["reference/api/ptirl.md"]
    assert page.startswith("# `ptirl`\n\n::: ptirl\n")
    for name in ptirl.__all__:
        if name != "__version__":
            assert f"| `ptirl.{name}`" in page, name
    assert "| `ptirl.prepare` (= `prepare_scenario`) |" in page
    assert ":func:" not in page


def test_tutorials_exist_and_are_listed() -> None:
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    for script, extras in gen_pages.TUTORIAL_LIST:
        assert (gen_pages.TUTORIALS / script).exists(), script
        for extra in extras:
            assert (gen_pages.TUTORIALS / extra).exists(), extra
        assert f"tutorials/{Path(script).stem}.md" in nav, script


def test_griffe_extension_rewrites_roles_and_math() -> None:
    griffe = pytest.importorskip("griffe", reason="the docs extra is not installed")
    spec = importlib.util.spec_from_file_location(
        "griffe_sphinx_roles", ROOT / "docs" / "griffe_sphinx_roles.py"
    )
    assert spec is not None
    assert spec.loader is not None
    ext = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ext)
    module = griffe.Module("ptirl")
    text = ext.convert(
        module,
        "See :func:`ptirl.design.design` and :class:`~ptirl.game.Game`, "
        ":math:`\\alpha_c`.\n\n.. math::\n\n    x = 1\n\nEnd.",
    )
    assert '<autoref identifier="ptirl.design.design" optional>' in text
    assert "<code>Game</code>" in text
    assert "\\(\\alpha_c\\)" in text
    assert "\\[\nx = 1\n\\]" in text
    assert text.endswith("End.")


def _code_blocks(path: Path, language: str) -> list[str]:
    text = path.read_text(encoding="utf-8")
    return re.findall(rf"^```{language}\n(.*?)^```", text, re.M | re.S)


def _public_api_snippet(path: Path) -> str:
    blocks = [b for b in _code_blocks(path, "python") if "ptirl.prepare(" in b]
    assert len(blocks) == 1, f"{path.name}: one 'Use it from Python' snippet"
    return blocks[0]


def test_the_python_snippet_uses_public_names_only() -> None:
    """README and docs/index.md show the same snippet; every ``ptirl.NAME`` in it is public
    (the snippet itself was run when it was written: it takes minutes)."""
    import ptirl

    readme = _public_api_snippet(ROOT / "README.md")
    assert _public_api_snippet(ROOT / "docs" / "index.md") == readme
    tree = ast.parse(readme)
    used = {
        node.attr
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "ptirl"
    }
    assert used
    assert used <= set(ptirl.__all__) | {"design", "simulate"}, used - set(ptirl.__all__)
    imports = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    assert [ast.unparse(n) for n in imports] == ["import ptirl"]


def test_the_readme_quick_start_is_two_commands() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Quick start\n", 1)[1].split("\n## ", 1)[0]
    commands = [b.strip() for b in re.findall(r"^```sh\n(.*?)^```", section, re.M | re.S)]
    assert len(commands) == 2
    assert all("\n" not in c for c in commands), commands


WALL_TIME = re.compile(r"\b\d+(?:\.\d+)? (?:s|min|µs)\b")
DATED = re.compile(r"measured 20\d\d-\d\d-\d\d", re.I)


def test_the_timings_of_the_quick_start_and_the_performance_section_are_dated() -> None:
    """A timing is a measurement of one day's machine (issue 23, item 15): the quick start's
    wall time says when and with which command it was measured, and the performance section
    opens with its date and fresh clone and names a benchmark command for every row."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    start = readme.split("## Quick start\n", 1)[1].split("```sh", 1)[0]
    assert WALL_TIME.search(start), "the quick start gives the main job's wall time"
    assert DATED.search(start), start
    assert "/usr/bin/time ptirl reproduce" in start
    results = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    perf = results.split("## Performance (`benchmarks/`)\n", 1)[1].split("\n## ", 1)[0]
    assert re.match(r"\s*Measured 20\d\d-\d\d-\d\d on a fresh clone", perf), perf[:200]
    commands = next(b for b in perf.split("\n\n") if b.startswith("| what | command |"))
    rows = commands.splitlines()[2:]  # after the header and its rule
    assert len(rows) >= 5
    assert all("benchmarks/" in row or "/usr/bin/time ptirl" in row for row in rows), rows
