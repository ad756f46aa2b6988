"""The paper study's configuration: deadlines, initial states, baselines, data protocols,
references and design variants, and the scenario of each run (:func:`scenario_for`,
:func:`baseline_scenario`, :func:`variant_scenario`).

Everything here is data or a pure function of it; nothing runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ptirl.experiments.scenario import BUILTIN, FiniteDifferenceSpec, Scenario, merged, updated

__all__ = [
    "BASELINES",
    "BASELINE_DEADLINE",
    "CERTIFIED_PROTOCOLS",
    "DEADLINES",
    "DEADLINE_PROTOCOL",
    "DEADLINE_TASK_GROUPS",
    "DEADLINE_WEIGHT",
    "DESIGN_RTOL",
    "FIXED_TIME_GAIN",
    "FIXED_TIME_LAMBDA_X",
    "GRADIENT_GAIN",
    "HEADLINE_PROTOCOL",
    "IC_LEVELS",
    "METHODS",
    "MODEL_BASED_BANK_WINDOWS",
    "MODEL_BASED_DEADLINE_WEIGHT",
    "MODEL_BASED_NOMINAL_DRAWS",
    "MULTI_IC_PROTOCOLS",
    "NEAR_BOUND",
    "NOMINAL_LEVEL",
    "OPTIONAL_PROTOCOLS",
    "PAPER_DESIGN",
    "PROTOCOLS",
    "QUICK_IC_LEVELS",
    "QUICK_LEARNER",
    "QUICK_MODEL_BASED",
    "QUICK_PI_ROUNDS",
    "QUICK_POLICY_MAXITER",
    "QUICK_REFERENCE_MAXITER",
    "QUICK_SEARCH_ITERATIONS",
    "QUICK_SIMULATION",
    "REFERENCES",
    "REFERENCES_LONGEST_FIRST",
    "REFERENCE_NORMS",
    "SEPARATE_SOURCE",
    "SEPARATE_VARIANTS",
    "SETTLE_TOL",
    "VARIANTS",
    "Protocol",
    "baseline_scenario",
    "initial_states",
    "protocol_order",
    "scenario_for",
    "variant_scenario",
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
#: β of the ``model-based`` protocol's deadline term: the value of the true-model study of
#: issue 21 (its "what is possible" table), fixed before the protocol was measured.
MODEL_BASED_DEADLINE_WEIGHT = 10.0
#: Bank windows of the ``model-based`` protocol: the stack's σ_min under the found policy was
#: 0.0276 from 600 windows at seed 0 (below σ_req = 0.03); the stack keeps the best 200.
MODEL_BASED_BANK_WINDOWS = 1500
#: Training draws of the ``model-based`` protocol that start from the run's own start, each
#: with its own random attack and disturbance (``learner.search.nominal_draws``, of 64): an
#: eighth of the objective on the start the designer knows, under attacks it does not. Fixed
#: before it was measured (docs/results.md, "The deadline delivered").
MODEL_BASED_NOMINAL_DRAWS = 8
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
    "model-based": Protocol(
        "model-based",
        "named variant, beyond the paper, built to meet the deadline: no warm start; a drift "
        "model fitted to measured windows (integral form, known g, no f), the critic's policy "
        "optimised on it for the deadline (the game's cost plus "
        f"{MODEL_BASED_DEADLINE_WEIGHT:g} ∫_{{T_p}}^{{T_p+2}} log(1 + ‖x‖²/r_x²) dt) over 64 "
        f"training draws ({MODEL_BASED_NOMINAL_DRAWS} from the run's start and "
        f"{64 - MODEL_BASED_NOMINAL_DRAWS} random starts, each with its own random attack and "
        "disturbance within ā, d̄; nominal_start, nominal_draws), two rounds of fit → "
        "optimise → closed-loop experiments on the plant; on the basis quadratic + ‖x‖ + "
        "‖x‖^1.5 + the cones of the sliding variables v_i + c q_i, c from the deadline "
        "(examples/model-based.toml). The found policy acts for the whole run while the "
        "critic learns alongside. The baselines get the same protocol without the deadline "
        "term, for their own cost",
        {
            "warm_start": {"kind": "none"},
            "policy_iterations": 0,
            "search": {
                "kind": "model-based",
                "deadline_weight": MODEL_BASED_DEADLINE_WEIGHT,
                "nominal_start": True,
                "nominal_draws": MODEL_BASED_NOMINAL_DRAWS,
                # the gradient recomputed, not stored: 1.6x faster (docs/results.md)
                "remat": True,
            },
            # under the stiffer found policy 600 windows gave σ_min = 0.028 < σ_req = 0.03
            "bank": {"windows": MODEL_BASED_BANK_WINDOWS},
        },
        {"norm_powers": [1.0, 1.5], "sliding_factors": [1.0, 2.0]},
    ),
}
#: How the T_p = 2.2 s protocols are split into worker tasks (the other deadline runs all of
#: them in one): the policy-iteration protocols and the searches take about as long.
DEADLINE_TASK_GROUPS: tuple[tuple[str, ...], ...] = (
    ("warm-start", "offline-pi"),
    ("policy-search", "deadline-search"),
    ("model-based",),
)
#: The protocol of the headline claims, chosen before measuring: the paper's claims 2, 7 and
#: 8 are about what the critic law does while it learns; under ``"offline-pi"`` the law
#: starts at the fixed point of the same stack and has nothing left to learn, so those
#: claims would test nothing.
HEADLINE_PROTOCOL = "warm-start"
#: The protocol named, before it was measured on this experiment, as the one that delivers
#: the deadline (issue 21): its claims 3 and 7 and the promise ‖x(t)‖ ≤ r_x for t ≥ T_p are
#: the product's; the headline stays the paper's reference row.
DEADLINE_PROTOCOL = "model-based"
#: The protocols whose nominal runs get the certificates next to what happened (the headline's,
#: and the deadline protocol's, whose residual the design change should shrink); one each
#: costs a compilation, so not every protocol has one.
CERTIFIED_PROTOCOLS = (HEADLINE_PROTOCOL, DEADLINE_PROTOCOL)
#: The protocols whose PT-IRL runs also start from every level of :data:`IC_LEVELS` (the
#: multi-initial-condition test, claims 5 and 6): the headline, and ``deadline-search``, the
#: variant that meets claim 3, so that claims 3, 4 and 5 are scored on one protocol. At
#: T_p = 10 s ``deadline-search``'s runs are ``policy-search``'s policy (the term is empty).
MULTI_IC_PROTOCOLS = (HEADLINE_PROTOCOL, "deadline-search", DEADLINE_PROTOCOL)

#: Coarser settings of ``--quick`` (CI smoke test): the numbers are not the reproduction's.
QUICK_LEARNER = {"bank": {"windows": 250}, "warm_start": {"rounds": 1}}
QUICK_PI_ROUNDS = 1
QUICK_SEARCH_ITERATIONS = 8
#: ``--quick``'s smaller model-based protocol (training draws, of them from the run's start
#: the same eighth as the full one, experiments per round).
QUICK_MODEL_BASED = {
    "starts": 8,
    "nominal_draws": 1,
    "rollouts": 4,
    "excitation_trajectories": 8,
}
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
        quick_learner = dict(QUICK_LEARNER)
        if data["learner"]["warm_start"]["kind"] != "quadratic-pi":  # no rounds to cut
            quick_learner.pop("warm_start")
        data = merged(data, {"learner": quick_learner})
        if "bank" in PROTOCOLS[protocol].learner:  # the protocol's own bank size stays
            data = merged(data, {"learner": {"bank": PROTOCOLS[protocol].learner["bank"]}})
        if data["learner"]["policy_iterations"] > 0:
            data["learner"]["policy_iterations"] = QUICK_PI_ROUNDS
        if data["learner"]["search"]["kind"] != "none":
            data["learner"]["search"]["iterations"] = QUICK_SEARCH_ITERATIONS
        if data["learner"]["search"]["kind"] == "model-based":
            data["learner"]["search"].update(QUICK_MODEL_BASED)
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


def variant_scenario(
    update: Mapping[str, Mapping[str, Any]], *, quick: bool, seed: int = 0
) -> Scenario:
    """The scenario of a design variant (an entry of :data:`VARIANTS`): ``update`` on top of
    the T_p = 2.2 s ``offline-pi`` scenario (``--quick``: the quick search budget)."""
    base = scenario_for(2.2, "offline-pi", quick=quick, seed=seed)
    sc = updated(base, {**update, "name": f"{base.name}-variant"})
    if quick and isinstance(sc.learner.search, FiniteDifferenceSpec):
        sc = updated(sc, {"learner": {"search": {"iterations": QUICK_SEARCH_ITERATIONS}}})
    return sc


#: Protocols run only on request (``ptirl reproduce --model-based``): each costs minutes of
#: policy optimisation per deadline and baseline, against seconds for the others.
OPTIONAL_PROTOCOLS = ("model-based",)


def protocol_order(*, model_based: bool = False) -> tuple[str, ...]:
    """The protocols in report order: the headline first, then the others as listed
    (:data:`OPTIONAL_PROTOCOLS` only with ``model_based``)."""
    return (
        HEADLINE_PROTOCOL,
        *(
            p
            for p in PROTOCOLS
            if p != HEADLINE_PROTOCOL and (model_based or p not in OPTIONAL_PROTOCOLS)
        ),
    )
