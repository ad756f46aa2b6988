"""The paper's figures from a reproduction's runs: :func:`figure_builders` (each figure
unbuilt), :func:`make_figures`, and :func:`save_figures` (PNG and PDF, optionally with a second
process drawing a third of them)."""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ptirl.studies.paper.config import DEADLINES, METHODS, MULTI_IC_PROTOCOLS
from ptirl.studies.paper.records import Reproduction, RunRecord

__all__ = [
    "draw_figures",
    "drawn_apart",
    "figure_builders",
    "make_figures",
    "save_figures",
    "weight_groups",
]


def weight_groups(labels: Sequence[str]) -> list[tuple[str, list[int]]]:
    """Split the basis like the paper's Fig. 1: quadratic vs higher-order terms; a purely
    quadratic basis is split into squares and cross terms instead."""

    def degree(label: str) -> int:
        total = 0
        for factor in label.split("*"):
            base, _, power = factor.partition("^")
            if not base.startswith("x"):
                return -1
            total += int(power) if power.isdigit() else 1
        return total

    degs = [degree(lab) for lab in labels]
    quad = [i for i, d in enumerate(degs) if d == 2]
    other = [i for i, d in enumerate(degs) if d != 2]
    if other and quad:
        return [("quadratic weights", quad), ("higher-order weights", other)]
    squares = [i for i in quad if "*" not in labels[i]]
    cross = [i for i in quad if "*" in labels[i]]
    if squares and cross:
        return [
            ("quadratic weights (squares)", squares),
            ("quadratic weights (cross terms)", cross),
        ]
    return [("critic weights", list(range(len(labels))))]


def make_figures(repro: Reproduction) -> dict[str, Any]:
    """Every figure of the paper from the runs: stem -> matplotlib Figure."""
    return {stem: build() for stem, build in figure_builders(repro).items()}


