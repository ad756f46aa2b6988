"""Figures: the only module that imports matplotlib (non-interactive ``Agg`` backend).

Functions take data (a :class:`ptirl.simulate.Trajectory` and the few numbers to mark) and
return a ``matplotlib.figure.Figure``; :func:`save_run_figures` writes PNG files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import matplotlib

matplotlib.use("Agg")

# isort: split
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ptirl.simulate import Trajectory

STATE_LABELS = ("$q_1$ [rad]", "$q_2$ [rad]", r"$\dot q_1$ [rad/s]", r"$\dot q_2$ [rad/s]")


def _mark_deadline(ax: plt.Axes, deadline: float | None) -> None:
    if deadline is not None:
        ax.axvline(deadline, color="k", ls="--", lw=0.8, label=f"$T_p$ = {deadline:g} s")


def plot_states(
    traj: Trajectory, *, deadline: float | None = None, r_x: float | None = None
) -> Figure:
    """States against time, and ‖x‖ on a log scale with ``r_x`` marked."""
    fig, (ax, axn) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    n = traj.x.shape[1]
    labels = STATE_LABELS if n == 4 else tuple(f"$x_{i + 1}$" for i in range(n))
    for i in range(n):
        ax.plot(traj.t, traj.x[:, i], label=labels[i])
    _mark_deadline(ax, deadline)
    ax.set_ylabel("state")
    ax.legend(ncol=3, fontsize=8)
    axn.semilogy(traj.t, np.maximum(traj.state_norm, 1e-12), label=r"$\|x\|$")
    if r_x is not None:
        axn.axhline(r_x, color="tab:red", ls=":", label=f"$r_x$ = {r_x:g}")
    _mark_deadline(axn, deadline)
    axn.set_xlabel("time [s]")
    axn.set_ylabel(r"$\|x\|$")
    axn.legend(fontsize=8)
    return fig


def plot_controls(
    traj: Trajectory, u_bar: Sequence[float], *, deadline: float | None = None
) -> Figure:
    """Applied inputs with the bounds ±ū."""
    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    for j in range(traj.u.shape[1]):
        ax.plot(traj.t, traj.u[:, j], label=f"$u_{j + 1}$")
    for b in sorted(set(float(v) for v in u_bar)):
        ax.axhline(b, color="tab:red", ls=":", lw=0.8)
        ax.axhline(-b, color="tab:red", ls=":", lw=0.8)
    _mark_deadline(ax, deadline)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("input [N·m]")
    ax.set_title(r"applied input, bounds $\pm\bar u$ dotted")
    ax.legend(fontsize=8)
    return fig


def plot_weights(traj: Trajectory, labels: Sequence[str]) -> Figure:
    """Critic weights against time (log time axis shows the fast first transient)."""
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    t = np.maximum(traj.t, traj.t[1] if len(traj.t) > 1 else 1e-3)
    for i, lab in enumerate(labels):
        ax.semilogx(t, traj.weights[:, i], lw=0.9, label=lab if len(labels) <= 12 else None)
    ax.set_xlabel("time [s] (log scale)")
    ax.set_ylabel("critic weight")
    if len(labels) <= 12:
        ax.legend(ncol=3, fontsize=7)
    return fig


def plot_sigma_min(
    traj: Trajectory, sigma_req: float, *, bank_sigma: float | None = None
) -> Figure:
    """σ_min of the replay stack over time with σ_req marked."""
    fig, ax = plt.subplots(figsize=(7, 3), constrained_layout=True)
    sig = np.where(np.isfinite(traj.sigma_min), traj.sigma_min, np.nan)
    ax.plot(traj.t, sig, label=r"$\sigma_{\min}(\bar\Omega)$")
    if bank_sigma is not None:
        ax.set_title(f"data bank collected before t = 0: σ_min = {bank_sigma:.3g}")
    ax.axhline(sigma_req, color="tab:red", ls=":", label=r"$\sigma_{req}$")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\sigma_{\min}$")
    ax.legend(fontsize=8)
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
) -> list[str]:
    """Write the run's PNG figures into ``out``; return the file names."""
    figs = {
        "states.png": plot_states(traj, deadline=deadline, r_x=r_x),
        "controls.png": plot_controls(traj, u_bar, deadline=deadline),
        "weights.png": plot_weights(traj, labels),
        "sigma_min.png": plot_sigma_min(traj, sigma_req, bank_sigma=bank_sigma),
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


def _mark_times(ax: plt.Axes, marks: Sequence[tuple[float, str]]) -> None:
    styles = ("--", "-.", ":")
    for i, (t, label) in enumerate(marks):
        ax.axvline(t, color="k", ls=styles[i % len(styles)], lw=0.8, label=label)


def _state_labels(n: int) -> tuple[str, ...]:
    return STATE_LABELS if n == 4 else tuple(f"$x_{i + 1}$" for i in range(n))


def plot_weight_groups(
    panels: Sequence[tuple[str, Trajectory, Sequence[tuple[float, str]]]],
    labels: Sequence[str],
    groups: Sequence[tuple[str, Sequence[int]]],
) -> Figure:
    """Critic weights: one column per panel ``(title, trajectory, time marks)``, one row per
    group ``(group title, basis indices)``; log time axis (the first transient is fast)."""
    fig, axes = plt.subplots(
        len(groups),
        len(panels),
        figsize=(4.2 * len(panels), 2.9 * len(groups)),
        squeeze=False,
        constrained_layout=True,
    )
    for j, (title, traj, marks) in enumerate(panels):
        sel = _thin(len(traj.t), log=True)
        t = np.maximum(traj.t, traj.t[1] if len(traj.t) > 1 else 1e-3)[sel]
        for i, (gname, idx) in enumerate(groups):
            ax = axes[i, j]
            for k in idx:
                ax.semilogx(t, traj.weights[sel, k], lw=0.9, label=labels[k])
            _mark_times(ax, marks)
            ax.set_title(f"{gname}: {title}", fontsize=9)
            ax.set_xlabel("time [s] (log scale)")
            ax.set_ylabel("critic weight [value units]")
            ax.legend(ncol=2, fontsize=6)
    return fig


def plot_states_deadlines(panels: Sequence[tuple[str, Trajectory, float]], *, r_x: float) -> Figure:
    """States (top) and ‖x‖ on a log scale (bottom) for each ``(title, trajectory, T_p)``."""
    fig, axes = plt.subplots(
        2, len(panels), figsize=(5 * len(panels), 6), squeeze=False, constrained_layout=True
    )
    for j, (title, traj, deadline) in enumerate(panels):
        ax, axn = axes[0, j], axes[1, j]
        labels = _state_labels(traj.x.shape[1])
        sel = _thin(len(traj.t))
        for i in range(traj.x.shape[1]):
            ax.plot(traj.t[sel], traj.x[sel, i], label=labels[i])
        _mark_deadline(ax, deadline)
        ax.set_title(title)
        ax.set_ylabel("state [rad, rad/s]")
        ax.legend(ncol=3, fontsize=7)
        axn.semilogy(traj.t[sel], np.maximum(traj.state_norm[sel], 1e-12), label=r"$\|x\|$")
        axn.axhline(r_x, color="tab:red", ls=":", label=f"$r_x$ = {r_x:g}")
        _mark_deadline(axn, deadline)
        axn.set_xlabel("time [s]")
        axn.set_ylabel(r"$\|x\|$ [state units]")
        axn.legend(fontsize=7)
    return fig


def plot_controls_deadlines(
    panels: Sequence[tuple[str, Trajectory, float]], u_bar: Sequence[float]
) -> Figure:
    """Applied inputs with ±ū for each ``(title, trajectory, T_p)``."""
    fig, axes = plt.subplots(
        1, len(panels), figsize=(5 * len(panels), 3.6), squeeze=False, constrained_layout=True
    )
    for j, (title, traj, deadline) in enumerate(panels):
        ax = axes[0, j]
        sel = _thin(len(traj.t))
        for k in range(traj.u.shape[1]):
            ax.plot(traj.t[sel], traj.u[sel, k], lw=0.9, label=f"$u_{k + 1}$")
        for i, b in enumerate(sorted({float(v) for v in u_bar})):
            ax.axhline(b, color="tab:red", ls=":", lw=0.9, label=r"$\pm\bar u$" if i == 0 else None)
            ax.axhline(-b, color="tab:red", ls=":", lw=0.9)
        _mark_deadline(ax, deadline)
        ax.set_title(title)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("input torque [N·m]")
        ax.legend(fontsize=7)
    return fig


def plot_exogenous(traj: Trajectory, deadlines: Sequence[float]) -> Figure:
    """The FDI attack ``a(t)`` and the torque disturbance ``τ_d(t)`` with the deadlines."""
    fig, (axa, axd) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for ax, values, name, sym in (
        (axa, traj.a, "FDI attack", "a_{"),
        (axd, traj.d, "torque disturbance", r"\tau_{d,"),
    ):
        sel = _thin(len(traj.t))
        for k in range(values.shape[1]):
            ax.plot(traj.t[sel], values[sel, k], lw=0.8, label=f"${sym}{k + 1}}}$")
        _mark_times(ax, [(d, f"$T_p$ = {d:g} s") for d in deadlines])
        ax.set_title(name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name} [N·m]")
        ax.legend(fontsize=7)
    return fig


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
        for label, traj in curves:
            sel = _thin(len(traj.t))
            ax.semilogy(traj.t[sel], np.maximum(traj.state_norm[sel], 1e-12), lw=0.9, label=label)
        ax.axhline(r_x, color="tab:red", ls=":", label=f"$r_x$ = {r_x:g}")
        _mark_deadline(ax, deadline)
        if ymin is not None:
            ax.set_ylim(bottom=ymin)
        ax.set_title(title)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(r"$\|x\|$ [state units]")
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
            for label, traj in curves:
                sel = _thin(len(traj.t))
                ax.plot(traj.t[sel], traj.u[sel, k], lw=0.8, label=label)
            b = float(u_bar[k])
            ax.axhline(b, color="tab:red", ls=":", lw=0.9, label=r"$\pm\bar u$")
            ax.axhline(-b, color="tab:red", ls=":", lw=0.9)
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


def plot_entry_histograms(entry_over_deadline: dict[str, np.ndarray], *, bins: int = 30) -> Figure:
    """Histograms of ``entry_time / T_p``, one per group label; the deadline at 1.

    Runs that never entered ``r_x`` (NaN) are counted in the legend.
    """
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    finite = [v[np.isfinite(v)] for v in entry_over_deadline.values()]
    top = max([float(np.max(v)) for v in finite if v.size] + [1.5])
    edges = np.linspace(0.0, top * 1.02, bins + 1).tolist()
    for (label, v), f in zip(entry_over_deadline.items(), finite, strict=True):
        never = int(np.sum(~np.isfinite(v)))
        ax.hist(f, bins=edges, histtype="step", lw=1.2, label=f"{label} (never: {never})")
    ax.axvline(1.0, color="k", ls="--", lw=0.8, label="$T_p$")
    ax.set_xlabel(r"entry time into $\|x\| \leq r_x$ / $T_p$")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=7)
    return fig


