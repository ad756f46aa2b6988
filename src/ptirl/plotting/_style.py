"""Shared pieces of the figures: labels and units, time marks, bound lines, curve styles,
saving. Package-internal."""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

# isort: split
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

#: The two-link manipulator's state ``(q1, q2, q̇1, q̇2)`` with units (the built-in plant).
STATE_LABELS = ("$q_1$ [rad]", "$q_2$ [rad]", r"$\dot q_1$ [rad/s]", r"$\dot q_2$ [rad/s]")
#: The manipulator's input unit (joint torques).
INPUT_UNIT = "N·m"

#: One time mark: ``(time [s], legend label)``; a span: ``(start, end, legend label)``.
Mark = tuple[float, str]
Span = tuple[float, float, str]

_UNIT = re.compile(r"\s*\[([^\]]+)\]\s*$")


def plant_labels(plant_model: str | None, n_state: int) -> tuple[tuple[str, ...], str | None]:
    """State labels (with units where known) and the input unit for a plant.

    ``plant_model`` is the scenario's ``plant.model``: ``"manipulator"`` gives
    :data:`STATE_LABELS` and N·m; any other plant ``x_1 … x_n`` without units (ptirl does not
    know them). ``None`` (not said) keeps the manipulator's labels for a 4-state plant.
    """
    manipulator = plant_model == "manipulator" or plant_model is None
    if manipulator and n_state == len(STATE_LABELS):
        return STATE_LABELS, INPUT_UNIT
    return tuple(f"$x_{{{i + 1}}}$" for i in range(n_state)), None


def plant_units(plant_model: str | None) -> tuple[str | None, str | None]:
    """The units of ``‖x‖`` and of ``u`` for a plant (see :func:`plant_labels`): the
    manipulator's ``("rad, rad/s", "N·m")`` for ``"manipulator"`` or ``None``, else none."""
    if plant_model in (None, "manipulator"):
        return ", ".join(u for u, _ in _unit_groups(STATE_LABELS) if u), INPUT_UNIT
    return None, None


def _split_unit(label: str) -> tuple[str, str | None]:
    m = _UNIT.search(label)
    return (label[: m.start()], m.group(1)) if m else (label, None)


def _unit_groups(labels: Sequence[str]) -> list[tuple[str | None, list[int]]]:
    """State indices grouped by unit, in order of first appearance."""
    groups: dict[str | None, list[int]] = {}
    for i, lab in enumerate(labels):
        groups.setdefault(_split_unit(lab)[1], []).append(i)
    return list(groups.items())


def _norm_label(labels: Sequence[str]) -> str:
    units = [u for u, _ in _unit_groups(labels) if u is not None]
    if not units:
        return r"$\|x\|_2$"
    return rf"$\|x\|_2$ [{', '.join(units)}]"


def _get(obj: Any, key: str) -> float | None:
    value = obj.get(key) if isinstance(obj, Mapping) else getattr(obj, key, None)
    if value is None:
        return None
    value = float(value)
    return value if np.isfinite(value) else None


def design_marks(design: Any, *, deadline: bool = False) -> list[Mark]:
    """The phase ends of the deadline allocation ``T_p = T_E + T_W + T + T_X``
    (``eq:deadline_allocation``) as time marks: ``T_E`` (stack informative) and ``T_E + T_W``
    (critic settled), and ``T_p`` with ``deadline=True``.

    ``design``: a :class:`ptirl.design.DesignResult` or its dict (``summary.json``'s
    ``"design"``); missing times are left out.
    """
    if design is None:
        return []
    T_E, T_W, T_p = (_get(design, k) for k in ("T_E", "T_W", "T_p"))
    marks: list[Mark] = []
    if T_E is not None:
        marks.append((T_E, f"$T_E$ = {T_E:.3g} s (allotted: data informative)"))
        if T_W is not None:
            marks.append((T_E + T_W, f"$T_E + T_W$ = {T_E + T_W:.3g} s (allotted: critic settled)"))
    if deadline and T_p is not None:
        marks.append((T_p, f"$T_p$ = {T_p:g} s"))
    return marks


