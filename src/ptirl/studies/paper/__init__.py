"""The paper's experiment (§VI, ``sec:simulation``) as a study: a client of ptirl's API.

:func:`reproduce` runs everything the paper reports and returns a :class:`Reproduction`;
:func:`write_reproduction` writes the figures (PNG and PDF), ``report.json``, ``report.md``
and ``manifest.json``. ``ptirl reproduce`` is the command-line form.

The modules:

* :mod:`~ptirl.studies.paper.config` -- deadlines, initial states, baselines, protocols,
  references and variants, and the scenario of every run;
* :mod:`~ptirl.studies.paper.tasks` -- the tasks (warm starts, deadlines, baselines,
  references, variants) and the process pool;
* :mod:`~ptirl.studies.paper.reproduction` -- :func:`reproduce`: the tasks scheduled and
  assembled;
* :mod:`~ptirl.studies.paper.claims`, :mod:`~ptirl.studies.paper.certificates` -- the
  claims as pure functions of a run table, and the certificates next to a run;
* :mod:`~ptirl.studies.paper.diagnostics` -- the numbers behind the failing claims;
* :mod:`~ptirl.studies.paper.figures`, :mod:`~ptirl.studies.paper.report` -- the figures,
  ``report.md`` and the results directory.

The report renders numbers, criteria and verdicts; what they mean is written in
docs/results.md ("Reading the report: why the claims fail").

What is run
    * PT-IRL (the predefined-time critic, gains from the design formulas) for ``T_p = 2.2``
      and ``10 s``, nominal ``x0``, 12 s, under the paper's attack and disturbance.
    * Five initial states with ``‖x0‖ ≈ 0.55, 1.02, 1.48, 1.94, 2.40``: the nominal direction
      scaled (the nominal state itself has ``‖x0‖ = 1.9418 ≈ 1.94`` and is used unscaled as
      the fourth level), for both deadlines (PT-IRL, under the headline protocol and
      ``deadline-search``, ``MULTI_IC_PROTOCOLS``; the paper's multi-IC test is
      PT-IRL's, the baselines start from the nominal x0).
    * The baselines (docs/baselines.md, ``BASELINES``), each a method with its own law
      and its own cost, neither derived from a deadline: fixed-time IRL (the same two-power
      law with the fixed gain ``FIXED_TIME_GAIN``, and the state penalty with the fixed
      gain ``FIXED_TIME_LAMBDA_X``) and conventional ADP-IRL (the normalised-gradient
      law with the gain ``GRADIENT_GAIN`` on the quadratic state cost, λx = 0). Each
      runs every data protocol as its own method: the same warm start (the very weights
      PT-IRL starts from at T_p = 2.2 s), the same banks' start states, seed, signals, bound
      and horizon, and its own cost in every window target, policy-iteration round and
      policy search. Nothing in a baseline depends on T_p, so one run (under the 2.2 s
      scenario) gives its rows at both deadlines.
    * Four data protocols (``PROTOCOLS``), reported side by side: ``"warm-start"`` (the
      headline, ``HEADLINE_PROTOCOL``) starts every critic law from the data-driven warm
      start (policy iteration with ``λx = 0``) with the stack recorded under that policy, so
      the critic law does the learning online; ``"offline-pi"`` is ``ptirl run``'s default
      (three more policy-iteration rounds with the design's ``λx`` before the run), where the
      offline rounds have already converged on the same stack and the online law has little
      left to do (run from the nominal x0 only). A third, ``"policy-search"``, is a named
      variant and not the paper's protocol: the critic weights are learned from the measured
      closed-loop cost of controlled experiments (:mod:`ptirl.learner.search`), and the
      searched policy acts for the whole run. A fourth, ``"deadline-search"``, is the same
      search with the design's deadline priced in its objective
      (``learner.search.deadline_weight`` = ``DEADLINE_WEIGHT``); the baselines,
      which have no deadline, keep the plain search there.
    * At ``T_p = 2.2``, the policy at the start of the online run of each protocol with the
      critic switched off (what online learning adds; not for ``"policy-search"``, whose
      searched policy acts anyway). ``variants=True`` (``--variants``)
      adds the design variants of ``VARIANTS``.
"""

from ptirl.studies.paper.claims import CLAIMS, evaluate_claims, run_row
from ptirl.studies.paper.config import (
    BASELINES,
    DEADLINES,
    HEADLINE_PROTOCOL,
    METHODS,
    PROTOCOLS,
    VARIANTS,
    baseline_scenario,
    initial_states,
    scenario_for,
)
from ptirl.studies.paper.figures import figure_builders, make_figures, save_figures
from ptirl.studies.paper.records import Reproduction, RunRecord
from ptirl.studies.paper.report import report_markdown, write_reproduction
from ptirl.studies.paper.reproduction import reproduce, reproduction_inputs
from ptirl.studies.paper.tasks import default_jobs

__all__ = [
    "BASELINES",
    "CLAIMS",
    "DEADLINES",
    "HEADLINE_PROTOCOL",
    "METHODS",
    "PROTOCOLS",
    "VARIANTS",
    "Reproduction",
    "RunRecord",
    "baseline_scenario",
    "default_jobs",
    "evaluate_claims",
    "figure_builders",
    "initial_states",
    "make_figures",
    "report_markdown",
    "reproduce",
    "reproduction_inputs",
    "run_row",
    "save_figures",
    "scenario_for",
    "write_reproduction",
]
