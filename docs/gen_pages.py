"""Generate the documentation's derived pages, then build with ``mkdocs build --strict``.

Run from anywhere (with ptirl and the ``docs`` extra installed)::

    python docs/gen_pages.py                    # everything, tutorials included (82 s, 2026-12-24)
    python docs/gen_pages.py --skip-tutorials   # reference pages and the theory table only
    mkdocs build --strict

What it writes (all git-ignored, see ``docs/.gitignore``; never edit them by hand):

* ``docs/reference/cli.md`` -- from the argument parser, :func:`ptirl.cli.build_parser`;
* ``docs/reference/api/*.md`` -- one page per top-level part of ptirl, rendered from the
  docstrings by mkdocstrings;
* ``docs/theory-to-code.md`` -- the paper's labels cited in the docstrings (``eq:...``,
  ``lem:...``, ...), the functions that cite them and the tests that exercise those functions;
* ``docs/tutorials/*.md`` -- each ``docs/tutorials/*.py`` script with the output it printed
  (and the figures it saved) when this script ran it;
* ``docs/changelog.md`` and ``docs/citing.md`` -- from ``CHANGELOG.md`` and ``CITATION.cff``.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import inspect
import os
import re
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
SRC = ROOT / "src" / "ptirl"
TESTS = ROOT / "tests"
TUTORIALS = DOCS / "tutorials"

#: Label kinds of the paper that code can implement (figures and pure proof steps aside).
LABEL = re.compile(r"\b(?:eq|lem|thm|rem|ass|def|prop|app|sec|subsec):[A-Za-z][A-Za-z0-9_]*")
#: Modules that need an optional dependency: documented only where it is installed.
NEEDS = {"ptirl.gym_env": "gymnasium"}
#: The API pages: one per top-level part, in reading order (a test checks this is complete).
API_ORDER = (
    "ptirl",
    "ptirl.design",
    "ptirl.game",
    "ptirl.basis",
    "ptirl.learner",
    "ptirl.plants",
    "ptirl.signals",
    "ptirl.simulate",
    "ptirl.warmstart",
    "ptirl.experiments",
    "ptirl.studies",
    "ptirl.results",
    "ptirl.compile_cache",
    "ptirl.plotting",
    "ptirl.cli",
    "ptirl.gym_env",
)
#: Tutorials in reading order: script, title, extra files shown on the page.
TUTORIAL_LIST = (
    ("paper.py", ()),
    ("own_plant.py", ("pendulum.py", "pendulum.toml")),
    ("sweep.py", ()),
    ("outside_simulator.py", ()),
    ("gymnasium_env.py", ()),
    ("mujoco_model.py", ()),
)
MAX_TESTS_SHOWN = 3


def write(path: Path, text: str) -> None:
    """Write ``text`` if it differs (keeps ``mkdocs serve`` from rebuilding for nothing)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


# --------------------------------------------------------------------------- modules


def all_modules(*, private: bool) -> list[str]:
    """Dotted names of the modules under ``src/ptirl`` (with or without private ones)."""
    names = []
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if not private and any(p.startswith("_") for p in parts):
            continue
        names.append(".".join(parts))
    return names


def available(name: str) -> bool:
    """False for a module whose optional dependency is missing."""
    extra = NEEDS.get(name)
    return extra is None or importlib.util.find_spec(extra) is not None


# --------------------------------------------------------------------------- CLI reference


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def _cell(text: str) -> str:
    # Plain text in a Markdown table cell, kept greppable: escape only what Markdown would
    # read as a cell border, a link, emphasis or an HTML tag.
    text = " ".join(text.split())
    for char in "|[]*":
        text = text.replace(char, "\\" + char)
    return re.sub(r"<(?=[A-Za-z/!])", r"\\<", text)


