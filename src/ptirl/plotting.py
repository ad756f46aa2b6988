"""Figures: the only module that imports matplotlib (non-interactive ``Agg`` backend).

Functions take data (a :class:`ptirl.simulate.Trajectory` and the few numbers to mark) and
return a ``matplotlib.figure.Figure``; :func:`save_run_figures` writes PNG files.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import matplotlib

matplotlib.use("Agg")

# isort: split
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ptirl.simulate import Trajectory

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


def plot_states(
    traj: Trajectory,
    *,
    deadline: float | None = None,
    r_x: float | None = None,
    marks: Sequence[Mark] = (),
    spans: Sequence[Span] = (),
    state_labels: Sequence[str] | None = None,
) -> Figure:
    """States against time, one panel per unit (rad, rad/s, ...), and ‖x‖ on a log scale with
    ``r_x``; the design times (``marks``, ``spans``, e.g. :func:`design_marks`) and ``T_p``
    drawn on every panel, labelled in the ‖x‖ panel's legend."""
    n = traj.x.shape[1]
    labels = list(state_labels) if state_labels is not None else list(_state_labels(n))
    groups = _unit_groups(labels)
    fig, axes = plt.subplots(
        len(groups) + 1,
        1,
        figsize=(7.5, 2.3 * len(groups) + 3.0),
        sharex=True,
        constrained_layout=True,
        gridspec_kw={"height_ratios": [1.0] * len(groups) + [1.3]},
    )
    for ax, (unit, idx) in zip(axes[:-1], groups, strict=True):
        for i in idx:
            ax.plot(traj.t, traj.x[:, i], color=f"C{i}", label=_split_unit(labels[i])[0])
        _mark_phases(ax, marks, spans, deadline)
        ax.set_ylabel(f"state [{unit}]" if unit else "state")
        handles, names = ax.get_legend_handles_labels()
        ax.legend(handles[: len(idx)], names[: len(idx)], ncol=len(idx), fontsize=8)
    axn = axes[-1]
    axn.semilogy(traj.t, np.maximum(traj.state_norm, 1e-12), label=r"$\|x\|_2$")
    if r_x is not None:
        axn.axhline(r_x, color="tab:red", ls="--", lw=1.0, label=f"$r_x$ = {r_x:g}")
    _mark_phases(axn, marks, spans, deadline)
    axn.set_xlabel("time [s]")
    axn.set_ylabel(_norm_label(labels))
    axn.legend(fontsize=7, loc="upper right")
    return fig


