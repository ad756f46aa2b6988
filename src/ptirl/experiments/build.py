"""The one factory: a scenario -> plant, signals, game, basis, design, critic law, controller.

Every module that needs an object of a scenario builds it here (``ptirl run``, the sweep,
the batched simulator, the data-protocol stages), so a new plant, basis or critic law is one
edit. Each builder raises :class:`ScenarioError` naming the scenario key at fault;
:func:`build_scenario` collects every problem of a scenario into one message.

The controller is built from what a real controller has: ``g``, ``k``, the cost and the
basis; the plant's drift stays with the simulator.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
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
from ptirl.experiments.scenario import Scenario
from ptirl.game import Game
from ptirl.learner import (
    FixedTimeCritic,
    GradientCritic,
    IRLController,
    PredefinedTimeCritic,
    damping_weights,
)
from ptirl.learner.critic import CriticLaw
from ptirl.plants import (
    LinearPlant,
    TwoLinkManipulator,
    VamvoudakisLewis2010,
    load_plant,
    validate_plant,
)
from ptirl.plants.base import ControlAffinePlant
from ptirl.plants.mjcf import MujocoPlant
from ptirl.signals import (
    MultiSineProbe,
    PaperAttack,
    PaperDisturbance,
    ZeroSignal,
    load_signal,
)

__all__ = [
    "MAX_BASIS",
    "PROBE_FREQUENCIES",
    "Built",
    "ScenarioError",
    "build_basis",
    "build_controller",
    "build_critic",
    "build_game",
    "build_plant",
    "build_scenario",
    "build_signal",
    "check_scenario",
    "critic_gain",
    "critic_law",
    "design_for",
    "game_lambda_x",
    "initial_weights",
    "probe_pre_activation",
    "scenario_controller",
    "sliding_cones",
    "sliding_slope",
]

_PLANTS: dict[str, Callable[..., ControlAffinePlant]] = {
    "manipulator": TwoLinkManipulator,
    "linear": LinearPlant,
    "vamvoudakis-lewis": VamvoudakisLewis2010,
    "mujoco": MujocoPlant,
}


#: Angular frequencies [rad/s] of the probing multi-sine (incommensurate, spanning the
#: manipulator's bandwidth; phases are drawn from the scenario's seed).
PROBE_FREQUENCIES = (7.3, 12.9, 23.1, 31.7)


class ScenarioError(ValueError):
    """A scenario that cannot be run as written (bad plant, shapes, infeasible design)."""


def one_line(text: str, limit: int = 400) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _matrix(name: str, v: Any, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n):
        raise ScenarioError(f"{name} has shape {a.shape}; the plant needs ({n}, {n})")
    return a


def construct_plant(sc: Scenario) -> ControlAffinePlant:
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
        msg = one_line(str(exc)) or type(exc).__name__
        raise ScenarioError(f"plant.model = {spec.model!r} with plant.params: {msg}") from None
    return plant


def build_plant(sc: Scenario) -> ControlAffinePlant:
    """The plant, checked at ``simulation.x0`` (shapes, finiteness, traceability)."""
    plant = construct_plant(sc)
    check_x0(sc, plant)
    return plant


def check_x0(sc: Scenario, plant: ControlAffinePlant) -> None:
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


def build_signal(kind: str, dim: int, paper: Callable[[], Any], what: str) -> Any:
    """The signal ``signals.<what> = kind`` (``"zero"``, ``"paper"`` via ``paper()``, or a
    user function), checked to have ``dim`` channels; ``ScenarioError`` naming the key."""
    if kind == "zero":
        return ZeroSignal(dim)
    try:
        sig = paper() if kind == "paper" else load_signal(kind)
        size = int(np.asarray(sig(jnp.asarray(0.0))).size)
    except Exception as exc:  # a user's signal failed: name the key
        raise ScenarioError(f"signals.{what} = {kind!r}: {one_line(str(exc))}") from None
    if size != dim:
        raise ScenarioError(
            f"signals.{what} = {kind!r} has dimension {size}; the plant needs {dim}"
        )
    return sig


def game_shape_problems(sc: Scenario, plant: ControlAffinePlant) -> list[str]:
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


def game_lambda_x(sc: Scenario, res: DesignResult) -> float:
    """``λx`` of the scenario's game: the design's (``eq:lambda_x``) or ``game.lambda_x``."""
    return float(res.lambda_x if sc.game.lambda_x == "design" else sc.game.lambda_x)


def build_game(sc: Scenario, plant: ControlAffinePlant, lambda_x: float) -> Game:
    """The game of ``sc.game`` for the plant's dimensions; ``ScenarioError`` naming the key."""
    problems = game_shape_problems(sc, plant)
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
    if b.sliding_factors:
        basis = ConcatBasis(basis, sliding_cones(sc, n_state))
    check_vanishes_at_origin(basis)
    return basis


