"""The sweep's figures (``ptirl sweep``): compliance, entry times, peak inputs, feasibility."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ptirl.plotting._style import INPUT_UNIT, _mark_times, plant_units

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
