"""What the figures draw (issue 23 item 16): units, design times, bounds, the attack, run
counts, and no line that implies an interpolation nobody measured."""

from __future__ import annotations

import hashlib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon, Rectangle

from ptirl import plotting  # selects the Agg backend
from ptirl.simulate import Trajectory

#: The design times of paper-tp2.2 (``summary.json``'s "design").
DESIGN = {"T_p": 2.2, "T_E": 0.3, "T": 0.05, "T_W": 0.555, "T_X": 1.295}
ASSUMPTIONS = {
    "attack_bound": {"assumed": 3.84, "declared": 3.84},
    "disturbance_bound": {"assumed": 0.977, "declared": 0.977},
}
LABELS = ("x1^2", "x1*x2", "x1*x3", "x1*x4", "x2^2", "x2*x3", "x2*x4", "x3^2", "x3*x4", "x4^2")


def _traj(*, fixed_stack: bool = True, attack: bool = True) -> Trajectory:
    t = np.linspace(0.0, 4.0, 401)
    decay = np.exp(-t)[:, None]
    x = decay * np.array([1.4, -1.1, 0.4, -0.3])
    u = np.clip(8.5 * decay * np.array([1.0, -0.5]), -8.0, 8.0)
    a = (1.5 * np.sin(5 * t)[:, None] * decay) * np.array([1.0, -0.7]) * attack
    d = 0.4 * np.cos(3 * t)[:, None] * decay * np.array([1.0, 1.0])
    w0 = np.linspace(30.0, 2.0, 10)
    weights = w0 + 0.3 * (1 - np.exp(-20 * t))[:, None] * np.linspace(-1.0, 1.0, 10)
    sigma = np.full_like(t, 0.39) if fixed_stack else np.minimum(0.01 + t / 4, 0.39)
    return Trajectory(
        t=t,
        x=x,
        u=u,
        u_learned=u,
        a=a,
        d=d,
        weights=weights,
        residual=np.zeros_like(t),
        sigma_min=sigma,
        cond=np.ones_like(t),
        cost_rate=np.zeros_like(t),
    )


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _legend(ax) -> list[str]:
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def _vlines(ax) -> set[float]:
    """x positions of the vertical lines (axvline) of an axes."""
    out = set()
    for line in ax.get_lines():
        xs = np.asarray(line.get_xdata(), dtype=float)
        if xs.size == 2 and xs[0] == xs[1] and tuple(line.get_ydata()) == (0, 1):
            out.add(round(float(xs[0]), 9))
    return out


def _spans(ax) -> list[tuple[float, float]]:
    """x extents of the shaded spans (axvspan) of an axes."""
    out = []
    for p in ax.patches:
        if isinstance(p, Rectangle) and p.get_fill():
            out.append((float(p.get_x()), float(p.get_x() + p.get_width())))
        elif isinstance(p, Polygon):  # older matplotlib
            xs = sorted({float(v[0]) for v in p.get_xy()})
            out.append((xs[0], xs[-1]))
    return out


def _hlines(ax) -> set[float]:
    out = set()
    for line in ax.get_lines():
        ys = np.asarray(line.get_ydata(), dtype=float)
        if ys.size == 2 and ys[0] == ys[1] and tuple(line.get_xdata()) == (0, 1):
            out.add(round(float(ys[0]), 9))
    return out


# --------------------------------------------------------------------------- run figures


def test_design_times_come_from_the_summary() -> None:
    marks = plotting.design_marks(DESIGN, deadline=True)
    assert [round(t, 9) for t, _ in marks] == [0.3, 0.855, 2.2]
    assert "$T_E$" in marks[0][1]
    assert "$T_E + T_W$" in marks[1][1]
    assert "$T_p$" in marks[2][1]
    ((a, b, label),) = plotting.design_spans(DESIGN)
    assert (round(a, 9), b) == (0.905, 2.2)
    assert "$T_X$" in label
    assert plotting.design_marks(None) == []
    assert plotting.design_spans({}) == []
    bounds = plotting.exogenous_bounds(ASSUMPTIONS)
    assert bounds == {"attack_bound": 3.84, "disturbance_bound": 0.977}
    unknown = {"attack_bound": {"assumed": float("inf")}}
    assert plotting.exogenous_bounds(unknown) == {"attack_bound": None, "disturbance_bound": None}