def sliding_slope(sc: Scenario) -> float:
    """``c = ln(R/r_x)/T_X`` (``R = learner.bank.radius``): the rate at which a state on the
    surface ``v + c q = 0`` shrinks from ``R`` to ``r_x`` within the deadline's state phase."""
    R, r_x = sc.learner.bank.radius, sc.simulation.r_x
    if r_x >= R:
        raise ScenarioError(
            f"basis.sliding_factors needs learner.bank.radius = {R:g} > simulation.r_x = {r_x:g}"
        )
    return math.log(R / r_x) / design_for(sc.design).T_X


def sliding_cones(sc: Scenario, n_state: int) -> Basis:
    """The cones ``√(s_i² + ε²) − ε`` of ``s_i = v_i + factor·c·q_i`` for each factor of
    ``basis.sliding_factors`` (``x = (q, v)``), as a :class:`PowerBasis` with ``D = c_i c_iᵀ``."""
    b = sc.basis
    if n_state % 2:
        raise ScenarioError(
            f"basis.sliding_factors needs a state (q, v) of even size; the plant has {n_state}"
        )
    half, slope = n_state // 2, sliding_slope(sc)
    mats = []
    for factor in b.sliding_factors:
        for i in range(half):
            c = np.zeros(n_state)
            c[i], c[half + i] = factor * slope, 1.0
            mats.append(np.outer(c, c))
    return PowerBasis(tuple(mats), powers=(1.0,), eps=b.norm_eps, prefix="s")


@dataclass(frozen=True)
class Built:
    """Every object of a scenario before any data: plant, critic basis, design (for the
    basis size), game (with the design's or the scenario's λx), signals, initial weights."""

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
            return damping_weights(basis, g0, radius=sc.learner.warm_start.radius)
        except ValueError as exc:  # e.g. g(0) = 0: no input direction to damp
            raise ScenarioError(f'learner.initial_weights = "damping": {exc}') from exc
    w0 = np.asarray(spec, dtype=float)
    if w0.shape != (basis.size,):
        raise ScenarioError(
            f"learner.initial_weights has {w0.size} entries; the basis has {basis.size}"
        )
    return w0


