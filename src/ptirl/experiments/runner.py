"""Build every object of a scenario, run it, and measure the outcome.

Order of work (the data flow of ARCHITECTURE.md):
scenario → design (λx, α_c from the deadline) → game, basis, controller → data protocol
(bank / online) → compiled simulation → metrics and status.

When ``learner.sigma_min_source = "stack"`` the gains are recomputed with the σ_min of the
recorded stack (λx does not depend on σ_min, so the game is unchanged).

Failures, by when they happen:

* before any data: :func:`check_scenario` builds the plant, basis, design, game and signals
  and raises :class:`ScenarioError` listing *every* problem with its key path;
* during the data bank or the simulation, an exception raised by the plant or a signal,
  non-finite values, or the state leaving Ω: a :class:`RunResult` with ``status = "failed"``,
  the reason and everything computed until then (the trajectory cut at the failure; empty
  when the compiled loop never returned);
* Ctrl-C during the data bank or the simulation: :class:`RunInterrupted` (a
  ``KeyboardInterrupt``) whose ``partial`` is that result with ``status = "interrupted"``.
"""

from __future__ import annotations

import json
import math
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax.numpy as jnp
import numpy as np

from ptirl.basis import (
    Basis,
    ConcatBasis,
    PolynomialBasis,
    PowerBasis,
    RBFBasis,
    check_vanishes_at_origin,
)
from ptirl.design import DesignParameters, DesignResult, design
from ptirl.experiments.protocol import (
    build_stack,
    closed_loop_costs,
    deadline_sample,
    policy_iteration,
    sample_ball,
)
from ptirl.experiments.scenario import Scenario
from ptirl.game import Game
from ptirl.learner import (
    FixedTimeCritic,
    GradientCritic,
    IRLController,
    PredefinedTimeCritic,
    ReplayStack,
    damping_weights,
    informativity,
)
from ptirl.learner.critic import CriticLaw
from ptirl.learner.search import measured_cost_search
from ptirl.plants import (
    LinearPlant,
    TwoLinkManipulator,
    VamvoudakisLewis2010,
    load_plant,
    validate_plant,
)
from ptirl.plants.base import ControlAffinePlant
from ptirl.signals import MultiSineProbe, PaperAttack, PaperDisturbance, ZeroSignal, load_signal
from ptirl.simulate import Trajectory, simulate

_PLANTS: dict[str, Callable[..., ControlAffinePlant]] = {
    "manipulator": TwoLinkManipulator,
    "linear": LinearPlant,
    "vamvoudakis-lewis": VamvoudakisLewis2010,
}


#: Angular frequencies [rad/s] of the probing multi-sine (incommensurate, spanning the
#: manipulator's bandwidth; phases are drawn from the scenario's seed).
PROBE_FREQUENCIES = (7.3, 12.9, 23.1, 31.7)


@dataclass
class PreparedScenario:
    """A scenario with its objects built, gains designed and data protocol done."""

    scenario: Scenario
    plant: ControlAffinePlant
    basis: Basis
    design: DesignResult
    controller: IRLController
    stack: ReplayStack
    weights: np.ndarray  # initial weights of the online run (after warm start / PI)
    attack: Any
    disturbance: Any
    stack_sigma: tuple[float, float]
    data_time: float
    timings: dict[str, float]
    warm_start: dict[str, Any] | None = None  # summary of the Koopman warm start, if any
    policy_search: dict[str, Any] | None = None  # summary of the measured-cost search, if any
    reusable_warm_start: WarmStart | None = None  # the quadratic-pi warm start, for reuse


@dataclass(frozen=True)
class WarmStart:
    """What the data-driven warm start (``learner.warm_start = "quadratic-pi"``) produced,
    so that other preparations with the same inputs can reuse it instead of recomputing it.

    ``key`` is :func:`warm_start_key` of the scenario it came from; ``rng_state`` the state of
    the scenario's generator after it (the later banks draw from there); ``data_time`` the
    plant time it took.
    """

    weights: np.ndarray
    rng_state: dict[str, Any]
    data_time: float
    key: str


#: Scenario fields that the warm start does not read (the later protocol steps, the online
#: run and the labels): preparations that differ only in these can share one warm start.
#: The warm start fits with the predefined-time law (:func:`warm_start_critic`), so the
#: online law and its gain are among them.
WARM_START_INDEPENDENT: dict[str, tuple[str, ...]] = {
    "": ("name", "description", "signals"),
    "game": ("lambda_x",),
    "learner": (
        "law",
        "gain",
        "policy_iterations",
        "bank_radius",
        "sigma_min_source",
        "policy_search_iterations",
        "policy_search_starts",
        "policy_search_horizon",
        "policy_search_dt",
        "policy_search_step",
        "policy_search_deadline_weight",
        "policy_search_until",
    ),
    "simulation": ("x0", "horizon", "r_x", "omega_radius"),
}


def warm_start_key(sc: Scenario) -> str:
    """A fingerprint of everything the warm start of ``sc`` depends on (JSON text): the
    scenario without the fields of :data:`WARM_START_INDEPENDENT`."""
    data = sc.model_dump(mode="json")
    for section, names in WARM_START_INDEPENDENT.items():
        target = data if section == "" else data[section]
        for name in names:
            target.pop(name, None)
    return json.dumps(data, sort_keys=True)


def deadline_term_acts(sc: Scenario) -> bool:
    """True when the policy search of ``sc`` charges the deadline term: a weight ``> 0`` and
    experiments that last until ``design.deadline`` (the term is empty otherwise)."""
    lrn = sc.learner
    return lrn.policy_search_deadline_weight > 0.0 and deadline_sample(
        sc.design.deadline, lrn.policy_search_dt
    ) <= round(lrn.policy_search_horizon / lrn.policy_search_dt)


def run_key(sc: Scenario) -> str:
    """A fingerprint of everything a run of ``sc`` depends on (JSON text): the scenario
    without its name and description, and with a deadline term that cannot act set to 0."""
    data = sc.model_dump(mode="json")
    data.pop("name", None)
    data.pop("description", None)
    if not deadline_term_acts(sc):
        data["learner"]["policy_search_deadline_weight"] = 0.0
    return json.dumps(data, sort_keys=True)


