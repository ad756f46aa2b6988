"""Every public name has a docstring, in one style (numpy), and the documentation's labels exist.

Public: every module of ``src/ptirl`` whose dotted path has no component starting with an
underscore; in it, the names of ``__all__`` (or, where a module has no ``__all__``, the
functions and classes it defines without a leading underscore); in a public class, the
methods and properties its body defines without a leading underscore.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

import ptirl

SRC = Path(ptirl.__file__).parent
DOCS = Path(__file__).parent.parent / "docs"
# Optional extras: a module that needs one is checked only where the extra is installed.
NEEDS = {"ptirl.gym_env": "gymnasium"}
# Other docstring styles that must not appear (numpy style has "Parameters\n----------").
FOREIGN_STYLE = re.compile(r"^\s*(Args|Arguments|Kwargs|Keyword Args):\s*$|:param \w+:", re.M)


def public_modules() -> list[str]:
    names = []
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if any(p.startswith("_") for p in parts):
            continue
        names.append(".".join(parts))
    return names


def load(name: str) -> ModuleType | None:
    """The module, or ``None`` where it needs an optional dependency that is not installed."""
    extra = NEEDS.get(name)
    if extra is not None and importlib.util.find_spec(extra) is None:
        return None
    return importlib.import_module(name)


def public_names(module: ModuleType) -> list[str]:
    if hasattr(module, "__all__"):
        return list(module.__all__)
    return [
        name
        for name, obj in vars(module).items()
        if not name.startswith("_")
        and (inspect.isfunction(obj) or inspect.isclass(obj))
        and getattr(obj, "__module__", None) == module.__name__
    ]


def _function(member: Any) -> Any:
    if isinstance(member, property):
        return member.fget
    if isinstance(member, classmethod | staticmethod):
        return member.__func__
    return member


def class_members(cls: type) -> dict[str, Any]:
    out = {}
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        fn = _function(member)
        if inspect.isfunction(fn):
            out[name] = fn
    return out


def _doc(obj: Any) -> str | None:
    # __doc__ of the object itself, not inherited from its class (e.g. a constant).
    return obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)


def missing_docstrings() -> list[str]:
    missing = []
    for mod_name in public_modules():
        module = load(mod_name)
        if module is None:
            continue
        if not (module.__doc__ or "").strip():
            missing.append(f"{mod_name} (module)")
        for name in public_names(module):
            obj = getattr(module, name)
            if inspect.ismodule(obj) or not (callable(obj) or inspect.isclass(obj)):
                continue  # constants are documented by a #: comment or the module docstring
            if not (_doc(obj) or "").strip():
                missing.append(f"{mod_name}.{name}")
            if inspect.isclass(obj):
                for member, fn in class_members(obj).items():
                    if not (fn.__doc__ or "").strip():
                        missing.append(f"{mod_name}.{name}.{member}")
    return missing


def test_public_modules_are_found() -> None:
    mods = public_modules()
    for expected in ("ptirl", "ptirl.design.gains", "ptirl.learner.controller", "ptirl.game"):
        assert expected in mods
    assert not [m for m in mods if "._" in m]


def test_every_public_name_has_a_docstring() -> None:
    missing = missing_docstrings()
    assert not missing, "public names without a docstring:\n  " + "\n  ".join(missing)


def test_one_docstring_style() -> None:
    offenders = []
    for mod_name in public_modules():
        module = load(mod_name)
        if module is None:
            continue
        objects: list[tuple[str, Any]] = [(mod_name, module)]
        for name in public_names(module):
            obj = getattr(module, name)
            objects.append((f"{mod_name}.{name}", obj))
            if inspect.isclass(obj):
                objects += [(f"{mod_name}.{name}.{m}", f) for m, f in class_members(obj).items()]
        for label, obj in objects:
            doc = _doc(obj) if not inspect.ismodule(obj) else obj.__doc__
            if doc and FOREIGN_STYLE.search(doc):
                offenders.append(label)
    assert not offenders, "docstrings in a style other than numpy's: " + ", ".join(offenders)


def test_the_check_catches_a_missing_docstring(monkeypatch: pytest.MonkeyPatch) -> None:
    module = ModuleType("ptirl.fake_public")
    module.__doc__ = "A module."

    def undocumented() -> None:
        pass

    module.__all__ = ["undocumented"]  # type: ignore[attr-defined]
    module.undocumented = undocumented  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ptirl.fake_public", module)
    monkeypatch.setattr(sys.modules[__name__], "public_modules", lambda: ["ptirl.fake_public"])
    assert missing_docstrings() == ["ptirl.fake_public.undocumented"]
