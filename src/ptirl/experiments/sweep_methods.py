"""``ptirl sweep --method LAW[:GAIN]`` values as the sweep's ``[[sweep.methods]]`` tables."""

from __future__ import annotations

from typing import Any

__all__ = ["method_tables", "parse_method"]


def parse_method(text: str) -> dict[str, Any]:
    """``"LAW"`` or ``"LAW:GAIN"`` → a ``MethodSpec`` table (validated by the sweep)."""
    law, sep, gain = text.partition(":")
    out: dict[str, Any] = {"law": law.strip()}
    if sep:
        try:
            out["gain"] = float(gain)
        except ValueError:
            raise ValueError(
                f"--method {text!r}: the gain after ':' must be a number, e.g. fixed_time:1000"
            ) from None
    return out


def method_tables(texts: list[str]) -> list[dict[str, Any]]:
    """``ptirl sweep --method`` values → ``MethodSpec`` tables; a law given more than once (with
    different gains) is labelled by its text, e.g. ``gradient:100``, so labels differ."""
    tables = [parse_method(t) for t in texts]
    laws = [t["law"] for t in tables]
    for text, table in zip(texts, tables, strict=True):
        if laws.count(table["law"]) > 1:
            table["name"] = text.strip()
    return tables