def warm_start_critic(res: DesignResult) -> CriticLaw:
    """The law that fits the warm start's policy-iteration rounds: the predefined-time law of
    the design, whatever the scenario's online law, so that every method of a comparison
    starts from the same weights. The fit runs to convergence. On a first bank recorded
    under W = 0 (the uncontrolled plant, the default before the damping start), the gradient
    law's least-squares fixed point is an indefinite quadratic form (on the paper's
    manipulator its loop leaves Ω at t = 0.26 s), and the two-power law's first round
    depends on the seed; the paper scenarios start from ``initial_weights = "damping"``."""
    return PredefinedTimeCritic.from_design(res)


def warm_start_controller(
    sc: Scenario, plant: ControlAffinePlant, bank_ctrl: IRLController, res: DesignResult
) -> IRLController:
    """The controller of the warm start's policy-iteration rounds (:func:`pi_warm_start`):
    ``bank_ctrl`` on the game with λx = 0, fitted by :func:`warm_start_critic`."""
    # An admissible start from data alone: policy iteration on the game without the
    # predefined-time penalty (λx = 0), whose value a quadratic basis represents well.
    return replace(bank_ctrl, game=build_game(sc, plant, 0.0), critic=warm_start_critic(res))


def pi_warm_start(
    sc: Scenario,
    plant: ControlAffinePlant,
    bank_ctrl: IRLController,
    res: DesignResult,
    w: Any,
    bank: dict[str, Any],
) -> tuple[Any, float]:
    """The warm start's rounds: policy iteration on the game with λx = 0, fitted by
    :func:`warm_start_critic`; returns the weights and the plant time its banks took
    (``bank["rng"]`` advances)."""
    lrn = sc.learner
    warm_ctrl = warm_start_controller(sc, plant, bank_ctrl, res)
    w, _, _ = policy_iteration(
        plant, warm_ctrl, w, rounds=lrn.warm_start_rounds, radius=lrn.warm_start_radius, **bank
    )
    return w, lrn.warm_start_rounds * lrn.bank_windows * sc.design.window


class ScenarioError(ValueError):
    """A scenario that cannot be run as written (bad plant, shapes, infeasible design)."""


@dataclass
class RunResult:
    """Everything one run produced.

    ``status`` is ``"ok"`` (the run reached the horizon), ``"failed"`` (stopped by the plant,
    a non-finite value, an exit from Ω or an uninformative stack; ``reason`` says which) or
    ``"interrupted"`` (Ctrl-C). Only ``"ok"`` results are complete; the others hold what was
    computed until the stop (``trajectory`` is cut there, and empty when the compiled loop
    never returned).
    """

    scenario: Scenario
    design: DesignResult
    basis_labels: tuple[str, ...]
    weights_initial: np.ndarray
    trajectory: Trajectory
    metrics: dict[str, Any]
    status: str = "ok"
    reason: str | None = None
    timings: dict[str, float] = field(default_factory=dict)
    #: Assumption checks of the run (:func:`exogenous_assumptions`).
    assumptions: dict[str, Any] = field(default_factory=dict)
    #: Type, message and traceback of an exception that stopped the run.
    error: dict[str, Any] | None = None

    @property
    def complete(self) -> bool:
        """``True`` when the run reached its horizon (``status == "ok"``)."""
        return self.status == "ok"

    @property
    def violated_assumptions(self) -> list[str]:
        """Keys of the assumptions the run violated (e.g. ``["attack_bound"]``)."""
        return [k for k, v in self.assumptions.items() if v.get("status") == "violated"]

    def summary(self) -> dict[str, Any]:
        """The JSON-ready summary (``summary.json``)."""
        w = self.trajectory.weights
        t = self.trajectory.t
        out: dict[str, Any] = {
            "scenario": self.scenario.name,
            "status": self.status,
            "complete": self.complete,
            "reason": self.reason,
            "design": self.design.to_dict(),
            "metrics": self.metrics,
            "assumptions": self.assumptions,
            "violated_assumptions": self.violated_assumptions,
            "critic": {
                "basis_labels": list(self.basis_labels),
                "weights_initial": [float(v) for v in self.weights_initial],
                "weights_final": [float(v) for v in w[-1]] if len(w) else [],
            },
            "trajectory": {
                "samples": len(t),
                "simulated_until": float(t[-1]) if len(t) else None,
            },
            "timings_s": self.timings,
        }
        if self.error is not None:
            out["error"] = self.error
        return out


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during the data bank or the simulation.

    A ``KeyboardInterrupt``, so that loops over runs still stop; :attr:`partial` is the
    :class:`RunResult` (``status = "interrupted"``) of what was computed until then.
    """

    def __init__(self, partial: RunResult) -> None:
        super().__init__(partial.reason)
        self.partial = partial


def _one_line(text: str, limit: int = 400) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _matrix(name: str, v: Any, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n):
        raise ScenarioError(f"{name} has shape {a.shape}; the plant needs ({n}, {n})")
    return a


def _construct_plant(sc: Scenario) -> ControlAffinePlant:
    """The plant of ``sc.plant``, checked at the origin; ``ScenarioError`` naming the key."""
    spec = sc.plant
    params = dict(spec.params)
    try:
        if spec.model in _PLANTS:
            if spec.model == "linear":
                params = {key: np.asarray(val, dtype=float) for key, val in params.items()}
            plant = _PLANTS[spec.model](**params)
        else:
            plant = load_plant(spec.model, **params)
    except Exception as exc:  # the user's plant (or its parameters) failed: say where
        msg = _one_line(str(exc)) or type(exc).__name__
        raise ScenarioError(f"plant.model = {spec.model!r} with plant.params: {msg}") from None
    return plant


def build_plant(sc: Scenario) -> ControlAffinePlant:
    """The plant, checked at ``simulation.x0`` (shapes, finiteness, traceability)."""
    plant = _construct_plant(sc)
    _check_x0(sc, plant)
    return plant


def _check_x0(sc: Scenario, plant: ControlAffinePlant) -> None:
    x0 = np.asarray(sc.simulation.x0, dtype=float)
    if x0.shape != (plant.n_state,):
        raise ScenarioError(
            f"simulation.x0 has {x0.size} entries; plant {sc.plant.model!r} has "
            f"n_state = {plant.n_state}"
        )
    try:
        validate_plant(plant, x0)
    except ValueError as exc:
        raise ScenarioError(f"simulation.x0 = {sc.simulation.x0}: {exc}") from None


def _signal(kind: str, dim: int, paper: Callable[[], Any], what: str) -> Any:
    if kind == "zero":
        return ZeroSignal(dim)
    try:
        sig = paper() if kind == "paper" else load_signal(kind)
        size = int(np.asarray(sig(jnp.asarray(0.0))).size)
    except Exception as exc:  # a user's signal failed: name the key
        raise ScenarioError(f"signals.{what} = {kind!r}: {_one_line(str(exc))}") from None
    if size != dim:
        raise ScenarioError(
            f"signals.{what} = {kind!r} has dimension {size}; the plant needs {dim}"
        )
    return sig


def _game_shape_problems(sc: Scenario, plant: ControlAffinePlant) -> list[str]:
    g = sc.game
    n, m, s = plant.n_state, plant.n_input, plant.n_disturbance
    problems = []
    for name, vec, dim in (("game.R", g.R, m), ("game.u_bar", g.u_bar, m)):
        if len(vec) != dim:
            problems.append(f"{name} has {len(vec)} entries; the plant has {dim} inputs")
    for name, value, dim, what in (
        ("game.Qx", g.Qx, n, "n_state"),
        ("game.T", g.T, m, "n_input"),
        ("game.S", g.S, s, "n_disturbance"),
    ):
        shape = np.shape(value)
        if shape not in ((dim,), (dim, dim)):
            problems.append(
                f"{name} has shape {shape}; the plant has {what} = {dim}: give {dim} diagonal "
                f"entries or a {dim}×{dim} matrix"
            )
    return problems


def build_game(sc: Scenario, plant: ControlAffinePlant, lambda_x: float) -> Game:
    """The game of ``sc.game`` for the plant's dimensions; ``ScenarioError`` naming the key."""
    problems = _game_shape_problems(sc, plant)
    if problems:
        raise ScenarioError("; ".join(problems))
    g, p = sc.game, sc.design
    n, m, s = plant.n_state, plant.n_input, plant.n_disturbance
    try:
        # Game.create checks again that T, S and Qx are symmetric positive definite.
        return Game.create(
            u_bar=np.asarray(g.u_bar),
            r=np.asarray(g.R),
            T=_matrix("game.T", g.T, m),
            S=_matrix("game.S", g.S, s),
            gamma_a=g.gamma_a,
            gamma_d=g.gamma_d,
            Qx=_matrix("game.Qx", g.Qx, n),
            lambda_x=lambda_x,
            kappa1=p.kappa1,
            kappa2=p.kappa2,
            p_low=p.gamma1,
            p_high=(p.gamma2 + 1.0) / 2.0,
        )
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(f"game.{exc}") from None