def build_scenario(sc: Scenario, *, plant: ControlAffinePlant | None = None) -> Built:
    """Build every object of ``sc`` (no data, no simulation) or raise one
    :class:`ScenarioError` listing every problem found. ``plant``: a plant object to use
    instead of ``sc.plant`` (e.g. a :class:`ptirl.plants.host.MeasuredPlant` wrapping an
    outside simulator), checked like a built one."""
    problems: list[str] = []

    def attempt(fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except ScenarioError as exc:
            problems.append(str(exc))
        except ValueError as exc:  # a check below the runner: keep its message
            problems.append(one_line(str(exc)))
        return None

    if plant is None:
        plant = attempt(lambda: construct_plant(sc))
    else:  # a plant object: checked at the origin, like a user's class
        given = plant
        attempt(lambda: validate_plant(given))
    if plant is None:
        # Without the plant's dimensions only the plant problem is certain.
        raise ScenarioError("; ".join(problems))
    attempt(lambda: check_x0(sc, plant))
    if sc.learner.search.kind == "model-based" and not getattr(plant, "differentiable", True):
        problems.append(
            f'learner.search.kind = "model-based" differentiates through g and k, which '
            f"{type(plant).__name__} evaluates on the host (not differentiable by JAX); "
            'allowed on it: kind = "finite-difference" or "none"'
        )
    basis = attempt(lambda: build_basis(sc, plant.n_state))
    res = attempt(lambda: design_for(sc.design, n_basis=basis.size)) if basis is not None else None
    shape_problems = game_shape_problems(sc, plant)
    problems.extend(shape_problems)
    game = None
    if res is not None and not shape_problems:
        game = attempt(lambda: build_game(sc, plant, game_lambda_x(sc, res)))
    attack = attempt(lambda: build_signal(sc.signals.attack, plant.n_input, PaperAttack, "attack"))
    disturbance = attempt(
        lambda: build_signal(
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
    return Built(plant, basis, res, game, attack, disturbance, w0)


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
    build_scenario(sc)


def critic_gain(sc: Scenario, res: DesignResult) -> float:
    """The gain of the scenario's critic law: ``α_c`` of ``res`` for the predefined-time law
    (``eq:alpha_practical``), ``learner.gain`` for the others."""
    lrn = sc.learner
    if lrn.law == "predefined_time":
        return float(res.alpha_c)
    if lrn.gain is None:  # the schema rejects this already; keep the message if built by hand
        raise ScenarioError(f"learner.gain is required for law = {lrn.law!r}")
    return float(lrn.gain)


def critic_law(sc: Scenario, gain: float) -> CriticLaw:
    """The scenario's critic law (``learner.law``, exponents from ``design``) with ``gain``."""
    law, p = sc.learner.law, sc.design
    if law == "predefined_time":
        return PredefinedTimeCritic(gain=gain, gamma1=p.gamma1, gamma2=p.gamma2)
    if law == "fixed_time":
        return FixedTimeCritic(gain=gain, gamma1=p.gamma1, gamma2=p.gamma2)
    return GradientCritic(gain=gain)


def build_critic(sc: Scenario, res: DesignResult) -> CriticLaw:
    """The scenario's critic law; the predefined-time law takes ``α_c`` from ``res``."""
    if sc.learner.law == "predefined_time":
        return PredefinedTimeCritic.from_design(res)
    return critic_law(sc, critic_gain(sc, res))


def probe_pre_activation(sc: Scenario) -> float:
    """The probe's amplitude on the policy pre-activation: ``learner.probe_amplitude`` (in
    input units) over ``max_j ū_j``, so that no input channel is probed by more than
    ``probe_amplitude`` (the paper's 4 N·m at ū = 8 N·m gives 0.5 exactly)."""
    return float(sc.learner.probe_amplitude) / max(float(u) for u in sc.game.u_bar)


def probe(sc: Scenario, n_input: int) -> MultiSineProbe | None:
    """The probing multi-sine of ``learner.probe_amplitude`` (``None`` at 0) on the policy
    pre-activation (:func:`probe_pre_activation`), phases from the scenario's seed."""
    if sc.learner.probe_amplitude <= 0:
        return None
    return MultiSineProbe(
        amplitude=probe_pre_activation(sc), freqs=PROBE_FREQUENCIES, dim=n_input, seed=sc.seed
    )


def build_controller(
    sc: Scenario,
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    critic: CriticLaw | None,
) -> IRLController:
    """The controller ``ptirl run`` simulates, before its data protocol (off-policy
    correction off; the data banks use ``replace(controller, off_policy=learner.off_policy)``)."""
    lrn, params, dt = sc.learner, sc.design, sc.simulation.dt
    return IRLController(
        basis=basis,
        game=game,
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=critic,
        dt=dt,
        window_steps=round(params.window / dt),
        recording="none" if lrn.data == "bank" else lrn.recording,
        record_until=params.informativity_time,
        record_every=lrn.record_every,
        learn_from=lrn.learn_from,
        probe=probe(sc, plant.n_input),
        probe_until=params.informativity_time,
        off_policy="off",
        online_term=lrn.online_term,
    )


def scenario_controller(sc: Scenario, built: Built) -> IRLController:
    """:func:`build_controller` of the built objects with the scenario's critic law."""
    return build_controller(
        sc, built.plant, built.basis, built.game, build_critic(sc, built.design)
    )


def design_for(params: DesignParameters, **update: Any) -> DesignResult:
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