def test_state_labels_and_units_follow_the_plant() -> None:
    labels, unit = plotting.plant_labels("manipulator", 4)
    assert labels == plotting.STATE_LABELS
    assert unit == "N·m"
    labels, unit = plotting.plant_labels("linear", 4)
    assert labels == ("$x_{1}$", "$x_{2}$", "$x_{3}$", "$x_{4}$")
    assert unit is None


def test_sweep_units_follow_the_plant() -> None:
    assert plotting.plant_units("manipulator") == ("rad, rad/s", "N·m")
    assert plotting.plant_units("linear") == (None, None)
    t = np.linspace(0.0, 1.0, 11)
    fig = plotting.plot_norm_bands(t, {"a": np.exp(-t)[None, :]}, norm_unit="rad, rad/s")
    assert fig.axes[0].get_ylabel().startswith(r"$\|x\|_2$ [rad, rad/s]")
    fig = plotting.plot_peak_u_histograms({"a": np.array([1.0, 2.0])}, [2.0], input_unit=None)
    assert fig.axes[0].get_xlabel() == r"peak $|u_j|$ over the run"


def test_states_have_one_axis_per_unit_a_norm_unit_and_every_design_time() -> None:
    fig = plotting.plot_states(
        _traj(),
        deadline=2.2,
        r_x=0.04,
        marks=plotting.design_marks(DESIGN),
        spans=plotting.design_spans(DESIGN),
    )
    ax_q, ax_qd, ax_n = fig.axes
    assert ax_q.get_ylabel() == "state [rad]"
    assert ax_qd.get_ylabel() == "state [rad/s]"
    assert _legend(ax_q) == ["$q_1$", "$q_2$"]
    assert _legend(ax_qd) == [r"$\dot q_1$", r"$\dot q_2$"]
    assert ax_n.get_ylabel() == r"$\|x\|_2$ [rad, rad/s]"
    names = " | ".join(_legend(ax_n))
    for sym in ("$T_E$", "$T_E + T_W$", "$T_X$", "$T_p$", "$r_x$"):
        assert sym in names
    for ax in fig.axes:
        assert {0.3, 0.855, 2.2} <= _vlines(ax)
        # the T_X span [T_p - T_X, T_p]
        assert any(np.allclose(span, (0.905, 2.2)) for span in _spans(ax))


def test_controls_show_the_bounds_in_the_legend_and_inside_the_frame_and_the_attack() -> None:
    fig = plotting.plot_controls(
        _traj(), [8.0, 8.0], deadline=2.2, marks=plotting.design_marks(DESIGN), attack_bound=3.84
    )
    ax, axa = fig.axes
    assert r"$\pm$$\bar u$ = 8 N·m" in _legend(ax)
    assert {8.0, -8.0} <= _hlines(ax)
    lo, hi = ax.get_ylim()
    assert lo < -8.0 * 1.05
    assert hi > 8.0 * 1.05
    texts = {t.get_text().strip() for t in ax.texts}
    assert {r"+$\bar u$", r"−$\bar u$"} <= texts
    names = _legend(axa)
    assert "$a_{1}$" in names
    assert "$a_{2}$" in names
    assert r"$\|a\|_2$" in names
    assert any(n.startswith(r"$\bar a$ = 3.84 N·m") for n in names)
    assert 3.84 in _hlines(axa)
    a_line = next(ln for ln in axa.get_lines() if ln.get_label() == "$a_{1}$")
    assert np.ptp(a_line.get_ydata()) > 0
    assert "attack" in axa.get_ylabel()


def test_controls_say_when_there_is_no_attack() -> None:
    fig = plotting.plot_controls(_traj(attack=False), [8.0, 8.0])
    assert "none" in fig.axes[1].get_title()