#: Largest critic basis a scenario may build (the replay stack is k × N).
MAX_BASIS = 5_000


def build_basis(sc: Scenario, n_state: int) -> Basis:
    """The critic basis of ``sc.basis`` for ``n_state`` states; ``ScenarioError`` if too big."""
    b = sc.basis
    if b.family == "polynomial":
        size = sum(math.comb(n_state + d - 1, d) for d in set(b.degrees))
        if size > MAX_BASIS:
            raise ScenarioError(
                f"basis.degrees = {b.degrees} gives {size} monomials in {n_state} states; "
                f"allowed: at most {MAX_BASIS}"
            )
        try:
            basis: Basis = PolynomialBasis(n_state, degrees=tuple(b.degrees))
        except ValueError as exc:
            raise ScenarioError(f"basis.degrees = {b.degrees}: {exc}") from None
    else:
        if b.n_rbf > MAX_BASIS:
            raise ScenarioError(f"basis.n_rbf = {b.n_rbf}; allowed: at most {MAX_BASIS}")
        try:
            basis = RBFBasis.random_in_ball(n_state, b.n_rbf, b.radius, b.width, b.seed)
        except ValueError as exc:
            raise ScenarioError(f"basis: {exc}") from None
    if b.norm_powers:
        try:
            norms = PowerBasis(
                (np.eye(n_state),), powers=tuple(b.norm_powers), eps=b.norm_eps, prefix="norm"
            )
        except ValueError as exc:
            raise ScenarioError(f"basis.norm_powers = {b.norm_powers}: {exc}") from None
        basis = ConcatBasis(basis, norms)
    check_vanishes_at_origin(basis)
    return basis


@dataclass(frozen=True)
class _Built:
    plant: ControlAffinePlant
    basis: Basis
    design: DesignResult
    game: Game
    attack: Any
    disturbance: Any
    weights: np.ndarray


def initial_weights(sc: Scenario, plant: ControlAffinePlant, basis: Basis) -> np.ndarray:
    """``learner.initial_weights`` of ``sc`` on ``basis``: zeros, the damping start
    (:func:`ptirl.learner.damping_weights` from ``g(0)``, fitted in the warm start's ball) or
    the list given; :class:`ScenarioError` when a list has the wrong length or the damping
    start cannot be formed (``g(0) = 0``)."""
    spec = sc.learner.initial_weights
    if spec == "zero":
        return np.zeros(basis.size)
    if spec == "damping":
        g0 = plant.input_map(jnp.zeros(plant.n_state))
        try:
            return damping_weights(basis, g0, radius=sc.learner.warm_start_radius)
        except ValueError as exc:  # e.g. g(0) = 0: no input direction to damp
            raise ScenarioError(f'learner.initial_weights = "damping": {exc}') from exc
    w0 = np.asarray(spec, dtype=float)
    if w0.shape != (basis.size,):
        raise ScenarioError(
            f"learner.initial_weights has {w0.size} entries; the basis has {basis.size}"
        )
    return w0


