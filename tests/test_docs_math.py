"""The docs' equations render offline (issue 23 item 17): MathJax is served by the site.

A small site is built with the project's own ``mkdocs.yml`` settings (theme, Markdown
extensions, scripts, hooks) and one page of math; its HTML must load math scripts from the
site only, the MathJax files must be in the site, and -- where a Chromium is installed --
the page opened from disk with every network request refused must show typeset math, not
TeX. (The full site is built by ``python docs/gen_pages.py && mkdocs build --strict``.)
"""

from __future__ import annotations

import html.parser
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MKDOCS_YML = ROOT / "mkdocs.yml"

PAGE = r"""# Math

Inline \(T_p = T_E + T_W + T + T_X\) and display:

\[
\dot{\hat W} = -\alpha_c \Big[\omega\big(\lceil e\rfloor^{\gamma_1}
+ \lceil e\rfloor^{\gamma_2}\big)\Big],
\qquad \sigma_{\min}(\bar\Omega) \ge \sigma_{req} .
\]

A TeX extension that MathJax loads on demand: \(\boldsymbol{x}\) and \(\cancel{y}\).
"""


def _config() -> dict:
    import yaml

    return yaml.safe_load(MKDOCS_YML.read_text(encoding="utf-8"))


def _remote(src: str) -> bool:
    return "://" in src or src.startswith("//")


def test_the_config_loads_math_from_the_site_only() -> None:
    pytest.importorskip("yaml")
    cfg = _config()
    scripts = cfg["extra_javascript"]
    assert scripts, "mkdocs.yml has no extra_javascript"
    for src in scripts:
        src = src if isinstance(src, str) else src["path"]
        assert not _remote(src), f"remote script {src}"
    assert "javascripts/mathjax/tex-mml-chtml.js" in scripts
    assert "docs/mathjax_offline.py" in cfg["hooks"]
    assert (ROOT / "docs" / "javascripts" / "mathjax.js").is_file()
    text = (ROOT / "docs" / "javascripts" / "mathjax.js").read_text(encoding="utf-8")
    assert "http" not in text


class _Scripts(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []
        self.links: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "script" and a.get("src"):
            self.srcs.append(str(a["src"]))
        if tag == "link" and a.get("rel") in ("stylesheet", "preload", "modulepreload"):
            self.links.append(str(a.get("href")))


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-page site built with the project's theme, extensions, scripts and hooks."""
    for module in ("mkdocs", "material", "pymdownx", "yaml"):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{module} is not installed (pip install -e '.[docs]')")
    if importlib.util.find_spec("mathjax") is None:
        pytest.fail(
            "django-static-mathjax (the docs extra) is not installed: the docs cannot serve MathJax"
        )
    import yaml

    cfg = _config()
    tmp = tmp_path_factory.mktemp("docs_math")
    docs = tmp / "docs"
    (docs / "javascripts").mkdir(parents=True)
    shutil.copy(ROOT / "docs" / "javascripts" / "mathjax.js", docs / "javascripts")
    (docs / "index.md").write_text(PAGE, encoding="utf-8")
    mini = {
        "site_name": "math",
        "docs_dir": str(docs),
        "site_dir": str(tmp / "site"),
        "theme": cfg["theme"],
        "markdown_extensions": cfg["markdown_extensions"],
        "extra_javascript": cfg["extra_javascript"],
        "hooks": [str(ROOT / h) for h in cfg.get("hooks", [])],
        "plugins": [],
    }
    yml = tmp / "mkdocs.yml"
    yml.write_text(yaml.safe_dump(mini), encoding="utf-8")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(yml)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return tmp / "site"


def test_the_built_page_loads_only_local_scripts_and_the_files_are_there(site: Path) -> None:
    page = site / "index.html"
    parser = _Scripts()
    parser.feed(page.read_text(encoding="utf-8"))
    assert parser.srcs
    for src in parser.srcs:
        assert not _remote(src), f"remote script {src}"
        assert (page.parent / src.split("?")[0]).resolve().is_file(), f"{src} is not in the site"
    mathjax = site / "javascripts" / "mathjax"
    assert "javascripts/mathjax/tex-mml-chtml.js" in " ".join(parser.srcs)
    assert (mathjax / "tex-mml-chtml.js").stat().st_size > 500_000
    fonts = list((mathjax / "output" / "chtml" / "fonts" / "woff-v2").glob("*.woff"))
    assert len(fonts) >= 20
    assert (mathjax / "input" / "tex" / "extensions" / "cancel.js").is_file()
    # the equations are in the page as arithmatex spans for MathJax to typeset
    assert page.read_text(encoding="utf-8").count('class="arithmatex"') == 4


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(
    _chromium() is None,
    reason="no Chromium on this machine (Debian: apt-get install chromium); the test without "
    "a browser above still checks that the page loads math from the site only",
)
def test_the_page_typesets_math_in_headless_chromium_with_the_network_off(
    site: Path, tmp_path: Path
) -> None:
    browser = _chromium()
    assert browser is not None
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--user-data-dir={tmp_path / 'profile'}",
        # every request that leaves the file system goes to a closed port: offline
        "--proxy-server=http://127.0.0.1:9",
        "--proxy-bypass-list=<-loopback>",
        "--allow-file-access-from-files",
        "--virtual-time-budget=20000",
        "--dump-dom",
        (site / "index.html").as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    dom = proc.stdout
    assert "<body" in dom, proc.stderr[-2000:]
    # every equation typeset by MathJax's CHTML output, none left as TeX
    assert dom.count("<mjx-container") == 4, proc.stderr[-2000:]
    assert "\\(" not in dom
    assert "\\[" not in dom
    assert "<mjx-merror" not in dom  # no TeX error (e.g. an extension that did not load)
