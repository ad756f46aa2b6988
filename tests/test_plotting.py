"""Figure layout rules that the report's figures rely on."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np

from ptirl import plotting  # selects the Agg backend


def _curves(n: int) -> list:
    t = np.linspace(0.0, 4.0, 200)
    return [(f"curve {i}", SimpleNamespace(t=t, state_norm=np.exp(-(i + 1) * t))) for i in range(n)]


def test_a_long_legend_goes_outside_the_axes_and_a_short_one_stays_inside() -> None:
    for n, outside in ((plotting.LEGEND_INSIDE_MAX, False), (plotting.LEGEND_INSIDE_MAX + 2, True)):
        fig = plotting.plot_norm_comparison([("t", 2.2, _curves(n))], r_x=0.04, ymin=1e-4)
        fig.canvas.draw()
        ax = fig.axes[0]
        legend = ax.get_legend()
        assert len(legend.get_texts()) == n + 2  # the curves, r_x and T_p
        box = legend.get_window_extent()
        axes_box = ax.get_window_extent()
        assert bool(box.x0 >= axes_box.x1) == outside
        assert ax.get_ylim()[0] == 1e-4
        plt.close(fig)
