"""``ptirl run`` as one import: build a scenario, prepare it, run it, measure the outcome.

The work is split by responsibility, and every name is importable from here:

* :mod:`ptirl.experiments.build`: the one factory (plant, signals, game, basis, design,
  critic law, controller) and :func:`check_scenario`;
* :mod:`ptirl.experiments.stages`: the data protocol as frozen stages folded over a context
  (warm starts, policy iteration, policy search, the bank, σ_min from the stack);
* :mod:`ptirl.experiments.run`: :func:`prepare_scenario` (the fold), :func:`run_prepared`,
  :func:`run_scenario` and the result objects;
* :mod:`ptirl.experiments.metrics`: the metrics of ``summary.json`` and the assumption checks.
"""

from __future__ import annotations

from ptirl.experiments.build import (
    MAX_BASIS,
    PROBE_FREQUENCIES,
    Built,
    ScenarioError,
    build_basis,
    build_controller,
    build_critic,
    build_game,
    build_plant,
    build_scenario,
    build_signal,
    check_scenario,
    critic_gain,
    critic_law,
    design_for,
    game_lambda_x,
    initial_weights,
    one_line,
    scenario_controller,
)
from ptirl.experiments.metrics import (
    check_trajectory,
    compute_metrics,
    entry_time,
    exogenous_assumptions,
)
from ptirl.experiments.run import (
    PreparedScenario,
    RunFailed,
    RunInterrupted,
    RunResult,
    at_deadline,
    compute_warm_start,
    prepare_scenario,
    replace_critic,
    run_key,
    run_prepared,
    run_scenario,
)
from ptirl.experiments.stages import (
    WARM_START_INDEPENDENT,
    WarmStart,
    deadline_term_acts,
    koopman_for_scenario,
    pi_warm_start,
    stages_for,
    warm_start_controller,
    warm_start_critic,
    warm_start_key,
)

__all__ = [
    "MAX_BASIS",
    "PROBE_FREQUENCIES",
    "WARM_START_INDEPENDENT",
    "Built",
    "PreparedScenario",
    "RunFailed",
    "RunInterrupted",
    "RunResult",
    "ScenarioError",
    "WarmStart",
    "at_deadline",
    "build_basis",
    "build_controller",
    "build_critic",
    "build_game",
    "build_plant",
    "build_scenario",
    "build_signal",
    "check_scenario",
    "check_trajectory",
    "compute_metrics",
    "compute_warm_start",
    "critic_gain",
    "critic_law",
    "deadline_term_acts",
    "design_for",
    "entry_time",
    "exogenous_assumptions",
    "game_lambda_x",
    "initial_weights",
    "koopman_for_scenario",
    "pi_warm_start",
    "prepare_scenario",
    "replace_critic",
    "run_key",
    "run_prepared",
    "run_scenario",
    "scenario_controller",
    "stages_for",
    "warm_start_controller",
    "warm_start_critic",
    "warm_start_key",
]

# The former private names, for callers outside this package's owners (reproduce, the
# batched simulator, research scripts) until they move to the public ones above.
_Built = Built
_build = build_scenario
_design = design_for
_controller = scenario_controller
_signal = build_signal
_check_trajectory = check_trajectory
_one_line = one_line