def design_spans(design: Any) -> list[Span]:
    """The closed-loop horizon ``[T_p − T_X, T_p]`` (``eq:deadline_allocation``) as a span."""
    if design is None:
        return []
    T_X, T_p = _get(design, "T_X"), _get(design, "T_p")
    if T_X is None or T_p is None:
        return []
    return [(T_p - T_X, T_p, f"$T_X$ = {T_X:.3g} s (allotted: closed loop settles)")]


def exogenous_bounds(assumptions: Mapping[str, Any] | None) -> dict[str, float | None]:
    """``{"attack_bound": ā, "disturbance_bound": d̄}`` from a run's ``assumptions`` (the
    bounds the design assumed; ``None`` where unknown or infinite)."""
    out: dict[str, float | None] = {}
    for key in ("attack_bound", "disturbance_bound"):
        entry = (assumptions or {}).get(key) or {}
        out[key] = _get(entry, "assumed") if isinstance(entry, Mapping) else None
    return out


def _mark_deadline(ax: plt.Axes, deadline: float | None) -> None:
    if deadline is not None:
        ax.axvline(deadline, color="k", ls="--", lw=0.9, label=f"$T_p$ = {deadline:g} s")


def _mark_phases(
    ax: plt.Axes,
    marks: Sequence[Mark] = (),
    spans: Sequence[Span] = (),
    deadline: float | None = None,
) -> None:
    """Design times: shaded spans, then marks (dotted, dash-dotted, ...), then ``T_p``."""
    for a, b, label in spans:
        ax.axvspan(a, b, color="tab:green", alpha=0.08, lw=0, label=label)
    _mark_times(ax, marks, styles=(":", "-.", (0, (5, 2, 1, 2))), color="0.35")
    _mark_deadline(ax, deadline)


def draw_state_panels(
    axes: Iterable[plt.Axes],
    t: np.ndarray,
    x: np.ndarray,
    labels: Sequence[str],
    groups: Sequence[tuple[str | None, list[int]]],
    *,
    marks: Sequence[Mark],
    spans: Sequence[Span],
    deadline: float | None,
    fontsize: float,
) -> None:
    """Draw the states ``x`` (``(len(t), n)``) on ``axes``, one axis per unit group of
    :func:`_unit_groups`, with the design times and ``T_p`` and a one-row legend."""
    for ax, (unit, idx) in zip(axes, groups, strict=True):
        for i in idx:
            ax.plot(t, x[:, i], color=f"C{i}", label=_split_unit(labels[i])[0])
        _mark_phases(ax, marks, spans, deadline)
        ax.set_ylabel(f"state [{unit}]" if unit else "state")
        handles, names = ax.get_legend_handles_labels()
        ax.legend(handles[: len(idx)], names[: len(idx)], ncol=len(idx), fontsize=fontsize)


def draw_norm_panel(
    ax: plt.Axes,
    t: np.ndarray,
    state_norm: np.ndarray,
    labels: Sequence[str],
    *,
    r_x: float | None,
    marks: Sequence[Mark],
    spans: Sequence[Span],
    deadline: float | None,
    fontsize: float,
) -> None:
    """Draw ``‖x‖`` on a log scale on ``ax`` (floored at 1e-12) with ``r_x`` (when given),
    the design times and ``T_p``; the time axis is labelled."""
    ax.semilogy(t, np.maximum(state_norm, 1e-12), label=r"$\|x\|_2$")
    if r_x is not None:
        ax.axhline(r_x, color="tab:red", ls="--", lw=1.0, label=f"$r_x$ = {r_x:g}")
    _mark_phases(ax, marks, spans, deadline)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(_norm_label(labels))
    ax.legend(fontsize=fontsize, loc="upper right")