def _arguments_table(parser: argparse.ArgumentParser) -> list[str]:
    rows = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction | argparse._HelpAction):
            continue
        name = ", ".join(f"`{o}`" for o in action.option_strings) or f"`{action.dest}`"
        if action.metavar and action.option_strings:
            name += f" `{action.metavar}`"
        default = action.default
        shown = "" if default in (None, False, argparse.SUPPRESS) else f"`{default}`"
        help_text = (action.help or "") % {"prog": parser.prog} if action.help else ""
        rows.append(f"| {name} | {_cell(help_text)} | {shown} |")
    if not rows:
        return []
    return ["| argument | meaning | default |", "|---|---|---|", *rows, ""]


def _command_section(parser: argparse.ArgumentParser, level: int) -> list[str]:
    lines = [f"{'#' * level} `{parser.prog}`", ""]
    if parser.description:
        lines += [parser.description, ""]
    lines += ["```text", parser.format_usage().strip(), "```", ""]
    lines += _arguments_table(parser)
    sub = _subparsers(parser)
    if sub is not None:
        helps = {a.dest: a.help or "" for a in sub._choices_actions}
        lines += ["| command | what it does |", "|---|---|"]
        lines += [f"| `{name}` | {_cell(helps.get(name, ''))} |" for name in sub.choices]
        lines.append("")
        for child in sub.choices.values():
            lines += _command_section(child, level + 1)
    return lines


def cli_reference() -> str:
    """The CLI reference page, generated from :func:`ptirl.cli.build_parser`."""
    os.environ["COLUMNS"] = "100"  # argparse wraps usage lines at the terminal width
    from ptirl.cli import build_parser

    parser = build_parser()
    head = [
        "# Command-line reference",
        "",
        "Generated from the argument parser (`ptirl.cli.build_parser()`) by "
        "`docs/gen_pages.py`; `ptirl COMMAND --help` prints the same text.",
        "",
    ]
    return "\n".join(head + _command_section(parser, 2)).rstrip() + "\n"


# --------------------------------------------------------------------------- API reference


def public_names() -> dict[str, tuple[str, str]]:
    """``{name: (module, attribute)}`` of ``import ptirl``, read from the typed imports of
    ``ptirl/__init__.py`` (the lazy names are these; ``tests/test_public_api.py`` checks it)."""
    import ptirl

    tree = ast.parse((SRC / "__init__.py").read_text(encoding="utf-8"))
    out: dict[str, tuple[str, str]] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for stmt in node.body:
                if isinstance(stmt, ast.ImportFrom) and stmt.module and stmt.module != "ptirl":
                    out.update({a.asname or a.name: (stmt.module, a.name) for a in stmt.names})
    return {name: out[name] for name in ptirl.__all__ if name in out}