def test_weights_keep_t0_show_the_motion_mark_the_design_and_use_math_labels() -> None:
    traj = _traj()
    fig = plotting.plot_weights(traj, LABELS, deadline=2.2, marks=plotting.design_marks(DESIGN))
    ax, axd = fig.axes
    assert axd.get_xscale() == "symlog"
    assert axd.get_xlim()[0] == 0.0
    names = _legend(ax)
    assert "$x_{1}^{2}$" in names
    assert r"$x_{1}\,x_{2}$" in names
    assert not any("^2" in n and "$" not in n for n in names)
    assert any("$T_E + T_W$" in n for n in names)
    assert any("$T_p$" in n for n in names)
    assert {0.855, 2.2} <= _vlines(ax)
    assert {0.855, 2.2} <= _vlines(axd)
    # the motion panel is W(t) - W(0): it starts at 0 whatever the weights' size
    motion = [ln for ln in axd.get_lines() if len(ln.get_xdata()) == len(traj.t)]
    assert len(motion) == 10
    assert all(ln.get_ydata()[0] == 0.0 for ln in motion)
    assert max(np.ptp(ln.get_ydata()) for ln in motion) == pytest.approx(0.3, rel=1e-2)
    assert "W_i(0)" in axd.get_ylabel()


def test_math_label() -> None:
    assert plotting.math_label("x1^2") == "$x_{1}^{2}$"
    assert plotting.math_label("x1*x3") == r"$x_{1}\,x_{3}$"
    assert plotting.math_label("rbf3") == r"$\mathrm{rbf}_{3}$"
    assert plotting.math_label("P2^0.5") == "$P_{2}^{0.5}$"
    assert plotting.math_label("pw2^0.5") == r"$\mathrm{pw}_{2}^{0.5}$"
    assert plotting.math_label("odd label!") == "odd label!"


def test_sigma_min_of_a_stack_fixed_from_t0_is_said_not_drawn_flat() -> None:
    fig = plotting.plot_sigma_min(_traj(fixed_stack=True), 0.03, bank_sigma=0.39)
    ax = fig.axes[0]
    curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert curves == []  # no flat line over time
    assert any("fixed from t = 0" in t.get_text() for t in ax.texts)
    assert 0.03 in _hlines(ax)
    fig = plotting.plot_sigma_min(
        _traj(fixed_stack=True), 0.03, bank_sigma=0.39, growth=np.linspace(0.001, 0.39, 50)
    )
    ax = fig.axes[0]
    assert "as the bank was selected" in ax.get_title()
    assert "windows" in ax.get_xlabel()


def test_sigma_min_of_a_growing_stack_is_a_curve() -> None:
    fig = plotting.plot_sigma_min(_traj(fixed_stack=False), 0.03)
    ax = fig.axes[0]
    assert any(len(ln.get_xdata()) > 2 for ln in ax.get_lines())
    assert not ax.texts


@pytest.mark.slow
def test_run_figures_use_the_summary_and_are_deterministic(tmp_path: Path) -> None:
    summary = {"design": DESIGN, "assumptions": ASSUMPTIONS}
    digests = []
    for k in range(2):
        out = tmp_path / str(k)
        out.mkdir()
        names = plotting.save_run_figures(
            out,
            _traj(),
            labels=LABELS,
            u_bar=[8.0, 8.0],
            deadline=2.2,
            r_x=0.04,
            sigma_req=0.03,
            bank_sigma=0.39,
            summary=summary,
            plant_model="manipulator",
        )
        assert names == ["states.png", "controls.png", "weights.png", "sigma_min.png"]
        digests.append({n: hashlib.sha256((out / n).read_bytes()).hexdigest() for n in names})
    assert digests[0] == digests[1]


# --------------------------------------------------------------------------- reproduction


def test_reproduction_states_and_controls_carry_units_design_times_and_the_attack() -> None:
    panels = [("PT-IRL, $T_p$ = 2.2 s", _traj(), 2.2)]
    fig = plotting.plot_states_deadlines(panels, r_x=0.04, designs=[DESIGN])
    ax_q, ax_qd, ax_n = fig.axes
    assert ax_q.get_ylabel() == "state [rad]"
    assert ax_qd.get_ylabel() == "state [rad/s]"
    assert "[rad, rad/s]" in ax_n.get_ylabel()
    assert {0.3, 0.855, 2.2} <= _vlines(ax_n)
    assert any("$T_X$" in n for n in _legend(ax_n))
    fig = plotting.plot_controls_deadlines(panels, [8.0, 8.0], designs=[DESIGN], attack_bound=3.84)
    ax, axa = fig.axes
    assert any(r"$\bar u$ = 8" in n for n in _legend(ax))
    assert ax.get_ylim()[1] > 8.0 * 1.05
    assert "$a_{1}$" in _legend(axa)
    assert 3.84 in _hlines(axa)


