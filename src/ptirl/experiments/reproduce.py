"""Reproduce the paper's experiment (§VI, ``sec:simulation``) and check its claims.

:func:`reproduce` runs everything the paper reports and returns a :class:`Reproduction`;
:func:`write_reproduction` writes the figures (PNG and PDF), ``report.json`` and
``report.md``. ``ptirl reproduce`` is the command-line form.

What is run
    * PT-IRL (the predefined-time critic, gains from the design formulas) for ``T_p = 2.2``
      and ``10 s``, nominal ``x0``, 12 s, under the paper's attack and disturbance.
    * Five initial states with ``‖x0‖ ≈ 0.55, 1.02, 1.48, 1.94, 2.40``: the nominal direction
      scaled (the nominal state itself has ``‖x0‖ = 1.9418 ≈ 1.94`` and is used unscaled as
      the fourth level), for both deadlines (PT-IRL, under the headline protocol and
      ``deadline-search``, :data:`MULTI_IC_PROTOCOLS`; the paper's multi-IC test is
      PT-IRL's, the baselines start from the nominal x0).
    * The baselines (docs/baselines.md, :data:`BASELINES`), each a method with its own law
      and its own cost, neither derived from a deadline: fixed-time IRL (the same two-power
      law with the fixed gain :data:`FIXED_TIME_GAIN`, and the state penalty with the fixed
      gain :data:`FIXED_TIME_LAMBDA_X`) and conventional ADP-IRL (the normalised-gradient
      law with the gain :data:`GRADIENT_GAIN` on the quadratic state cost, λx = 0). Each
      runs every data protocol as its own method: the same warm start (the very weights
      PT-IRL starts from at T_p = 2.2 s), the same banks' start states, seed, signals, bound
      and horizon, and its own cost in every window target, policy-iteration round and
      policy search. Nothing in a baseline depends on T_p, so one run (under the 2.2 s
      scenario) gives its rows at both deadlines.
    * Four data protocols (:data:`PROTOCOLS`), reported side by side: ``"warm-start"`` (the
      headline, :data:`HEADLINE_PROTOCOL`) starts every critic law from the data-driven warm
      start (policy iteration with ``λx = 0``) with the stack recorded under that policy, so
      the critic law does the learning online; ``"offline-pi"`` is ``ptirl run``'s default
      (three more policy-iteration rounds with the design's ``λx`` before the run), where the
      offline rounds have already converged on the same stack and the online law has little
      left to do (run from the nominal x0 only). A third, ``"policy-search"``, is a named
      variant and not the paper's protocol: the critic weights are learned from the measured
      closed-loop cost of controlled experiments (:mod:`ptirl.learner.search`), and the
      searched policy acts for the whole run. A fourth, ``"deadline-search"``, is the same
      search with the design's deadline priced in its objective
      (``learner.search.deadline_weight`` = :data:`DEADLINE_WEIGHT`); the baselines,
      which have no deadline, keep the plain search there.
    * At ``T_p = 2.2``, the policy at the start of the online run of each protocol with the
      critic switched off (what online learning adds; not for ``"policy-search"``, whose
      searched policy acts anyway). ``variants=True`` (``--variants``)
      adds the design variants of :data:`VARIANTS`.

Each deadline's warm start is computed first, one task per deadline. Then the deadlines
(at T_p = 2.2 s two tasks, the policy-iteration protocols and the searches), the baselines
(one task, from the BASELINE_DEADLINE warm start) and the references are independent tasks,
run in worker processes (``jobs``) when two CPUs are available; ``jobs=1`` runs everything in
this process.

Claims (SPEC §2, 1–8) are evaluated by the pure functions :func:`claim_1` … :func:`claim_8`
on a run table (a list of row dicts, :func:`run_row`), so they can be tested on synthetic
tables. Every claim states its pass criterion; nothing is tuned per claim.

Within one reproduction the compiled closed loops are reused through JAX's persistent
compilation cache in a temporary directory (removed at the end), unless the user has set
one already: the 12 s loops of one deadline differ only in their inputs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np

from ptirl._checks import check_int
from ptirl.design import DesignResult, ResidualConstants, certify, mismatch_coefficients
from ptirl.experiments.references import (
    BestPolicy,
    OptimalInput,
    PolicyRun,
    best_policy_weights,
    evaluate_policy,
    optimal_input,
)
from ptirl.experiments.runner import (
    PreparedScenario,
    RunResult,
    WarmStart,
    _build,
    at_deadline,
    build_basis,
    compute_warm_start,
    entry_time,
    prepare_scenario,
    run_key,
    run_prepared,
)
from ptirl.experiments.scenario import (
    BUILTIN,
    FiniteDifferenceSpec,
    KoopmanSpec,
    NoWarmStartSpec,
    Scenario,
    merged,
    updated,
)

if TYPE_CHECKING:
    from ptirl.results import ManifestStart

__all__ = [
    "BASELINES",
    "BASELINE_DEADLINE",
    "CLAIMS",
    "DEADLINES",
    "FIXED_TIME_GAIN",
    "FIXED_TIME_LAMBDA_X",
    "GRADIENT_GAIN",
    "HEADLINE_PROTOCOL",
    "IC_LEVELS",
    "METHODS",
    "MULTI_IC_PROTOCOLS",
    "PAPER_DESIGN",
    "PROTOCOLS",
    "Protocol",
    "Reproduction",
    "baseline_scenario",
    "certificate_check",
    "claim_1",
    "claim_2",
    "claim_3",
    "claim_4",
    "claim_5",
    "claim_6",
    "claim_7",
    "claim_8",
    "default_jobs",
    "design_entries",
    "evaluate_claims",
    "figure_builders",
    "initial_states",
    "make_figures",
    "report_markdown",
    "reproduce",
    "run_row",
    "scenario_for",
    "settling_time",
    "sigma_growth",
    "weight_path_fraction",
    "write_reproduction",
]

DEADLINES = (2.2, 10.0)
#: ``‖x0‖`` levels of the multi-initial-condition test (§VI).
IC_LEVELS = (0.55, 1.02, 1.48, 1.94, 2.40)
QUICK_IC_LEVELS = (1.94, 2.40)
#: The level the nominal ``x0`` stands for (its norm is 1.9418).
NOMINAL_LEVEL = 1.94

#: Gain of the fixed-time IRL baseline: one round number for both deadlines, below both
#: deadline-derived ``α_c`` (2.9e3 and 1.1e4), so the baseline gets no deadline information.
FIXED_TIME_GAIN = 1.0e3
#: Gain of the conventional ADP-IRL baseline (normalised gradient on ``½e²``), the same number.
GRADIENT_GAIN = 1.0e3
#: State-penalty gain of the fixed-time IRL baseline's cost: the penalty terms
#: ``κ1‖x‖^{2γ1} + κ2‖x‖^{2ν}`` of Remark cost_induced_fixed_time with a unit gain, one
#: round number not derived from a deadline (chosen before any baseline was run).
FIXED_TIME_LAMBDA_X = 1.0

#: The baselines as methods of their own (docs/baselines.md): method -> scenario updates by
#: section. ADP-IRL's cost is the quadratic state cost ``xᵀQx x`` (λx = 0).
BASELINES: dict[str, dict[str, dict[str, Any]]] = {
    # no deadline: a protocol's deadline term (``deadline-search``) is not theirs
    "fixed-time-irl": {
        "learner": {
            "law": "fixed_time",
            "gain": FIXED_TIME_GAIN,
            "search": {"deadline_weight": 0.0},
        },
        "game": {"lambda_x": FIXED_TIME_LAMBDA_X},
    },
    "adp-irl": {
        "learner": {"law": "gradient", "gain": GRADIENT_GAIN, "search": {"deadline_weight": 0.0}},
        "game": {"lambda_x": 0.0},
    },
}
#: Weight β of the deadline term of the ``deadline-search`` protocol
#: (``learner.search.deadline_weight``): the round number of the first deadline-term
#: probe (research/deadline_search.py, a hinge), kept for this form before it was measured.
#: docs/results.md shows β = 3, 10, 30 and 100.
DEADLINE_WEIGHT = 10.0
#: The deadline of the scenario the baselines run under. Their gains and costs do not depend
#: on T_p, so the same run gives their rows at every deadline (``runner.at_deadline``); their
#: warm start is then bit for bit PT-IRL's at this deadline.
BASELINE_DEADLINE = 2.2

#: The methods, in table order: key -> label.
METHODS: dict[str, str] = {
    "pt-irl": "PT-IRL",
    "fixed-time-irl": "Fixed-time IRL",
    "adp-irl": "ADP-IRL",
}

#: The model-based references of the report (:mod:`ptirl.experiments.references`), nominal
#: x0 at T_p = 2.2 s, in report order: name -> ``kind`` ("open-loop": :func:`optimal_input`;
#: "policy": :func:`best_policy_weights` on the critic's basis, plus the norms of
#: :data:`REFERENCE_NORMS` where ``extra``) and keyword arguments. The cost problems run 4 s
#: so that they do not end at the deadline. Open-loop cost, measured: 400 L-BFGS-B iterations
#: give J = 92.29 against 92.20 after 3000, and RK4 at 10 ms against 5 ms changes J by 0.01 %.
REFERENCES: dict[str, dict[str, Any]] = {
    "open-loop optimum of ‖x(2.2)‖": {
        "kind": "open-loop",
        "objective": "terminal",
        "horizon": 2.2,
        "hold": 0.01,
        "substeps": 5,
        "maxiter": 3000,
    },
    "open-loop optimum of the game's cost (design λx)": {
        "kind": "open-loop",
        "objective": "cost",
        "horizon": 4.0,
        "hold": 0.02,
        "substeps": 2,
        "maxiter": 400,
    },
    "best policy of the critic's basis for the game's cost": {
        "kind": "policy",
        "extra": False,
        "horizon": 4.0,
        "dt": 2e-3,
        "maxiter": 300,
    },
    "best policy of quadratic + ‖x‖ + ‖x‖^1.5 critics for the game's cost": {
        "kind": "policy",
        "extra": True,
        "horizon": 4.0,
        "dt": 2e-3,
        "maxiter": 300,
    },
}
#: The order in which they are submitted to the workers: longest first, so that the short
#: ones fill in at the end.
REFERENCES_LONGEST_FIRST = (
    "best policy of quadratic + ‖x‖ + ‖x‖^1.5 critics for the game's cost",
    "open-loop optimum of the game's cost (design λx)",
    "best policy of the critic's basis for the game's cost",
    "open-loop optimum of ‖x(2.2)‖",
)
#: The richer basis of the second policy reference (and of the matching ``--variants`` row):
#: the critic's basis plus the smoothed norms ``(‖x‖² + ε²)^{p/2} − ε^p`` (``PowerBasis``),
#: the shapes V* has near 0 (SPEC §3); scenario fields of ``[basis]``.
REFERENCE_NORMS: dict[str, Any] = {"norm_powers": [1.0, 1.5], "norm_eps": 0.03}
#: ``--quick``: fewer iterations (a smoke test of the path, not the numbers).
QUICK_REFERENCE_MAXITER = 60
QUICK_POLICY_MAXITER = 15

#: Relative tolerance of the critic settling time: ``‖W(t) − W(end)‖ ≤ SETTLE_TOL ‖W(end)‖``.
SETTLE_TOL = 1e-3
#: Share of ``ū`` above which the input counts as "at the bound" (claims 4, 5, 8).
NEAR_BOUND = 0.9
#: The paper's design numbers (§VI): T_p -> name -> value.
PAPER_DESIGN: dict[float, dict[str, Any]] = {
    2.2: {
        "T_W": 0.555,
        "T_X": 1.295,
        "lambda_x": 4.137109e1,
        "alpha_c": 1.064897e4,
        "alpha_binding": "critic",
    },
    10.0: {
        "T_W": 2.895,
        "T_X": 6.755,
        "lambda_x": 7.931245,
        "alpha_c": 2.876914e3,
        "alpha_binding": "closed_loop_high",
    },
}
DESIGN_RTOL = 1e-6

# What the research helper measured with frozen-policy experiments outside this command
# (issue notes), at seed 0; shown in the variants table of a seed-0 reproduction, clearly
# labelled.
SEPARATE_VARIANTS: tuple[dict[str, Any], ...] = (
    {
        "name": "warm start only, policy frozen (λx = 0 PI)",
        "basis": "quadratic (10)",
        "data": "banks of 600 windows",
        "pi_rounds": 0,
        "warm_start": "quadratic-pi (3 rounds)",
        "probing": "0.5",
        "state_norm_at_2.2": 0.143,
        "entry_time": None,
        "max_abs_u": None,
    },
    {
        "name": "quadratic + (xᵀP̂x)^{3/4} (PowerBasis, P̂ from the learned form, two stages)",
        "basis": "quadratic (10) + PowerBasis",
        "data": "banks of 600 windows",
        "pi_rounds": "chained over two stages",
        "warm_start": "quadratic-pi",
        "probing": "0.5",
        "state_norm_at_2.2": 0.122,
        "entry_time": 3.2,
        "max_abs_u": None,
    },
)
SEPARATE_SOURCE = "measured separately (see issue notes)"


@dataclass(frozen=True)
class Protocol:
    """A data protocol: updates of ``scenario.learner`` (and ``scenario.basis``) on top of the
    built-in scenario."""

    name: str
    description: str
    learner: Mapping[str, Any]
    basis: Mapping[str, Any] = field(default_factory=dict)


PROTOCOLS: dict[str, Protocol] = {
    "warm-start": Protocol(
        "warm-start",
        "warm start by 3 policy-iteration rounds with λx = 0, then the replay stack recorded "
        "under the warm-start policy (policy_iterations = 0): every critic law starts from the "
        "same weights and does the learning online",
        {"policy_iterations": 0},
    ),
    "offline-pi": Protocol(
        "offline-pi",
        "`ptirl run` default: the warm start, then 3 offline policy-iteration rounds with the "
        "design's λx on fresh banks, then the stack; the online critic starts where the offline "
        "rounds converged",
        {},
    ),
    "policy-search": Protocol(
        "policy-search",
        "named variant, not the paper's protocol: the warm start, then measured-cost policy "
        "search (`ptirl.learner.search`: at most 100 L-BFGS-B iterations, each cost measured "
        "on 16 controlled 4 s experiments from Ω, no f) on the same quadratic basis; the "
        "searched policy acts for the whole run while the online critic learns alongside, "
        "because the critic's own fixed point is a worse policy (docs/results.md)",
        {"policy_iterations": 0, "search": {"kind": "finite-difference", "iterations": 100}},
    ),
    "deadline-search": Protocol(
        "deadline-search",
        "named variant, beyond the paper: `policy-search` with the design's deadline in the "
        "measured objective, each experiment also charged "
        f"{DEADLINE_WEIGHT:g} ∫_{{T_p}}^{{4 s}} log(1 + ‖x‖²/r_x²) dt (the promise ‖x‖ ≤ r_x "
        "after T_p, eq:pointwise_x, priced by the relative miss; no f). At T_p = 10 s the "
        "experiments end before the deadline, so the term is empty there and the runs are "
        "`policy-search`'s. The baselines have no deadline and keep the plain search",
        {
            "policy_iterations": 0,
            "search": {
                "kind": "finite-difference",
                "iterations": 100,
                "deadline_weight": DEADLINE_WEIGHT,
            },
        },
    ),
}
#: How the T_p = 2.2 s protocols are split into worker tasks (the other deadline runs all of
#: them in one): the policy-iteration protocols and the searches take about as long.
DEADLINE_TASK_GROUPS: tuple[tuple[str, ...], ...] = (
    ("warm-start", "offline-pi"),
    ("policy-search", "deadline-search"),
)
#: The protocol of the headline claims, chosen before measuring: the paper's claims 2, 7 and
#: 8 are about what the critic law does while it learns; under ``"offline-pi"`` the law
#: starts at the fixed point of the same stack and has nothing left to learn, so those
#: claims would test nothing.
HEADLINE_PROTOCOL = "warm-start"
#: The protocols whose PT-IRL runs also start from every level of :data:`IC_LEVELS` (the
#: multi-initial-condition test, claims 5 and 6): the headline, and ``deadline-search``, the
#: variant that meets claim 3, so that claims 3, 4 and 5 are scored on one protocol. At
#: T_p = 10 s ``deadline-search``'s runs are ``policy-search``'s policy (the term is empty).
MULTI_IC_PROTOCOLS = (HEADLINE_PROTOCOL, "deadline-search")

#: Coarser settings of ``--quick`` (CI smoke test): the numbers are not the reproduction's.
QUICK_LEARNER = {"bank": {"windows": 250}, "warm_start": {"rounds": 1}}
QUICK_PI_ROUNDS = 1
QUICK_SEARCH_ITERATIONS = 8
QUICK_SIMULATION = {"horizon": 10.0, "dt": 2e-3}

#: Design variants run by ``--variants`` at ``T_p = 2.2`` (PT-IRL, nominal x0):
#: name -> (scenario updates by section, what changes).
VARIANTS: dict[str, dict[str, dict[str, Any]]] = {
    "paper literal (W0 = 0, no warm start, no PI)": {
        "learner": {
            "warm_start": {"kind": "none"},
            "policy_iterations": 0,
            "initial_weights": "zero",
        }
    },
    "paper literal, online recording while t <= T_E": {
        "learner": {
            "data": "online",
            "warm_start": {"kind": "none"},
            "policy_iterations": 0,
            "initial_weights": "zero",
        }
    },
    # the warm start's policy iteration from W = 0 (the uncontrolled arm), the default
    # before the damping start: its first round depends on the seed (docs/results.md)
    "warm-start, policy iteration from W0 = 0": {
        "learner": {"policy_iterations": 0, "initial_weights": "zero"}
    },
    "offline-pi, 6 PI rounds": {"learner": {"policy_iterations": 6}},
    "offline-pi, no probing": {"learner": {"probe_amplitude": 0.0}},
    "offline-pi, no off-policy correction": {"learner": {"off_policy": "off"}},
    "offline-pi, bank radius 1": {"learner": {"bank": {"radius": 1.0}}},
    "offline-pi, α_c from the stack's σ_min": {"learner": {"sigma_min_source": "stack"}},
    "warm-start, quadratic + quartic basis": {
        "learner": {"policy_iterations": 0},
        "basis": {"degrees": [2, 4]},
    },
    "offline-pi, 20 Gaussian RBFs (paper text)": {"basis": {"family": "rbf", "n_rbf": 20}},
    # the basis whose best weights meet claim 3 (see the references): what PI makes of it
    "offline-pi, quadratic + ‖x‖ + ‖x‖^1.5 (the reference's richer basis)": {
        "basis": dict(REFERENCE_NORMS)
    },
    # ... and what the measured-cost policy search makes of it (protocol "policy-search")
    "policy-search, quadratic + ‖x‖ + ‖x‖^1.5": {
        "learner": dict(PROTOCOLS["policy-search"].learner),
        "basis": dict(REFERENCE_NORMS),
    },
    # ... and with the deadline term of "deadline-search"
    "deadline-search, quadratic + ‖x‖ + ‖x‖^1.5": {
        "learner": dict(PROTOCOLS["deadline-search"].learner),
        "basis": dict(REFERENCE_NORMS),
    },
    # why the searched policy keeps acting: the online critic's own fixed point
    "policy-search, handed to the online critic at t = 0 (policy_search_until = 0)": {
        "learner": {
            **PROTOCOLS["policy-search"].learner,
            "search": {**PROTOCOLS["policy-search"].learner["search"], "until": 0.0},
        }
    },
    # App. B: the Koopman warm start on the manipulator does not certify (2‖P‖c_K > λ_min(Q),
    # `ptirl warmstart paper-tp2.2`), so these proceed without the certificate and say so
    "Koopman warm start (App. B, uncertified), no PI": {
        "learner": {
            "warm_start": {"kind": "koopman", "proceed_without_certificate": True},
            "policy_iterations": 0,
        }
    },
    "Koopman warm start (App. B, uncertified), then offline PI": {
        "learner": {"warm_start": {"kind": "koopman", "proceed_without_certificate": True}}
    },
}

Progress = Callable[[str], None]


# --------------------------------------------------------------------------- building blocks


def scenario_for(deadline: float, protocol: str, *, quick: bool = False, seed: int = 0) -> Scenario:
    """The built-in paper scenario for ``deadline`` under ``protocol`` (and ``--quick``), with
    ``seed`` (:attr:`Scenario.seed`: the data banks, the probing signal and the policy
    search's starts; the built-in scenarios have 0)."""
    base = BUILTIN[f"paper-tp{deadline:g}"]
    data = base.model_dump()
    data["name"] = f"{base.name}-{protocol}" + ("-quick" if quick else "")
    data["seed"] = seed
    data = merged(data, {"learner": PROTOCOLS[protocol].learner})
    data["basis"].update(PROTOCOLS[protocol].basis)
    if quick:
        data = merged(data, {"learner": QUICK_LEARNER})
        if data["learner"]["policy_iterations"] > 0:
            data["learner"]["policy_iterations"] = QUICK_PI_ROUNDS
        if data["learner"]["search"]["kind"] != "none":
            data["learner"]["search"]["iterations"] = QUICK_SEARCH_ITERATIONS
        data["simulation"].update(QUICK_SIMULATION)
    return Scenario.model_validate(data)


def baseline_scenario(
    method: str, protocol: str, *, quick: bool = False, seed: int = 0
) -> Scenario:
    """The scenario of a baseline (:data:`BASELINES`) under ``protocol``: the
    :data:`BASELINE_DEADLINE` scenario with the baseline's law, gain and cost."""
    if method not in BASELINES:
        raise ValueError(f"method = {method!r}; the baselines are {', '.join(BASELINES)}")
    sc = scenario_for(BASELINE_DEADLINE, protocol, quick=quick, seed=seed)
    update = dict(BASELINES[method])
    if sc.learner.search.kind == "none":  # no search: no deadline term to switch off
        update["learner"] = {k: v for k, v in update["learner"].items() if k != "search"}
    return updated(sc, {**update, "name": f"{sc.name}-{method}"})


def initial_states(
    x0_nominal: Sequence[float], levels: Sequence[float] = IC_LEVELS
) -> list[tuple[str, np.ndarray]]:
    """``(label, x0)`` for each level: the nominal direction scaled to ``‖x0‖ = level``.

    The level :data:`NOMINAL_LEVEL` is the nominal state itself (``‖x0‖ = 1.9418``), label
    ``"nominal"``; the others are labelled ``"|x0|=0.55"`` etc.
    """
    x_nom = np.asarray(x0_nominal, dtype=float)
    norm = float(np.linalg.norm(x_nom))
    out = []
    for level in levels:
        if math.isclose(level, NOMINAL_LEVEL) and abs(norm - level) < 0.005:
            out.append(("nominal", x_nom.copy()))
        else:
            out.append((f"|x0|={level:.2f}", x_nom * (level / norm)))
    return out


def settling_time(t: np.ndarray, weights: np.ndarray, tol: float = SETTLE_TOL) -> float | None:
    """First time after which ``‖W(t) − W(end)‖ ≤ tol · ‖W(end)‖`` for the rest of the run."""
    if len(t) == 0:
        return None
    w_end = weights[-1]
    dev = np.linalg.norm(weights - w_end, axis=1)
    outside = np.nonzero(dev > tol * max(float(np.linalg.norm(w_end)), 1e-300))[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def weight_path_fraction(
    t: np.ndarray, weights: np.ndarray, w_initial: np.ndarray, until: float
) -> float:
    """Share of the weight path length ``∫‖Ẇ‖dt`` travelled by ``t = until``.

    The path starts at ``w_initial`` (the weights before the first update at ``t = 0``).
    Returns 1 when the weights never move.
    """
    path = np.vstack([np.asarray(w_initial, dtype=float)[None], weights])
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)  # steps[j]: the update at t[j]
    total = float(np.sum(steps))
    if total == 0.0:
        return 1.0
    return float(np.sum(steps[t <= until + 1e-12]) / total)


def sigma_growth(omega: np.ndarray, filled: np.ndarray) -> np.ndarray:
    """``σ_min`` of the first ``j`` filled stack rows, ``j = 1 … k`` (0 until N rows)."""
    rows = np.asarray(omega)[np.asarray(filled, dtype=bool)]
    n = rows.shape[1]
    gram = np.zeros((n, n))
    out = np.zeros(len(rows))
    for j, row in enumerate(rows):
        gram += np.outer(row, row)
        if j + 1 >= n:
            out[j] = math.sqrt(max(float(np.linalg.eigvalsh(gram)[0]), 0.0))
    return out


def _finite(v: Any) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def run_row(
    result: RunResult,
    *,
    protocol: str,
    method: str,
    ic: str,
    x0: np.ndarray,
    u_bar: Sequence[float],
) -> dict[str, Any]:
    """One row of the run table (JSON-ready): what the claims are evaluated on."""
    m = result.metrics
    traj = result.trajectory
    deadline = float(result.design.T_p)
    near = None
    change = None
    if len(traj.t) > 1:
        dt = float(traj.t[1] - traj.t[0])
        ratio = np.max(np.abs(traj.u) / np.asarray(u_bar, dtype=float)[None, :], axis=1)
        near = float(np.sum((ratio >= NEAR_BOUND) & (traj.t <= deadline)) * dt)
        w0 = np.asarray(result.weights_initial, dtype=float)
        change = float(np.linalg.norm(traj.weights[-1] - w0)) / max(
            float(np.linalg.norm(w0)), 1e-300
        )
    return {
        "protocol": protocol,
        "method": method,
        "deadline": deadline,
        "ic": ic,
        "x0_norm": float(np.linalg.norm(x0)),
        "status": result.status,
        "reason": result.reason,
        "state_norm_at_deadline": _finite(m.get("state_norm_at_deadline")),
        "entry_time": _finite(m.get("entry_time")),
        "max_abs_u": _finite(m.get("max_abs_u")),
        "u_bound_respected": bool(m.get("u_bound_respected", False)),
        "final_state_norm": _finite(m.get("final_state_norm")),
        "time_near_bound": near,
        "weight_change": change,
    }


# --------------------------------------------------------------------------- claims

#: id -> (what the paper claims, the paper's number(s)); the pass criterion is added by the
#: claim function.
CLAIMS: dict[int, tuple[str, str]] = {
    1: (
        "σ_req is reached before T_E; σ_min of the stack then ≈ 1.24e-1.",
        "σ_req = 3e-2 reached at ≈ 0.13 s < T_E = 0.30 s; σ_min ≈ 1.24e-1",
    ),
    2: (
        "Most critic-weight motion happens in the first 0.05 s; both deadlines give nearly "
        "the same weights.",
        "most motion within 5e-2 s; weight solutions essentially identical",
    ),
    3: (
        "T_p = 2.2 s: the state is near the origin much faster than with 10 s; "
        "‖x(2.2)‖ ≈ 1e-2 < r_x = 0.04.",
        "‖x(2.2)‖ ≈ 1e-2",
    ),
    4: (
        "T_p = 2.2 s: one control channel reaches ≈ ū = 8 for a finite interval; |u_j| < 8 "
        "always (hard constraint).",
        "peak |u| ≈ 8, |u_j| < 8",
    ),
    5: (
        "T_p = 10 s: large actuator margin; all five initial conditions enter r_x well before "
        "10 s.",
        "all five ICs inside r_x well before 10 s",
    ),
    6: (
        "T_p = 2.2 s, multi-IC: closer ICs enter r_x by ≈ T_p; the farthest (‖x0‖ = 2.40) is "
        "slightly above r_x at T_p and enters shortly after.",
        "ICs with ‖x0‖ ≤ 1.94 inside r_x by ≈ 2.2 s; ‖x0‖ = 2.40 shortly after",
    ),
    7: (
        "At 2.2 s, Fixed-time IRL and ADP-IRL state norms are about one order larger than "
        "PT-IRL's; at 10 s all three are small.",
        "baselines ≈ 10× PT-IRL at T_p = 2.2; all small at T_p = 10",
    ),
    8: (
        "Peak |u|: PT-IRL ≈ 8 at T_p = 2.2; the baselines ≈ 6–6.5.",
        "PT-IRL ≈ 8; baselines ≈ 6–6.5",
    ),
}


def _entry(cid: int, criterion: str, measured: str, ok: bool, **values: Any) -> dict[str, Any]:
    claim, paper = CLAIMS[cid]
    return {
        "id": cid,
        "claim": f"{claim} Pass if {criterion}",
        "paper": paper,
        "measured": measured,
        "pass": bool(ok),
        "values": values,
    }


def _rows(
    rows: Sequence[Mapping[str, Any]],
    *,
    method: str = "pt-irl",
    deadline: float | None = None,
    ic: str | None = None,
) -> list[Mapping[str, Any]]:
    return [
        r
        for r in rows
        if r["method"] == method
        and (deadline is None or math.isclose(r["deadline"], deadline))
        and (ic is None or r["ic"] == ic)
    ]


def _one(rows: Sequence[Mapping[str, Any]], **kw: Any) -> Mapping[str, Any] | None:
    found = _rows(rows, **kw)
    return found[0] if found else None


def _num(v: Any, fmt: str = ".3g") -> str:
    return "—" if v is None else format(v, fmt)


def _inf(v: Any) -> float:
    return math.inf if v is None else float(v)


def _stopped(rows: Sequence[Mapping[str, Any]]) -> str:
    """``"; the run ... stopped (reason)"`` for each of ``rows`` that did not finish its
    horizon (empty when all did): what a peak or a weight path over a partial run means."""
    return "".join(
        f"; the {METHODS.get(str(r['method']), r['method'])} run at T_p = {r['deadline']:g} s "
        f"stopped ({r['status']}: {r.get('reason')})"
        for r in rows
        if r["status"] != "ok"
    )


def claim_1(
    stacks: Mapping[float, Mapping[str, Any]], *, T_E: float, sigma_req: float
) -> dict[str, Any]:
    """Informativity. ``stacks``: deadline -> ``{sigma_min, cond, informativity_time,
    data_time}`` (the replay stack each deadline's runs used)."""
    ok = bool(stacks)
    parts = []
    for d, s in sorted(stacks.items()):
        t_inf = s.get("informativity_time")
        smin = s.get("sigma_min")
        good = t_inf is not None and t_inf <= T_E and smin is not None and smin >= sigma_req
        ok = ok and good
        parts.append(
            f"T_p = {d:g}: σ_min = {_num(smin)} (cond {_num(s.get('cond'))}) from t = "
            f"{_num(t_inf, 'g')} s"
        )
    data_time = max((s.get("data_time") or 0.0) for s in stacks.values()) if stacks else 0.0
    measured = (
        "; ".join(parts) + f". The replay stack comes from a data bank collected before t = 0 "
        f"(up to {data_time:g} s of short experiments, not charged to the online clock; the "
        "design still books T_E), so σ_req holds from t = 0 and the paper's 0.13 s has no "
        "online counterpart."
    )
    return _entry(
        1,
        f"σ_min(Ω̄) ≥ σ_req = {sigma_req:g} holds at some t ≤ T_E = {T_E:g} s for every "
        "deadline's stack.",
        measured,
        ok,
        stacks={str(k): dict(v) for k, v in stacks.items()},
    )


def claim_2(
    weights: Mapping[float, Mapping[str, Any]],
    *,
    window: float = 0.05,
    runs: Sequence[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """Fast critic transient. ``weights``: deadline -> ``{path_fraction, w_final}`` of PT-IRL
    at the nominal x0 (``path_fraction``: share of ``∫‖Ẇ‖dt`` done by ``window``). ``runs``:
    those runs' rows; one that stopped before its horizon fails the claim (its weight path
    is partial)."""
    stopped = _stopped(runs)
    fr = {d: float(v["path_fraction"]) for d, v in weights.items()}
    ok_fast = bool(fr) and all(f >= 0.5 for f in fr.values())
    rel = None
    if 2.2 in weights and 10.0 in weights:
        w_a = np.asarray(weights[2.2]["w_final"], dtype=float)
        w_b = np.asarray(weights[10.0]["w_final"], dtype=float)
        rel = float(np.linalg.norm(w_a - w_b)) / max(float(np.linalg.norm(w_b)), 1e-300)
    ok = ok_fast and rel is not None and rel < 0.1 and not stopped
    measured = (
        ", ".join(
            f"T_p = {d:g}: {100 * f:.1f} % of the path by {window:g} s" for d, f in fr.items()
        )
        + f"; ‖W_2.2 − W_10‖/‖W_10‖ = {_num(rel)} (final weights)"
        + stopped
    )
    return _entry(
        2,
        f"for both deadlines at least 50 % of the weight path length ∫‖Ẇ‖dt is done by "
        f"{window:g} s, and ‖W_2.2(end) − W_10(end)‖/‖W_10(end)‖ < 0.1 (runs that complete "
        "their horizon).",
        measured,
        ok,
        path_fraction={str(k): v for k, v in fr.items()},
        relative_difference=rel,
    )


def claim_3(rows: Sequence[Mapping[str, Any]], *, r_x: float = 0.04) -> dict[str, Any]:
    """‖x(2.2)‖ < r_x for PT-IRL at T_p = 2.2 (nominal) and faster entry than at 10 s."""
    a = _one(rows, deadline=2.2, ic="nominal")
    b = _one(rows, deadline=10.0, ic="nominal")
    n = None if a is None else a["state_norm_at_deadline"]
    e_a = None if a is None else a["entry_time"]
    e_b = None if b is None else b["entry_time"]
    ok = (
        a is not None
        and a["status"] == "ok"
        and n is not None
        and n < r_x
        and _inf(e_a) < _inf(e_b)
    )
    measured = (
        f"‖x(2.2)‖ = {_num(n)}; entry into r_x at {_num(e_a, '.3g')} s (T_p = 2.2) vs "
        f"{_num(e_b, '.3g')} s (T_p = 10)"
    )
    return _entry(
        3,
        f"PT-IRL at T_p = 2.2 s from the nominal x0 has ‖x(2.2)‖ < r_x = {r_x:g} and enters "
        "r_x earlier than at T_p = 10 s.",
        measured,
        ok,
        state_norm_at_deadline=n,
        entry_time_2_2=e_a,
        entry_time_10=e_b,
    )


def claim_4(rows: Sequence[Mapping[str, Any]], *, u_bar: float = 8.0) -> dict[str, Any]:
    """Peak |u| of PT-IRL at 2.2 s within 10 % of ū, and |u_j| < ū in every run."""
    a = _one(rows, deadline=2.2, ic="nominal")
    peak = None if a is None else a["max_abs_u"]
    all_ok = bool(rows) and all(r["u_bound_respected"] for r in rows)
    near = None if a is None else a.get("time_near_bound")
    ok = (
        a is not None
        and a["status"] == "ok"
        and peak is not None
        and NEAR_BOUND * u_bar <= peak < u_bar
        and all_ok
    )
    measured = (
        f"peak |u| = {_num(peak, '.6g')} (T_p = 2.2, nominal), {_num(near, '.3g')} s with "
        f"max_j |u_j| ≥ {NEAR_BOUND:g} ū before T_p; |u_j| < ū in "
        f"{sum(bool(r['u_bound_respected']) for r in rows)} of {len(rows)} runs"
        + ("" if a is None else _stopped([a]))
    )
    return _entry(
        4,
        f"PT-IRL's run at T_p = 2.2 s (nominal x0) completes its horizon with its peak |u| in "
        f"[{NEAR_BOUND:g} ū, ū) = [{NEAR_BOUND * u_bar:g}, {u_bar:g}), and |u_j(t)| < ū at "
        "every sample of every run.",
        measured,
        ok,
        max_abs_u=peak,
        time_near_bound=near,
        all_runs_respect_bound=all_ok,
    )


def claim_5(rows: Sequence[Mapping[str, Any]], *, deadline: float = 10.0) -> dict[str, Any]:
    """All ICs of PT-IRL at T_p = 10 inside r_x before 10 s (margin reported)."""
    ics = _rows(rows, deadline=deadline)
    entries = {r["ic"]: r["entry_time"] for r in ics}
    ok = bool(ics) and all(r["status"] == "ok" and _inf(r["entry_time"]) < deadline for r in ics)
    a = _one(rows, deadline=deadline, ic="nominal")
    peak = None if a is None else a["max_abs_u"]
    near = None if a is None else a.get("time_near_bound")
    measured = (
        ", ".join(f"{k}: {_num(v, '.3g')} s" for k, v in entries.items())
        + f" ({len(ics)} ICs); actuator margin (nominal): peak |u| = {_num(peak, '.4g')}, "
        f"{_num(near, '.3g')} s of [0, {deadline:g}] s with max_j |u_j| ≥ {NEAR_BOUND:g} ū"
    )
    return _entry(
        5,
        f"every initial condition of the multi-IC test enters r_x (and stays) before "
        f"{deadline:g} s with PT-IRL at T_p = {deadline:g} s (the margin is reported, not "
        "scored).",
        measured,
        ok,
        entry_times=entries,
        max_abs_u=peak,
        time_near_bound=near,
    )


def claim_6(rows: Sequence[Mapping[str, Any]], *, deadline: float = 2.2) -> dict[str, Any]:
    """Multi-IC at T_p = 2.2: closer ICs enter by ≈ T_p, the farthest shortly after."""
    ics = sorted(_rows(rows, deadline=deadline), key=lambda r: r["x0_norm"])
    if not ics:
        return _entry(6, "(no runs)", "no multi-IC runs", False)
    far = ics[-1]
    near = ics[:-1]
    ok = (
        all(_inf(r["entry_time"]) <= 1.1 * deadline for r in near)
        and _inf(far["entry_time"]) <= 1.5 * deadline
    )
    measured = ", ".join(
        f"‖x0‖ = {r['x0_norm']:.2f}: ‖x(T_p)‖ = {_num(r['state_norm_at_deadline'])}, entry "
        f"{_num(r['entry_time'], '.3g')} s"
        for r in ics
    )
    return _entry(
        6,
        f"with PT-IRL at T_p = {deadline:g} s every IC but the farthest enters r_x by "
        f"1.1 T_p = {1.1 * deadline:.3g} s and the farthest by 1.5 T_p = {1.5 * deadline:.3g} s.",
        measured,
        ok,
        entry_times={f"{r['x0_norm']:.2f}": r["entry_time"] for r in ics},
    )


def claim_7(rows: Sequence[Mapping[str, Any]], *, r_x: float = 0.04) -> dict[str, Any]:
    """Baselines ≥ 5× PT-IRL's ‖x(2.2)‖ at T_p = 2.2; all three < r_x at T_p = 10."""
    pt = _one(rows, deadline=2.2, ic="nominal")
    ratios: dict[str, float | None] = {}
    ok = pt is not None and pt["state_norm_at_deadline"] is not None
    for m in ("fixed-time-irl", "adp-irl"):
        b = _one(rows, method=m, deadline=2.2, ic="nominal")
        if b is None or pt is None or pt["state_norm_at_deadline"] in (None, 0.0):
            ratios[m] = None
            ok = False
            continue
        ratio = _inf(b["state_norm_at_deadline"]) / float(pt["state_norm_at_deadline"])
        ratios[m] = ratio if math.isfinite(ratio) else None
        ok = ok and ratio >= 5.0
    at10 = {m: _one(rows, method=m, deadline=10.0, ic="nominal") for m in METHODS}
    small = {m: (None if r is None else r["state_norm_at_deadline"]) for m, r in at10.items()}
    ok = ok and all(v is not None and v < r_x for v in small.values())
    at22 = {m: _one(rows, method=m, deadline=2.2, ic="nominal") for m in METHODS}
    norms22 = {m: (None if r is None else r["state_norm_at_deadline"]) for m, r in at22.items()}
    measured = (
        f"‖x(2.2)‖: PT-IRL {_num(norms22['pt-irl'])}, "
        + ", ".join(f"{METHODS[m]} {_num(norms22[m])} (ratio {_num(ratios[m])})" for m in ratios)
        + "; ‖x(10)‖ at T_p = 10: "
        + ", ".join(f"{METHODS[m]} {_num(v)}" for m, v in small.items())
    )
    return _entry(
        7,
        "at T_p = 2.2 s (nominal x0) both baselines' ‖x(2.2)‖ are at least 5× PT-IRL's, and at "
        f"T_p = 10 s all three ‖x(10)‖ < r_x = {r_x:g}.",
        measured,
        ok,
        ratios=ratios,
        state_norm_at_10=small,
    )


def claim_8(rows: Sequence[Mapping[str, Any]], *, u_bar: float = 8.0) -> dict[str, Any]:
    """Peak |u| at T_p = 2.2: PT-IRL within 10 % of ū; baselines in 6–6.5 ± 10 %."""
    lo, hi = 0.9 * 6.0, 1.1 * 6.5
    runs = {m: _one(rows, method=m, deadline=2.2, ic="nominal") for m in METHODS}
    peaks = {m: (None if r is None else r["max_abs_u"]) for m, r in runs.items()}
    stopped = _stopped([r for r in runs.values() if r is not None])
    pt = peaks.get("pt-irl")
    ok = pt is not None and pt >= NEAR_BOUND * u_bar and not stopped
    for m in ("fixed-time-irl", "adp-irl"):
        v = peaks.get(m)
        ok = ok and v is not None and lo <= v <= hi
    measured = ", ".join(f"{METHODS[m]} {_num(v, '.6g')}" for m, v in peaks.items()) + stopped
    return _entry(
        8,
        f"at T_p = 2.2 s (nominal x0, runs that complete their horizon) PT-IRL's peak |u| ≥ "
        f"{NEAR_BOUND:g} ū = {NEAR_BOUND * u_bar:g} and each baseline's peak is in "
        f"[0.9·6, 1.1·6.5] = [{lo:.3g}, {hi:.3g}].",
        measured,
        ok,
        max_abs_u=peaks,
    )


def evaluate_claims(
    rows: Sequence[Mapping[str, Any]],
    *,
    stacks: Mapping[float, Mapping[str, Any]],
    weights: Mapping[float, Mapping[str, Any]],
    T_E: float = 0.3,
    sigma_req: float = 3e-2,
    window: float = 0.05,
    r_x: float = 0.04,
    u_bar: float = 8.0,
    multi_ic: bool = True,
) -> list[dict[str, Any]]:
    """Claims 1–8 on one protocol's run table (rows of :func:`run_row`); without the
    multi-initial-condition runs (``multi_ic = False``) claims 5 and 6 are left out."""
    entries = [
        claim_1(stacks, T_E=T_E, sigma_req=sigma_req),
        claim_2(
            weights,
            window=window,
            runs=[r for d in weights if (r := _one(rows, deadline=d, ic="nominal")) is not None],
        ),
        claim_3(rows, r_x=r_x),
        claim_4(rows, u_bar=u_bar),
        claim_5(rows),
        claim_6(rows),
        claim_7(rows, r_x=r_x),
        claim_8(rows, u_bar=u_bar),
    ]
    return [e for e in entries if multi_ic or e["id"] not in (5, 6)]


def design_entries(designs: Mapping[float, DesignResult]) -> list[dict[str, Any]]:
    """The design numbers against the paper's (SPEC §2), one entry per number."""
    names = {
        "T_W": "critic horizon T_W [s] (eq:deadline_allocation)",
        "T_X": "closed-loop horizon T_X [s] (eq:deadline_allocation)",
        "lambda_x": "state-penalty gain λx (eq:lambda_x)",
        "alpha_c": "critic gain α_c (eq:alpha_practical, eq:alpha_closed)",
        "alpha_binding": "binding α_c bound",
    }
    out = []
    for d, res in sorted(designs.items()):
        paper = PAPER_DESIGN.get(float(d))
        if paper is None:
            continue
        for key, text in names.items():
            value = getattr(res, key)
            ref = paper[key]
            if isinstance(ref, str):
                ok = value == ref
                crit = "the same bound binds"
                shown = str(value)
            else:
                ok = abs(float(value) - ref) <= DESIGN_RTOL * abs(ref)
                crit = f"|measured − paper| ≤ {DESIGN_RTOL:g}·|paper| (7 printed digits)"
                shown = f"{float(value):.7g}"
            out.append(
                {
                    "id": f"design.T_p={d:g}.{key}",
                    "claim": f"{text} at T_p = {d:g} s. Pass if {crit}.",
                    "paper": ref if isinstance(ref, str) else f"{ref:.7g}",
                    "measured": shown,
                    "pass": bool(ok),
                    "value": value if isinstance(value, str) else float(value),
                }
            )
    return out


# --------------------------------------------------------------------------- certificates


def certificate_check(
    prep: PreparedScenario, result: RunResult, *, tol: float = SETTLE_TOL
) -> dict[str, Any]:
    """The certificates of the design next to what the run did.

    Residual constants are estimated from the run (after ``T_E``) and fed to
    :func:`ptirl.design.certify`; every estimate is named in ``estimates``.
    """
    res = prep.design
    traj = result.trajectory
    out: dict[str, Any] = {"deadline": float(res.T_p), "tolerance": tol}
    if result.status != "ok" or len(traj.t) < 2:
        out["note"] = f"run {result.status}: {result.reason}"
        return out
    t, w, x = traj.t, traj.weights, traj.x
    w_end = w[-1]
    settle = settling_time(t, w, tol)
    out["critic"] = {
        "settling_time": settle,
        "T_W": float(res.T_W),
        "T_E_plus_T_W": float(res.T_E + res.T_W),
        "critic_time_bound": float(res.critic_time_bound),
        "within_T_E_plus_T_W": settle is not None and settle <= res.T_E + res.T_W,
    }
    after = t >= res.T_E
    stack = prep.stack
    filled = np.asarray(stack.filled, dtype=bool)
    om = np.asarray(stack.omega)[filled]
    c = np.asarray(stack.target)[filled]
    e_stack = float(np.max(np.abs(w[after] @ om.T + c[None, :])))
    e_online = float(np.max(np.abs(traj.residual[after])))
    ctrl = prep.controller
    game = ctrl.game
    pol = jax.jit(jax.vmap(ctrl.policy))(jnp.asarray(w[after]), jnp.asarray(x[after]))
    _, a_hat, d_hat, _, _, jac, g, k = (np.asarray(v) for v in pol)
    T_mat, S_mat = np.asarray(game.T), np.asarray(game.S)
    ga, gd = float(game.gamma_a), float(game.gamma_d)
    supply = ga**2 * np.einsum("ti,ij,tj->t", a_hat, T_mat, a_hat) + gd**2 * np.einsum(
        "ti,ij,tj->t", d_hat, S_mat, d_hat
    )
    grad_v = np.einsum("tnk,tn->tk", jac, w[after])
    phi = np.asarray(prep.basis(jnp.asarray(x)))
    xn = np.linalg.norm(x, axis=1)
    sel = xn > 1e-3 * max(float(np.max(xn)), 1e-300)
    v_ratio = float(np.min((phi[sel] @ w_end) / xn[sel] ** 2)) if np.any(sel) else float("nan")
    est = {
        "eps_Hm": max(e_stack, e_online),
        "eps_Hm_stack": e_stack,
        "eps_Hm_online": e_online,
        "Delta_H": float(np.max(supply)),
        "p_V": float(np.max(np.linalg.norm(grad_v, axis=1))),
        "g_bar": float(np.max(np.linalg.norm(g, ord=2, axis=(1, 2)))),
        "k_bar": float(np.max(np.linalg.norm(k, ord=2, axis=(1, 2)))),
        "phi_g": float(np.max(np.linalg.norm(jac, ord=2, axis=(1, 2)))),
        "eps_g": 0.0,
        "a_r": float(np.max(np.linalg.norm(traj.a[after] - a_hat, axis=1))),
        "d_r": float(np.max(np.linalg.norm(traj.d[after] - d_hat, axis=1))),
        "b1": 1.0,
        "b2": 1.0,
        "v_lower": v_ratio,
    }
    out["estimates"] = est
    out["estimate_notes"] = {
        "eps_Hm": "max |normalised residual| over the stack and the online windows after T_E",
        "Delta_H": "max γa²âᵀTâ + γd²d̂ᵀSd̂ along the run after T_E (learned â, d̂)",
        "p_V": "max ‖∇V̂(x)‖ along the run (stands in for c_∇V r_Ω)",
        "g_bar, k_bar, phi_g": "max spectral norms along the run",
        "eps_g": "basis gradient error: not measurable without V*; 0 (optimistic)",
        "a_r, d_r": "max ‖a − â‖, ‖d − d̂‖ along the run after T_E",
        "b1, b2": "Young splitting weights, free: 1",
        "v_lower": "min V̂(x)/‖x‖² over the visited states with the final weights",
    }
    x_after = float(np.max(xn[t >= res.T_p]))
    w_after = float(np.max(np.linalg.norm(w[t >= res.T_p] - w_end, axis=1)))
    out["measured_after_T_p"] = {"max_state_norm": x_after, "max_weight_deviation": w_after}
    if not v_ratio > 0.0:
        out["note"] = "V̂ is not positive on the visited states: no r_x certificate"
        return out
    try:
        u_bar = np.asarray(game.u_bar)
        c_w, c_0 = mismatch_coefficients(
            est["p_V"],
            est["g_bar"],
            est["k_bar"],
            est["phi_g"],
            est["eps_g"],
            u_bar,
            np.asarray(game.r),
            T_mat,
            S_mat,
            ga,
            gd,
            est["a_r"],
            est["d_r"],
        )
        cert = certify(
            res,
            ResidualConstants(
                eps_Hm=est["eps_Hm"],
                Delta_H=est["Delta_H"],
                c_W=c_w,
                c_0=c_0,
                b1=1.0,
                b2=1.0,
                v_lower=v_ratio,
            ),
        )
    except ValueError as exc:
        out["note"] = f"certificate not computable: {exc}"
        return out
    out["certificate"] = cert.to_dict()
    x0n = float(xn[0])
    floor = math.sqrt(2.0 * res.parameters.l_vdot * res.T / v_ratio)
    out["r_x"] = {
        "certified": cert.r_x,
        "floor_sqrt_2LT_over_v": floor,
        "measured": x_after,
        "x0_norm": x0n,
        "verdict": _verdict(cert.r_x, x_after, x0n),
    }
    out["r_W"] = {
        "certified": cert.r_W,
        "measured": w_after,
        "W_end_norm": float(np.linalg.norm(w_end)),
        "verdict": _verdict(cert.r_W, w_after, float(np.linalg.norm(w_end))),
    }
    return out


def _verdict(certified: float, measured: float, scale: float) -> str:
    if measured > certified:
        return "violated"
    if certified >= scale:
        return "vacuous"
    return "holds"


# --------------------------------------------------------------------------- the reproduction


@dataclass
class RunRecord:
    """One online run of the reproduction."""

    protocol: str
    method: str
    ic: str
    x0: np.ndarray
    result: RunResult
    row: dict[str, Any]


@dataclass
class Reproduction:
    """Everything :func:`reproduce` measured (see the module docstring)."""

    quick: bool
    headline: str
    protocols: tuple[str, ...]
    designs: dict[float, DesignResult]
    records: list[RunRecord]
    stacks: dict[str, dict[float, dict[str, Any]]]
    weights: dict[str, dict[float, dict[str, Any]]]
    claims: dict[str, list[dict[str, Any]]]
    design_numbers: list[dict[str, Any]]
    certificates: dict[float, dict[str, Any]]
    variants: list[dict[str, Any]]
    settings: dict[str, Any]
    wall_time_s: float
    timings: dict[str, float] = field(default_factory=dict)
    #: Model-based references (:data:`REFERENCES`): rows, and the trajectories behind them.
    references: list[dict[str, Any]] = field(default_factory=list)
    reference_paths: dict[str, Any] = field(default_factory=dict)
    #: :attr:`Scenario.seed` of every scenario of the reproduction (``ptirl reproduce --seed``).
    seed: int = 0

    def rows(self, protocol: str | None = None) -> list[dict[str, Any]]:
        """The run table (all protocols, or one)."""
        return [r.row for r in self.records if protocol is None or r.protocol == protocol]

    def record(
        self, protocol: str, method: str, deadline: float, ic: str = "nominal"
    ) -> RunRecord | None:
        """The run of ``method`` at ``deadline`` from ``ic`` under ``protocol`` (or ``None``)."""
        for r in self.records:
            if (
                r.protocol == protocol
                and r.method == method
                and r.ic == ic
                and math.isclose(r.row["deadline"], deadline)
            ):
                return r
        return None

    def to_json(self) -> dict[str, Any]:
        """The content of ``report.json``."""
        return {
            "quick": self.quick,
            "wall_time_s": self.wall_time_s,
            "timings_s": self.timings,
            "headline_protocol": self.headline,
            "protocols": {p: PROTOCOLS[p].description for p in self.protocols},
            "settings": self.settings,
            "claims": self.claims[self.headline],
            "claims_by_protocol": self.claims,
            "design_numbers": self.design_numbers,
            "runs": self.rows(),
            "all_runs_respect_u_bound": all(r.row["u_bound_respected"] for r in self.records),
            "stacks": {p: {str(d): v for d, v in s.items()} for p, s in self.stacks.items()},
            "critic": {p: {str(d): v for d, v in s.items()} for p, s in self.weights.items()},
            "certificates": {str(d): v for d, v in self.certificates.items()},
            "variants": self.variants,
            "references": self.references,
        }


@contextlib.contextmanager
def _compilation_cache(path: str | None = None) -> Iterator[str | None]:
    """Reuse compiled loops within the reproduction: JAX's persistent compilation cache in
    ``path`` (a new temporary directory when ``None``, removed at the end). A cache the user
    has configured already is left alone (and yielded)."""
    current = getattr(jax.config, "jax_compilation_cache_dir", None)
    if current:
        yield current
        return
    from jax.experimental.compilation_cache import compilation_cache as cc

    keys = (
        "jax_persistent_cache_min_compile_time_secs",
        "jax_persistent_cache_min_entry_size_bytes",
    )
    old = {key: getattr(jax.config, key) for key in keys}
    with contextlib.ExitStack() as stack:
        if path is None:
            path = stack.enter_context(tempfile.TemporaryDirectory(prefix="ptirl-jax-cache-"))
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
        try:
            yield path
        finally:
            jax.config.update("jax_compilation_cache_dir", None)
            for key, value in old.items():
                jax.config.update(key, value)
            cc.reset_cache()


def _frozen(prep: PreparedScenario) -> PreparedScenario:
    """The same preparation with the critic switched off (the policy stays at its start)."""
    return dataclasses.replace(prep, controller=dataclasses.replace(prep.controller, critic=None))


def _w0_text(initial_weights: Any) -> str:
    """``learner.initial_weights`` in a variant row: ``W0 = 0``, ``damping W0`` or a list."""
    if initial_weights == "zero":
        return "W0 = 0"
    if initial_weights == "damping":
        return "damping W0"
    return "W0 given"


def _variant_row(
    name: str, sc: Scenario, result: RunResult | None, source: str, reason: str | None = None
) -> dict[str, Any]:
    lrn, b = sc.learner, sc.basis
    basis = f"polynomial degrees {b.degrees}" if b.family == "polynomial" else f"{b.n_rbf} RBFs"
    if b.norm_powers:
        basis += " + " + " + ".join(f"‖x‖^{p:g}" for p in b.norm_powers) + f" (ε = {b.norm_eps:g})"
    data = (
        f"bank: {lrn.bank.windows} windows in ‖x‖ ≤ {lrn.bank.radius:g}, off-policy "
        f"{lrn.off_policy}"
        if lrn.data == "bank"
        else f"online recording ({lrn.recording}) while t ≤ T_E"
    )
    m = result.metrics if result is not None else {}
    ws = lrn.warm_start
    return {
        "name": name,
        "basis": basis,
        "data": data,
        "pi_rounds": lrn.policy_iterations if lrn.data == "bank" else 0,
        "warm_start": (
            f"none ({_w0_text(lrn.initial_weights)})"
            if isinstance(ws, NoWarmStartSpec) or lrn.data != "bank"
            else f"koopman ({ws.trajectories} trajectories of {ws.horizon:g} s)"
            if isinstance(ws, KoopmanSpec)
            else f"{ws.kind} ({ws.rounds} rounds from {_w0_text(lrn.initial_weights)})"
        ),
        "probing": f"{lrn.probe_amplitude:g}",
        "status": "failed" if result is None else result.status,
        "reason": reason if result is None else result.reason,
        "state_norm_at_2.2": _finite(m.get("state_norm_at_deadline")),
        "entry_time": _finite(m.get("entry_time")),
        "max_abs_u": _finite(m.get("max_abs_u")),
        "data_collection_time": _finite(m.get("data_collection_time")),
        "source": source,
    }


# Progress of a worker process goes through this queue (set by :func:`_init_worker`).
_QUEUE: Any = None


def _init_worker(queue: Any, cache: str | None) -> None:
    global _QUEUE
    _QUEUE = queue
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _prefixed(say: Progress, prefix: str) -> Progress:
    return lambda msg: say(prefix + msg)


def _emitter(progress: Progress | None) -> Progress:
    if _QUEUE is not None:
        return lambda msg: _QUEUE.put(msg)
    return progress or (lambda msg: None)


def _applies_fixed_policy(sc: Scenario) -> bool:
    """True when a fixed policy acts for the whole run (the searched one), so the frozen-critic
    run would repeat the online run."""
    lrn = sc.learner
    return isinstance(lrn.search, FiniteDifferenceSpec) and lrn.search.until is None


def _deadline_task(
    deadline: float,
    quick: bool,
    seed: int,
    protocols: Sequence[str] | None = None,
    warm: WarmStart | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """PT-IRL at one deadline for ``protocols`` (default all, headline first): all initial
    states, the stack and weight facts, the certificates and the frozen-policy runs. The
    protocols share one warm start (the same inputs give the same weights): ``warm`` (from
    :func:`_warm_start_task`), else the first preparation's."""
    say = _emitter(progress)
    tag = f"T_p = {deadline:g}"
    levels = QUICK_IC_LEVELS if quick else IC_LEVELS
    if protocols is None:
        protocols = (HEADLINE_PROTOCOL, *(p for p in PROTOCOLS if p != HEADLINE_PROTOCOL))
    frozen_runs = math.isclose(deadline, 2.2) and not quick
    scenarios = {p: scenario_for(deadline, p, quick=quick, seed=seed) for p in protocols}
    n_runs = sum(
        (len(levels) if p in MULTI_IC_PROTOCOLS else 1)
        + (frozen_runs and not _applies_fixed_policy(sc))
        for p, sc in scenarios.items()
    )
    out = _empty_deadline_result()
    done = 0
    preps: dict[str, tuple[str, PreparedScenario]] = {}
    runs: dict[tuple[str, str], RunResult] = {}
    for protocol in protocols:
        sc = scenarios[protocol]
        t0 = time.perf_counter()
        key = run_key(sc)
        if key in preps:  # e.g. deadline-search at a deadline after the experiments end
            say(f"{tag}, {protocol}: the same scenario as {preps[key][0]}; its preparation")
            prep = preps[key][1]
        else:
            say(f"{tag}, {protocol}: data protocol")
            prep = prepare_scenario(
                sc, progress=_prefixed(say, f"{tag}, {protocol}:   "), warm_start=warm
            )
            preps[key] = (protocol, prep)
        warm = warm or prep.reusable_warm_start
        out["timings"][f"prepare {protocol} {deadline:g}"] = time.perf_counter() - t0
        if out["design"] is None:
            out["design"] = prep.design
        if out["warm_start"] is None and warm is not None:
            out["warm_start"] = np.asarray(warm.weights).tolist()
        ics = initial_states(sc.simulation.x0, levels)
        if protocol not in MULTI_IC_PROTOCOLS:
            ics = [ic for ic in ics if ic[0] == "nominal"]
        nominal: RunRecord | None = None
        for label, x0 in ics:
            # a reused preparation gives the same run: reuse that too
            result = runs.get((key, label)) or run_prepared(prep, x0=x0)
            runs[(key, label)] = result
            row = run_row(
                result, protocol=protocol, method="pt-irl", ic=label, x0=x0, u_bar=sc.game.u_bar
            )
            rec = RunRecord(protocol, "pt-irl", label, x0, result, row)
            out["records"].append(rec)
            if label == "nominal":
                nominal = rec
            done += 1
            say(f"{tag}, run {done}/{n_runs}: {protocol}, PT-IRL, {label}: " + _row_line(row))
        smin, cond = prep.stack_sigma
        out["stacks"][protocol] = {
            "sigma_min": _finite(smin),
            "cond": _finite(cond),
            "informativity_time": 0.0 if _finite(smin) else None,
            "data_time": float(prep.data_time),
            "windows": int(np.sum(np.asarray(prep.stack.filled))),
            "growth": sigma_growth(
                np.asarray(prep.stack.omega), np.asarray(prep.stack.filled)
            ).tolist(),
        }
        if nominal is not None and len(nominal.result.trajectory.t):
            tr = nominal.result.trajectory
            out["weights"][protocol] = {
                "path_fraction": weight_path_fraction(
                    tr.t, tr.weights, nominal.result.weights_initial, sc.design.window
                ),
                "settling_time": settling_time(tr.t, tr.weights),
                "w_initial": np.asarray(nominal.result.weights_initial).tolist(),
                "w_final": np.asarray(tr.weights[-1]).tolist(),
            }
        if protocol == HEADLINE_PROTOCOL and nominal is not None:
            out["certificate"] = certificate_check(prep, nominal.result)
        if math.isclose(deadline, 2.2) and nominal is not None and protocol in out["weights"]:
            say(f"{tag}, {protocol}: its learned policy on the references' closed-loop problem")
            out["learned_references"][protocol] = _learned_reference_row(
                protocol, prep, nominal.result.weights_initial
            )
        if frozen_runs and not _applies_fixed_policy(sc):
            # the policy at the start of the online run, frozen: what online learning adds
            frozen = run_prepared(_frozen(prep))
            done += 1
            out["frozen"].append(
                _variant_row(
                    f"{protocol}: initial policy frozen (no online critic)",
                    prep.scenario,
                    frozen,
                    "this run",
                )
            )
            say(
                f"{tag}, run {done}/{n_runs}: {protocol}, frozen policy: ‖x(T_p)‖ = "
                f"{_num(frozen.metrics.get('state_norm_at_deadline'))}"
            )
    return out


def _empty_deadline_result() -> dict[str, Any]:
    """What :func:`_deadline_task` returns, before it has run anything."""
    return {
        "records": [],
        "stacks": {},
        "weights": {},
        "certificate": None,
        "frozen": [],
        "timings": {},
        "design": None,
        "warm_start": None,
        "learned_references": {},
    }


def _warm_start_task(
    deadline: float, quick: bool, seed: int, progress: Progress | None = None
) -> WarmStart:
    """The warm start of PT-IRL's headline scenario at ``deadline``, computed once (without
    the data bank a preparation would collect after it) and handed to every task that starts
    from it (the baselines share the one at :data:`BASELINE_DEADLINE`); reusing it gives the
    same weights as computing it again."""
    say = _emitter(progress)
    return compute_warm_start(
        scenario_for(deadline, HEADLINE_PROTOCOL, quick=quick, seed=seed),
        progress=_prefixed(say, f"T_p = {deadline:g}, warm start:   "),
    )


def _merge_deadline_parts(parts: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One deadline's result from its tasks' (:func:`_deadline_task` on disjoint protocols)."""
    out = _empty_deadline_result()
    for part in parts:
        out["records"] += part["records"]
        out["frozen"] += part["frozen"]
        for key in ("stacks", "weights", "timings", "learned_references"):
            out[key].update(part[key])
        for key in ("certificate", "design", "warm_start"):
            if out[key] is None:
                out[key] = part[key]
    return out


def _max_abs_gap(a: Sequence[float] | None, b: Sequence[float] | None) -> float | None:
    """``max |a − b|`` of two weight vectors, ``None`` when either is missing."""
    if a is None or b is None:
        return None
    return float(np.max(np.abs(np.subtract(a, b))))


def _row_line(row: Mapping[str, Any]) -> str:
    """A run's progress line: its deadline numbers."""
    return (
        f"‖x(T_p)‖ = {_num(row['state_norm_at_deadline'])}, entry {_num(row['entry_time'])} s, "
        f"max|u| {_num(row['max_abs_u'], '.6g')}"
        + ("" if row["status"] == "ok" else f" ({row['status']})")
    )


def _baselines_task(
    methods: Sequence[str],
    quick: bool,
    seed: int,
    protocols: Sequence[str] | None = None,
    warm: WarmStart | None = None,
    progress: Progress | None = None,
) -> dict[str, dict[str, Any]]:
    """The baselines ``methods`` (of :data:`BASELINES`) under each of ``protocols`` (default
    all): each one's own data protocol from one shared warm start (``warm``, PT-IRL's at
    :data:`BASELINE_DEADLINE`, else the first preparation's), one run from the nominal x0,
    and its rows at every deadline of :data:`DEADLINES` from that run."""
    say = _emitter(progress)
    if protocols is None:
        protocols = (HEADLINE_PROTOCOL, *(p for p in PROTOCOLS if p != HEADLINE_PROTOCOL))
    designs = {
        d: _build(scenario_for(d, HEADLINE_PROTOCOL, quick=quick, seed=seed)).design
        for d in DEADLINES
    }
    results = {}
    for method in methods:
        results[method], warm = _baseline(method, quick, seed, protocols, designs, warm, say)
    return results


def _baseline(
    method: str,
    quick: bool,
    seed: int,
    protocols: Sequence[str],
    designs: Mapping[float, DesignResult],
    warm: WarmStart | None,
    say: Progress,
) -> tuple[dict[str, Any], WarmStart | None]:
    """One baseline of :func:`_baselines_task`; returns its results and the warm start."""
    label = METHODS[method]
    out: dict[str, Any] = {"records": [], "info": {}, "timings": {}, "warm_start": None}
    preps: dict[str, tuple[str, PreparedScenario | str]] = {}
    runs: dict[str, RunResult] = {}
    for protocol in protocols:
        sc = baseline_scenario(method, protocol, quick=quick, seed=seed)
        t0 = time.perf_counter()
        key = run_key(sc)
        if key in preps:  # e.g. deadline-search: the baselines have no deadline term
            say(f"{label}, {protocol}: the same scenario as {preps[key][0]}; its preparation")
            known = preps[key][1]
            if isinstance(known, str):
                out["info"][protocol] = {"stopped": known}
                continue
            prep = known
        else:
            say(f"{label}, {protocol}: its own data protocol (λx = {sc.game.lambda_x:g})")
            try:
                prep = prepare_scenario(
                    sc, progress=_prefixed(say, f"{label}, {protocol}:   "), warm_start=warm
                )
            except (ValueError, RuntimeError) as exc:  # e.g. an uninformative stack
                reason = " ".join(str(exc).split())
                say(f"{label}, {protocol}: stopped before the run: {reason}")
                out["info"][protocol] = {"stopped": reason}
                preps[key] = (protocol, reason)
                continue
            preps[key] = (protocol, prep)
        warm = warm or prep.reusable_warm_start
        if out["warm_start"] is None and warm is not None:
            out["warm_start"] = np.asarray(warm.weights).tolist()
        out["timings"][f"prepare {protocol} {method}"] = time.perf_counter() - t0
        x0 = np.asarray(sc.simulation.x0, dtype=float)
        result = runs.get(key) or run_prepared(prep, x0=x0)  # a reused preparation: its run
        runs[key] = result
        smin, cond = prep.stack_sigma
        out["info"][protocol] = {
            "law": sc.learner.law,
            "gain": sc.learner.gain,
            "lambda_x": float(sc.game.lambda_x),
            "sigma_min": _finite(smin),
            "cond": _finite(cond),
            "data_time": float(prep.data_time),
            "w_initial": np.asarray(prep.weights).tolist(),
            "policy_search": prep.policy_search,
        }
        for d in DEADLINES:
            res_d = at_deadline(result, designs[d])
            row = run_row(
                res_d, protocol=protocol, method=method, ic="nominal", x0=x0, u_bar=sc.game.u_bar
            )
            out["records"].append(RunRecord(protocol, method, "nominal", x0, res_d, row))
            say(f"{label}, {protocol}, T_p = {d:g}: " + _row_line(row))
    return out, warm


def _variant_task(
    name: str, quick: bool, seed: int, progress: Progress | None = None
) -> dict[str, Any]:
    """One design variant of :data:`VARIANTS` at T_p = 2.2 (PT-IRL, nominal x0)."""
    say = _emitter(progress)
    sc = _variant_scenario(VARIANTS[name], quick=quick, seed=seed)
    say(f"variant: {name}")
    try:
        result = run_prepared(prepare_scenario(sc, progress=_prefixed(say, f"variant {name}:   ")))
    except (ValueError, RuntimeError) as exc:
        say(f"variant {name}: failed: {exc}")
        return _variant_row(name, sc, None, "this run (--variants)", " ".join(str(exc).split()))
    row = _variant_row(name, sc, result, "this run (--variants)")
    say(
        f"variant {name}: ‖x(2.2)‖ = {_num(row['state_norm_at_2.2'])}, entry "
        f"{_num(row['entry_time'])} s, max|u| {_num(row['max_abs_u'], '.6g')}"
        + ("" if row["status"] == "ok" else f" ({row['status']}: {row['reason']})")
    )
    return row


def _reference_row(
    name: str,
    objective: str,
    ref: OptimalInput | PolicyRun,
    *,
    hold: float,
    basis_size: int | None,
    r_x: float | None,
    iterations: int,
    converged: bool,
    message: str,
    wall_time_s: float,
) -> dict[str, Any]:
    """One row of the references table; ``r_x = None``: no entry time (terminal objective)."""
    return {
        "name": name,
        "objective": objective,
        "horizon": ref.horizon,
        "hold": hold,
        "basis_size": basis_size,
        "state_norm_at_2.2": ref.state_norm_at(2.2),
        "entry_time": None if r_x is None else entry_time(ref.t, ref.state_norm, r_x),
        "max_abs_u": ref.max_abs_u,
        "objective_value": ref.objective_value,
        "iterations": iterations,
        "converged": converged,
        "message": message,
        "wall_time_s": wall_time_s,
    }


def _reference_task(name: str, quick: bool, progress: Progress | None = None) -> dict[str, Any]:
    """One model-based reference of :data:`REFERENCES` (it uses f: not a learner)."""
    say = _emitter(progress)
    sc = scenario_for(2.2, HEADLINE_PROTOCOL, quick=quick)
    built = _build(sc)
    r_x = sc.simulation.r_x
    spec = dict(REFERENCES[name])
    kind = spec.pop("kind")
    if quick:
        spec["maxiter"] = QUICK_REFERENCE_MAXITER if kind == "open-loop" else QUICK_POLICY_MAXITER
    say(f"reference: {name} (model-based, L-BFGS-B, at most {spec['maxiter']} iterations)")
    ref: OptimalInput | BestPolicy
    if kind == "open-loop":
        ref = optimal_input(
            built.plant,
            sc.simulation.x0,
            u_bar=np.asarray(sc.game.u_bar, dtype=float),
            attack=built.attack,
            disturbance=built.disturbance,
            game=built.game,
            **spec,
        )
        objective, step = spec["objective"], spec["hold"]
        basis_size = None
    else:
        basis = built.basis
        if spec.pop("extra"):
            data = sc.model_dump()
            data["basis"].update(REFERENCE_NORMS)
            basis = build_basis(Scenario.model_validate(data), built.plant.n_state)
        ref = best_policy_weights(
            built.plant,
            basis,
            built.game,
            [sc.simulation.x0],
            attack=built.attack,
            disturbance=built.disturbance,
            **spec,
        )
        objective, step, basis_size = "policy-cost", spec["dt"], basis.size
    row = _reference_row(
        name,
        objective,
        ref,
        hold=step,
        basis_size=basis_size,
        r_x=r_x if objective != "terminal" else None,
        iterations=ref.iterations,
        converged=ref.converged,
        message=ref.message,
        wall_time_s=ref.wall_time_s,
    )
    say(
        f"reference: {name}: ‖x(2.2)‖ = {_num(row['state_norm_at_2.2'])}, max|u| "
        f"{_num(row['max_abs_u'], '.15g')}, {ref.iterations} iterations, "
        f"{ref.wall_time_s:.1f} s"
    )
    return {"row": row, "path": ref}


def _learned_reference_row(protocol: str, prep: PreparedScenario, weights: Any) -> dict[str, Any]:
    """A learned policy (``weights``: those at the start of ``protocol``'s online run,
    T_p = 2.2, prepared as ``prep``) on the closed-loop problem of the policy references: its
    cost on the same footing. Computed in the deadline's task, next to the run it comes from."""
    spec = REFERENCES["best policy of the critic's basis for the game's cost"]
    sim = prep.scenario.simulation
    run = evaluate_policy(
        prep.plant,
        prep.basis,  # the protocol's own basis
        prep.controller.game,
        [sim.x0],
        weights,
        attack=prep.attack,
        disturbance=prep.disturbance,
        horizon=spec["horizon"],
        dt=spec["dt"],
    )
    return _reference_row(
        f"learned policy of `{protocol}` (its weights at t = 0, frozen)",
        "learned-policy-cost",
        run,
        hold=spec["dt"],
        basis_size=prep.basis.size,
        r_x=sim.r_x,
        iterations=0,
        converged=True,
        message="evaluated, not optimised",
        wall_time_s=0.0,
    )


def _run_tasks(
    tasks: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
    *,
    jobs: int,
    cache: str | None,
    say: Progress,
    then: Callable[[list[Any]], Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]] | None = None,
) -> list[Any]:
    """Run ``fn(*args)`` for each task, in ``jobs`` worker processes (spawned) or inline.

    ``then(results)``: more tasks, built from the first tasks' results and run by the same
    workers once those are done; their results follow the first ones'.
    """
    if jobs <= 1:
        results = [fn(*args, say) for fn, args in tasks]
        if then is not None:
            results += [fn(*args, say) for fn, args in then(results)]
        return results
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    q = ctx.Queue()

    def drain(futures: list[Any]) -> list[Any]:
        while not all(f.done() for f in futures):
            with contextlib.suppress(queue_mod.Empty):
                say(q.get(timeout=0.2))
        while True:
            try:
                say(q.get_nowait())
            except queue_mod.Empty:
                break
        return [f.result() for f in futures]

    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(q, cache)
    ) as pool:
        results = drain([pool.submit(fn, *args) for fn, args in tasks])
        if then is not None:
            results += drain([pool.submit(fn, *args) for fn, args in then(results)])
        return results


def default_jobs() -> int:
    """Worker processes of a reproduction: one per deadline, at most the CPU count."""
    return max(1, min(len(DEADLINES), os.cpu_count() or 1))


def reproduce(
    *,
    quick: bool = False,
    variants: bool = False,
    jobs: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> Reproduction:
    """Run the paper's experiment and evaluate its claims (module docstring).

    ``quick``: coarser settings for smoke tests (:data:`QUICK_LEARNER`,
    :data:`QUICK_SIMULATION`, two initial states). ``variants``: also run the design variants
    of :data:`VARIANTS` at ``T_p = 2.2`` (a few minutes more). ``jobs``: worker processes
    (default :func:`default_jobs`; 1 runs everything in this process); the deadlines are
    independent, so two workers halve the wall time on two free cores. ``seed``: the
    :attr:`Scenario.seed` of every run (data banks, probing, the searches' starts; the
    model-based references do not depend on it), an integer >= 0. ``progress`` receives one
    line per step.
    """
    import resource

    seed = check_int("seed", seed, low=0)

    def children_cpu() -> float:
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return float(ru.ru_utime + ru.ru_stime)

    t_start = time.perf_counter()
    cpu_start = time.process_time()
    children_start = children_cpu()
    load_start = os.getloadavg()[0]
    user = progress or (lambda msg: None)

    def say(msg: str) -> None:
        user(f"[{time.perf_counter() - t_start:6.1f} s] {msg}")

    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    levels = QUICK_IC_LEVELS if quick else IC_LEVELS
    protocols = (HEADLINE_PROTOCOL, *(p for p in PROTOCOLS if p != HEADLINE_PROTOCOL))
    # After the warm starts, longest first: the baselines (one task), the deadlines' tasks,
    # then REFERENCES_LONGEST_FIRST.
    baselines = tuple(BASELINES)
    # First the warm starts (one per deadline, the baselines share the BASELINE_DEADLINE
    # one), then everything that starts from them, with the searches split from the
    # policy-iteration protocols at T_p = 2.2 so that two workers finish together.
    deadline_slots = [
        (d, part)
        for d in DEADLINES
        for group in (DEADLINE_TASK_GROUPS if math.isclose(d, 2.2) else (protocols,))
        if (part := tuple(p for p in protocols if p in group))
    ]

    def after_warm_starts(warms: list[Any]) -> list[tuple[Callable[..., Any], tuple[Any, ...]]]:
        warm = dict(zip(DEADLINES, warms, strict=True))
        later: list[tuple[Callable[..., Any], tuple[Any, ...]]] = [
            (_baselines_task, (baselines, quick, seed, protocols, warm[BASELINE_DEADLINE])),
            *((_deadline_task, (d, quick, seed, group, warm[d])) for d, group in deadline_slots),
            *((_reference_task, (name, quick)) for name in REFERENCES_LONGEST_FIRST),
        ]
        if variants:
            later += [(_variant_task, (name, quick, seed)) for name in VARIANTS]
        return later

    say(
        f"{len(DEADLINES)} deadlines × {len(protocols)} protocols × {len(METHODS)} methods, "
        f"{len(levels)} initial states"
        + f", {len(REFERENCES)} model-based references"
        + (f", {len(VARIANTS)} variants" if variants else "")
        + f"; {jobs} worker process{'es' if jobs > 1 else ''}"
    )
    with _compilation_cache() as cache:
        results = _run_tasks(
            [(_warm_start_task, (d, quick, seed)) for d in DEADLINES],
            jobs=jobs,
            cache=cache,
            say=say,
            then=after_warm_starts,
        )
    results = results[len(DEADLINES) :]
    n_deadline = 1 + len(deadline_slots)
    n_fixed = n_deadline + len(REFERENCES)
    baseline_results = results[0]
    per_deadline = {
        d: _merge_deadline_parts(
            [r for (d2, _), r in zip(deadline_slots, results[1:n_deadline], strict=True) if d2 == d]
        )
        for d in DEADLINES
    }
    by_name = {r["row"]["name"]: r for r in results[n_deadline:n_fixed]}
    references = [by_name[name] for name in REFERENCES]
    variant_results = results[n_fixed:]

    order = {p: i for i, p in enumerate(protocols)}
    m_order = {m: i for i, m in enumerate(METHODS)}
    records = sorted(
        [
            *(rec for d in DEADLINES for rec in per_deadline[d]["records"]),
            *(rec for b in baselines for rec in baseline_results[b]["records"]),
        ],
        key=lambda r: (order[r.protocol], m_order[r.method], r.row["deadline"], r.row["x0_norm"]),
    )
    designs = {d: per_deadline[d]["design"] for d in DEADLINES}
    stacks = {p: {d: per_deadline[d]["stacks"][p] for d in DEADLINES} for p in protocols}
    weights = {
        p: {d: per_deadline[d]["weights"][p] for d in DEADLINES if p in per_deadline[d]["weights"]}
        for p in protocols
    }
    certificates = {d: per_deadline[d]["certificate"] for d in DEADLINES}
    certificates = {d: c for d, c in certificates.items() if c is not None}
    timings: dict[str, float] = {}
    for d in DEADLINES:
        timings.update(per_deadline[d]["timings"])
    for b in baselines:
        timings.update(baseline_results[b]["timings"])
    # the baselines start from PT-IRL's warm start at BASELINE_DEADLINE: check it is the same
    pt_warm = per_deadline[BASELINE_DEADLINE]["warm_start"]
    warm_gap = {b: _max_abs_gap(baseline_results[b]["warm_start"], pt_warm) for b in baselines}
    # ... and how far that is from PT-IRL's warm start at the other deadline (its fit law's
    # α_c differs, the fixed point does not): what "nothing in a baseline depends on T_p" costs
    first, last = (per_deadline[d]["warm_start"] for d in (DEADLINES[0], DEADLINES[-1]))
    warm_deadline_gap = _max_abs_gap(first, last)

    variant_rows = [row for d in DEADLINES for row in per_deadline[d]["frozen"]]
    for protocol in protocols:
        rec = next(
            (
                r
                for r in records
                if r.protocol == protocol
                and r.method == "pt-irl"
                and r.ic == "nominal"
                and math.isclose(r.row["deadline"], 2.2)
            ),
            None,
        )
        if rec is not None:
            head = " (headline)" if protocol == HEADLINE_PROTOCOL else ""
            variant_rows.append(
                _variant_row(
                    f"{protocol}: PT-IRL online{head}", rec.result.scenario, rec.result, "this run"
                )
            )
    variant_rows += variant_results
    variant_rows += [
        dict(v, source=SEPARATE_SOURCE, status="ok", reason=None)
        for v in (SEPARATE_VARIANTS if seed == 0 else ())  # they were measured at seed 0
    ]

    learned = per_deadline[2.2]["learned_references"]
    learned_refs = [learned[p] for p in protocols if p in learned]
    base = scenario_for(2.2, HEADLINE_PROTOCOL, quick=quick, seed=seed)
    p = base.design
    claims = {
        protocol: evaluate_claims(
            [r.row for r in records if r.protocol == protocol],
            stacks=stacks.get(protocol, {}),
            weights=weights.get(protocol, {}),
            T_E=p.informativity_time,
            sigma_req=p.sigma_req,
            window=p.window,
            r_x=base.simulation.r_x,
            u_bar=float(min(base.game.u_bar)),
            multi_ic=protocol in MULTI_IC_PROTOCOLS,
        )
        for protocol in protocols
    }
    settings = {
        "deadlines": list(DEADLINES),
        "ic_levels": list(levels),
        "multi_ic_protocols": [p for p in protocols if p in MULTI_IC_PROTOCOLS],
        "ic_rule": "nominal direction scaled to each level; the 1.94 level is the nominal x0 "
        f"itself (‖x0‖ = {np.linalg.norm(base.simulation.x0):.4f})",
        "fixed_time_gain": FIXED_TIME_GAIN,
        "gradient_gain": GRADIENT_GAIN,
        "baselines": {
            b: {
                "law": BASELINES[b]["learner"]["law"],
                "gain": BASELINES[b]["learner"]["gain"],
                "lambda_x": BASELINES[b]["game"]["lambda_x"],
                "scenario_deadline": BASELINE_DEADLINE,
                "warm_start_max_abs_difference_to_pt_irl": warm_gap[b],
                "by_protocol": baseline_results[b]["info"],
            }
            for b in baselines
        },
        "pt_irl_warm_start_max_abs_difference_between_deadlines": warm_deadline_gap,
        "settle_tolerance": SETTLE_TOL,
        "horizon": base.simulation.horizon,
        "dt": base.simulation.dt,
        "r_x": base.simulation.r_x,
        "u_bar": list(base.game.u_bar),
        "bank_windows": base.learner.bank.windows,
        "variants_run": variants,
        "jobs": jobs,
        "seed": seed,
    }
    timings["cpu_main_process"] = time.process_time() - cpu_start
    timings["cpu_workers"] = children_cpu() - children_start
    timings["cpu_total"] = timings["cpu_main_process"] + timings["cpu_workers"]
    timings["load_average_start"] = load_start
    timings["load_average_end"] = os.getloadavg()[0]
    return Reproduction(
        quick=quick,
        headline=HEADLINE_PROTOCOL,
        protocols=protocols,
        designs=designs,
        records=records,
        stacks=stacks,
        weights=weights,
        claims=claims,
        design_numbers=design_entries(designs),
        certificates=certificates,
        variants=variant_rows,
        settings=settings,
        wall_time_s=time.perf_counter() - t_start,
        timings=timings,
        references=[r["row"] for r in references] + learned_refs,
        reference_paths={r["row"]["name"]: r["path"] for r in references},
        seed=seed,
    )


def _variant_scenario(
    update: Mapping[str, Mapping[str, Any]], *, quick: bool, seed: int = 0
) -> Scenario:
    base = scenario_for(2.2, "offline-pi", quick=quick, seed=seed)
    sc = updated(base, {**update, "name": f"{base.name}-variant"})
    if quick and isinstance(sc.learner.search, FiniteDifferenceSpec):
        sc = updated(sc, {"learner": {"search": {"iterations": QUICK_SEARCH_ITERATIONS}}})
    return sc


# --------------------------------------------------------------------------- writing


def _weight_groups(labels: Sequence[str]) -> list[tuple[str, list[int]]]:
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
            marks = [
                (float(res.T), f"T = {res.T:g} s"),
                (float(res.T_W), f"$T_W$ = {res.T_W:.3g} s"),
            ]
            panels_w.append((f"$T_p$ = {d:g} s", rec.result.trajectory, marks))
        builders["critic_weights"] = lambda: plotting.plot_weight_groups(
            panels_w, labels, _weight_groups(labels)
        )
        panels = [
            (f"PT-IRL, $T_p$ = {d:g} s", rec.result.trajectory, d) for d, rec in avail.items()
        ]
        builders["states"] = lambda: plotting.plot_states_deadlines(panels, r_x=r_x)
        builders["controls"] = lambda: plotting.plot_controls_deadlines(panels, u_bar)
        builders["attack_disturbance"] = lambda: plotting.plot_exogenous(
            any_rec.result.trajectory, list(DEADLINES)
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


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        if isinstance(v, bool):
            return "**pass**" if v else "FAIL"
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def report_markdown(repro: Reproduction, report: Mapping[str, Any] | None = None) -> str:
    """``report.md``: the claims, design numbers, runs, certificates and variants."""
    rep = report if report is not None else repro.to_json()
    head = repro.headline
    out: list[str] = []
    add = out.append
    add("# Reproduction of the paper's experiment (§VI)\n")
    add(
        f"Produced by `ptirl reproduce{' --quick' if repro.quick else ''}"
        f"{f' --seed {repro.seed}' if repro.seed else ''}"
        f"{' --variants' if repro.settings.get('variants_run') else ''}`; wall time "
        f"{rep.get('wall_time_s', repro.wall_time_s):.1f} s (runs "
        f"{repro.wall_time_s:.1f} s) with {repro.settings.get('jobs', 1)} worker "
        f"process(es); CPU time {repro.timings.get('cpu_total', float('nan')):.0f} s; load "
        f"average {repro.timings.get('load_average_start', float('nan')):.1f} at the start, "
        f"on {os.cpu_count()} CPUs."
        + (
            " **Quick mode: coarser settings (fewer bank windows and rounds, dt = 2 ms, 10 s, two "
            "initial states); the numbers are a smoke test, not the reproduction.**"
            if repro.quick
            else ""
        )
        + "\n"
    )
    add(
        f"Headline protocol: **{head}** — {PROTOCOLS[head].description}. Chosen before "
        "measuring: claims 2, 7 and 8 are about what the critic law does while it learns; under "
        "`offline-pi` the offline policy iteration has already converged on the same stack, so "
        "every law starts at the fixed point and the law barely matters online. The other "
        "protocols are reported below.\n"
    )
    claims = repro.claims[head]
    n_pass = sum(c["pass"] for c in claims)
    add(f"## Claims (SPEC §2), headline protocol `{head}`: {n_pass} of {len(claims)} pass\n")
    add(
        _md_table(
            ["id", "claim and pass criterion", "paper", "measured", "result"],
            [(c["id"], c["claim"], c["paper"], c["measured"], c["pass"]) for c in claims],
        )
        + "\n"
    )
    for protocol in repro.protocols:
        if protocol == head:
            continue
        other = repro.claims[protocol]
        multi = ", ".join(f"`{p}`" for p in repro.protocols if p in MULTI_IC_PROTOCOLS)
        add(
            f"### The same claims under `{protocol}` ({sum(c['pass'] for c in other)} of "
            f"{len(other)} pass"
            + (
                ""
                if protocol in MULTI_IC_PROTOCOLS
                else f"; claims 5 and 6 need the multi-IC runs, done under {multi} only"
            )
            + ")\n"
        )
        add(
            _md_table(
                ["id", "measured", "result"], [(c["id"], c["measured"], c["pass"]) for c in other]
            )
            + "\n"
        )
    dn = repro.design_numbers
    add(f"## Design numbers ({sum(e['pass'] for e in dn)} of {len(dn)} match)\n")
    add(
        _md_table(
            ["id", "quantity and criterion", "paper", "measured", "result"],
            [(e["id"], e["claim"], e["paper"], e["measured"], e["pass"]) for e in dn],
        )
        + "\n"
    )
    add("## Protocols side by side (nominal x0)\n")
    add(
        "`weight change` is ‖W(end) − W(0)‖/‖W(0)‖ over the online run: how much the critic "
        "law moved the weights.\n"
    )
    cmp_rows = []
    for d in DEADLINES:
        for protocol in repro.protocols:
            for m in METHODS:
                rec = repro.record(protocol, m, d)
                if rec is None:
                    continue
                r = rec.row
                cmp_rows.append(
                    (
                        f"{d:g}",
                        protocol,
                        METHODS[m],
                        r["state_norm_at_deadline"],
                        r["entry_time"],
                        _num(r["max_abs_u"], ".6g"),
                        r["weight_change"],
                        r["status"],
                    )
                )
    add(
        _md_table(
            [
                "T_p [s]",
                "protocol",
                "method",
                "‖x(T_p)‖",
                "entry [s]",
                "max|u|",
                "weight change",
                "status",
            ],
            cmp_rows,
        )
        + "\n"
    )
    add("## Certificates next to what happened (headline protocol, PT-IRL, nominal x0)\n")
    for d, cert in sorted(repro.certificates.items()):
        add(f"### T_p = {d:g} s\n")
        if "critic" in cert:
            c = cert["critic"]
            add(
                f"- Critic settling time (first t after which ‖W(t) − W(end)‖ ≤ "
                f"{cert['tolerance']:g}·‖W(end)‖): {_num(c['settling_time'], '.4g')} s; "
                f"T_W = {c['T_W']:.4g} s, T_E + T_W = {c['T_E_plus_T_W']:.4g} s "
                f"({'within' if c['within_T_E_plus_T_W'] else '**not** within'} T_E + T_W). "
                "The online term keeps the weights moving with the state, so the tolerance is "
                "met only once the state has settled."
            )
        if "estimates" in cert:
            est = cert["estimates"]
            add(
                "- Residual constants estimated from the run (after T_E): "
                + ", ".join(f"{k} = {v:.3g}" for k, v in est.items())
                + "."
            )
            add(
                "  Estimates: "
                + "; ".join(f"{k}: {v}" for k, v in cert["estimate_notes"].items())
                + "."
            )
        if "certificate" in cert:
            cc = cert["certificate"]
            add(
                f"- Fed to `ptirl.design.certify`: V̄_c = {cc['Vbar_c']:.3g}, W̄_c = "
                f"{cc['Wbar_c']:.3g}, J̄ = {cc['Jbar']:.3g}, r_x = {cc['r_x']:.3g}, "
                f"r_W = {cc['r_W']:.3g}."
            )
            rx, rw = cert["r_x"], cert["r_W"]
            add(
                f"- State after T_p: max ‖x(t)‖ = {rx['measured']:.3g} vs certified r_x = "
                f"{rx['certified']:.3g} (‖x0‖ = {rx['x0_norm']:.3g}; the term "
                f"√(2 L_V̇ T / v) = {rx['floor_sqrt_2LT_over_v']:.3g} alone bounds r_x from "
                f"below): **{rx['verdict']}**."
            )
            add(
                f"- Weights after T_p: max ‖W(t) − W(end)‖ = {rw['measured']:.3g} (W̃ ≈ W(t) − "
                f"W(end)) vs certified r_W = {rw['certified']:.3g} (‖W(end)‖ = "
                f"{rw['W_end_norm']:.3g}): **{rw['verdict']}**."
            )
        if "note" in cert:
            add(f"- {cert['note']}")
        add("")
    add(
        "A certificate is *vacuous* when its radius is at least the scale it should shrink (r_x ≥ "
        "‖x0‖, r_W ≥ ‖W(end)‖) and *violated* when the run leaves it.\n"
    )
    add("## Run table\n")
    add(
        f"Initial states: {repro.settings['ic_rule']}. The multi-IC runs are PT-IRL's (the "
        "paper's multi-IC test), under "
        + ", ".join(f"`{p}`" for p in repro.protocols if p in MULTI_IC_PROTOCOLS)
        + "; the baselines start from the nominal x0.\n"
    )
    add(
        _md_table(
            [
                "protocol",
                "method",
                "T_p [s]",
                "IC",
                "‖x0‖",
                "‖x(T_p)‖",
                "entry [s]",
                "max|u|",
                "|u|<ū",
                "status",
            ],
            [
                (
                    r["protocol"],
                    METHODS[r["method"]],
                    f"{r['deadline']:g}",
                    r["ic"],
                    r["x0_norm"],
                    r["state_norm_at_deadline"],
                    r["entry_time"],
                    _num(r["max_abs_u"], ".6g"),
                    "yes" if r["u_bound_respected"] else "NO",
                    r["status"],
                )
                for r in repro.rows()
            ],
        )
        + "\n"
    )
    add("## Design variants tried (T_p = 2.2 s, PT-IRL, nominal x0)\n")
    if not repro.settings.get("variants_run"):
        add("Run `ptirl reproduce --variants` to run the full list; shown: the runs above.\n")
    add(
        _md_table(
            [
                "variant",
                "basis",
                "data",
                "PI rounds",
                "warm start",
                "probing",
                "‖x(2.2)‖",
                "entry [s]",
                "max|u|",
                "data time [s]",
                "status",
                "source",
            ],
            [
                (
                    v["name"],
                    v["basis"],
                    v["data"],
                    v["pi_rounds"],
                    v["warm_start"],
                    v["probing"],
                    v["state_norm_at_2.2"],
                    v["entry_time"],
                    _num(v["max_abs_u"], ".6g"),
                    _num(v.get("data_collection_time"), ".4g"),
                    v["status"] + (f" ({v['reason']})" if v.get("reason") else ""),
                    v["source"],
                )
                for v in repro.variants
            ],
        )
        + "\n"
    )
    if repro.references:
        add("## What the deadline allows (model-based references, not learners)\n")
        add(
            "Computed **with the drift f and the attack and disturbance known in advance** "
            "(`ptirl.experiments.references`), so they are references, not learners; they tell "
            "whether a failed claim is physics, the critic's basis, or learning. *Open-loop*: "
            "the best input `u = ū tanh(v)`, piecewise constant on `hold`, from u = 0. *Best "
            "policy*: the critic weights W whose saddle policy `u = −ū tanh(½R⁻¹Ū⁻¹gᵀ∇φᵀW)` "
            "minimises the game's cost in closed loop, from the LQR weights of the "
            "linearisation: what a learner that found the best weights of that basis would do. "
            "RK4, `jax.value_and_grad`, L-BFGS-B. The problems are non-convex: each number is "
            "what a local optimum reaches. Both kinds are tuned to this x0 and this attack "
            "realisation, so they are optimistic for a feedback learned over Ω. *Learned policy*: "
            "the weights a protocol learned, on the same closed-loop problem, for comparison.\n"
        )
        add(
            _md_table(
                [
                    "reference",
                    "minimises",
                    "horizon [s]",
                    "‖x(2.2)‖",
                    "entry [s]",
                    "max\\|u\\|",
                    "objective",
                    "iterations",
                    "converged",
                ],
                [
                    (
                        r["name"],
                        {
                            "terminal": "‖x(T_p)‖² over inputs",
                            "cost": "∫ Q(x) + U(u) dt over inputs",
                            "learned-policy-cost": "— (the same closed-loop cost, evaluated)",
                        }.get(
                            r["objective"],
                            f"∫ Q(x) + U(u) dt over the {r.get('basis_size')} weights",
                        ),
                        f"{r['horizon']:g}",
                        _num(r["state_norm_at_2.2"]),
                        _num(r["entry_time"], ".4g"),
                        _num(r["max_abs_u"], ".15g"),
                        _num(r["objective_value"], ".6g"),
                        r["iterations"],
                        _converged(r),
                    )
                    for r in repro.references
                ],
            )
            + "\n"
        )
    notes = _failure_notes(repro)
    if notes:
        add("## What failed and why\n")
        add("\n".join(f"- {n}" for n in notes) + "\n")
    add("## Baselines\n")
    add(
        "Each baseline is a method of its own, with a law and a cost that do not depend on "
        f"T_p. Fixed-time IRL: the two-power law with the fixed gain {FIXED_TIME_GAIN:g} and "
        f"the state penalty with the fixed gain λx = {FIXED_TIME_LAMBDA_X:g}. Conventional "
        f"ADP-IRL: the normalised-gradient law with the gain {GRADIENT_GAIN:g} and the quadratic "
        "state cost xᵀQx x (λx = 0). Each runs every data protocol from PT-IRL's warm start, "
        "with the same banks' start states, seed, signals, bound and horizon; its window "
        "targets, policy-iteration rounds and policy search use its own cost. One run (under "
        f"the T_p = {BASELINE_DEADLINE:g} s scenario) gives its rows at both deadlines. See "
        "docs/baselines.md.\n"
    )
    base_info = repro.settings.get("baselines", {})
    if base_info:
        gaps = {
            METHODS[b]: v.get("warm_start_max_abs_difference_to_pt_irl")
            for b, v in base_info.items()
        }
        between = repro.settings.get("pt_irl_warm_start_max_abs_difference_between_deadlines")
        add(
            "Largest |ΔW| between a baseline's warm start and PT-IRL's at T_p = "
            f"{BASELINE_DEADLINE:g} s: "
            + ", ".join(f"{k} {_num(v)}" for k, v in gaps.items())
            + f"; between PT-IRL's warm starts at the two deadlines: {_num(between)} (their "
            "fits differ only in the gain α_c, which moves where the fit stops, not its fixed "
            "point).\n"
        )
        add(
            _md_table(
                ["method", "protocol", "law", "gain", "λx", "σ_min of stack", "plant time [s]"],
                [
                    (
                        METHODS[b],
                        protocol,
                        info.get("law", "—"),
                        _num(info.get("gain"), ".6g"),
                        _num(info.get("lambda_x")),
                        info.get("sigma_min", info.get("stopped")),
                        _num(info.get("data_time"), ".6g"),
                    )
                    for b, v in base_info.items()
                    for protocol, info in v["by_protocol"].items()
                ],
            )
            + "\n"
        )
    if rep.get("figures"):
        add("## Figures\n")
        add(", ".join(f"`{f}`" for f in rep["figures"]) + "\n")
    return "\n".join(out)


def _converged(row: Mapping[str, Any]) -> str:
    """The optimiser's verdict for the references table, in words."""
    if row["converged"]:
        return "yes"
    msg = str(row["message"]).strip().rstrip(":").strip()
    if msg.upper().startswith("ABNORMAL"):
        return "no (the line search found no decrease: at a minimum to rounding, or stuck)"
    return f"no ({msg.lower()})"


def _failure_notes(repro: Reproduction) -> list[str]:
    """Short explanations of the failing headline claims, with the measured numbers."""
    failing = {c["id"] for c in repro.claims[repro.headline] if not c["pass"]}
    lam = {d: float(r.lambda_x) for d, r in repro.designs.items()}
    frozen = {
        v["name"].split(":")[0]: v.get("state_norm_at_2.2")
        for v in repro.variants
        if "frozen" in v["name"] and v["source"] == "this run"
    }
    notes = []
    if 2 in failing:
        notes.append(
            "Claim 2: the weights of the two deadlines differ because the running cost does: "
            "λx = "
            + ", ".join(f"{v:.4g} at T_p = {d:g} s" for d, v in sorted(lam.items()))
            + ", so V* and its best quadratic fit differ. The paper's 'essentially identical' "
            "weights are not what its own deadline-dependent cost implies."
        )
    rec = repro.record(repro.headline, "pt-irl", 2.2)
    attack = ""
    if rec is not None and len(rec.result.trajectory.t) > 1:
        tr = rec.result.trajectory
        a_norm = np.linalg.norm(tr.a, axis=1)
        late = (tr.t >= 1.7) & (tr.t <= 2.2)  # empty when the run stopped before 1.7 s
        attack = (
            f" (max ‖a(t)‖ = {float(np.max(a_norm)):.3g} N·m"
            + (
                f", still up to {float(np.max(a_norm[late])):.3g} N·m in [1.7, 2.2] s"
                if late.any()
                else ""
            )
            + "; it decays only as e^{-0.26t})"
        )

    def reached(rows: list[dict[str, Any]]) -> str:
        return "; ".join(
            f"{r['name']}: ‖x(2.2)‖ = {_num(r['state_norm_at_2.2'])}"
            + (f", entry {_num(r['entry_time'], '.3g')} s" if r["entry_time"] is not None else "")
            for r in rows
        )

    refs = [r for r in repro.references if r.get("state_norm_at_2.2") is not None]
    open_loop = [r for r in refs if r["objective"] in ("terminal", "cost")]
    policies = [r for r in refs if r["objective"] == "policy-cost"]
    learned = [r for r in refs if r["objective"] == "learned-policy-cost"]
    physics = ""
    if open_loop:
        r_x = float(repro.settings["r_x"])
        feasible = min(float(r["state_norm_at_2.2"]) for r in open_loop) < r_x
        physics += (
            " The deadline itself "
            + (
                "is feasible"
                if feasible
                else f"is not met by any open-loop input found (r_x = {r_x:g})"
            )
            + f" (model-based, open loop): {reached(open_loop)}."
        )
    if policies:
        physics += (
            " What the critic's policy class allows, with the best weights for the game's cost "
            f"(model-based): {reached(policies)}. Where that is below r_x, what is missing is in "
            "the learning or in what it optimises: the learner solves the zero-sum game (a "
            "worst-case attacker and disturbance over Ω), the reference minimises Q + U under "
            "the attack that acts, from this x0. Where it is above, the best weights found "
            "miss the claim too (a local optimum: evidence, not proof, that the basis limits "
            "it)."
        )
        if learned:
            physics += " On the same problem: " + "; ".join(
                f"{r['name']}: J = {_num(r['objective_value'], '.5g')}" for r in learned
            )
            physics += ", against " + "; ".join(
                f"J = {_num(r['objective_value'], '.5g')} ({r['name']})" for r in policies
            )
            same_basis = [r for r in policies if r.get("basis_size") == learned[0]["basis_size"]]
            if same_basis and same_basis[0]["objective_value"]:
                best_j = float(same_basis[0]["objective_value"])
                physics += (
                    " ("
                    + ", ".join(
                        f"{100.0 * (float(r['objective_value']) / best_j - 1.0):+.2g} %"
                        for r in learned
                    )
                    + " against the best weights of the same basis)"
                )
            physics += "."
    if failing & {3, 6}:
        notes.append(
            "Claims 3 and 6: the learned closed loop is stable and respects |u| < ū, but the "
            "state under the attack is still far from r_x = 0.04 at 2.2 s. The attack"
            + attack
            + " is rejected by a feedback whose stiffness the quadratic critic sets. Near the "
            "origin V̂ is quadratic and the "
            "policy nearly linear, while the λx κ1 ‖x‖ penalty makes V* grow like a fractional "
            "power of ‖x‖ (SPEC §3)."
            + (
                " The policy at the start of the online run, frozen, gives "
                + ", ".join(f"{k}: ‖x(2.2)‖ = {_num(v)}" for k, v in frozen.items())
                + "."
                if frozen
                else ""
            )
            + (
                " Online learning from the warm start makes it worse, not better."
                if frozen.get(repro.headline) is not None
                and rec is not None
                and rec.row["state_norm_at_deadline"] is not None
                and rec.row["state_norm_at_deadline"] > frozen[repro.headline]
                else ""
            )
            + physics
        )
    search = next(
        (v for v in repro.variants if v["name"].startswith("policy-search: PT-IRL online")), None
    )
    r_x_claim = float(repro.settings["r_x"])
    if 3 in failing and search is not None and search.get("state_norm_at_2.2") is not None:
        rich = [
            v
            for v in repro.variants
            if v["name"].startswith("policy-search, ") and v.get("state_norm_at_2.2") is not None
        ]
        plant_time = repro.stacks.get("policy-search", {}).get(2.2, {}).get("data_time")
        notes.append(
            "Claim 3 under the named variant `policy-search` (a learner of the measured "
            "closed-loop cost, not of the Bellman projection; no f, but "
            + (f"{float(plant_time) / 3600:.3g} h" if plant_time else "hours")
            + " of plant time in experiments before t = 0): ‖x(2.2)‖ = "
            f"{_num(search['state_norm_at_2.2'])}"
            + (
                f", entry {_num(search['entry_time'], '.3g')} s"
                if search["entry_time"] is not None
                else ""
            )
            + f", so the claim {'passes' if search['state_norm_at_2.2'] < r_x_claim else 'fails'} "
            "there on the shared quadratic basis."
            + (
                " Its variants (--variants): "
                + "; ".join(f"{v['name']}: {_num(v['state_norm_at_2.2'])}" for v in rich)
                + ". docs/results.md shows how this number moves with the seed of the "
                "experiments."
                if rich
                else ""
            )
            + " A choice among several searches by the share of held-out experiments that "
            "meet the deadline (research/search_selection.py) does not make the pass robust; "
            "see docs/results.md."
        )
    deadline_note = _deadline_search_note(repro) if 3 in failing else None
    if deadline_note:
        notes.append(deadline_note)
    if failing & {7, 8}:
        notes.append(_baseline_note(repro))
    if 5 in failing:
        notes.append("Claim 5: at least one initial condition does not enter r_x before 10 s.")
    if 4 in failing:
        notes.append("Claim 4: the peak |u| at T_p = 2.2 s is not within 10 % of ū.")
    if 1 in failing:
        notes.append("Claim 1: a replay stack is below σ_req.")
    return notes


def _deadline_search_note(repro: Reproduction) -> str | None:
    """Claim 3 under ``deadline-search``: the number, and whether the state stays in r_x."""
    if "deadline-search" not in repro.protocols:
        return None
    rec = repro.record("deadline-search", "pt-irl", 2.2)
    if rec is None or rec.row["state_norm_at_deadline"] is None:
        return None
    r_x = float(repro.settings["r_x"])
    norm = float(rec.row["state_norm_at_deadline"])
    verdict = next(
        (c["pass"] for c in repro.claims.get("deadline-search", []) if c["id"] == 3), None
    )
    tr = rec.result.trajectory
    after = np.linalg.norm(tr.x, axis=1)[tr.t >= 2.2]
    peak = float(np.max(after)) if after.size else float("nan")
    entry = rec.row["entry_time"]
    weight = PROTOCOLS["deadline-search"].learner["search"]["deadline_weight"]
    return (
        "Claim 3 under the named variant `deadline-search` (the measured search with the "
        f"deadline term {weight:g} ∫_{{T_p}}^{{4 s}} log(1 + ‖x‖²/r_x²) dt in its objective, "
        "beyond the paper; the baselines keep the plain search): ‖x(2.2)‖ = "
        f"{_num(norm)}"
        + ("" if verdict is None else f", and the claim {'passes' if verdict else 'fails'} there")
        + (
            f". After T_p the state under the attack reaches ‖x‖ = {_num(peak)} > r_x = "
            f"{r_x:g} and "
            + (
                f"enters r_x for good at {_num(entry, '.3g')} s"
                if entry is not None
                else "is not inside r_x for good by the end of the run"
            )
            + ": the design's ‖x(t)‖ ≤ r_x for t ≥ T_p (eq:pointwise_x) does not hold. The "
            "search's experiments have no attack, and the critic's near-linear feedback near "
            "0 does not hold r_x against it"
            if peak > r_x
            else f", and the state stays inside r_x after T_p (max ‖x‖ = {_num(peak)})"
        )
        + ". docs/results.md shows the number over ten seeds and for other weights."
    )


def _baseline_note(repro: Reproduction) -> str:
    """Claims 7 and 8 in numbers: each protocol's three closed loops at T_p = 2.2 s."""
    parts, ahead, behind = [], [], []
    fivefold = False
    peaks: list[float] = []
    for protocol in repro.protocols:
        recs = {m: repro.record(protocol, m, 2.2) for m in METHODS}
        if any(r is None for r in recs.values()):
            continue
        norm = {m: r.row["state_norm_at_deadline"] for m, r in recs.items() if r is not None}
        peak = {m: r.row["max_abs_u"] for m, r in recs.items() if r is not None}
        peaks += [float(peak[b]) for b in BASELINES if peak[b] is not None]
        parts.append(
            f"{protocol}: "
            + ", ".join(
                f"{METHODS[m]} {_num(norm[m])} (peak |u| {_num(peak[m], '.6g')})" for m in METHODS
            )
        )
        pt = norm["pt-irl"]
        ratios = [_inf(norm[b]) / pt for b in BASELINES] if pt else []
        if ratios and min(ratios) > 1.0:
            ahead.append(f"{protocol} (" + ", ".join(f"{r:.2g}×" for r in ratios) + ")")
            fivefold = fivefold or min(ratios) >= 5.0
        elif ratios and max(ratios) < 1.0:
            behind.append(protocol)
    lam = float(repro.designs[2.2].lambda_x)
    # behind under policy iteration / online learning, or behind under the policy search
    searched = [p for p in behind if "search" in PROTOCOLS[p].learner]
    bellman = [p for p in behind if p not in searched]
    return (
        "Claims 7 and 8: the baselines learn their own costs (fixed-time IRL λx = "
        f"{FIXED_TIME_LAMBDA_X:g}, ADP-IRL λx = 0; PT-IRL λx = {lam:.4g} from the deadline) "
        "from the same warm start, so the three closed loops differ through the cost, as the "
        "paper's explanation by control effort implies. ‖x(2.2)‖ at T_p = 2.2 s: "
        + "; ".join(parts)
        + ". "
        + (
            "PT-IRL is ahead of both baselines under "
            + ", ".join(ahead)
            + (
                "; the claim asks for 5× (the paper reports an order of magnitude). "
                if not fivefold
                else ". "
            )
            if ahead
            else "PT-IRL is ahead of both baselines under no protocol. "
        )
        + (
            "It is behind both under "
            + ", ".join(bellman)
            + ": its larger λx asks for a faster loop, and what the critic's Bellman fixed "
            "point makes of that cost is a slower one (claims 3 and 6), while the baselines' "
            "costs, with λx ≤ 1, are ones the critic's basis fits better. "
            if bellman
            else ""
        )
        + (
            "It is behind both under "
            + ", ".join(searched)
            + ", where every method's policy comes from the measured-cost search. "
            if searched
            else ""
        )
        + (
            f"The baselines' peaks are {min(peaks):.3g}–{max(peaks):.3g}, against the paper's "
            "6–6.5."
            if peaks
            else ""
        )
    )


def reproduction_inputs(repro: Reproduction) -> dict[str, Any]:
    """The resolved inputs of a reproduction, for its ``manifest.json``: the options and
    every scenario it ran (one per deadline and protocol), as JSON."""
    return {
        "reproduce": {
            "quick": repro.quick,
            "seed": repro.seed,
            "variants": bool(repro.settings.get("variants_run")),
            "jobs": repro.settings.get("jobs"),
            "headline_protocol": repro.headline,
        },
        "scenarios": {
            f"{protocol}@{d:g}": scenario_for(
                d, protocol, quick=repro.quick, seed=repro.seed
            ).model_dump(mode="json")
            for protocol in repro.protocols
            for d in DEADLINES
        }
        | {
            f"{protocol}@{method}": baseline_scenario(
                method, protocol, quick=repro.quick, seed=repro.seed
            ).model_dump(mode="json")
            for protocol in repro.protocols
            for method in BASELINES
        },
    }


def _drawn_apart(stem: str) -> bool:
    """The figures the second process of :func:`write_reproduction` draws (``jobs > 1``):
    the method comparisons and multi-IC figures of the protocols after the headline, about a
    third of the drawing time, so that it finishes with the main process despite its start
    (~3 s)."""
    return stem.startswith(("methods_", "multi_ic_norms_")) and stem not in (
        "methods_norms",
        "methods_controls",
    )


def _draw_figures(repro: Reproduction, out: Path, stems: Sequence[str]) -> dict[str, list[str]]:
    """Draw the figures ``stems`` of :func:`figure_builders` and save each as PNG and PDF
    into ``out``: stem -> file names."""
    from ptirl import plotting

    builders = figure_builders(repro)
    return {stem: plotting.save_figure(builders[stem](), Path(out), stem) for stem in stems}


def _save_figures(repro: Reproduction, out: Path, jobs: int) -> list[str]:
    """Every figure into ``out``, in :func:`figure_builders`'s order; with ``jobs > 1`` a
    second (spawned) process draws the :func:`_drawn_apart` ones meanwhile."""
    stems = list(figure_builders(repro))
    apart = [s for s in stems if jobs > 1 and _drawn_apart(s)]
    with contextlib.ExitStack() as stack:
        future = None
        if apart:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            pool = stack.enter_context(
                ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
            )
            future = pool.submit(_draw_figures, repro, out, apart)
        drawn = _draw_figures(repro, out, [s for s in stems if s not in apart])
        if future is not None:
            drawn.update(future.result())
    return [name for stem in stems for name in drawn[stem]]


def write_reproduction(
    repro: Reproduction,
    out: Path,
    *,
    force: bool = False,
    started: ManifestStart | None = None,
    jobs: int = 1,
) -> dict[str, Any]:
    """Write the figures (PNG and PDF), ``report.json``, ``report.md`` and ``manifest.json``
    into ``out``.

    ``started``: the :class:`ptirl.results.ManifestStart` taken when the reproduction began
    (its inputs are replaced by :func:`reproduction_inputs`); by default the manifest's
    start is the start of writing. ``ptirl show DIR`` verifies the directory against it.
    ``jobs``: processes that draw the figures (at most 2; a second one is spawned, so a
    script that passes ``jobs > 1`` needs ``if __name__ == "__main__":``, as for
    :func:`reproduce`). Returns the report (``report.json``'s content). Raises
    ``ValueError`` if ``out`` exists and ``force`` is false.
    """
    from ptirl.results import ManifestStart, write_json, write_results

    start = started if started is not None else ManifestStart("reproduce", {})
    manifest = dataclasses.replace(start, command="reproduce", inputs=reproduction_inputs(repro))
    t0 = time.perf_counter()
    report = repro.to_json()

    def writer(tmp: Path) -> None:
        report["figures"] = _save_figures(repro, tmp, jobs)
        report["timings_s"]["write"] = time.perf_counter() - t0
        report["wall_time_s"] = repro.wall_time_s + report["timings_s"]["write"]
        write_json(tmp / "report.json", _clean(report))
        (tmp / "report.md").write_text(report_markdown(repro, report), encoding="utf-8")

    write_results(Path(out), force=force, writer=writer, manifest=manifest)
    return report


def _clean(value: Any) -> Any:
    """JSON-ready: NaN and ±inf become ``None``; NumPy scalars and arrays become Python."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        return _clean(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