def _bound_lines(
    ax: plt.Axes, bounds: Sequence[float], symbol: str, unit: str | None, *, both: bool = True
) -> None:
    """``±bound`` lines, labelled once in the legend and at the right end inside the frame."""
    values = sorted({float(v) for v in bounds if np.isfinite(v)})
    suffix = f" {unit}" if unit else ""
    for i, b in enumerate(values):
        sym = symbol if len(values) == 1 else f"{symbol[:-1]}_{{{i + 1}}}$"
        pm = r"$\pm$" if both else ""
        ax.axhline(b, color="tab:red", ls="--", lw=1.0, label=f"{pm}{sym} = {b:g}{suffix}")
        ax.text(
            1.0,
            b,
            f"+{sym} " if both else f"{sym} ",
            color="tab:red",
            fontsize=8,
            ha="right",
            va="bottom",
            transform=ax.get_yaxis_transform(),
        )
        if both:
            ax.axhline(-b, color="tab:red", ls="--", lw=1.0)
            ax.text(
                1.0,
                -b,
                f"−{sym} ",
                color="tab:red",
                fontsize=8,
                ha="right",
                va="top",
                transform=ax.get_yaxis_transform(),
            )


def _symmetric_limits(ax: plt.Axes, values: np.ndarray, bounds: Sequence[float]) -> None:
    """y limits that hold the curves and ``±bound`` with a margin (bounds inside the frame)."""
    finite = [abs(float(b)) for b in bounds if np.isfinite(b)]
    v = np.abs(values[np.isfinite(values)])
    top = max([*finite, float(v.max()) if v.size else 0.0, 1e-12])
    ax.set_ylim(-1.18 * top, 1.18 * top)


def save_figure(fig: Figure, out: Path, stem: str) -> list[str]:
    """Write ``fig`` as ``stem.png`` (120 dpi) and ``stem.pdf`` into ``out``; close it."""
    names = [f"{stem}.png", f"{stem}.pdf"]
    fig.savefig(out / names[0], dpi=120)
    # The layout found for the PNG holds for the PDF (same size, in figure units): freezing it
    # skips a second constrained-layout pass, which costs more than drawing the figure.
    fig.set_layout_engine("none")
    fig.savefig(out / names[1])
    plt.close(fig)
    return names


def _thin(n: int, max_points: int = 2500, *, log: bool = False) -> np.ndarray:
    """Indices of at most about ``max_points`` of ``n`` samples (all ends kept) for drawing:
    uniform, or geometric for a log time axis. Keeps the PDF files small."""
    if n <= max_points:
        return np.arange(n)
    if log:
        idx = np.geomspace(1, n - 1, max_points).astype(int)
    else:
        idx = np.arange(0, n, -(-n // max_points))
    return np.unique(np.concatenate([[0], idx, [n - 1]]))


def _mark_times(
    ax: plt.Axes,
    marks: Sequence[Mark],
    *,
    styles: Sequence[Any] = ("--", "-.", ":"),
    color: str = "k",
) -> None:
    for i, (t, label) in enumerate(marks):
        ax.axvline(t, color=color, ls=styles[i % len(styles)], lw=0.9, label=label)


def _state_labels(n: int) -> tuple[str, ...]:
    return STATE_LABELS if n == 4 else tuple(f"$x_{i + 1}$" for i in range(n))


CURVE_STYLES: tuple[Any, ...] = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))
#: Markers of the curves of a comparison panel, in order (drawn sparsely).
CURVE_MARKERS = ("", "o", "s", "^", "v", "D")


#: Colours of the curves of a comparison panel: the default cycle less red, which marks the
#: bounds (r_x, ±ū).
CURVE_COLORS = ("C0", "C1", "C2", "C4", "C5", "C6", "C7", "C8", "C9")


def _curve_style(i: int) -> dict[str, Any]:
    return {
        "color": CURVE_COLORS[i % len(CURVE_COLORS)],
        "ls": CURVE_STYLES[i % len(CURVE_STYLES)],
        "marker": CURVE_MARKERS[i % len(CURVE_MARKERS)] or None,
        "markevery": 0.1 + 0.013 * i,
        "ms": 3.5,
        "mfc": "none",
    }


#: Most curves of a panel whose legend is drawn inside the axes.
LEGEND_INSIDE_MAX = 5
