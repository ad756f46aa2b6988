"""Figures: the only package that imports matplotlib (non-interactive ``Agg`` backend).

Functions take data (a :class:`ptirl.simulate.Trajectory` and the few numbers to mark) and
return a ``matplotlib.figure.Figure``; :func:`save_run_figures` writes PNG files. One module
per result kind: :mod:`ptirl.plotting.run` (``ptirl run``), :mod:`ptirl.plotting.sweep`
(``ptirl sweep``), :mod:`ptirl.plotting.paper` (``ptirl reproduce``); labels, units, marks and
styles they share live in one package-internal module.
"""

from __future__ import annotations

from ptirl.plotting._style import (
    CURVE_COLORS,
    CURVE_MARKERS,
    CURVE_STYLES,
    INPUT_UNIT,
    LEGEND_INSIDE_MAX,
    STATE_LABELS,
    Mark,
    Span,
    design_marks,
    design_spans,
    exogenous_bounds,
    plant_labels,
    plant_units,
    save_figure,
)
from ptirl.plotting.paper import (
    ComparisonPanel,
    NormCurve,
    NormPanel,
    plot_control_comparison,
    plot_controls_deadlines,
    plot_exogenous,
    plot_norm_comparison,
    plot_sigma_growth,
    plot_states_deadlines,
    plot_weight_groups,
)
from ptirl.plotting.run import (
    math_label,
    plot_controls,
    plot_sigma_min,
    plot_states,
    plot_weights,
    save_run_figures,
)
from ptirl.plotting.sweep import (
    ENTRY_RATIO_LABEL,
    plot_compliance,
    plot_entry_histograms,
    plot_feasibility,
    plot_norm_bands,
    plot_peak_u_histograms,
    save_sweep_figures,
)

__all__ = [
    "CURVE_COLORS",
    "CURVE_MARKERS",
    "CURVE_STYLES",
    "ENTRY_RATIO_LABEL",
    "INPUT_UNIT",
    "LEGEND_INSIDE_MAX",
    "STATE_LABELS",
    "ComparisonPanel",
    "Mark",
    "NormCurve",
    "NormPanel",
    "Span",
    "design_marks",
    "design_spans",
    "exogenous_bounds",
    "math_label",
    "plant_labels",
    "plant_units",
    "plot_compliance",
    "plot_control_comparison",
    "plot_controls",
    "plot_controls_deadlines",
    "plot_entry_histograms",
    "plot_exogenous",
    "plot_feasibility",
    "plot_norm_bands",
    "plot_norm_comparison",
    "plot_peak_u_histograms",
    "plot_sigma_growth",
    "plot_sigma_min",
    "plot_states",
    "plot_states_deadlines",
    "plot_weight_groups",
    "plot_weights",
    "save_figure",
    "save_run_figures",
    "save_sweep_figures",
]
