"""Figures: the only module that imports matplotlib (non-interactive ``Agg`` backend).

Functions take data (a :class:`ptirl.simulate.Trajectory` and the few numbers to mark) and
return a ``matplotlib.figure.Figure``; :func:`save_run_figures` writes PNG files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

# isort: split
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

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
