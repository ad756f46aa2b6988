"""A griffe extension: render ptirl's Sphinx-style roles in mkdocstrings' Markdown.

ptirl's numpy-style docstrings use the reST roles that read well in ``help()`` and IDEs:
``:func:`ptirl.design.design```, ``:class:`Game```, ``:math:`\\alpha_c``` and
``.. math::`` blocks. mkdocstrings renders docstrings as Markdown, so this extension rewrites
them while griffe loads the package:

* ``:func:``, ``:class:``, ``:meth:``, ``:mod:``, ``:data:``, ``:attr:``, ``:exc:`` become
  optional autorefs cross-references (a link where the target is documented, plain code
  otherwise); a relative name is resolved in the scope of the object that cites it, and a
  leading ``~`` shows only the last component;
* ``:math:`x``` becomes ``\\(x\\)`` and a ``.. math::`` block becomes ``\\[ … \\]``, which
  ``pymdownx.arithmatex`` hands to MathJax.
"""

from __future__ import annotations

import html
import re
import textwrap
from typing import Any

import griffe

ROLE = re.compile(r":(func|class|meth|mod|data|attr|exc|obj):`(~?)([^`<>]+?)`")
MATH = re.compile(r":math:`([^`]+)`")
MATH_BLOCK = re.compile(
    r"^(?P<indent>[ \t]*)\.\. math::[ \t]*\n(?P<body>(?:(?P=indent)[ \t]+.*\n|[ \t]*\n)+)", re.M
)


def _resolve(obj: griffe.Object, name: str) -> str:
    if name.startswith("ptirl"):
        return name
    head, _, rest = name.lstrip(".").partition(".")
    scope: Any = obj
    while scope is not None:
        try:
            path = scope.resolve(head)
        except Exception:  # griffe raises NameResolutionError for an unknown name
            scope = scope.parent
            continue
        return f"{path}.{rest}" if rest else path
    return name


def _xref(obj: griffe.Object, match: re.Match[str]) -> str:
    short, name = match.group(2), match.group(3).strip()
    target = _resolve(obj, name)
    shown = name.rsplit(".", 1)[-1] if short else name
    return (
        f'<autoref identifier="{html.escape(target)}" optional>'
        f"<code>{html.escape(shown)}</code></autoref>"
    )


def _math_block(match: re.Match[str]) -> str:
    indent = match.group("indent")
    body = textwrap.dedent(match.group("body")).strip("\n")
    inner = textwrap.indent(body, indent)
    return f"{indent}\\[\n{inner}\n{indent}\\]\n\n"


def convert(obj: griffe.Object, text: str) -> str:
    """The docstring ``text`` of ``obj`` with its roles and math rewritten."""
    text = MATH_BLOCK.sub(_math_block, text + ("\n" if not text.endswith("\n") else ""))
    text = MATH.sub(lambda m: f"\\({m.group(1)}\\)", text)
    return ROLE.sub(lambda m: _xref(obj, m), text).rstrip("\n")


class SphinxRoles(griffe.Extension):
    """Rewrite the roles of every docstring once the whole package is loaded."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        def visit(obj: griffe.Object) -> None:
            if obj.docstring is not None:
                obj.docstring.value = convert(obj, obj.docstring.value)
            for member in obj.members.values():
                if not member.is_alias:
                    visit(member)  # type: ignore[arg-type]

        visit(pkg)