def figure_builders(repro: Reproduction) -> dict[str, Callable[[], Any]]:
    """Every figure of the paper from the runs, unbuilt: stem -> a function that draws it
    (so that a subset can be drawn, e.g. in another process; :func:`write_reproduction`)."""
    from ptirl import plotting

    head = repro.headline
    settings = repro.settings
    r_x, u_bar = float(settings["r_x"]), settings["u_bar"]
    builders: dict[str, Callable[[], Any]] = {}

    def nominal(protocol: str, method: str, d: float) -> RunRecord | None:
        rec = repro.record(protocol, method, d)
        return rec if rec is not None and len(rec.result.trajectory.t) > 1 else None

    pt = {d: nominal(head, "pt-irl", d) for d in DEADLINES}
    avail = {d: r for d, r in pt.items() if r is not None}
    if avail:
        any_rec = next(iter(avail.values()))
        labels = any_rec.result.basis_labels
        panels_w = []
        for d, rec in avail.items():
            res = repro.designs[d]
            marks = plotting.design_marks(res, deadline=True)
            panels_w.append((f"$T_p$ = {d:g} s", rec.result.trajectory, marks))
        builders["critic_weights"] = lambda: plotting.plot_weight_groups(
            panels_w, labels, weight_groups(labels)
        )
        panels = [
            (f"PT-IRL, $T_p$ = {d:g} s", rec.result.trajectory, d) for d, rec in avail.items()
        ]
        designs = [repro.designs[d] for d in avail]
        bounds = plotting.exogenous_bounds(any_rec.result.assumptions)
        builders["states"] = lambda: plotting.plot_states_deadlines(
            panels, r_x=r_x, designs=designs
        )
        builders["controls"] = lambda: plotting.plot_controls_deadlines(
            panels, u_bar, designs=designs, attack_bound=bounds["attack_bound"]
        )
        builders["attack_disturbance"] = lambda: plotting.plot_exogenous(
            any_rec.result.trajectory, list(DEADLINES), **bounds
        )
    for protocol in (p for p in repro.protocols if p in MULTI_IC_PROTOCOLS):
        ic_panels = []
        for d in DEADLINES:
            curves = [
                (f"‖x0‖ = {r.row['x0_norm']:.2f}", r.result.trajectory)
                for r in sorted(
                    (
                        r
                        for r in repro.records
                        if r.protocol == protocol
                        and r.method == "pt-irl"
                        and math.isclose(r.row["deadline"], d)
                        and len(r.result.trajectory.t) > 1
                    ),
                    key=lambda r: r.row["x0_norm"],
                )
            ]
            if curves:
                where = "PT-IRL" if protocol == head else f"PT-IRL, {protocol}"
                ic_panels.append((f"{where}, $T_p$ = {d:g} s", d, curves))
        if ic_panels:
            suffix = "" if protocol == head else f"_{protocol}"
            builders[f"multi_ic_norms{suffix}"] = functools.partial(
                plotting.plot_norm_comparison, ic_panels, r_x=r_x
            )
    for protocol in repro.protocols:
        cmp_panels = []
        for d in DEADLINES:
            found = {m: nominal(protocol, m, d) for m in METHODS}
            curves = [(METHODS[m], r.result.trajectory) for m, r in found.items() if r is not None]
            if curves:
                cmp_panels.append((f"{protocol}, $T_p$ = {d:g} s", d, curves))
        if cmp_panels:
            suffix = "" if protocol == head else f"_{protocol}"
            builders[f"methods_norms{suffix}"] = functools.partial(
                plotting.plot_norm_comparison, cmp_panels, r_x=r_x
            )
            builders[f"methods_controls{suffix}"] = functools.partial(
                plotting.plot_control_comparison, cmp_panels, u_bar
            )
    if repro.reference_paths:
        curves_r: list[tuple[str, Any]] = [
            (f"{name} (model-based)", ref) for name, ref in repro.reference_paths.items()
        ]
        for protocol in repro.protocols:
            run = nominal(protocol, "pt-irl", 2.2)
            if run is not None:
                curves_r.append((f"PT-IRL, {protocol}", run.result.trajectory))
        builders["references_norms"] = lambda: plotting.plot_norm_comparison(
            [("What the deadline allows: $T_p$ = 2.2 s, nominal $x_0$", 2.2, curves_r)],
            r_x=r_x,
            ymin=1e-4,
        )
    curves_s = [
        (f"{p}, $T_p$ = {d:g} s", np.asarray(v["growth"]))
        for p, per in repro.stacks.items()
        for d, v in per.items()
    ]
    if curves_s:
        sreq = float(repro.designs[DEADLINES[0]].sigma_req) if repro.designs else 3e-2
        builders["sigma_min"] = lambda: plotting.plot_sigma_growth(
            curves_s,
            sreq,
            note="data bank collected before t = 0: σ_min of the stack as its windows are added",
        )
    return builders


def drawn_apart(stem: str) -> bool:
    """The figures the second process of :func:`write_reproduction` draws (``jobs > 1``):
    the method comparisons and multi-IC figures of the protocols after the headline, about a
    third of the drawing time, so that it finishes with the main process despite its start
    (~3 s)."""
    return stem.startswith(("methods_", "multi_ic_norms_")) and stem not in (
        "methods_norms",
        "methods_controls",
    )


def draw_figures(repro: Reproduction, out: Path, stems: Sequence[str]) -> dict[str, list[str]]:
    """Draw the figures ``stems`` of :func:`figure_builders` and save each as PNG and PDF
    into ``out``: stem -> file names."""
    from ptirl import plotting

    builders = figure_builders(repro)
    return {stem: plotting.save_figure(builders[stem](), Path(out), stem) for stem in stems}


def save_figures(repro: Reproduction, out: Path, jobs: int) -> list[str]:
    """Every figure into ``out``, in :func:`figure_builders`'s order; with ``jobs > 1`` a
    second (spawned) process draws the :func:`drawn_apart` ones meanwhile."""
    stems = list(figure_builders(repro))
    apart = [s for s in stems if jobs > 1 and drawn_apart(s)]
    with contextlib.ExitStack() as stack:
        future = None
        if apart:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            pool = stack.enter_context(
                ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
            )
            future = pool.submit(draw_figures, repro, out, apart)
        drawn = draw_figures(repro, out, [s for s in stems if s not in apart])
        if future is not None:
            drawn.update(future.result())
    return [name for stem in stems for name in drawn[stem]]