def _build(sc: Scenario) -> _Built:
    """Build every object of ``sc`` (no data, no simulation) or raise one
    :class:`ScenarioError` listing every problem found."""
    problems: list[str] = []

    def attempt(fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except ScenarioError as exc:
            problems.append(str(exc))
        except ValueError as exc:  # a check below the runner: keep its message
            problems.append(_one_line(str(exc)))
        return None

    plant = attempt(lambda: _construct_plant(sc))
    if plant is None:
        # Without the plant's dimensions only the plant problem is certain.
        raise ScenarioError("; ".join(problems))
    attempt(lambda: _check_x0(sc, plant))
    basis = attempt(lambda: build_basis(sc, plant.n_state))
    res = attempt(lambda: _design(sc.design, n_basis=basis.size)) if basis is not None else None
    shape_problems = _game_shape_problems(sc, plant)
    problems.extend(shape_problems)
    game = None
    if res is not None and not shape_problems:
        lam = res.lambda_x if sc.game.lambda_x == "design" else sc.game.lambda_x
        game = attempt(lambda: build_game(sc, plant, lam))
    attack = attempt(lambda: _signal(sc.signals.attack, plant.n_input, PaperAttack, "attack"))
    disturbance = attempt(
        lambda: _signal(
            sc.signals.disturbance, plant.n_disturbance, PaperDisturbance, "disturbance"
        )
    )
    w0 = None
    if basis is not None:
        try:
            w0 = initial_weights(sc, plant, basis)
        except ScenarioError as exc:
            problems.append(str(exc))
    if problems or basis is None or res is None or game is None or w0 is None:
        raise ScenarioError("; ".join(problems) or "the scenario could not be built")
    return _Built(plant, basis, res, game, attack, disturbance, w0)


def check_scenario(sc: Scenario) -> None:
    """Check a schema-valid scenario against its plant without collecting data or simulating.

    Builds the plant (checked at ``simulation.x0``), the basis, the design for the basis size,
    the game (shapes against the plant's dimensions; ``R, T, S, Qx`` symmetric positive
    definite) and the signals (dimensions), and checks the initial weights.

    Raises
    ------
    ScenarioError
        Every problem found, each with its key path, in one line.
    """
    _build(sc)


def build_critic(sc: Scenario, res: DesignResult) -> CriticLaw:
    """The scenario's critic law; the predefined-time law takes ``α_c`` from ``res``."""
    lrn, p = sc.learner, sc.design
    if lrn.law == "predefined_time":
        return PredefinedTimeCritic.from_design(res)
    if lrn.gain is None:  # the schema rejects this already; keep the message if built by hand
        raise ScenarioError(f"learner.gain is required for law = {lrn.law!r}")
    if lrn.law == "fixed_time":
        return FixedTimeCritic(gain=lrn.gain, gamma1=p.gamma1, gamma2=p.gamma2)
    return GradientCritic(gain=lrn.gain)


def _design(params: DesignParameters, **update: Any) -> DesignResult:
    """:func:`ptirl.design.design` with ``update``; ``ScenarioError`` for parameters it
    rejects or whose gain formulas overflow (extreme but schema-valid values)."""
    try:
        merged = DesignParameters.model_validate({**params.model_dump(), **update})
        with np.errstate(over="raise", divide="raise", invalid="raise"), warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            return design(merged)
    except ValueError as exc:
        raise ScenarioError(f"design: {exc}") from None
    except (ArithmeticError, RuntimeWarning) as exc:
        raise ScenarioError(
            f"design: the gain formulas are not finite for these parameters "
            f"({type(exc).__name__}: {exc}); move the design parameters towards the paper's"
        ) from None


def entry_time(t: np.ndarray, norm: np.ndarray, r_x: float) -> float | None:
    """First time after which ``‖x‖ ≤ r_x`` for the rest of the run (``None`` if never)."""
    outside = np.nonzero(norm > r_x)[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def _policy_search(
    sc: Scenario,
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    w: Any,
    rng: np.random.Generator,
    say: Callable[[str], None],
) -> tuple[Any, dict[str, Any]]:
    """The measured-cost policy search of ``sc`` from ``w``: ``(weights, summary)``.

    The experiments start uniform in the bank's ball; the learner sees only their costs.
    """
    lrn = sc.learner
    n, H = lrn.policy_search_starts, lrn.policy_search_horizon
    say(
        f"policy search: at most {lrn.policy_search_iterations} iterations on the measured cost "
        f"of {n} experiments of {H:g} s in ‖x‖ <= {lrn.bank_radius:g}"
    )
    beta, T_p, r_x = lrn.policy_search_deadline_weight, sc.design.deadline, sc.simulation.r_x
    deadline_term = deadline_term_acts(sc)
    if beta > 0.0:
        say(
            f"policy search: deadline term {beta:g} ∫ log(1 + ‖x‖²/r_x²) dt over "
            f"[{T_p:g}, {H:g}] s added to each experiment's cost"
            if deadline_term
            else f"policy search: no deadline term: the experiments end at {H:g} s, before "
            f"T_p = {T_p:g} s"
        )
    x0s = sample_ball(n, plant.n_state, lrn.bank_radius, rng)
    measure = closed_loop_costs(
        plant,
        basis,
        game,
        x0s,
        horizon=H,
        dt=lrn.policy_search_dt,
        deadline=T_p,
        r_x=r_x,
        deadline_weight=beta,  # an empty term is dropped there
    )
    found = measured_cost_search(
        measure,
        np.asarray(w),
        step=lrn.policy_search_step,
        maxiter=lrn.policy_search_iterations,
        progress=say,
    )
    info = found.summary()
    info.update(
        experiments=found.evaluations * n,
        plant_time_s=found.evaluations * n * H,
        deadline_weight=beta if deadline_term else 0.0,
        until=lrn.policy_search_until,
    )
    say(
        f"policy search: measured J {found.start_cost:.5g} -> {found.cost:.5g} in "
        f"{found.iterations} iterations ({found.message})"
    )
    return jnp.asarray(found.weights), info


def _controller(sc: Scenario, built: _Built) -> IRLController:
    """The scenario's controller, before its data protocol (off-policy correction off; the
    data banks use ``replace(controller, off_policy=sc.learner.off_policy)``)."""
    lrn, params, plant = sc.learner, sc.design, built.plant
    probe = (
        MultiSineProbe(
            amplitude=lrn.probe_amplitude, freqs=PROBE_FREQUENCIES, dim=plant.n_input, seed=sc.seed
        )
        if lrn.probe_amplitude > 0
        else None
    )
    return IRLController(
        basis=built.basis,
        game=built.game,
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=build_critic(sc, built.design),
        dt=sc.simulation.dt,
        window_steps=round(params.window / sc.simulation.dt),
        recording="none" if lrn.data == "bank" else lrn.recording,
        record_until=params.informativity_time,
        record_every=lrn.record_every,
        learn_from=lrn.learn_from,
        probe=probe,
        probe_until=params.informativity_time,
        off_policy="off",
        online_term=lrn.online_term,
    )


def _warm_start(
    sc: Scenario,
    plant: ControlAffinePlant,
    bank_ctrl: IRLController,
    res: DesignResult,
    w: Any,
    bank: dict[str, Any],
    say: Callable[[str], None],
) -> WarmStart:
    """The ``"quadratic-pi"`` warm start from weights ``w`` (:func:`pi_warm_start`), as a
    reusable :class:`WarmStart` (``bank["rng"]`` advances)."""
    lrn = sc.learner
    say(
        f"warm start: {lrn.warm_start_rounds} policy-iteration rounds with λx = 0 (banks of "
        f"{lrn.bank_windows} windows in ‖x‖ <= {lrn.warm_start_radius:g})"
    )
    w, warm_time = pi_warm_start(sc, plant, bank_ctrl, res, w, bank)
    return WarmStart(
        weights=np.asarray(w),
        rng_state=dict(bank["rng"].bit_generator.state),
        data_time=warm_time,
        key=warm_start_key(sc),
    )


def compute_warm_start(sc: Scenario, *, progress: Callable[[str], None] | None = None) -> WarmStart:
    """The scenario's ``"quadratic-pi"`` warm start alone: what
    ``prepare_scenario(sc).reusable_warm_start`` gives, bit for bit, without the protocol
    steps and the data bank that follow it. Hand it to :func:`prepare_scenario`
    (``warm_start=``) of every scenario with the same :func:`warm_start_key`."""
    lrn = sc.learner
    if lrn.data != "bank" or lrn.warm_start != "quadratic-pi":
        raise ScenarioError(
            "compute_warm_start needs learner.data = 'bank' and learner.warm_start = "
            f"'quadratic-pi'; got {lrn.data!r} and {lrn.warm_start!r}"
        )
    built = _build(sc)
    bank_ctrl = replace(_controller(sc, built), off_policy=lrn.off_policy)
    bank: dict[str, Any] = {
        "k": sc.design.stack_size,
        "n_windows": lrn.bank_windows,
        "rng": np.random.default_rng(sc.seed),
    }
    say = progress or (lambda msg: None)
    w0 = jnp.asarray(built.weights)
    return _warm_start(sc, built.plant, bank_ctrl, built.design, w0, bank, say)


def prepare_scenario(
    sc: Scenario,
    *,
    progress: Callable[[str], None] | None = None,
    warm_start: WarmStart | None = None,
) -> PreparedScenario:
    """Everything before the online run: objects, gains and the data protocol.

    Raises :class:`ScenarioError` for inputs that cannot run. Several runs (initial states,
    critic laws) can share one preparation: see :func:`run_prepared`. ``warm_start``: the
    :attr:`PreparedScenario.reusable_warm_start` of another preparation, used instead of
    computing it again; the result is the same as without it (its key must equal
    :func:`warm_start_key` of ``sc``, else :class:`ScenarioError`).
    """
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    built = _build(sc)
    plant, basis, res, game = built.plant, built.basis, built.design, built.game
    attack, disturbance, w0 = built.attack, built.disturbance, built.weights
    params = sc.design
    lrn = sc.learner
    k = params.stack_size
    rng = np.random.default_rng(sc.seed)
    if warm_start is not None:
        if lrn.warm_start != "quadratic-pi":
            raise ScenarioError(
                f"a warm start to reuse was given, but learner.warm_start = {lrn.warm_start!r}; "
                "only the 'quadratic-pi' warm start is reusable"
            )
        if warm_start.key != warm_start_key(sc):
            raise ScenarioError(
                "the warm start to reuse comes from a scenario whose warm-start inputs differ "
                "from this one's (see ptirl.experiments.runner.WARM_START_INDEPENDENT for the "
                "fields that may differ)"
            )
    reusable: WarmStart | None = None

    controller = _controller(sc, built)
    timings["build"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    data_time = 0.0
    warm_info: dict[str, Any] | None = None
    search_info: dict[str, Any] | None = None
    w = jnp.asarray(w0)
    stack = ReplayStack.empty(k, basis.size)
    smin = cond = float("nan")
    phase = "the data bank"

    def stopped(status: str, reason: str, exc: BaseException | None = None) -> RunResult:
        timings["data"] = time.perf_counter() - t1
        metrics = {"data_collection_time": data_time, "stopped_during": phase}
        return _stopped_result(
            sc, res, plant, basis, np.asarray(w), metrics, timings, status, reason, exc
        )

    if lrn.data == "bank":
        bank_ctrl = replace(controller, off_policy=lrn.off_policy)
        bank: dict[str, Any] = {"k": k, "n_windows": lrn.bank_windows, "rng": rng}
        try:
            if lrn.warm_start == "quadratic-pi":
                phase = "the warm start (policy iteration with λx = 0)"
                if warm_start is not None:
                    say("warm start: reused from a preparation with the same inputs")
                    rng.bit_generator.state = warm_start.rng_state
                    reusable = warm_start
                else:
                    reusable = _warm_start(sc, plant, bank_ctrl, res, w, bank, say)
                w = jnp.asarray(reusable.weights)
                data_time += reusable.data_time
            elif lrn.warm_start == "koopman":
                phase = "the Koopman warm start (App. B)"
                say(
                    f"Koopman warm start: {lrn.koopman_trajectories} excitation trajectories "
                    f"of {lrn.koopman_horizon:g} s in ‖x‖ <= {lrn.warm_start_radius:g}"
                )
                koop = koopman_for_scenario(sc, plant, basis, game)
                w = jnp.asarray(koop.weights)
                warm_info = koop.summary()
                data_time += koop.data_time
                until = lrn.koopman_policy_until
                controller = replace(
                    controller,
                    initial_policy=koop.policy,
                    initial_policy_until=params.informativity_time if until is None else until,
                )
                bank_ctrl = replace(bank_ctrl, initial_policy=koop.policy, initial_policy_until=0.0)
            if lrn.policy_iterations > 0:
                phase = "policy iteration"
                whose = "the design's" if sc.game.lambda_x == "design" else "the scenario's"
                say(
                    f"{lrn.policy_iterations} policy-iteration rounds with {whose} λx = "
                    f"{game.lambda_x:.4g}"
                )
                w, _, _ = policy_iteration(
                    plant,
                    bank_ctrl,
                    w,
                    rounds=lrn.policy_iterations,
                    radius=lrn.bank_radius,
                    **bank,
                )
                data_time += lrn.policy_iterations * lrn.bank_windows * params.window
            if lrn.policy_search_iterations > 0:
                phase = "the policy search"
                w, search_info = _policy_search(sc, plant, basis, game, w, rng, say)
                data_time += search_info["plant_time_s"]
                applied, learned = jnp.asarray(w), controller.policy
                until = lrn.policy_search_until
                controller = replace(
                    controller,
                    initial_policy=lambda x: learned(applied, x)[0],
                    initial_policy_until=math.inf if until is None else until,
                )
            phase = "the data bank"
            say(
                f"collecting a data bank of {lrn.bank_windows} windows in "
                f"‖x‖ <= {lrn.bank_radius:g}"
            )
            stack = build_stack(plant, bank_ctrl, w, radius=lrn.bank_radius, **bank)
            data_time += lrn.bank_windows * params.window
        except KeyboardInterrupt:
            raise RunInterrupted(
                stopped(
                    "interrupted",
                    f"interrupted (Ctrl-C) during {phase}, before the run: no trajectory "
                    "exists (the compiled data loops keep no partial arrays)",
                )
            ) from None
        except ScenarioError:  # an input problem found on the way (e.g. App. B certificate)
            raise
        except Exception as exc:  # the plant (user code) or its numbers failed: keep the rest
            raise RunFailed(stopped("failed", f"{phase} stopped: {_describe(exc)}", exc)) from exc
        w0 = np.asarray(w)
        smin, cond = (float(v) for v in informativity(stack))
        if smin < params.sigma_req:
            raise ScenarioError(
                f"uninformative replay stack: σ_min = {smin:.3g} < σ_req = {params.sigma_req:g} "
                f"after the data bank (cond = {cond:.3g}); use more or wider bank windows or a "
                f"smaller basis"
            )
    timings["data"] = time.perf_counter() - t1

    if lrn.sigma_min_source == "stack" and lrn.data == "bank":
        res = _design(params, n_basis=basis.size, sigma_min=smin)
        controller = replace_critic(controller, build_critic(sc, res))

    return PreparedScenario(
        scenario=sc,
        plant=plant,
        basis=basis,
        design=res,
        controller=controller,
        stack=stack,
        weights=w0,
        attack=attack,
        disturbance=disturbance,
        stack_sigma=(smin, cond),
        data_time=data_time,
        timings=timings,
        warm_start=warm_info,
        policy_search=search_info,
        reusable_warm_start=reusable,
    )


def run_prepared(
    prep: PreparedScenario,
    *,
    x0: Any = None,
    critic: CriticLaw | None = None,
    design_result: DesignResult | None = None,
    progress: Callable[[str], None] | None = None,
) -> RunResult:
    """The online run of a prepared scenario, from ``x0`` (default: the scenario's) with
    ``critic`` (default: the scenario's law). A run that fails part-way returns
    ``status = "failed"`` with the trajectory cut where it failed."""
    say = progress or (lambda msg: None)
    sc, res = prep.scenario, design_result or prep.design
    lrn, sim, params = sc.learner, sc.simulation, sc.design
    dt = sim.dt
    controller = prep.controller if critic is None else replace_critic(prep.controller, critic)
    x_start = np.asarray(sim.x0 if x0 is None else x0, dtype=float)
    if x_start.shape != (prep.plant.n_state,):
        raise ScenarioError(
            f"x0 has shape {x_start.shape}; the plant has n_state = {prep.plant.n_state}"
        )
    smin, cond = prep.stack_sigma
    w0, stack, plant = prep.weights, prep.stack, prep.plant
    attack, disturbance = prep.attack, prep.disturbance
    timings = dict(prep.timings)

    say(f"simulating {sim.horizon:g} s at dt = {dt:g} s (compiling first)")
    t2 = time.perf_counter()

    def stopped(status: str, reason: str, exc: BaseException | None = None) -> RunResult:
        timings["simulate"] = time.perf_counter() - t2
        metrics = {
            "data_collection_time": prep.data_time,
            "sigma_min": smin,
            "cond": cond,
            "stopped_during": "the simulation",
        }
        return _stopped_result(
            sc,
            res,
            plant,
            prep.basis,
            w0,
            metrics,
            timings,
            status,
            reason,
            exc,
            assumptions=exogenous_assumptions(sc, attack, disturbance, None),
        )

    try:
        state0 = controller.init(jnp.asarray(w0), stack)
        _, traj = simulate(
            plant,
            controller,
            x_start,
            state0,
            attack=attack,
            disturbance=disturbance,
            t_final=sim.horizon,
        )
    except KeyboardInterrupt:
        raise RunInterrupted(
            stopped(
                "interrupted",
                "interrupted (Ctrl-C) during the simulation: the compiled loop keeps no partial "
                "arrays, so no trajectory was saved; the scenario, design and data bank were",
            )
        ) from None
    except Exception as exc:  # the plant (user code) raised inside the compiled loop
        return stopped("failed", f"the simulation stopped: {_describe(exc)}", exc)
    timings["simulate"] = time.perf_counter() - t2

    status, reason, traj = _check_trajectory(traj, sim.omega_radius)
    if status == "ok" and lrn.data == "online":
        j = min(round(params.informativity_time / dt), len(traj.t) - 1)
        if traj.sigma_min[j] < params.sigma_req:
            status = "failed"
            reason = (
                f"uninformative replay stack: σ_min = {traj.sigma_min[j]:.3g} < σ_req = "
                f"{params.sigma_req:g} at T_E = {params.informativity_time:g} s"
            )
    metrics = compute_metrics(
        traj,
        res,
        sim.r_x,
        params.sigma_req,
        bank=lrn.data == "bank",
        stack_sigma=(smin, cond),
        u_bar=np.asarray(sc.game.u_bar),
    )
    metrics["data_collection_time"] = prep.data_time
    if prep.warm_start is not None:
        metrics["warm_start"] = prep.warm_start
    if prep.policy_search is not None:
        metrics["policy_search"] = prep.policy_search
    return RunResult(
        sc,
        res,
        prep.basis.labels,
        w0,
        traj,
        metrics,
        status,
        reason,
        timings,
        assumptions=exogenous_assumptions(sc, attack, disturbance, traj),
    )


def run_scenario(sc: Scenario, *, progress: Callable[[str], None] | None = None) -> RunResult:
    """Run one scenario end to end (:func:`prepare_scenario` then :func:`run_prepared`).

    Raises :class:`ScenarioError` before any data collection for inputs that cannot run, and
    :class:`RunInterrupted` on Ctrl-C (its ``partial`` holds what was computed). A run that
    stops part-way (the plant raised or returned non-finite values, the state left Ω, the
    stack stayed uninformative) returns ``status = "failed"`` with the reason.
    """
    try:
        prep = prepare_scenario(sc, progress=progress)
    except RunFailed as exc:
        return exc.partial
    return run_prepared(prep, progress=progress)


class RunFailed(ValueError):
    """The data protocol of :func:`prepare_scenario` stopped (the plant raised or returned
    non-finite values); :attr:`partial` is the ``status = "failed"`` :class:`RunResult`.

    A ``ValueError`` (with the one-line reason) as the data bank's errors were before, so
    callers that only catch input errors still get a message; :func:`run_scenario` turns
    it into its ``partial`` result.
    """

    def __init__(self, partial: RunResult) -> None:
        super().__init__(partial.reason)
        self.partial = partial


def _describe(exc: BaseException) -> str:
    """One line naming an exception. JAX wraps an error raised by host code inside the
    compiled loop (``jax.pure_callback``) in a message that carries its traceback; then the
    last line, the original ``TypeName: message``, is what the user needs."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    if len(lines) > 1 and any(
        line.startswith("Traceback") or "Traceback (" in line for line in lines
    ):
        return _one_line(f"the plant's code raised {lines[-1]} ({type(exc).__name__})", 300)
    return _one_line(f"{type(exc).__name__}: {lines[0] if lines else '(no message)'}", 300)


def _empty_trajectory(plant: ControlAffinePlant, n_basis: int) -> Trajectory:
    n, m, s = plant.n_state, plant.n_input, plant.n_disturbance
    widths = {"x": n, "u": m, "u_learned": m, "a": m, "d": s, "weights": n_basis}
    return Trajectory(
        **{
            f.name: np.empty((0, widths[f.name]) if f.name in widths else (0,))
            for f in fields(Trajectory)
        }
    )


def _stopped_result(
    sc: Scenario,
    res: DesignResult,
    plant: ControlAffinePlant,
    basis: Basis,
    weights: np.ndarray,
    metrics: dict[str, Any],
    timings: dict[str, float],
    status: str,
    reason: str,
    exc: BaseException | None,
    *,
    assumptions: dict[str, Any] | None = None,
) -> RunResult:
    """A run stopped before the compiled loop returned: no trajectory, the rest kept."""
    error = None
    if exc is not None:
        error = {
            "type": type(exc).__name__,
            "message": str(exc),
            "traceback": traceback.format_exception(exc),
        }
    return RunResult(
        sc,
        res,
        basis.labels,
        np.asarray(weights),
        _empty_trajectory(plant, basis.size),
        metrics,
        status,
        reason,
        timings,
        assumptions=assumptions or {},
        error=error,
    )


def _assumption(
    key: str, assumed: float, source: str, signal: Any, observed: np.ndarray | None
) -> dict[str, Any]:
    declared = float(getattr(signal, "bound", math.inf))
    peak = float(np.max(np.linalg.norm(observed, axis=1))) if observed is not None else None
    if observed is not None and not observed.size:
        peak = None
    # A relative slack of 1e-12 so that a signal exactly at its bound counts as within it.
    slack = 1e-12 * max(1.0, assumed)
    if peak is not None and peak > assumed + slack:
        status = "violated"
        message = f"max ‖·‖ over the run = {peak:.4g} > assumed {assumed:.4g} ({key})"
    elif declared > assumed + slack:
        status = "unverified"
        message = (
            f"the signal's declared bound {declared:.4g} exceeds the assumed {assumed:.4g} "
            f"({key}); the run stayed within it"
            if peak is not None
            else f"the signal's declared bound {declared:.4g} exceeds the assumed {assumed:.4g}"
        )
    else:
        status = "holds"
        message = f"declared bound {declared:.4g} <= assumed {assumed:.4g}"
    return {
        "key": key,
        "assumed": assumed,
        "assumed_from": source,
        "declared": declared if math.isfinite(declared) else None,
        "observed_max": peak,
        "status": status,
        "message": message,
    }


def exogenous_assumptions(
    sc: Scenario, attack: Any, disturbance: Any, traj: Trajectory | None
) -> dict[str, Any]:
    """Check Assumption ``ass:bounded_exogenous``: ``‖a(t)‖ <= ā`` and ``‖d(t)‖ <= d̄``.

    The assumed bounds are ``signals.attack_bound`` / ``signals.disturbance_bound``, or the
    paper signals' own bounds when unset. Each entry has ``status``: ``"violated"`` (the run
    exceeded the bound), ``"unverified"`` (the signal's declared ``bound`` exceeds it, or is
    unknown, but the run stayed within it) or ``"holds"``.
    """
    spec = sc.signals
    out = {}
    for key, assumed, paper, signal, values in (
        ("attack_bound", spec.attack_bound, PaperAttack, attack, None if traj is None else traj.a),
        (
            "disturbance_bound",
            spec.disturbance_bound,
            PaperDisturbance,
            disturbance,
            None if traj is None else traj.d,
        ),
    ):
        source = f"signals.{key}"
        if assumed is None:
            assumed, source = paper().bound, "the paper signal's bound"
        out[key] = _assumption(f"signals.{key}", float(assumed), source, signal, values)
    return out


def koopman_for_scenario(
    sc: Scenario,
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    *,
    proceed_hint: str = "set learner.proceed_without_certificate = true to run with it anyway",
) -> Any:
    """App. B's warm start with the scenario's ``learner.koopman_*`` settings.

    Raises ``ScenarioError`` (naming the failed inequality, then ``proceed_hint``) when the
    certificate fails and ``learner.proceed_without_certificate`` is false.
    """
    from ptirl.warmstart import CertificateError, koopman_warm_start

    lrn = sc.learner
    try:
        return koopman_warm_start(
            plant,
            basis,
            game,
            omega_radius=lrn.warm_start_radius,
            n_traj=lrn.koopman_trajectories,
            horizon=lrn.koopman_horizon,
            dt=sc.simulation.dt,
            seed=sc.seed,
            proceed_without_certificate=lrn.proceed_without_certificate,
        )
    except CertificateError as exc:
        failed = "; ".join(exc.certificate.failures)
        raise ScenarioError(
            f"App. B certificate does not hold on ‖x‖ <= {lrn.warm_start_radius:g}: "
            f"{failed}; {proceed_hint}"
        ) from None


def at_deadline(result: RunResult, res: DesignResult) -> RunResult:
    """The same run with its metrics measured against the deadline of ``res`` (for a run
    that nothing in depends on the deadline, e.g. a baseline with a fixed gain and cost)."""
    sc, m = result.scenario, result.metrics
    metrics = dict(m)
    if len(result.trajectory.t):
        metrics.update(
            compute_metrics(
                result.trajectory,
                res,
                sc.simulation.r_x,
                sc.design.sigma_req,
                bank=sc.learner.data == "bank",
                stack_sigma=(m.get("sigma_min", math.nan), m.get("cond", math.nan)),
                u_bar=np.asarray(sc.game.u_bar),
            )
        )
    return replace(result, design=res, metrics=metrics)


def replace_critic(controller: IRLController, critic: CriticLaw) -> IRLController:
    """A copy of ``controller`` with another critic law (same basis, game, data and clock)."""
    return replace(controller, critic=critic)


def _check_trajectory(traj: Trajectory, radius: float) -> tuple[str, str | None, Trajectory]:
    """Cut the trajectory at the first non-finite sample or exit from Ω."""
    norm = np.linalg.norm(traj.x, axis=1)
    finite = np.all(np.isfinite(traj.x), axis=1) & np.all(np.isfinite(traj.weights), axis=1)
    bad_nan = np.nonzero(~finite)[0]
    bad_out = np.nonzero(finite & (norm > radius))[0]
    first = min([int(b[0]) for b in (bad_nan, bad_out) if b.size] or [len(norm)])
    if first == len(norm):
        return "ok", None, traj
    if bad_nan.size and bad_nan[0] == first:
        reason = f"non-finite state or weights at t = {traj.t[first]:.4g} s"
    else:
        reason = f"state left Ω (‖x‖ = {norm[first]:.3g} > {radius:g}) at t = {traj.t[first]:.4g} s"
    keep = max(first, 1)
    cut = Trajectory(**{k: v[:keep] for k, v in traj.arrays().items()})
    return "failed", reason, cut


def compute_metrics(
    traj: Trajectory,
    res: DesignResult,
    r_x: float,
    sigma_req: float,
    *,
    bank: bool,
    stack_sigma: tuple[float, float],
    u_bar: np.ndarray,
) -> dict[str, Any]:
    """The ``metrics`` block of ``summary.json``."""
    norm = np.linalg.norm(traj.x, axis=1)
    t = traj.t
    j_dead = round(res.T_p / (t[1] - t[0])) if len(t) > 1 else 0
    reached = np.nonzero(traj.sigma_min >= sigma_req)[0]
    informativity_time: float | None
    if bank:
        informativity_time = 0.0  # the bank is complete before online learning starts
        smin, cond = stack_sigma
    else:
        informativity_time = float(t[reached[0]]) if reached.size else None
        smin, cond = float(traj.sigma_min[-1]), float(traj.cond[-1])
    return {
        "state_norm_at_deadline": float(norm[j_dead]) if j_dead < len(norm) else None,
        "max_abs_u": float(np.max(np.abs(traj.u))),
        "u_bound_respected": bool(np.all(np.abs(traj.u) < u_bar[None, :])),
        "entry_time": entry_time(t, norm, r_x),
        "final_state_norm": float(norm[-1]),
        "sigma_min": smin,
        "cond": cond,
        "informativity_time": informativity_time,
        "r_x": r_x,
        "deadline": res.T_p,
        "simulated_until": float(t[-1]),
    }