def plot_peak_u_histograms(
    peak_u: dict[str, np.ndarray], u_bar: Sequence[float], *, bins: int = 30
) -> Figure:
    """Histograms of the peak ``|u|`` of each run, one per group label, with ``ū`` marked."""
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    hi = max(float(max(u_bar)), *[float(np.nanmax(v)) for v in peak_u.values() if v.size])
    edges = np.linspace(0.0, hi * 1.02, bins + 1).tolist()
    for label, v in peak_u.items():
        ax.hist(v[np.isfinite(v)], bins=edges, histtype="step", lw=1.2, label=label)
    for b in sorted(set(float(v) for v in u_bar)):
        ax.axvline(b, color="tab:red", ls=":", lw=1.0, label=rf"$\bar u$ = {b:g}")
    ax.set_xlabel(r"peak $|u_j|$ over the run")
    ax.set_ylabel("runs")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=7)
    return fig


def plot_compliance(
    curves: dict[str, tuple[np.ndarray, np.ndarray]], *, fraction: float | None = None
) -> Figure:
    """Fraction of runs that meet the deadline against ``T_p``, one curve per label.

    ``curves[label] = (deadlines, fractions)``; ``fraction`` (the target) is drawn dotted.
    """
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for label, (t, f) in curves.items():
        order = np.argsort(t)
        ax.plot(np.asarray(t)[order], np.asarray(f)[order], "o-", label=label)
    if fraction is not None:
        ax.axhline(fraction, color="tab:red", ls=":", lw=0.8, label=f"target {fraction:g}")
    ax.set_xlabel("$T_p$ [s]")
    ax.set_ylabel(r"fraction with entry time $\leq T_p$")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7)
    return fig