def test_attack_and_disturbance_draw_their_bounds() -> None:
    fig = plotting.plot_exogenous(_traj(), [2.2, 10.0], attack_bound=3.84, disturbance_bound=0.977)
    axa, axd = fig.axes
    assert 3.84 in _hlines(axa)
    assert 0.977 in _hlines(axd)
    assert any(n.startswith(r"$\bar a$ = 3.84") for n in _legend(axa))
    assert any(n.startswith(r"$\bar d$ = 0.977") for n in _legend(axd))
    assert r"$\|a\|_2$" in _legend(axa)
    assert r"$\|\tau_d\|_2$" in _legend(axd)


def test_critic_weight_groups_keep_t0_show_the_motion_and_use_math_labels() -> None:
    traj = _traj()
    marks = plotting.design_marks(DESIGN, deadline=True)
    fig = plotting.plot_weight_groups(
        [("$T_p$ = 2.2 s", traj, marks)], LABELS, [("squares", [0, 4, 7, 9])]
    )
    ax = fig.axes[0]
    assert ax.get_xscale() == "symlog"
    assert ax.get_xlim()[0] == 0.0
    names = _legend(ax)
    assert names[0].startswith("$x_{1}^{2}$ (30)")
    assert {0.3, 0.855, 2.2} <= _vlines(ax)
    curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert all(ln.get_ydata()[0] == 0.0 for ln in curves)


def test_methods_curves_are_distinguishable_even_when_they_coincide() -> None:
    traj = _traj()
    curves = [("PT-IRL", traj), ("Fixed-time IRL", traj), ("ADP-IRL", traj)]
    for fig in (
        plotting.plot_norm_comparison([("p", 2.2, curves)], r_x=0.04),
        plotting.plot_control_comparison([("p", 2.2, curves)], [8.0, 8.0]),
    ):
        for ax in fig.axes:
            drawn = [ln for ln in ax.get_lines() if ln.get_label() in dict(curves)]
            styles = {(ln.get_color(), str(ln.get_linestyle()), ln.get_marker()) for ln in drawn}
            assert len(drawn) == 3
            assert len({s[1] for s in styles}) == 3  # line styles differ, not only colours
            assert len({s[2] for s in styles}) == 3


# --------------------------------------------------------------------------- sweeps


def test_compliance_points_are_not_joined_and_show_the_run_counts() -> None:
    curves = {
        "predefined_time": (np.array([4.0, 2.2]), np.array([11 / 16, 0.0]), np.array([16, 16])),
        "gradient": (np.array([2.2, 4.0]), np.array([0.0, 14 / 16]), np.array([16, 16])),
    }
    fig = plotting.plot_compliance(curves, fraction=0.95)
    ax = fig.axes[0]
    for line in ax.get_lines():
        if line.get_label() in ("predefined_time (n = 16 runs per $T_p$)",):
            assert line.get_linestyle() == "None"
    data = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2 and ln.get_marker() != "None"]
    assert len(data) == 2
    assert all(ln.get_linestyle() == "None" for ln in data)
    assert {t.get_text() for t in ax.texts} == {"11/16", "0/16", "14/16"}
    assert any("n = 16 runs" in n for n in _legend(ax))
    assert list(ax.get_xticks()) == [2.2, 4.0]


def test_entry_histograms_are_visible_when_they_overlap_and_say_what_the_ratio_is() -> None:
    rng = np.random.default_rng(0)
    groups = {
        "a, $T_p$ = 2.2 s": rng.uniform(0.5, 1.5, 16),
        "b, $T_p$ = 2.2 s": np.append(rng.uniform(0.6, 1.4, 15), np.nan),
    }
    fig = plotting.plot_entry_histograms(groups)
    ax = fig.axes[0]
    filled = [p for p in ax.patches if p.get_fill()]
    outlines = [p for p in ax.patches if not p.get_fill()]
    assert len(filled) == 2
    assert all(p.get_alpha() == 0.3 for p in filled)
    assert len(outlines) == 2
    assert len({p.get_linestyle() for p in outlines}) == 2
    names = _legend(ax)
    assert "a, $T_p$ = 2.2 s (n = 16 runs; never entered: 0)" in names
    assert "b, $T_p$ = 2.2 s (n = 16 runs; never entered: 1)" in names
    label = ax.get_xlabel()
    assert label.startswith(r"$t_\mathrm{entry}\,/\,T_p$")
    assert "for the rest of the run" in label
    assert 1.0 in _vlines(ax)