def public_api_table() -> list[str]:
    """The API page's table of the names of ``import ptirl``: where each one is documented
    and the first line of its docstring."""
    import ptirl

    rows = ["## The names of `import ptirl`", "", "| name | documented at | what it is |"]
    rows.append("|---|---|---|")
    for name, (module, attribute) in public_names().items():
        obj = getattr(ptirl, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            target = f"{obj.__module__}.{obj.__qualname__}"
            summary = (inspect.getdoc(obj) or "").split("\n\n")[0]
            summary = re.sub(r":\w+:`~?([^`]+)`", r"``\1``", summary)  # roles as code
        else:  # a constant: documented by its module
            target, summary = f"{module}.{attribute}", f"see `{module}`"
        link = f'<autoref identifier="{target}" optional><code>{target}</code></autoref>'
        alias = "" if name == attribute else f" (= `{attribute}`)"
        summary = " ".join(summary.split()).replace("|", "\\|")  # code spans keep [ ] * as is
        rows.append(f"| `ptirl.{name}`{alias} | {link} | {summary} |")
    return [*rows, ""]


def api_pages() -> dict[str, str]:
    """``{"reference/api/<part>.md": markdown}``: mkdocstrings directives per module."""
    groups: dict[str, list[str]] = defaultdict(list)
    for name in all_modules(private=False):
        if not available(name):
            continue
        top = ".".join(name.split(".")[:2])
        groups[top].append(name)
    unknown = sorted(set(groups) - set(API_ORDER))
    if unknown:
        raise SystemExit(f"gen_pages: add {unknown} to API_ORDER (and to the nav in mkdocs.yml)")
    pages = {}
    for top in API_ORDER:
        if top not in groups:
            continue
        mods = sorted(groups[top], key=lambda m: (m != top, m))
        lines = [f"# `{top}`", ""]
        for mod in mods:
            is_package = (SRC.parent / Path(*mod.split("."))).is_dir()
            if mod == "ptirl":
                lines += ["::: ptirl", "    options:", "      members: false", ""]
                lines += public_api_table()
                continue
            if is_package:
                # the package's docstring here; its members on the pages of its modules
                # (a re-exported name is an alias of the same object)
                lines += [f"::: {mod}", "    options:", "      members: false", ""]
            else:
                heading = "##" if mod != top else "#"
                if mod != top:
                    lines += [f"{heading} `{mod}`", ""]
                lines += [f"::: {mod}", "    options:", "      show_root_heading: false", ""]
        pages[f"reference/api/{top.removeprefix('ptirl.') or 'ptirl'}.md"] = "\n".join(lines)
    return pages


# --------------------------------------------------------------------------- theory to code


def paper_labels() -> dict[str, str]:
    """``label -> what it is``, in the paper's order, from ``docs/paper-labels.txt``."""
    out: dict[str, str] = {}
    for line in (DOCS / "paper-labels.txt").read_text(encoding="utf-8").splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        label, _, what = line.partition("\t")
        out[label.strip()] = what.strip()
    return out


@dataclass(frozen=True)
class Citation:
    """A label cited in the docstring of ``qualname`` (a function, class, method or module)."""

    label: str
    module: str
    qualname: str
    kind: str  # "function", "class", "method", "module"

    @property
    def key(self) -> tuple[str, str]:
        return (self.module, self.qualname)

    @property
    def target(self) -> str:
        return self.module if self.kind == "module" else f"{self.module}.{self.qualname}"


def _own_members(module: Any) -> list[tuple[str, Any, str]]:
    out = []
    for name, obj in vars(module).items():
        if getattr(obj, "__module__", None) != module.__name__:
            continue
        obj = inspect.unwrap(obj) if callable(obj) and not inspect.isclass(obj) else obj
        if inspect.isclass(obj):
            out.append((name, obj, "class"))
            for mname, member in vars(obj).items():
                fn = member.fget if isinstance(member, property) else member
                fn = fn.__func__ if isinstance(fn, classmethod | staticmethod) else fn
                if inspect.isfunction(fn) and fn.__doc__:
                    out.append((f"{name}.{mname}", fn, "method"))
        elif inspect.isfunction(obj):
            out.append((name, obj, "function"))
    return out


def citations() -> list[Citation]:
    """Every (label, object) pair found in the docstrings of ``src/ptirl``."""
    found: set[Citation] = set()
    for mod_name in all_modules(private=True):
        if not available(mod_name):
            continue
        module = importlib.import_module(mod_name)
        # A package's docstring summarises its modules; their own citations are the rows.
        if not hasattr(module, "__path__"):
            for label in LABEL.findall(module.__doc__ or ""):
                found.add(Citation(label, mod_name, "", "module"))
        for qualname, obj, kind in _own_members(module):
            doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
            for label in LABEL.findall(doc or ""):
                found.add(Citation(label, mod_name, qualname, kind))
    return sorted(found, key=lambda c: (c.label, c.target))


def _object_key(obj: Any) -> tuple[str, str] | None:
    if isinstance(obj, property):
        obj = obj.fget
    if inspect.ismethod(obj):
        obj = obj.__func__
    if callable(obj) and not inspect.isclass(obj):
        obj = inspect.unwrap(obj)
    module, qualname = getattr(obj, "__module__", None), getattr(obj, "__qualname__", None)
    if inspect.ismodule(obj):
        return (obj.__name__, "")
    if not isinstance(module, str) or not isinstance(qualname, str):
        return None
    return (module, qualname)


_resolved: dict[str, tuple[str, str] | None] = {}


def _resolve(dotted: str) -> tuple[str, str] | None:
    """The (module, qualname) of the object a dotted name points to, if it is ptirl's."""
    if dotted in _resolved:
        return _resolved[dotted]
    parts = dotted.split(".")
    key = None
    for cut in range(len(parts), 0, -1):
        mod_name = ".".join(parts[:cut])
        if not mod_name.startswith("ptirl") or not available(mod_name):
            continue
        try:
            obj: Any = importlib.import_module(mod_name)
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = (
                    inspect.getattr_static(obj, attr)
                    if inspect.isclass(obj)
                    else getattr(obj, attr)
                )
        except AttributeError:
            break
        key = _object_key(obj)
        break
    _resolved[dotted] = key
    return key


@dataclass
class _Scope:
    refs: set[tuple[str, str]] = field(default_factory=set)
    attrs: set[str] = field(default_factory=set)
    names: set[str] = field(default_factory=set)
    text: str = ""


def _dotted(node: ast.AST) -> list[str] | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return [node.id, *reversed(parts)]
    return None


def _scan_function(fn: ast.AST, imports: dict[str, str], source: str) -> _Scope:
    scope = _Scope(text=ast.get_source_segment(source, fn) or "")
    for node in ast.walk(fn):
        if isinstance(node, ast.Attribute):
            scope.attrs.add(node.attr)
        if isinstance(node, ast.Name):
            scope.names.add(node.id)
        if isinstance(node, ast.arg):
            scope.names.add(node.arg)  # fixtures by parameter name
        if isinstance(node, ast.Attribute | ast.Name):
            chain = _dotted(node)
            if chain and chain[0] in imports:
                key = _resolve(".".join([imports[chain[0]], *chain[1:]]))
                if key is not None:
                    scope.refs.add(key)
    return scope


def test_index() -> dict[str, _Scope]:
    """``test node id -> what it references``, with the module's helpers and fixtures folded in."""
    index: dict[str, _Scope] = {}
    for path in sorted(TESTS.glob("test_*.py")):
        source = path.read_text(encoding="utf-8")
        tree = ast.parse(source)
        imports: dict[str, str] = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.asname:
                        imports[a.asname] = a.name
                    else:
                        imports[a.name.split(".")[0]] = a.name.split(".")[0]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    imports[a.asname or a.name] = f"{node.module}.{a.name}"
        helpers: dict[str, _Scope] = {}
        tests: dict[str, _Scope] = {}
        for node in tree.body:
            items = [(node, "")]
            if isinstance(node, ast.ClassDef):
                items = [(n, f"{node.name}::") for n in node.body]
            for fn, prefix in items:
                if not isinstance(fn, ast.FunctionDef):
                    continue
                scope = _scan_function(fn, imports, source)
                if fn.name.startswith("test") and (not prefix or prefix.startswith("Test")):
                    tests[f"{path.relative_to(ROOT).as_posix()}::{prefix}{fn.name}"] = scope
                else:
                    helpers[fn.name] = scope
        for scope in tests.values():
            seen: set[str] = set()
            todo = [n for n in scope.names if n in helpers]
            while todo:
                name = todo.pop()
                if name in seen:
                    continue
                seen.add(name)
                helper = helpers[name]
                scope.refs |= helper.refs
                scope.attrs |= helper.attrs
                scope.text += helper.text
                todo += [n for n in helper.names if n in helpers and n not in seen]
        index.update(tests)
    return index


def tests_for(cit: Citation, index: dict[str, _Scope]) -> list[str]:
    """Tests that reference the cited object (or, for a method, its class and its name), or
    whose source names the label."""
    out = []
    for test_id, scope in index.items():
        hit = cit.label in scope.text
        if cit.kind == "module":
            inside = cit.module + "."
            hit = hit or any(m == cit.module or m.startswith(inside) for m, _ in scope.refs)
        elif cit.key in scope.refs:
            hit = True
        elif cit.kind == "method":
            cls, _, meth = cit.qualname.rpartition(".")
            hit = hit or ((cit.module, cls) in scope.refs and meth in scope.attrs)
        if hit:
            out.append(test_id)
    return out


def _summary(cit: Citation) -> str:
    module = importlib.import_module(cit.module)
    obj: Any = module
    for attr in filter(None, cit.qualname.split(".")):
        obj = inspect.getattr_static(obj, attr)
    if isinstance(obj, property):
        obj = obj.fget
    if isinstance(obj, classmethod | staticmethod):
        obj = obj.__func__
    doc = inspect.getdoc(obj) or ""
    return doc.strip().split("\n\n")[0].replace("\n", " ")


def theory_rows() -> tuple[list[tuple[str, str, Citation, list[str]]], list[str]]:
    """Rows ``(label, what, citation, tests)`` in the paper's order, and unknown labels."""
    labels = paper_labels()
    order = {label: i for i, label in enumerate(labels)}
    index = test_index()
    rows, unknown = [], []
    for cit in citations():
        if cit.label not in labels:
            unknown.append(f"{cit.label} (in {cit.target})")
            continue
        what = labels[cit.label] or _summary(cit)
        rows.append((cit.label, what, cit, tests_for(cit, index)))
    kind_rank = {"function": 0, "method": 0, "class": 1, "module": 2}
    rows.sort(key=lambda r: (order[r[0]], kind_rank[r[2].kind], r[2].target))
    return rows, unknown


def theory_to_code() -> str:
    """The theory-to-code page."""
    rows, unknown = theory_rows()
    if unknown:
        raise SystemExit("gen_pages: labels not in docs/paper-labels.txt: " + ", ".join(unknown))
    labels = paper_labels()
    implemented = {r[0] for r in rows}
    n_tested = sum(1 for r in rows if r[3])
    lines = [
        "# Theory to code",
        "",
        "Every label of the paper (`\\label{...}` in its LaTeX source) that a docstring in "
        "`src/ptirl` cites, the function (class, method or module) whose docstring cites it, "
        "and the tests that exercise that function: tests that call it (resolved through the "
        "test module's imports, helpers and fixtures included) or that name the label. "
        "Generated by `docs/gen_pages.py`; one line per (label, function), so `grep` finds "
        "everything about a label:",
        "",
        "```sh",
        "grep 'eq:alpha_practical' docs/theory-to-code.md",
        "```",
        "",
        f"{len(implemented)} of the paper's {len(labels)} labels are cited, in {len(rows)} "
        f"(label, function) pairs; {n_tested} of the pairs have at least one test that calls "
        "the function or names the label.",
        "",
        "| label | what | implementing function | test(s) |",
        "|---|---|---|---|",
    ]
    for label, what, cit, tests in rows:
        shown = [f"`{t}`" for t in tests[:MAX_TESTS_SHOWN]]
        if len(tests) > MAX_TESTS_SHOWN:
            shown.append(f"(+{len(tests) - MAX_TESTS_SHOWN} more)")
        target = f"`{cit.target}`" + (" (module)" if cit.kind == "module" else "")
        lines.append(f"| `{label}` | {_cell(what)} | {target} | {', '.join(shown) or '—'} |")
    missing = [label for label in labels if label not in implemented]
    lines += [
        "",
        "## Labels of the paper that no docstring cites",
        "",
        "Mostly steps of proofs, definitions used only in the analysis, figures and sections. "
        "A label here that the code does implement is a missing citation: add the label to "
        "the implementing function's docstring.",
        "",
        "| label | what |",
        "|---|---|",
    ]
    lines += [f"| `{label}` | {_cell(labels[label])} |" for label in missing]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- tutorials


def _rst_to_md(text: str) -> str:
    """The little reST a tutorial docstring uses, as Markdown: roles, ``::`` before code."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    return re.sub(r"(?<=\S)::$", ":", text, flags=re.M)


def _tutorial_docstring(path: Path) -> tuple[str, str]:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or path.stem
    title, _, body = _rst_to_md(doc).partition("\n")
    return title.strip().rstrip("."), body.strip()


def _strip_docstring(source: str) -> str:
    tree = ast.parse(source)
    first = tree.body[0] if tree.body else None
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        lines = source.splitlines()
        return "\n".join(lines[first.end_lineno :]).lstrip("\n")
    return source


def run_tutorial(script: str, extras: tuple[str, ...]) -> str:
    """Run one tutorial script; return its page (intro, files, code, output, figures)."""
    path = TUTORIALS / script
    figures = DOCS / "tutorials" / "figures" / path.stem
    figures.mkdir(parents=True, exist_ok=True)
    for old in figures.glob("*.png"):
        old.unlink()
    env = {**os.environ, "PTIRL_FIGURES": str(figures), "PYTHONHASHSEED": "0", "COLUMNS": "100"}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(path)],
        cwd=TUTORIALS,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"gen_pages: {script} failed ({proc.returncode}):\n{proc.stderr}")
    print(f"gen_pages: {script} ran in {wall:.0f} s", file=sys.stderr)
    title, intro = _tutorial_docstring(path)
    lang = {".py": "python", ".toml": "toml"}
    lines = [f"# {title}", "", intro, ""]
    for extra in extras:
        text = (TUTORIALS / extra).read_text(encoding="utf-8").rstrip()
        lines += [
            f"## `{extra}`",
            "",
            f"```{lang.get(Path(extra).suffix, 'text')}",
            text,
            "```",
            "",
        ]
    lines += [
        f"## The script: `docs/tutorials/{script}`",
        "",
        "```python",
        _strip_docstring(path.read_text(encoding="utf-8")).rstrip(),
        "```",
        "",
        "## What it printed",
        "",
        f"Output of `python docs/tutorials/{script}` when the documentation was built:",
        "",
        "```text",
        proc.stdout.rstrip(),
        "```",
        "",
    ]
    for png in sorted(figures.glob("*.png")):
        rel = png.relative_to(DOCS / "tutorials").as_posix()
        lines += [f"![{png.stem}]({rel})", ""]
    if not any(figures.iterdir()):
        figures.rmdir()
    return "\n".join(lines)


# --------------------------------------------------------------------------- misc pages


def changelog() -> str:
    """``CHANGELOG.md`` as a page."""
    return (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")


def citing() -> str:
    """How to cite, from ``CITATION.cff``."""
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8").rstrip()
    return "\n".join(
        [
            "# Citing",
            "",
            "If you use ptirl, please cite the paper whose method it implements and the "
            "software. GitHub and Zenodo read this file (`CITATION.cff` in the repository):",
            "",
            "```yaml",
            cff,
            "```",
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    """Write every generated page; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--skip-tutorials", action="store_true", help="do not run the tutorials")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    write(DOCS / "reference" / "cli.md", cli_reference())
    for rel, text in api_pages().items():
        write(DOCS / rel, text)
    write(DOCS / "theory-to-code.md", theory_to_code())
    write(DOCS / "changelog.md", changelog())
    write(DOCS / "citing.md", citing())
    for script, extras in TUTORIAL_LIST:
        page = DOCS / "tutorials" / f"{Path(script).stem}.md"
        if not args.skip_tutorials:
            write(page, run_tutorial(script, extras))
        elif not page.exists():  # keep the nav complete; the real page needs the full run
            title, intro = _tutorial_docstring(TUTORIALS / script)
            write(
                page,
                f"# {title}\n\n{intro}\n\n*Run `python docs/gen_pages.py` to fill in "
                "the script and its output.*\n",
            )
    print(f"gen_pages: done in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