def plot_feasibility(
    curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    *,
    fraction: float,
) -> Figure:
    """The minimum feasible deadline ``T_p,min`` against ``‖x0‖``, one curve per ``ū``.

    ``curves[label] = (radius, t_min, lower, upper)``: ``t_min`` the smallest deadline that
    met ``fraction`` (NaN where none up to the search's top), ``[lower, upper]`` the final
    bisection bracket (drawn as error bars).
    """
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    n = max(len(curves), 1)
    for i, (label, (r, t, lo, hi)) in enumerate(curves.items()):
        r, t, lo, hi = (np.asarray(a, dtype=float) for a in (r, t, lo, hi))
        err = np.vstack([np.clip(t - lo, 0, None), np.clip(hi - t, 0, None)])
        ok = np.isfinite(t)
        (line, *_) = ax.errorbar(r[ok], t[ok], yerr=err[:, ok], fmt="o-", capsize=3, label=label)
        if np.any(~ok):
            # in this curve's colour, nudged sideways so that several ū stay apart
            span = float(np.ptp(r)) if r.size > 1 else 1.0
            shift = (i - (n - 1) / 2) * 0.012 * max(span, 0.1)
            tops = ", ".join(f"{v:g}" for v in sorted(set(hi[~ok].tolist())))
            ax.plot(
                r[~ok] + shift,
                hi[~ok],
                "x",
                ms=8,
                mew=1.5,
                color=line.get_color(),
                label=f"{label}: none met up to {tops} s",
            )
    ax.set_xlabel(r"$\|x_0\|$")
    ax.set_ylabel(r"$T_{p,\min}$ [s]")
    ax.set_title(f"smallest deadline met by {100 * fraction:g} % of the runs", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def plot_norm_bands(
    t: np.ndarray, norms: dict[str, np.ndarray], *, r_x: float | None = None
) -> Figure:
    """Median and 5–95 % band of ``‖x(t)‖`` across runs, one band per label (log scale)."""
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for label, n in norms.items():
        if n.size == 0:
            continue
        with np.errstate(all="ignore"):
            lo, med, hi = np.nanpercentile(n, [5, 50, 95], axis=0)
        (line,) = ax.semilogy(t, np.maximum(med, 1e-12), label=label)
        band = (np.maximum(lo, 1e-12), np.maximum(hi, 1e-12))
        ax.fill_between(t, *band, alpha=0.2, color=line.get_color())
    if r_x is not None:
        ax.axhline(r_x, color="tab:red", ls=":", label=f"$r_x$ = {r_x:g}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$\|x\|$ (median, 5–95 %)")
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
) -> list[str]:
    """Write the sweep's PNG figures into ``out``; return the file names.

    ``runs``: the per-run columns (``method``, ``deadline``, ``entry_over_deadline``,
    ``max_abs_u``, ``meets_deadline``); ``min_deadline``: the search's rows.
    """
    figs: dict[str, Figure] = {}
    if runs and len(runs.get("method", ())):
        labels = [
            f"{m}, T_p = {t:g} s" for m, t in zip(runs["method"], runs["deadline"], strict=True)
        ]
        groups = {lab: np.asarray([x == lab for x in labels]) for lab in dict.fromkeys(labels)}
        figs["entry_time_hist.png"] = plot_entry_histograms(
            {k: runs["entry_over_deadline"][m] for k, m in groups.items()}
        )
        figs["peak_u_hist.png"] = plot_peak_u_histograms(
            {k: runs["max_abs_u"][m] for k, m in groups.items()}, u_bar
        )
        figs["norm_bands.png"] = plot_norm_bands(
            norm_times, {k: norm_grid[m] for k, m in groups.items()}, r_x=r_x
        )
        curves = {}
        for method in dict.fromkeys(runs["method"]):
            sel = runs["method"] == method
            ts = np.unique(runs["deadline"][sel])
            met = [np.mean(runs["meets_deadline"][sel & (runs["deadline"] == t)]) for t in ts]
            curves[str(method)] = (ts, np.asarray(met))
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
            {k: (a[0], a[1], a[2], a[3]) for k, a in arrays.items()}, fraction=fraction
        )
    for name, fig in figs.items():
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
    return list(figs)