def test_peak_u_histograms_put_u_bar_on_the_u_axis() -> None:
    peaks = {"a": np.array([7.6, 7.9, 8.0, 8.0]), "b": np.array([7.8, 8.0, 8.0])}
    fig = plotting.plot_peak_u_histograms(peaks, [8.0, 8.0])
    ax = fig.axes[0]
    assert ax.get_xlabel() == r"peak $|u_j|$ over the run [N·m]"
    top = [c for c in ax.child_axes if c.get_xticks().size]
    assert [t.get_text() for t in top[0].get_xticklabels()] == [r"$\bar u$ = 8"]
    assert 8.0 in _vlines(ax)
    lo, hi = ax.get_xlim()
    assert lo < 7.6
    assert hi > 8.0
    assert "a (n = 4 runs)" in _legend(ax)
    assert "b (n = 3 runs)" in _legend(ax)
    assert [p.get_alpha() for p in ax.patches if p.get_fill()] == [0.3, 0.3]


def test_norm_bands_mark_each_deadline_and_show_run_counts() -> None:
    t = np.linspace(0.0, 6.0, 61)
    norms = {"a, 2.2": np.exp(-t)[None, :] * np.ones((5, 1)), "a, 4": np.exp(-t)[None, :]}
    fig = plotting.plot_norm_bands(t, norms, r_x=0.04, deadlines={"a, 2.2": 2.2, "a, 4": 4.0})
    ax = fig.axes[0]
    assert {2.2, 4.0} <= _vlines(ax)
    names = _legend(ax)
    assert "a, 2.2 (n = 5 runs)" in names
    assert "a, 4 (n = 1 runs)" in names
    assert "$T_p$ = 2.2 s" in names
    assert "$T_p$ = 4 s" in names


def test_feasibility_points_with_equal_results_stay_apart() -> None:
    r = np.array([0.55, 1.02])
    curves = {
        "ū = 8": (r, np.array([4.07, np.nan]), np.array([3.3, 5.0]), np.array([4.07, 5.0])),
        "ū = 6": (r, np.array([4.07, np.nan]), np.array([3.3, 5.0]), np.array([4.07, 5.0])),
    }
    fig = plotting.plot_feasibility(curves, fraction=0.95, norm_unit="rad, rad/s")
    ax = fig.axes[0]
    points = [c.lines[0] for c in ax.containers if c.get_label() in curves]
    assert len(points) == 2
    assert all(ln.get_linestyle() == "None" for ln in points)
    assert points[0].get_xdata()[0] != points[1].get_xdata()[0]
    assert points[0].get_marker() != points[1].get_marker()
    assert ax.get_xlabel() == r"$\|x_0\|_2$ [rad, rad/s]"


def test_sweep_figures_carry_run_counts_and_deadlines(tmp_path: Path) -> None:
    n = 8
    runs = {
        "method": np.array(["pt"] * n),
        "deadline": np.array([2.2] * 4 + [4.0] * 4),
        "entry_over_deadline": np.linspace(0.5, 1.5, n),
        "max_abs_u": np.full(n, 8.0),
        "meets_deadline": np.array([True, False, False, False, True, True, True, False]),
    }
    grid = np.exp(-np.linspace(0, 6, 31))[None, :] * np.ones((n, 1))
    names = plotting.save_sweep_figures(
        tmp_path,
        runs=runs,
        norm_times=np.linspace(0, 6, 31),
        norm_grid=grid,
        min_deadline=[],
        u_bar=[8.0, 8.0],
        r_x=0.04,
        fraction=0.95,
    )
    assert set(names) == {
        "entry_time_hist.png",
        "peak_u_hist.png",
        "norm_bands.png",
        "compliance.png",
    }
    assert all((tmp_path / name).stat().st_size > 0 for name in names)


def test_vline_helper_finds_marks() -> None:
    _fig, ax = plt.subplots()
    ax.axvline(1.5)
    ax.add_line(Line2D([0, 1], [0, 1]))
    assert _vlines(ax) == {1.5}
