"""A sweep and the minimum-feasible-deadline curve: ``ptirl sweep`` through the API.

One run (*Reproduce the paper*) says how one initial state fares under one attack. A
deadline is a promise about every initial state in a region and every attack within the
bounds, so ptirl has a second kind of study: :func:`ptirl.experiments.sweep.run_sweep` runs
many closed loops of one scenario at once (one compiled program for a batch of runs) and
reports, for each deadline ``T_p``,

* the share of runs that *meet the deadline*: ``‖x(t)‖ <= r_x`` from some ``t <= T_p`` to
  the end of the horizon (the entry time is at most ``T_p``);
* the share inside ``r_x`` at ``t = T_p``, the quantiles of the entry time, the peak
  ``|u|`` against ``ū``, and the runs that failed (left Ω, non-finite);

and, with a :class:`~ptirl.experiments.sweep.MinDeadlineSpec`, the *minimum feasible
deadline* ``T_p,min`` for each radius ``‖x0‖``: the smallest ``T_p`` that a fraction of the
runs meet, found by bisection over ``T_p``. At every ``T_p`` tried, the gains ``λx`` and
``α_c`` are recomputed from the design formulas (``ptirl design --deadline T_p``), so the
curve answers "how short a deadline can this design be asked for", for each ``ū``.

Initial states are drawn on spheres ``‖x0‖ = r``; each run's attack and disturbance are
decaying multi-sines with the paper's frequencies, random phases, random decay and random
amplitudes whose certified bound is a random fraction of ``ā`` (``d̄``), the bounds of the
paper's signals. The same draws are used at every deadline and bisection step (common random
numbers), so differences between deadlines come from the gains. The data protocol (warm
start, policy iteration, data bank) runs once per ``ū`` at the scenario's deadline and serves
every ``T_p`` (``protocol = "shared"``, see :mod:`ptirl.experiments.sweep`).

**This study is small, for the documentation build** (under a minute on two cores, most of
it the two data protocols): 6 runs per deadline, 3 runs per radius in the search, 2
bisection steps in ``[2.2, 5] s``, 6 s simulated instead of 12 s (so "stays inside ``r_x``"
is checked up to 6 s only), and a shorter data protocol: banks of 200 windows instead of
600, 2 rounds of policy iteration with ``λx = 0`` and none with the design's ``λx`` instead of
3 + 3 (*Reproduce the paper* keeps 2 + 1; here each ``ū`` needs a protocol of its own, and
the round with the design's ``λx`` would add about 5 s to each). Its fractions are
shares of 3 or 6 runs and its brackets are coarse: read them as an example of the output,
not as a measurement. The output ends with the command that runs exactly this study from
the command line. The full-size study is ``ptirl sweep paper-tp2.2 --min-deadline``: 256
runs at ``T_p = 2.2 s`` (add ``--deadlines``) on the paper's five radii, a search with 40
runs per radius for ``ū × 1, 0.75, 1.5``, the full protocol, 12 s simulated, bisection in
``[0.4, 10] s`` to 2 %: many sweeps, each of them the batched loop of this page
(``--scheduler`` sends the chunks to a Dask cluster instead).
``ptirl sweep paper-tp2.2 --quick --min-deadline`` is a middle size.

Reading the figures (the five that ``ptirl sweep`` writes into its results directory, drawn
here by the same :func:`ptirl.plotting.save_sweep_figures`, and one more):
``feasibility.png`` is the curve ``T_p,min`` against ``‖x0‖``, one line per ``ū``, the bars
spanning the final bisection bracket and a cross at ``high`` where no deadline up to it was
met; ``compliance.png`` is the share of the grid's runs that meet each grid deadline;
``search_compliance.png`` (:func:`ptirl.plotting.plot_compliance` on the bisection's own
evaluations) is the same share at every ``T_p`` the search tried, per radius and ``ū``: the
check that the share does grow with ``T_p``, as bisection assumes; ``entry_time_hist.png``
histograms ``entry time / T_p`` per deadline (a run meets the deadline left of the dashed
line at 1); ``peak_u_hist.png`` and ``norm_bands.png`` are the peak ``|u|`` against ``ū``
and the 5–95 % band of ``‖x(t)‖``.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from ptirl import Scenario, SweepSpec, load_scenario, load_sweep, run_sweep, scenario_to_toml
from ptirl.experiments.batch import LocalExecutor
from ptirl.experiments.sweep import NoProgress
from ptirl.plotting import plot_compliance, save_sweep_figures

HERE = Path(__file__).resolve().parent
FIGURES = Path(os.environ.get("PTIRL_FIGURES", HERE / "figures" / "sweep"))

# The scenario: paper-tp2.2 with a shorter data protocol (the only change to it).
paper = load_scenario("paper-tp2.2")
learner = paper.learner.model_dump()
learner["bank"]["windows"] = 200
learner["warm_start"]["rounds"] = 2
learner["policy_iterations"] = 0
scenario = Scenario.model_validate({**paper.model_dump(), "learner": learner})

# The sweep, as the fields of a [sweep] table (SweepSpec validates them).
SWEEP = {
    "n_runs": 6,  # per deadline, split evenly over the radii: 2 per shell
    "deadlines": [2.2, 3.5, 5.0],
    "horizon": 6.0,  # [s]; every T_p (and the search's high) must be <= the horizon
    "chunk_size": 3,  # runs per compiled call: the grid and the search share one program
    "seed": 0,
    "initial_states": {"sampling": "shells", "radii": [0.55, 1.48, 2.4]},
    "min_deadline": {
        "fraction": 0.95,  # with 3 runs per radius: all 3 must meet T_p
        "radii": [0.55, 1.02],
        "runs_per_radius": 3,
        "u_bar_scales": [1.0, 0.75],  # ū = 8 (the paper's) and ū = 6
        "low": 2.2,  # the bracket [low, high]: the paper's deadline to 5 s
        "high": 5.0,
        "max_steps": 2,
    },
}
spec = SweepSpec.model_validate({**SWEEP, "scenario": scenario})


class Phases(NoProgress):
    """Print the phases of the sweep (data protocols, grid, searches), not every chunk."""

    label = ""

    def start(self, total: int, label: str) -> None:
        if label != self.label:  # a search calls start once per bisection step
            print(f"  [sweep] {label}")
        self.label = label

    def note(self, text: str) -> None:
        if text.startswith(("data protocol", "  done")):
            print(f"  [sweep] {text}")


t0 = time.perf_counter()
result = run_sweep(spec, progress=Phases(), executor=LocalExecutor(workers=2))
wall = time.perf_counter() - t0
n_sim = len(result.runs["run"]) + len(result.search_runs["run"])
print(f"{n_sim} closed loops of {spec.horizon_s:g} s in {wall:.0f} s")

# 1. The gains at each deadline of the grid: recomputed from T_p, the data bank shared.
print("\nthe gains of each deadline (ptirl design --deadline T_p):")
print(f"  {'T_p [s]':>7s} {'λx':>8s} {'α_c':>9s}  binding bound")
for d in result.designs:
    if d["u_bar_scale"] == 1.0 and d["deadline"] in spec.deadline_list:
        print(f"  {d['deadline']:7.3g} {d['lambda_x']:8.4g} {d['gain']:9.4g}  {d['alpha_binding']}")

# 2. The statistics per deadline: over all runs ("all"), then per shell ‖x0‖ = r.
r_x = scenario.simulation.r_x
u_bar = max(scenario.game.u_bar)
print(f"\nstatistics per deadline (r_x = {r_x:g}, ū = {u_bar:g}; entry: into ‖x‖ <= r_x for good)")
LEFT = "  {:>4s} {:>5s} {:>4s} {:>5s} {:>6s} {:>5s}  "
COLUMNS = LEFT + "{:>6s} {:>6s} {:>6s}  {:>8s}  {}"
print(" " * len(LEFT.format(*[""] * 6)) + f"{'entry time [s]':^20s}")
head = COLUMNS.format(
    "T_p", "‖x0‖", "runs", "meets", "inside", "never", "p5", "median", "p95", "ū−max|u|", "failed"
)
print(head)
print("  " + "-" * (len(head) - 2))


def _s(v: float | None) -> str:
    return "never" if v is None else f"{v:.2f}"  # None: no run of the group entered


for row in result.statistics:
    q = row["entry_over_deadline"]  # quantiles of entry / T_p; times T_p: seconds
    t_p = row["deadline"]
    fails = ", ".join(f"{n} {k}" for k, n in row["failures"].items()) or "0"
    print(
        COLUMNS.format(
            f"{t_p:.3g}",
            "all" if row["radius"] is None else f"{row['radius']:.2f}",
            str(row["n_runs"]),
            f"{row['fraction_meets_deadline']:.2f}",
            f"{row['fraction_inside_at_deadline']:.2f}",
            f"{row['fraction_never_entered']:.2f}",
            *(_s(None if q[k] is None else q[k] * t_p) for k in ("p05", "median", "p95")),
            f"{u_bar - row['max_abs_u']['max']:.1e}",
            fails,
        )
    )
respected = all(r["u_bound_always_respected"] for r in result.statistics)
print(f"  |u| < ū in every run at every time: {respected}")

# 3. The minimum feasible deadline per radius and ū, with the points the bisection tried.
md = spec.min_deadline
assert md is not None
print(
    f"\nminimum feasible deadline: smallest T_p in [{md.low:g}, {md.high:g}] s met by"
    f" >= {md.fraction:g} of {md.runs_per_radius} runs per radius"
)
print(
    f"  {'ū':>4s} {'‖x0‖':>5s} {'T_p,min':>7s}  {'bracket [s]':13s} {'verdict':21s}",
    "tried T_p: share",
)
for row in result.min_deadline:
    t_min = "-" if row["deadline_min"] is None else f"{row['deadline_min']:.2f}"
    lo, hi = row["bracket"]
    tried = ", ".join(
        f"{e['deadline']:.2f}: {e['fraction_meets']:.2f}"
        for e in sorted(row["evaluations"], key=lambda e: e["deadline"])
    )
    print(
        f"  {max(row['u_bar']):4g} {row['radius']:5.2f} {t_min:>7s}  [{lo:.2f}, {hi:.2f}]"
        f"  {row['verdict']:21s} {tried}"
    )

# 4. Figures: those `ptirl sweep` writes (save_sweep_figures), and the compliance curves
#    that the bisection's own evaluations trace (one per radius and ū).
FIGURES.mkdir(parents=True, exist_ok=True)
names = save_sweep_figures(
    FIGURES,
    runs=result.runs,
    norm_times=result.norm_times,
    norm_grid=result.norm_grid,
    min_deadline=result.min_deadline,
    u_bar=scenario.game.u_bar,
    r_x=r_x,
    fraction=md.fraction,
)
curves = {
    f"‖x0‖ = {row['radius']:g}, ū = {max(row['u_bar']):g}": (
        np.array([e["deadline"] for e in row["evaluations"]]),
        np.array([e["fraction_meets"] for e in row["evaluations"]]),
    )
    for row in result.min_deadline
}
fig = plot_compliance(curves, fraction=md.fraction)
fig.axes[0].set_title("compliance at the deadlines the bisection tried", fontsize=9)
fig.savefig(FIGURES / "search_compliance.png", dpi=120)
names.append("search_compliance.png")
print(f"\nfigures: {', '.join(sorted(names))}")

print(
    """
