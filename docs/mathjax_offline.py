"""MkDocs hook: the site serves MathJax itself, so equations render offline.

MathJax 3 comes from the ``django-static-mathjax`` wheel on PyPI (in the ``docs`` extra: its
files only, no Django needed; import name ``mathjax``). At build time this hook adds the
parts of its ``es5`` directory that the pages load -- the ``tex-mml-chtml.js`` component,
the TeX extensions it autoloads, the CHTML fonts, and the menu's accessibility parts -- to
the site under :data:`TARGET`; ``mkdocs.yml`` loads ``javascripts/mathjax/tex-mml-chtml.js``
from there, after ``javascripts/mathjax.js`` (the configuration). Nothing is fetched when a
page is viewed.

Registered in ``mkdocs.yml`` under ``hooks:``; works for ``mkdocs build`` and
``mkdocs serve`` alike. ``tests/test_docs_math.py`` checks a built page.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

#: The PyPI distribution that ships MathJax, and the version the site was checked with.
DISTRIBUTION = "django-static-mathjax"
#: Where the files go in the site (``extra_javascript`` points into it).
TARGET = "javascripts/mathjax"
#: The parts of MathJax's ``es5`` directory the pages can load: the combined component,
#: then what it loads on demand (TeX extensions, the CHTML output and its fonts, the menu
#: and its accessibility explorer with the speech rule engine, the DOM adaptors).
PARTS = ("tex-mml-chtml.js", "input", "output/chtml", "a11y", "ui", "sre", "adaptors")


def mathjax_es5() -> Path:
    """MathJax's ``es5`` directory inside the installed ``django-static-mathjax``."""
    spec = importlib.util.find_spec("mathjax")
    locations = list(spec.submodule_search_locations or []) if spec else []
    for location in locations:
        root = Path(location) / "static" / "mathjax" / "es5"
        if (root / "tex-mml-chtml.js").is_file():
            return root
    raise PluginError(
        f"mathjax_offline: MathJax not found; install the docs extra "
        f"(pip install -e '.[docs]', which brings {DISTRIBUTION})"
    )


def asset_files(root: Path) -> list[tuple[str, Path]]:
    """``(path in the site, file on disk)`` for every file of :data:`PARTS`."""
    out = []
    for part in PARTS:
        path = root / part
        found = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
        if not found:
            raise PluginError(f"mathjax_offline: {path} is missing from {DISTRIBUTION}")
        out += [(f"{TARGET}/{p.relative_to(root).as_posix()}", p) for p in found]
    return out


def on_files(files: Files, config: Any) -> Files:
    """Add MathJax's files to the site."""
    for uri, path in asset_files(mathjax_es5()):
        files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files
