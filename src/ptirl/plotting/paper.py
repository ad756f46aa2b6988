"""The reproduction's figures (``ptirl reproduce``): both deadlines, methods, references."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ptirl.plotting._style import (
    INPUT_UNIT,
    LEGEND_INSIDE_MAX,
    STATE_LABELS,
    Mark,
    Span,
    _bound_lines,
    _curve_style,
    _mark_deadline,
    _mark_phases,
    _mark_times,
    _norm_label,
    _state_labels,
    _symmetric_limits,
    _thin,
    _unit_groups,
    design_marks,
    design_spans,
    draw_norm_panel,
    draw_state_panels,
)
from ptirl.plotting.run import _time_symlog, math_label
from ptirl.simulate import Trajectory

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
        draw_state_panels(
            axes[:-1, j],
            traj.t[sel],
            traj.x[sel],
            labels,
            units,
            marks=marks,
            spans=spans,
            deadline=deadline,
            fontsize=7,
        )
        axes[0, j].set_title(title)
        draw_norm_panel(
            axes[-1, j],
            traj.t[sel],
            traj.state_norm[sel],
            labels,
            r_x=r_x,
            marks=marks,
            spans=spans,
            deadline=deadline,
            fontsize=6,
        )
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