how to read it:
  meets    share of runs inside r_x from some t <= T_p on (entry time <= T_p): compliance
  inside   share with ‖x(T_p)‖ <= r_x (a run can be inside at T_p and leave again)
  never    share of runs that did not end inside r_x (entry time undefined)
  entry    quantiles over the runs of the time from which ‖x‖ stays <= r_x
  ū−max|u| how close the largest |u_j| of any run came to ū (near 0: saturated); the
           bounded policy keeps |u_j| < ū by construction
  T_p,min  the top of the final bracket: the shortest deadline tried that the fraction met;
           the deadline can be between the bracket's ends. "met at low": even low is met;
           "infeasible up to high": not even high is. Bisection assumes the share grows with
           T_p; the tried points (and search_compliance.png) show whether it did here"""
)

# 5. The same study from the command line: a scenario file with a [sweep] table.
lines = ["[sweep]"]
tables = []
for key, value in SWEEP.items():
    if isinstance(value, dict):
        tables += ["", f"[sweep.{key}]", *(f"{k} = {json.dumps(v)}" for k, v in value.items())]
    else:
        lines.append(f"{key} = {json.dumps(value)}")
table = "\n".join(f"  {line}" if line else "" for line in lines + tables)
with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "sweep.toml"
    path.write_text(scenario_to_toml(scenario) + "\n" + table + "\n", encoding="utf-8")
    assert load_sweep(str(path)) == spec  # `ptirl sweep` reads the file as exactly this study
print(
    f"""
the same study from the command line (the file gives the sweep's fields; flags override):
  ptirl scenario show paper-tp2.2 > sweep.toml
  # in it: [learner] policy_iterations = 0, [learner.bank] windows = 200,
  #        [learner.warm_start] rounds = 2
  # append:
{table}
  ptirl sweep sweep.toml --out runs/sweep-tutorial
writes runs.csv, statistics.csv, min_deadline.csv, search_runs.csv, summary.json and the
figures above (all but search_compliance.png) into runs/sweep-tutorial.
the full-size study: ptirl sweep paper-tp2.2 --min-deadline
a middle size:       ptirl sweep paper-tp2.2 --quick --min-deadline"""
)
