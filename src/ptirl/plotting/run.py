"""The figures of one run (``ptirl run``): states, inputs, critic weights, σ_min."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ptirl.plotting._style import (
    INPUT_UNIT,
    Mark,
    Span,
    _bound_lines,
    _mark_deadline,
    _mark_phases,
    _state_labels,
    _symmetric_limits,
    _unit_groups,
    design_marks,
    design_spans,
    draw_norm_panel,
    draw_state_panels,
    exogenous_bounds,
    plant_labels,
)
from ptirl.simulate import Trajectory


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
    draw_state_panels(
        axes[:-1],
        traj.t,
        traj.x,
        labels,
        groups,
        marks=marks,
        spans=spans,
        deadline=deadline,
        fontsize=8,
    )
    draw_norm_panel(
        axes[-1],
        traj.t,
        traj.state_norm,
        labels,
        r_x=r_x,
        marks=marks,
        spans=spans,
        deadline=deadline,
        fontsize=7,
    )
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
