"""Input validation shared by every layer.

Validation raises :class:`ValueError` naming the parameter, its value and the allowed
range; never ``assert`` (stripped under ``python -O``).
"""

from __future__ import annotations

import importlib
import math
import numbers
from typing import Any

import numpy as np


def _fmt_interval(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    return f"{left}{lo}, {hi}{right}"


def check_real(
    name: str,
    value: Any,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = True,
    high_open: bool = True,
    allow_inf: bool = False,
) -> float:
    """Return ``value`` as a finite float inside the interval, or raise ``ValueError``.

    ``low_open``/``high_open`` say whether the bound itself is excluded; ``allow_inf``
    admits ±inf when the interval contains it.

    >>> check_real("chi", 0.3, low=0.0, high=1.0)
    0.3
    >>> check_real("chi", 1.0, low=0.0, high=1.0)
    Traceback (most recent call last):
    ...
    ValueError: chi = 1 is outside its allowed range (0, 1)
    """
    interval = _fmt_interval(low, high, low_open, high_open)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} = {value!r} is not a real number; allowed range {interval}"
        ) from None
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ValueError(f"{name} = {x:g} is not finite; allowed range {interval}")
    bad_low = low is not None and (x <= low if low_open else x < low)
    bad_high = high is not None and (x >= high if high_open else x > high)
    if bad_low or bad_high:
        raise ValueError(f"{name} = {x:g} is outside its allowed range {interval}")
    return x


def check_positive(name: str, value: Any) -> float:
    """Finite and strictly positive."""
    return check_real(name, value, low=0.0)


def check_unit_open(name: str, value: Any) -> float:
    """Finite and inside the open interval (0, 1)."""
    return check_real(name, value, low=0.0, high=1.0)


def check_int(name: str, value: Any, *, low: int) -> int:
    """An integer ``>= low``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} = {value!r} is not an integer; allowed range [{low}, inf)")
    n = int(value)
    if n < low:
        raise ValueError(f"{name} = {n} is outside its allowed range [{low}, inf)")
    return n


def import_attribute(path: str, *, what: str, allowed: str) -> tuple[Any, str]:
    """Import ``"package.module:name"`` and return ``(object, name)``, or raise ``ValueError``.

    ``what`` names the path in messages (``"plant"``, ``"signal"``); ``allowed`` is the form
    shown for a malformed path (``"'package.module:ClassName'"``). A path without ``:``, a
    module that cannot be imported and a missing attribute each raise with the path named.
    """
    module_name, sep, attr = path.partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"{what} path {path!r}; allowed: {allowed}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(
            f"{what} path {path!r}: cannot import module {module_name!r}: {exc}"
        ) from exc
    try:
        obj = getattr(module, attr)
    except AttributeError:
        raise ValueError(
            f"{what} path {path!r}: module {module_name!r} has no attribute {attr!r}"
        ) from None
    return obj, attr


def check_finite_array(name: str, value: np.ndarray) -> np.ndarray:
    """Return ``value`` made read-only if every entry is finite, or raise ``ValueError``.

    The message names ``name`` and lists the entries.
    """
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{name} = {value.tolist()} has non-finite entries; allowed: finite")
    value.setflags(write=False)
    return value
