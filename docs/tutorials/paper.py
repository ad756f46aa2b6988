"""Reproduce the paper's experiment: ``ptirl run paper-tp2.2`` through the API.

The built-in scenario ``paper-tp2.2`` is the paper's §VI: the two-link manipulator from
``x0 = (1.470, −1.155, 0.420, −0.315)`` under the FDI attack and the torque disturbance, the
game and design parameters of the paper, the deadline ``T_p = 2.2 s``, 12 s simulated at
1 ms. ``ptirl run paper-tp2.2`` runs it and writes a results directory; here the same run
goes through the Python API, so that every number is at hand.

To keep the documentation build short, this script shortens the data protocol that runs
before the online learning (banks of 200 windows instead of 600, 2 + 1 policy-iteration
rounds instead of 3 + 3). The full default protocol is ``ptirl run paper-tp2.2`` (well under a
minute on two cores); its numbers are on the page *Measured results*, and they differ from
these. This is one scenario of the paper, not the whole of it (both deadlines, the five
initial conditions, the two baselines, the figures): the end of the output says whether
this version of ptirl has a command for that.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from ptirl.experiments.runner import run_scenario
from ptirl.experiments.scenario import Scenario, load_scenario

paper = load_scenario("paper-tp2.2")
# Shorter data protocol (the only change): validated like any scenario.
learner = paper.learner.model_dump()
learner["bank"]["windows"] = 200
learner["warm_start"]["rounds"] = 2
learner["policy_iterations"] = 1
scenario = Scenario.model_validate({**paper.model_dump(), "learner": learner})

t0 = time.perf_counter()
result = run_scenario(scenario, progress=lambda msg: print(f"  [ptirl] {msg}"))
print(f"status: {result.status}   ({time.perf_counter() - t0:.0f} s)")

d = result.design
print("\nthe gains the deadline implies (ptirl design --deadline 2.2):")
print(f"  T_W = {d.T_W:.4g} s, T_X = {d.T_X:.4g} s  (T_p = T_E + T_W + T + T_X)")
print(f"  lambda_x = {d.lambda_x:.7g}   alpha_c = {d.alpha_c:.7g}  (binding: {d.alpha_binding})")

m = result.metrics
print("\nthe outcome of the run (summary.json's metrics):")
print(f"  ‖x(T_p)‖           = {m['state_norm_at_deadline']:.3g}   (r_x = {m['r_x']:g})")
entry = m["entry_time"]
print(f"  entry into r_x     = {'never' if entry is None else f'{entry:.3g} s'}")
print(f"  max |u|            = {m['max_abs_u']:.6g}   (ū = 8, respected: {m['u_bound_respected']})")
print(f"  final ‖x‖ (12 s)   = {m['final_state_norm']:.2g}")
print(f"  σ_min of the stack = {m['sigma_min']:.3g}   (σ_req = {scenario.design.sigma_req:g})")

figures = os.environ.get("PTIRL_FIGURES")
if figures:
    from ptirl.plotting import plot_states

    fig = plot_states(result.trajectory, deadline=d.T_p, r_x=scenario.simulation.r_x)
    fig.savefig(Path(figures) / "states.png", dpi=100)

from ptirl.cli import build_parser  # noqa: E402  (only to list the commands)

if " reproduce " in build_parser().format_help():
    print("\nthe whole paper (both deadlines, five initial states, baselines): ptirl reproduce")
else:
    print("\nno command reproduces the whole paper yet (both deadlines, five initial states,")
    print("baselines); this tutorial runs one of its scenarios")