def plot_controls(
    traj: Trajectory,
    u_bar: Sequence[float],
    *,
    deadline: float | None = None,
    marks: Sequence[Mark] = (),
    spans: Sequence[Span] = (),
    attack_bound: float | None = None,
    input_unit: str | None = INPUT_UNIT,
) -> Figure:
    """Applied inputs with the bounds ±ū (top) and the FDI attack ``a(t)`` that enters with
    them, ``ẋ = f + g(u + a) + k d``, with its norm and the assumed bound ā (bottom)."""
    fig, (ax, axa) = plt.subplots(
        2,
        1,
        figsize=(9.5, 5.6),
        sharex=True,
        constrained_layout=True,
        gridspec_kw={"height_ratios": [1.4, 1.0]},
    )
    unit = f" [{input_unit}]" if input_unit else ""
    for j in range(traj.u.shape[1]):
        ax.plot(traj.t, traj.u[:, j], color=f"C{j}", label=f"$u_{{{j + 1}}}$")
    _bound_lines(ax, u_bar, r"$\bar u$", input_unit)
    _symmetric_limits(ax, traj.u, u_bar)
    _mark_phases(ax, marks, spans, deadline)
    ax.set_ylabel(f"applied input $u${unit}")
    ax.set_title(r"applied input $u$ and its bounds $\pm\bar u$", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    a = np.asarray(traj.a, dtype=float)
    for j in range(a.shape[1]):
        axa.plot(traj.t, a[:, j], color=f"C{j}", lw=0.9, label=f"$a_{{{j + 1}}}$")
    if a.size and np.any(a != 0):
        axa.plot(traj.t, np.linalg.norm(a, axis=1), color="k", lw=0.8, label=r"$\|a\|_2$")
        axa.set_title("FDI attack $a(t)$ on the input channels", fontsize=10)
    else:
        axa.set_title("FDI attack: none ($a \\equiv 0$)", fontsize=10)
    if attack_bound is not None and np.isfinite(attack_bound):
        axa.axhline(
            attack_bound,
            color="tab:red",
            ls="--",
            lw=1.0,
            label=rf"$\bar a$ = {attack_bound:.3g}{' ' + input_unit if input_unit else ''}"
            r" (bound on $\|a\|$)",
        )
    _symmetric_limits(axa, a, [attack_bound] if attack_bound is not None else [])
    _mark_phases(axa, (), (), deadline)
    axa.set_xlabel("time [s]")
    axa.set_ylabel(f"attack $a${unit}")
    axa.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


_FACTOR = re.compile(r"([A-Za-z]+)(\d*)(?:\^([0-9.]+))?")


def math_label(label: str) -> str:
    """A basis label as math text: ``"x1^2"`` → ``$x_{1}^{2}$``, ``"x1*x3"`` → ``$x_{1} x_{3}$``,
    ``"rbf3"`` → ``$\\mathrm{rbf}_{3}$``; anything else unchanged."""
    factors = label.split("*")
    parts = []
    for f in factors:
        m = _FACTOR.fullmatch(f)
        if m is None:
            return label
        name, idx, power = m.groups()
        name = name if len(name) == 1 else rf"\mathrm{{{name}}}"
        parts.append(name + (f"_{{{idx}}}" if idx else "") + (f"^{{{power}}}" if power else ""))
    return "$" + r"\,".join(parts) + "$"


def _time_symlog(ax: plt.Axes, t: np.ndarray) -> str:
    """A symmetric-log time axis: linear from 0 (kept) to ten samples, logarithmic beyond;
    returns the axis label."""
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    linthresh = max(10.0 * dt, 1e-6)
    ax.set_xscale("symlog", linthresh=linthresh, linscale=0.6)
    ax.set_xlim(0.0, float(t[-1]) if len(t) else 1.0)
    return f"time [s] (linear to {linthresh:g} s, logarithmic beyond)"


def plot_weights(
    traj: Trajectory,
    labels: Sequence[str],
    *,
    deadline: float | None = None,
    marks: Sequence[Mark] = (),
    spans: Sequence[Span] = (),
) -> Figure:
    """Critic weights: ``Ŵ_i(t)`` (top) and their motion ``Ŵ_i(t) − Ŵ_i(0)`` (bottom, the
    scale on which a warm-started critic's changes show), on a time axis that keeps ``t = 0``
    and spreads the fast first transient; the design times and ``T_p`` marked."""
    fig, (ax, axd) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, constrained_layout=True)
    w = np.asarray(traj.weights, dtype=float)
    show = len(labels) <= 12
    for i in range(w.shape[1]):
        lab = math_label(labels[i]) if show and i < len(labels) else None
        ax.plot(traj.t, w[:, i], lw=0.9, color=f"C{i % 10}", label=lab)
        axd.plot(traj.t, w[:, i] - w[0, i], lw=0.9, color=f"C{i % 10}")
    xlabel = _time_symlog(axd, np.asarray(traj.t))
    for a in (ax, axd):
        _mark_phases(a, marks, spans, deadline)
    ax.set_ylabel(r"$\hat W_i(t)$")
    ax.set_title(r"critic weights $\hat W_i$ (legend: basis function $\phi_i$)", fontsize=10)
    axd.set_ylabel(r"$\hat W_i(t) - \hat W_i(0)$")
    axd.axhline(0.0, color="0.6", lw=0.6)
    axd.set_xlabel(xlabel)
    if show:
        ax.legend(ncol=1, fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def plot_sigma_min(
    traj: Trajectory,
    sigma_req: float,
    *,
    bank_sigma: float | None = None,
    growth: np.ndarray | None = None,
    deadline: float | None = None,
) -> Figure:
    """σ_min of the replay stack with σ_req marked.

    A stack that changes during the run: σ_min against time. A stack fixed from ``t = 0``
    (a data bank collected before the run, ``bank_sigma`` its σ_min): with ``growth`` (σ_min
    as the bank's windows were added) that curve against the window count, otherwise the one
    value at ``t = 0`` and a note that it holds for the whole run, instead of a flat line.
    """
    fig, ax = plt.subplots(figsize=(7.5, 3.4), constrained_layout=True)
    sig = np.where(np.isfinite(traj.sigma_min), traj.sigma_min, np.nan)
    finite = sig[np.isfinite(sig)]
    fixed = bank_sigma is not None or (finite.size > 1 and float(np.ptp(finite)) == 0.0)
    req = rf"$\sigma_{{req}}$ = {sigma_req:g}"
    if fixed and growth is not None:
        g = np.asarray(growth, dtype=float)
        j = np.arange(1, len(g) + 1)
        ax.semilogy(j[g > 0], g[g > 0], lw=1.0, label=r"$\sigma_{\min}(\bar\Omega)$")
        ax.axhline(sigma_req, color="tab:red", ls="--", lw=1.0, label=req)
        ax.set_xlabel("windows in the data bank as it was selected (before t = 0)")
        ax.set_title("replay stack fixed from t = 0: σ_min as the bank was selected", fontsize=10)
    elif fixed:
        value = float(bank_sigma) if bank_sigma is not None else float(finite[0])
        t_end = float(traj.t[-1]) if len(traj.t) else 0.0
        ax.semilogy(
            [0.0],
            [value],
            "o",
            ms=7,
            label=rf"$\sigma_{{\min}}(\bar\Omega)$ = {value:.3g} at t = 0 (fixed)",
        )
        ax.axhline(sigma_req, color="tab:red", ls="--", lw=1.0, label=req)
        ax.set_xlim(-0.05 * max(t_end, 1.0), max(t_end, 1.0))
        ax.set_ylim(min(value, sigma_req) / 3, max(value, sigma_req) * 3)
        ax.text(
            0.5,
            0.5,
            "replay stack fixed from t = 0 (data bank collected before the run):\n"
            f"σ_min = {value:.3g} for all t in [0, {t_end:g}] s, "
            f"{'≥' if value >= sigma_req else '<'} σ_req = {sigma_req:g}",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=9,
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.6"},
        )
        ax.set_xlabel("time [s]")
        ax.set_title("σ_min of the replay stack: constant during the run", fontsize=10)
    else:
        ax.semilogy(traj.t, sig, label=r"$\sigma_{\min}(\bar\Omega)$")
        ax.axhline(sigma_req, color="tab:red", ls="--", lw=1.0, label=req)
        _mark_deadline(ax, deadline)
        ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\sigma_{\min}(\bar\Omega)$")
    ax.legend(fontsize=8, loc="lower right")
    return fig


def save_run_figures(
    out: Path,
    traj: Trajectory,
    *,
    labels: Sequence[str],
    u_bar: Sequence[float],
    deadline: float,
    r_x: float,
    sigma_req: float,
    bank_sigma: float | None,
    summary: Mapping[str, Any] | None = None,
    plant_model: str | None = None,
) -> list[str]:
    """Write the run's PNG figures into ``out``; return the file names.

    ``summary`` (the run's ``summary.json`` dict): its ``"design"`` times are marked
    (:func:`design_marks`, :func:`design_spans`) and its ``"assumptions"`` give ā
    (:func:`exogenous_bounds`). ``plant_model`` (the scenario's ``plant.model``) picks the
    state labels and units (:func:`plant_labels`).
    """
    design = (summary or {}).get("design")
    marks, spans = design_marks(design), design_spans(design)
    state_labels, input_unit = plant_labels(plant_model, traj.x.shape[1])
    bounds = exogenous_bounds((summary or {}).get("assumptions"))
    figs = {
        "states.png": plot_states(
            traj, deadline=deadline, r_x=r_x, marks=marks, spans=spans, state_labels=state_labels
        ),
        "controls.png": plot_controls(
            traj,
            u_bar,
            deadline=deadline,
            marks=marks,
            spans=spans,
            attack_bound=bounds["attack_bound"],
            input_unit=input_unit,
        ),
        "weights.png": plot_weights(traj, labels, deadline=deadline, marks=marks, spans=spans),
        "sigma_min.png": plot_sigma_min(traj, sigma_req, bank_sigma=bank_sigma, deadline=deadline),
    }
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    return list(figs)


# --------------------------------------------------------------------------- reproduction
# Figures of ``ptirl reproduce`` (the paper's Figs.; ptirl.experiments.reproduce).

#: A panel of a comparison figure: (title, deadline T_p, [(curve label, trajectory), ...]).
ComparisonPanel = tuple[str, float, Sequence[tuple[str, Trajectory]]]


class NormCurve(Protocol):
    """Anything with sample times ``t`` and ``state_norm`` (a run, a model-based reference)."""

    @property
    def t(self) -> np.ndarray:
        """Sample times [s], shape ``(n,)``."""
        ...

    @property
    def state_norm(self) -> np.ndarray:
        """``‖x(t_j)‖`` at the sample times, shape ``(n,)``."""
        ...


NormPanel = tuple[str, float, Sequence[tuple[str, NormCurve]]]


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


def plot_weight_groups(
    panels: Sequence[tuple[str, Trajectory, Sequence[tuple[float, str]]]],
    labels: Sequence[str],
    groups: Sequence[tuple[str, Sequence[int]]],
) -> Figure:
    """Critic weights: one column per panel ``(title, trajectory, time marks)``, one row per
    group ``(group title, basis indices)``.

    Each curve is the motion ``Ŵ_i(t) − Ŵ_i(0)`` (the legend gives ``Ŵ_i(0)``), the scale on
    which a warm-started critic's changes show; the time axis keeps ``t = 0`` and spreads the
    fast first transient (linear to ten samples, logarithmic beyond). Basis labels are drawn
    as math (:func:`math_label`); the marks are e.g. ``design_marks(design, deadline=True)``.
    """
    fig, axes = plt.subplots(
        len(groups),
        len(panels),
        figsize=(4.6 * len(panels), 3.1 * len(groups)),
        squeeze=False,
        constrained_layout=True,
    )
    for j, (title, traj, marks) in enumerate(panels):
        sel = _thin(len(traj.t), log=True)
        t = np.asarray(traj.t)[sel]
        w = np.asarray(traj.weights, dtype=float)
        for i, (gname, idx) in enumerate(groups):
            ax = axes[i, j]
            for n, k in enumerate(idx):
                ax.plot(
                    t,
                    w[sel, k] - w[0, k],
                    lw=0.9,
                    color=f"C{n % 10}",
                    label=f"{math_label(labels[k])} ({w[0, k]:.3g})",
                )
            ax.axhline(0.0, color="0.6", lw=0.6)
            xlabel = _time_symlog(ax, np.asarray(traj.t))
            _mark_times(ax, marks, styles=(":", "-.", "--"), color="k")
            ax.set_title(f"{gname}: {title}", fontsize=9)
            ax.set_xlabel(xlabel, fontsize=8)
            ax.set_ylabel(r"$\hat W_i(t) - \hat W_i(0)$")
            ax.legend(
                ncol=2, fontsize=6, loc="best", title=r"$\phi_i$ ($\hat W_i(0)$)", title_fontsize=6
            )
    return fig


def _panel_marks(designs: Sequence[Any] | None, j: int) -> tuple[list[Mark], list[Span]]:
    if designs is None or j >= len(designs):
        return [], []
    return design_marks(designs[j]), design_spans(designs[j])


def plot_states_deadlines(
    panels: Sequence[tuple[str, Trajectory, float]],
    *,
    r_x: float,
    designs: Sequence[Any] | None = None,
    state_labels: Sequence[str] | None = None,
) -> Figure:
    """For each ``(title, trajectory, T_p)``: the states, one row per unit (rad, rad/s), and
    ‖x‖ on a log scale (bottom row) with ``r_x``; ``designs`` (one
    :class:`ptirl.design.DesignResult` per panel) adds ``T_E``, ``T_E + T_W`` and ``T_X``."""
    n_state = panels[0][1].x.shape[1] if panels else 4
    labels = list(state_labels) if state_labels is not None else list(_state_labels(n_state))
    units = _unit_groups(labels)
    fig, axes = plt.subplots(
        len(units) + 1,
        len(panels),
        figsize=(5.2 * len(panels), 2.2 * len(units) + 3.2),
        squeeze=False,
        sharex="col",
        constrained_layout=True,
    )
    for j, (title, traj, deadline) in enumerate(panels):
        marks, spans = _panel_marks(designs, j)
        sel = _thin(len(traj.t))
        for r, (unit, idx) in enumerate(units):
            ax = axes[r, j]
            for i in idx:
                ax.plot(traj.t[sel], traj.x[sel, i], color=f"C{i}", label=_split_unit(labels[i])[0])
            _mark_phases(ax, marks, spans, deadline)
            if r == 0:
                ax.set_title(title)
            ax.set_ylabel(f"state [{unit}]" if unit else "state")
            handles, names = ax.get_legend_handles_labels()
            ax.legend(handles[: len(idx)], names[: len(idx)], ncol=len(idx), fontsize=7)
        axn = axes[-1, j]
        axn.semilogy(traj.t[sel], np.maximum(traj.state_norm[sel], 1e-12), label=r"$\|x\|_2$")
        axn.axhline(r_x, color="tab:red", ls="--", lw=1.0, label=f"$r_x$ = {r_x:g}")
        _mark_phases(axn, marks, spans, deadline)
        axn.set_xlabel("time [s]")
        axn.set_ylabel(_norm_label(labels))
        axn.legend(fontsize=6, loc="upper right")
    return fig


def plot_controls_deadlines(
    panels: Sequence[tuple[str, Trajectory, float]],
    u_bar: Sequence[float],
    *,
    designs: Sequence[Any] | None = None,
    attack_bound: float | None = None,
    input_unit: str | None = INPUT_UNIT,
) -> Figure:
    """For each ``(title, trajectory, T_p)``: the applied inputs with ±ū inside the frame (top)
    and the FDI attack ``a(t)`` with ``‖a‖`` and ā (bottom)."""
    fig, axes = plt.subplots(
        2,
        len(panels),
        figsize=(5.2 * len(panels), 6.2),
        squeeze=False,
        sharex="col",
        constrained_layout=True,
        gridspec_kw={"height_ratios": [1.4, 1.0]},
    )
    unit = f" [{input_unit}]" if input_unit else ""
    for j, (title, traj, deadline) in enumerate(panels):
        marks, spans = _panel_marks(designs, j)
        ax, axa = axes[0, j], axes[1, j]
        sel = _thin(len(traj.t))
        for k in range(traj.u.shape[1]):
            ax.plot(traj.t[sel], traj.u[sel, k], lw=0.9, color=f"C{k}", label=f"$u_{{{k + 1}}}$")
        _bound_lines(ax, u_bar, r"$\bar u$", input_unit)
        _symmetric_limits(ax, traj.u, u_bar)
        _mark_phases(ax, marks, spans, deadline)
        ax.set_title(title)
        ax.set_ylabel(f"applied input $u${unit}")
        # below the +ū line and its label, which sit at the top right
        ax.legend(fontsize=6, loc="upper right", bbox_to_anchor=(1.0, 0.9))
        _draw_attack(axa, traj, sel, attack_bound, input_unit)
        _mark_deadline(axa, deadline)
        axa.set_xlabel("time [s]")
        axa.legend(fontsize=6, loc="lower right", ncol=2)
    return fig


def _draw_attack(
    ax: plt.Axes,
    traj: Trajectory,
    sel: np.ndarray,
    attack_bound: float | None,
    input_unit: str | None,
) -> None:
    a = np.asarray(traj.a, dtype=float)
    t = np.asarray(traj.t)[sel]
    for k in range(a.shape[1]):
        ax.plot(t, a[sel, k], color=f"C{k}", lw=0.8, label=f"$a_{{{k + 1}}}$")
    if a.size and np.any(a != 0):
        ax.plot(t, np.linalg.norm(a[sel], axis=1), color="k", lw=0.8, label=r"$\|a\|_2$")
        ax.set_title("FDI attack $a(t)$ on the input channels", fontsize=9)
    else:
        ax.set_title("FDI attack: none ($a \\equiv 0$)", fontsize=9)
    bounds = [attack_bound] if attack_bound is not None and np.isfinite(attack_bound) else []
    for b in bounds:
        suffix = f" {input_unit}" if input_unit else ""
        ax.axhline(b, color="tab:red", ls="--", lw=1.0, label=rf"$\bar a$ = {b:.3g}{suffix}")
    _symmetric_limits(ax, a, bounds)
    ax.set_ylabel(f"attack $a${f' [{input_unit}]' if input_unit else ''}")


def plot_exogenous(
    traj: Trajectory,
    deadlines: Sequence[float],
    *,
    attack_bound: float | None = None,
    disturbance_bound: float | None = None,
) -> Figure:
    """The FDI attack ``a(t)`` and the torque disturbance ``τ_d(t)`` per channel, their norms
    and the bounds ā, d̄ the design assumes for the norms (``ass:bounded_exogenous``; e.g.
    ``**exogenous_bounds(result.assumptions)``), with the deadlines."""
    fig, (axa, axd) = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    for ax, values, name, sym, bound, bsym in (
        (axa, traj.a, "FDI attack", "a_{", attack_bound, r"\bar a"),
        (axd, traj.d, "torque disturbance", r"\tau_{d,", disturbance_bound, r"\bar d"),
    ):
        sel = _thin(len(traj.t))
        v = np.asarray(values, dtype=float)
        for k in range(v.shape[1]):
            ax.plot(traj.t[sel], v[sel, k], lw=0.8, color=f"C{k}", label=f"${sym}{k + 1}}}$")
        norm_sym = r"\|a\|_2" if bsym == r"\bar a" else r"\|\tau_d\|_2"
        ax.plot(
            traj.t[sel], np.linalg.norm(v[sel], axis=1), color="k", lw=0.8, label=f"${norm_sym}$"
        )
        bounds = [bound] if bound is not None and np.isfinite(bound) else []
        for b in bounds:
            ax.axhline(b, color="tab:red", ls="--", lw=1.0, label=f"${bsym}$ = {b:.3g} N·m")
        _symmetric_limits(ax, v, bounds)
        _mark_times(ax, [(d, f"$T_p$ = {d:g} s") for d in deadlines])
        ax.set_title(name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name} [N·m]")
        ax.legend(fontsize=7, ncol=2, loc="lower right")
    return fig


#: Line styles of the curves of a comparison panel, in order (with the colours, so that
#: curves that lie on each other, e.g. the two baselines, stay apart).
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


def plot_norm_comparison(
    panels: Sequence[NormPanel], *, r_x: float, ymin: float | None = None
) -> Figure:
    """‖x‖ on a log scale, several curves per panel, with ``r_x`` and ``T_p`` marked.

    ``ymin``: lower end of the axis (curves that go below it leave the plot there). With more
    than :data:`LEGEND_INSIDE_MAX` curves in a panel the legend goes to the right of the axes,
    so that it does not hide the curves.
    """
    outside = any(len(curves) > LEGEND_INSIDE_MAX for _, _, curves in panels)
    width = 5 * len(panels) + (4 if outside else 0)
    fig, axes = plt.subplots(
        1, len(panels), figsize=(width, 3.8), squeeze=False, constrained_layout=True
    )
    for j, (title, deadline, curves) in enumerate(panels):
        ax = axes[0, j]
        for i, (label, traj) in enumerate(curves):
            sel = _thin(len(traj.t))
            norm = np.maximum(traj.state_norm[sel], 1e-12)
            ax.semilogy(traj.t[sel], norm, lw=1.0, label=label, **_curve_style(i))
        ax.axhline(r_x, color="tab:red", ls=":", label=f"$r_x$ = {r_x:g}")
        _mark_deadline(ax, deadline)
        if ymin is not None:
            ax.set_ylim(bottom=ymin)
        ax.set_title(title)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(_norm_label(STATE_LABELS))
        if outside:
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        else:
            ax.legend(fontsize=7)
    return fig


def plot_control_comparison(panels: Sequence[ComparisonPanel], u_bar: Sequence[float]) -> Figure:
    """Each input channel (rows) per panel (columns), one curve per method, with ±ū."""
    n_in = max((traj.u.shape[1] for _, _, curves in panels for _, traj in curves), default=1)
    fig, axes = plt.subplots(
        n_in,
        len(panels),
        figsize=(5 * len(panels), 2.8 * n_in),
        squeeze=False,
        sharex="col",
        constrained_layout=True,
    )
    for j, (title, deadline, curves) in enumerate(panels):
        for k in range(n_in):
            ax = axes[k, j]
            for i, (label, traj) in enumerate(curves):
                sel = _thin(len(traj.t))
                ax.plot(traj.t[sel], traj.u[sel, k], lw=0.9, label=label, **_curve_style(i))
            b = float(u_bar[k])
            _bound_lines(ax, [b], r"$\bar u$", INPUT_UNIT)
            _symmetric_limits(ax, np.concatenate([c.u[:, k] for _, c in curves]), [b])
            _mark_deadline(ax, deadline)
            ax.set_title(f"{title}: $u_{k + 1}$", fontsize=9)
            ax.set_ylabel(f"$u_{k + 1}$ [N·m]")
            if k == n_in - 1:
                ax.set_xlabel("time [s]")
            ax.legend(fontsize=6)
    return fig


def plot_sigma_growth(
    curves: Sequence[tuple[str, np.ndarray]], sigma_req: float, *, note: str = ""
) -> Figure:
    """σ_min of the replay stack as it fills, one curve per stack, with ``σ_req`` marked."""
    fig, ax = plt.subplots(figsize=(7, 3.6), constrained_layout=True)
    for label, growth in curves:
        g = np.asarray(growth, dtype=float)
        j = np.arange(1, len(g) + 1)
        ax.semilogy(j[g > 0], g[g > 0], lw=1.0, label=label)
    ax.axhline(sigma_req, color="tab:red", ls=":", label=rf"$\sigma_{{req}}$ = {sigma_req:g}")
    ax.set_xlabel("windows in the replay stack")
    ax.set_ylabel(r"$\sigma_{\min}(\bar\Omega)$")
    if note:
        ax.set_title(note, fontsize=9)
    ax.legend(fontsize=7)
    return fig


# --------------------------------------------------------------------------- sweeps
# Figures of ``ptirl sweep`` (batched studies; the data come from ptirl.experiments.sweep as
# plain columns and dicts, so this module does not import the experiments layer).


#: The x-axis label of the entry-time histograms: the ratio, then what the entry time is.
ENTRY_RATIO_LABEL = (
    r"$t_\mathrm{entry}\,/\,T_p$   ($t_\mathrm{entry}$: the time from which "
    r"$\|x\| \leq r_x$ for the rest of the run)"
)


def _hist_layers(
    ax: plt.Axes, values: Sequence[np.ndarray], labels: Sequence[str], edges: list[float]
) -> None:
    """Overlapping histograms that stay visible: translucent fills (alpha 0.3) under step
    outlines of the same colour, the outlines of later groups dashed."""
    styles = ("-", "--", "-.", ":")
    for i, (v, label) in enumerate(zip(values, labels, strict=True)):
        color = f"C{i % 10}"
        ax.hist(v, bins=edges, histtype="stepfilled", alpha=0.3, color=color, lw=0)
        ax.hist(
            v,
            bins=edges,
            histtype="step",
            lw=1.4,
            color=color,
            ls=styles[i % len(styles)],
            label=label,
        )


def plot_entry_histograms(entry_over_deadline: dict[str, np.ndarray], *, bins: int = 30) -> Figure:
    """Histograms of ``t_entry / T_p``, one per group label (its run count in the legend);
    the deadline at 1.

    Runs that never entered ``r_x`` (NaN) are counted in the legend.
    """
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    finite = [v[np.isfinite(v)] for v in entry_over_deadline.values()]
    top = max([float(np.max(v)) for v in finite if v.size] + [1.5])
    edges = np.linspace(0.0, top * 1.02, bins + 1).tolist()
    labels = [
        f"{label} (n = {v.size} runs; never entered: {int(np.sum(~np.isfinite(v)))})"
        for label, v in entry_over_deadline.items()
    ]
    _hist_layers(ax, finite, labels, edges)
    ax.axvline(1.0, color="k", ls="--", lw=0.9, label=r"$t_\mathrm{entry} = T_p$")
    ax.set_xlabel(ENTRY_RATIO_LABEL, fontsize=9)
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.01), ncol=2)
    return fig


def plot_peak_u_histograms(
    peak_u: dict[str, np.ndarray],
    u_bar: Sequence[float],
    *,
    bins: int = 30,
    input_unit: str | None = INPUT_UNIT,
) -> Figure:
    """Histograms of the peak ``|u|`` of each run, one per group label (its run count in the
    legend), with ``ū`` marked on the u axis and in the frame."""
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    values = [v[np.isfinite(v)] for v in peak_u.values()]
    hi = max(float(max(u_bar)), *[float(np.max(v)) for v in values if v.size])
    lo = min([float(np.min(v)) for v in values if v.size] + [hi])
    # the axis spans the peaks and ū (a run's peak is mostly near ū), not 0 .. ū
    lo = max(0.0, lo - 0.1 * max(hi - lo, 0.05 * hi))
    hi *= 1.02
    edges = np.linspace(lo, hi, bins + 1).tolist()
    labels = [f"{label} (n = {v.size} runs)" for label, v in peak_u.items()]
    _hist_layers(ax, values, labels, edges)
    bars = sorted({float(v) for v in u_bar})
    suffix = f" {input_unit}" if input_unit else ""
    for b in bars:
        ax.axvline(b, color="tab:red", ls="--", lw=1.0, label=rf"$\bar u$ = {b:g}{suffix}")
    ax.set_xlim(lo, hi)
    top = ax.secondary_xaxis("top")
    top.set_xticks(bars, [rf"$\bar u$ = {b:g}" for b in bars])
    top.tick_params(colors="tab:red", labelsize=8)
    unit = f" [{input_unit}]" if input_unit else ""
    ax.set_xlabel(rf"peak $|u_j|$ over the run{unit}")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def plot_compliance(
    curves: Mapping[str, tuple[np.ndarray, ...]], *, fraction: float | None = None
) -> Figure:
    """Fraction of runs that meet the deadline at each ``T_p`` tried, one marker set per label.

    ``curves[label] = (deadlines, fractions)`` or ``(deadlines, fractions, run counts)``; with
    the counts each point is annotated ``met/n``. Points only: the fraction between two
    deadlines tried was not measured, so no line joins them. ``fraction`` (the target) is
    drawn dashed.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.2), constrained_layout=True)
    markers = ("o", "s", "^", "D", "v")
    n_curves = max(len(curves), 1)
    all_t = np.concatenate([np.asarray(c[0], dtype=float) for c in curves.values()] + [np.ones(0)])
    span = float(np.ptp(all_t)) if all_t.size > 1 else 1.0
    for i, (label, data) in enumerate(curves.items()):
        t, f = np.asarray(data[0], dtype=float), np.asarray(data[1], dtype=float)
        counts = np.asarray(data[2], dtype=int) if len(data) > 2 else None
        order = np.argsort(t)
        t, f = t[order], f[order]
        # nudged sideways so that several labels at one deadline stay apart
        x = t + (i - (n_curves - 1) / 2) * 0.015 * max(span, 0.5)
        name = label if counts is None else f"{label} (n = {int(np.max(counts))} runs per $T_p$)"
        ax.plot(
            x,
            f,
            ls="none",
            marker=markers[i % len(markers)],
            ms=7,
            color=f"C{i % 10}",
            label=name,
        )
        if counts is not None:
            counts = counts[order]
            for xi, fi, ni in zip(x, f, counts, strict=True):
                ax.annotate(
                    f"{round(fi * ni):d}/{ni:d}",
                    (xi, fi),
                    textcoords="offset points",
                    xytext=(7, 4 + 11 * i if fi < 0.1 else -12 - 11 * i),
                    fontsize=7,
                    color=f"C{i % 10}",
                )
    if fraction is not None:
        ax.axhline(fraction, color="tab:red", ls="--", lw=0.9, label=f"target {fraction:g}")
    if all_t.size:
        ax.set_xticks(np.unique(all_t))
    ax.set_xlabel("$T_p$ [s] (the deadlines tried)")
    ax.set_ylabel(r"fraction of runs with $t_\mathrm{entry} \leq T_p$")
    ax.set_ylim(-0.04, 1.08)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_feasibility(
    curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    *,
    fraction: float,
    norm_unit: str | None = None,
) -> Figure:
    """The minimum feasible deadline ``T_p,min`` against ``‖x0‖``, one set of points per ``ū``.

    ``curves[label] = (radius, t_min, lower, upper)``: ``t_min`` the smallest deadline that
    met ``fraction`` (NaN where none up to the search's top), ``[lower, upper]`` the final
    bisection bracket (drawn as error bars). Points only (the deadline between two radii
    searched was not measured), each label with its own marker and nudged sideways, so that
    labels with equal results stay apart.
    """
    fig, ax = plt.subplots(figsize=(7.5, 4.2), constrained_layout=True)
    n = max(len(curves), 1)
    markers = ("o", "s", "^", "D", "v")
    radii = np.concatenate([np.asarray(c[0], dtype=float) for c in curves.values()] + [np.ones(0)])
    span = float(np.ptp(radii)) if radii.size > 1 else 1.0
    for i, (label, (r, t, lo, hi)) in enumerate(curves.items()):
        r, t, lo, hi = (np.asarray(a, dtype=float) for a in (r, t, lo, hi))
        err = np.vstack([np.clip(t - lo, 0, None), np.clip(hi - t, 0, None)])
        ok = np.isfinite(t)
        shift = (i - (n - 1) / 2) * 0.015 * max(span, 0.1)
        color = f"C{i % 10}"
        ax.errorbar(
            r[ok] + shift,
            t[ok],
            yerr=err[:, ok],
            fmt=markers[i % len(markers)],
            capsize=3,
            color=color,
            label=label,
        )
        if np.any(~ok):
            tops = ", ".join(f"{v:g}" for v in sorted(set(hi[~ok].tolist())))
            ax.plot(
                r[~ok] + shift,
                hi[~ok],
                "x",
                ms=8,
                mew=1.5,
                color=color,
                label=f"{label}: none met up to {tops} s",
            )
    unit = f" [{norm_unit}]" if norm_unit else ""
    ax.set_xlabel(rf"$\|x_0\|_2${unit}")
    ax.set_ylabel(r"$T_{p,\min}$ [s]")
    ax.set_title(f"smallest deadline met by {100 * fraction:g} % of the runs", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def plot_norm_bands(
    t: np.ndarray,
    norms: dict[str, np.ndarray],
    *,
    r_x: float | None = None,
    deadlines: Mapping[str, float] | None = None,
    norm_unit: str | None = None,
) -> Figure:
    """Median and 5–95 % band of ``‖x(t)‖`` across runs, one band per label (its run count in
    the legend; log scale); the deadlines ``T_p`` of ``deadlines`` (label -> T_p) marked."""
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    for i, (label, n) in enumerate(norms.items()):
        if n.size == 0:
            continue
        with np.errstate(all="ignore"):
            lo, med, hi = np.nanpercentile(n, [5, 50, 95], axis=0)
        color = f"C{i % 10}"
        runs = n.shape[0] if n.ndim > 1 else 1
        ax.semilogy(t, np.maximum(med, 1e-12), color=color, label=f"{label} (n = {runs} runs)")
        band = (np.maximum(lo, 1e-12), np.maximum(hi, 1e-12))
        ax.fill_between(t, *band, alpha=0.15, color=color, lw=0.5, ec=color)
    # one line per deadline (the group labels say which groups it belongs to)
    values = sorted({float(d) for d in (deadlines or {}).values() if np.isfinite(d)})
    _mark_times(ax, [(d, f"$T_p$ = {d:g} s") for d in values], styles=("--", "-.", ":"))
    if r_x is not None:
        ax.axhline(r_x, color="tab:red", ls=":", label=f"$r_x$ = {r_x:g}")
    ax.set_xlabel("time [s]")
    unit = f" [{norm_unit}]" if norm_unit else ""
    ax.set_ylabel(rf"$\|x\|_2${unit} (median, 5–95 % band)")
    ax.legend(fontsize=7)
    return fig


def save_sweep_figures(
    out: Path,
    *,
    runs: dict[str, np.ndarray],
    norm_times: np.ndarray,
    norm_grid: np.ndarray,
    min_deadline: Sequence[dict],
    u_bar: Sequence[float],
    r_x: float,
    fraction: float,
    plant_model: str | None = None,
) -> list[str]:
    """Write the sweep's PNG figures into ``out``; return the file names.

    ``plant_model`` (the scenario's ``plant.model``) gives the units on the axes
    (:func:`plant_units`).

    ``runs``: the per-run columns (``method``, ``deadline``, ``entry_over_deadline``,
    ``max_abs_u``, ``meets_deadline``); ``min_deadline``: the search's rows.
    """
    figs: dict[str, Figure] = {}
    if runs and len(runs.get("method", ())):
        labels = [
            f"{m}, $T_p$ = {t:g} s" for m, t in zip(runs["method"], runs["deadline"], strict=True)
        ]
        groups = {lab: np.asarray([x == lab for x in labels]) for lab in dict.fromkeys(labels)}
        figs["entry_time_hist.png"] = plot_entry_histograms(
            {k: runs["entry_over_deadline"][m] for k, m in groups.items()}
        )
        norm_unit, input_unit = plant_units(plant_model)
        figs["peak_u_hist.png"] = plot_peak_u_histograms(
            {k: runs["max_abs_u"][m] for k, m in groups.items()}, u_bar, input_unit=input_unit
        )
        group_deadline = {lab: float(t) for lab, t in zip(labels, runs["deadline"], strict=True)}
        figs["norm_bands.png"] = plot_norm_bands(
            norm_times,
            {k: norm_grid[m] for k, m in groups.items()},
            r_x=r_x,
            deadlines=group_deadline,
            norm_unit=norm_unit,
        )
        curves = {}
        for method in dict.fromkeys(runs["method"]):
            sel = runs["method"] == method
            ts = np.unique(runs["deadline"][sel])
            met = [np.mean(runs["meets_deadline"][sel & (runs["deadline"] == t)]) for t in ts]
            counts = [int(np.sum(sel & (runs["deadline"] == t))) for t in ts]
            curves[str(method)] = (ts, np.asarray(met), np.asarray(counts))
        figs["compliance.png"] = plot_compliance(curves, fraction=fraction)
    if min_deadline:
        feas: dict[str, list[list[float]]] = {}
        for row in min_deadline:
            key = f"{row['method']}, ū = {max(row['u_bar']):g}"
            t = row["deadline_min"]
            lo, hi = row["bracket"]
            feas.setdefault(key, []).append(
                [float(row["radius"]), np.nan if t is None else float(t), float(lo), float(hi)]
            )
        arrays = {k: np.asarray(v).T for k, v in feas.items()}
        figs["feasibility.png"] = plot_feasibility(
            {k: (a[0], a[1], a[2], a[3]) for k, a in arrays.items()},
            fraction=fraction,
            norm_unit=plant_units(plant_model)[0],
        )
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    return list(figs)
