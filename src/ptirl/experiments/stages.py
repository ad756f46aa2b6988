"""The data protocol as a sequence of small frozen stages, each ``run(context) -> context``.

:func:`stages_for` turns a scenario's ``[learner]`` table into its stages, in the order of
work: the initial weights, the warm start (``[learner.warm_start] kind``), the offline
policy-iteration rounds, the measured-cost policy search (``[learner.search] kind``), the
data bank and its stack selection (``[learner.bank]``), and the gains from the stack's
``σ_min`` (``learner.sigma_min_source = "stack"``). :func:`fold` runs them on a
:class:`Context`; ``ptirl run`` (:func:`ptirl.experiments.run.prepare_scenario`) and the
sweep (:mod:`ptirl.experiments.sweep`) fold the same stages, so they draw the same numbers
in the same order from the scenario's generator.

A new data protocol is one new stage (a frozen dataclass with a ``phase`` and ``run``) and
one line in :func:`stages_for`. A stage names its ``phase`` so that a failure or Ctrl-C
says during what it happened; a stage that leaves a policy acting in the online run says so
in :meth:`Stage.online_policy` (the batched sweep cannot carry one).
"""

from __future__ import annotations

import abc
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax.numpy as jnp
import numpy as np

from ptirl.basis import Basis
from ptirl.design import DesignResult
from ptirl.experiments.build import (
    Built,
    ScenarioError,
    build_critic,
    build_game,
    design_for,
    scenario_controller,
    sliding_slope,
)
from ptirl.experiments.protocol import (
    admissibility,
    build_stack,
    closed_loop_costs,
    collect_bank,
    deadline_sample,
    policy_iteration,
    sample_ball,
)
from ptirl.experiments.scenario import (
    BankSpec,
    FiniteDifferenceSpec,
    KoopmanSpec,
    ModelBasedSpec,
    QuadraticPISpec,
    Scenario,
)
from ptirl.game import Game
from ptirl.learner import (
    IRLController,
    PredefinedTimeCritic,
    ReplayStack,
    informativity,
    select_informative,
)
from ptirl.learner.critic import CriticLaw
from ptirl.learner.search import measured_cost_search
from ptirl.plants.base import ControlAffinePlant
from ptirl.plants.mjcf import mjcf_digest

__all__ = [
    "WARM_START_INDEPENDENT",
    "AdmissibleStart",
    "Bank",
    "Context",
    "InitialWeights",
    "KoopmanWarmStart",
    "ModelBasedSearch",
    "PipelineInterrupted",
    "PipelineStopped",
    "PolicyIteration",
    "PolicySearch",
    "QuadraticPIWarmStart",
    "SharedBank",
    "SigmaFromStack",
    "Stage",
    "WarmStart",
    "deadline_term_acts",
    "fold",
    "koopman_for_scenario",
    "pi_warm_start",
    "stages_for",
    "start",
    "warm_start_controller",
    "warm_start_critic",
    "warm_start_key",
]


# --------------------------------------------------------------------------- the context


@dataclass(frozen=True)
class WarmStart:
    """What the data-driven warm start (``[learner.warm_start] kind = "quadratic-pi"``)
    produced, so that other preparations with the same inputs can reuse it instead of
    recomputing it.

    ``key`` is :func:`warm_start_key` of the scenario it came from; ``rng_state`` the state of
    the scenario's generator after it (the later banks draw from there); ``data_time`` the
    plant time it took.
    """

    weights: np.ndarray
    rng_state: dict[str, Any]
    data_time: float
    key: str


@dataclass(frozen=True)
class Context:
    """What the stages hand on: the built objects, the online and bank controllers, the
    weights, the stack, the design the gains come from, the plant time used and the
    summaries of the steps (``info``: ``"warm_start"``, ``"policy_search"``).

    ``rng`` is the scenario's generator: the banks advance it in place, so the stages draw
    in their order. ``target1`` is set by :class:`SharedBank` only.
    """

    scenario: Scenario
    built: Built
    controller: IRLController
    bank_controller: IRLController
    rng: np.random.Generator
    weights: Any
    stack: ReplayStack
    design: DesignResult
    stack_sigma: tuple[float, float] = (math.nan, math.nan)
    data_time: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)
    reusable_warm_start: WarmStart | None = None
    target1: np.ndarray | None = None
    progress: Callable[[str], None] | None = None

    def say(self, msg: str) -> None:
        """Report ``msg`` to ``progress`` (nothing when it is ``None``)."""
        if self.progress is not None:
            self.progress(msg)

    def bank_arguments(self) -> dict[str, Any]:
        """``k``, ``n_windows`` and ``rng`` of every bank (:func:`build_stack`)."""
        sc = self.scenario
        return {"k": sc.design.stack_size, "n_windows": sc.learner.bank.windows, "rng": self.rng}

    def noted(self, key: str, value: Any) -> dict[str, Any]:
        """``info`` with ``key`` set to ``value``."""
        return {**self.info, key: value}


def start(sc: Scenario, built: Built, *, progress: Callable[[str], None] | None = None) -> Context:
    """The context before the first stage: the initial weights, an empty stack, a fresh
    generator seeded by ``sc.seed``, the scenario's controller (its bank form with the
    off-policy correction of ``learner.off_policy``)."""
    controller = scenario_controller(sc, built)
    return Context(
        scenario=sc,
        built=built,
        controller=controller,
        bank_controller=replace(controller, off_policy=sc.learner.off_policy),
        rng=np.random.default_rng(sc.seed),
        weights=jnp.asarray(built.weights),
        stack=ReplayStack.empty(sc.design.stack_size, built.basis.size),
        design=built.design,
        progress=progress,
    )


class Stage(abc.ABC):
    """One step of the data protocol."""

    #: What the step is, for "interrupted during ..." and "... stopped".
    phase: ClassVar[str]

    @abc.abstractmethod
    def run(self, ctx: Context) -> Context:
        """The context after this step."""

    def online_policy(self) -> str | None:
        """The scenario key of a policy this step leaves acting in the online run (then the
        batched sweep cannot run it), else ``None``."""
        return None


class PipelineStopped(Exception):
    """A stage raised (the plant or its numbers failed): ``phase``, the ``context`` before
    the stage and the ``cause``."""

    def __init__(self, phase: str, context: Context, cause: BaseException) -> None:
        super().__init__(f"{phase} stopped: {cause}")
        self.phase, self.context, self.cause = phase, context, cause


class PipelineInterrupted(KeyboardInterrupt):
    """Ctrl-C during a stage: ``phase`` and the ``context`` before it."""

    def __init__(self, phase: str, context: Context) -> None:
        super().__init__(f"interrupted during {phase}")
        self.phase, self.context = phase, context


def fold(stages: Sequence[Stage], ctx: Context) -> Context:
    """Run ``stages`` in order. :class:`ScenarioError` (an input problem found on the way)
    passes through; any other exception becomes :class:`PipelineStopped`, Ctrl-C
    :class:`PipelineInterrupted`, both with the phase and the context before the stage."""
    for stage in stages:
        try:
            ctx = stage.run(ctx)
        except ScenarioError:
            raise
        except KeyboardInterrupt:
            raise PipelineInterrupted(stage.phase, ctx) from None
        except Exception as exc:
            raise PipelineStopped(stage.phase, ctx, exc) from exc
    return ctx


# --------------------------------------------------------------------------- warm starts


#: Scenario fields that the warm start does not read (the later protocol steps, the online
#: run and the labels), by table (``"learner.bank"`` is ``[learner.bank]``): preparations
#: that differ only in these can share one warm start. The warm start fits with the
#: predefined-time law (:func:`warm_start_critic`), so the online law and its gain are
#: among them.
WARM_START_INDEPENDENT: dict[str, tuple[str, ...]] = {
    "": ("name", "description", "signals"),
    "game": ("lambda_x",),
    "learner": ("law", "gain", "policy_iterations", "sigma_min_source", "search"),
    "learner.bank": ("radius",),
    "simulation": ("x0", "horizon", "r_x", "omega_radius"),
}


def warm_start_key(sc: Scenario) -> str:
    """A fingerprint of everything the warm start of ``sc`` depends on (JSON text): the
    scenario without the fields of :data:`WARM_START_INDEPENDENT`, with the slope of the
    sliding cones (``basis.sliding_factors``) in it, which reads the bank radius, ``r_x`` and
    the deadline, and a MuJoCo plant's MJCF file's SHA-256 instead of its path (an edited
    model is a new plant, a moved one is not)."""
    data = sc.model_dump(mode="json")
    if sc.basis.sliding_factors:
        data["basis"]["sliding_slope"] = sliding_slope(sc)
    if sc.plant.model == "mujoco":  # the model's content, not where the file lies
        data["plant"]["mjcf_sha256"] = mjcf_digest(data["plant"]["params"].pop("file", None))
    for section, names in WARM_START_INDEPENDENT.items():
        target = data
        for part in section.split(".") if section else ():
            target = target[part]
        for name in names:
            target.pop(name, None)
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
    *,
    spec: QuadraticPISpec | None = None,
) -> tuple[Any, float]:
    """The warm start's rounds: policy iteration on the game with λx = 0, fitted by
    :func:`warm_start_critic`; returns the weights and the plant time its banks took
    (``bank["rng"]`` advances). ``spec``: the rounds and ball (default: the scenario's
    ``[learner.warm_start]``, which must then be ``"quadratic-pi"``)."""
    lrn = sc.learner
    ws = lrn.warm_start if spec is None else spec
    if not isinstance(ws, QuadraticPISpec):
        raise ScenarioError(f"learner.warm_start.kind = {ws.kind!r}; this is 'quadratic-pi'")
    warm_ctrl = warm_start_controller(sc, plant, bank_ctrl, res)
    w, _, _ = policy_iteration(plant, warm_ctrl, w, rounds=ws.rounds, radius=ws.radius, **bank)
    return w, ws.rounds * lrn.bank.windows * sc.design.window


@dataclass(frozen=True)
class InitialWeights(Stage):
    """The weights ``learner.initial_weights`` (built and checked with the scenario)."""

    phase: ClassVar[str] = "the data bank"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        return replace(ctx, weights=jnp.asarray(ctx.built.weights))


#: Seed of the initial states of :class:`AdmissibleStart`'s windows: a generator of its own,
#: so that the scenario's generator (and every bank after) is as without the check.
ADMISSIBILITY_SEED = 0


@dataclass(frozen=True)
class AdmissibleStart(Stage):
    """Policy iteration needs a stabilising start: one bank's worth of windows under the
    initial weights (states drawn by a generator of their own, in the first bank's ball);
    :class:`ScenarioError` naming ``learner.initial_weights`` when a window leaves Ω or
    most windows grow (:func:`ptirl.experiments.protocol.admissibility`)."""

    radius: float
    phase: ClassVar[str] = "the data bank"  # its windows are the first bank's kind

    def run(self, ctx: Context) -> Context:
        """The context with the check's plant time charged (its windows are experiments
        like a bank's); weights, stack and generator unchanged."""
        sc, plant = ctx.scenario, ctx.built.plant
        x0s = sample_ball(
            sc.learner.bank.windows,
            plant.n_state,
            self.radius,
            np.random.default_rng(ADMISSIBILITY_SEED),
        )
        failed = admissibility(
            plant, ctx.bank_controller, ctx.weights, x0s, sc.simulation.omega_radius
        )
        if failed is not None:
            iw = sc.learner.initial_weights
            raise ScenarioError(
                f"learner.initial_weights = {iw!r} is not a stabilising start: {failed}; "
                'use initial_weights = "damping", a list of stabilising weights, or a warm '
                'start (learner.warm_start.kind = "koopman")'
            )
        return replace(ctx, data_time=ctx.data_time + len(x0s) * sc.design.window)


@dataclass(frozen=True)
class QuadraticPIWarmStart(Stage):
    """``kind = "quadratic-pi"``: :func:`pi_warm_start` from the current weights, or the
    ``reuse`` of another preparation with the same :func:`warm_start_key` (the generator
    then continues from the state it left)."""

    spec: QuadraticPISpec
    reuse: WarmStart | None = None
    phase: ClassVar[str] = "the warm start (policy iteration with λx = 0)"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        if self.reuse is not None:
            ctx.say("warm start: reused from a preparation with the same inputs")
            ctx.rng.bit_generator.state = self.reuse.rng_state
            found = self.reuse
        else:
            found = self.compute(ctx)
        return replace(
            ctx,
            weights=jnp.asarray(found.weights),
            data_time=ctx.data_time + found.data_time,
            reusable_warm_start=found,
        )

    def compute(self, ctx: Context) -> WarmStart:
        """The warm start from ``ctx`` (its generator advances), as a reusable
        :class:`WarmStart`."""
        sc = ctx.scenario
        ctx.say(
            f"warm start: {self.spec.rounds} policy-iteration rounds with λx = 0 (banks of "
            f"{sc.learner.bank.windows} windows in ‖x‖ <= {self.spec.radius:g})"
        )
        w, warm_time = pi_warm_start(
            sc,
            ctx.built.plant,
            ctx.bank_controller,
            ctx.built.design,
            ctx.weights,
            ctx.bank_arguments(),
            spec=self.spec,
        )
        return WarmStart(
            weights=np.asarray(w),
            rng_state=dict(ctx.rng.bit_generator.state),
            data_time=warm_time,
            key=warm_start_key(sc),
        )


def koopman_for_scenario(
    sc: Scenario,
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    *,
    proceed_hint: str = (
        "set learner.warm_start.proceed_without_certificate = true to run with it anyway"
    ),
) -> Any:
    """App. B's warm start with the scenario's ``[learner.warm_start]`` settings (its
    ``kind`` must be ``"koopman"``).

    Raises ``ScenarioError`` (naming the failed inequality, then ``proceed_hint``) when the
    certificate fails and ``proceed_without_certificate`` is false.
    """
    from ptirl.warmstart import CertificateError, koopman_warm_start

    spec = sc.learner.warm_start
    if not isinstance(spec, KoopmanSpec):
        raise ScenarioError(f"learner.warm_start.kind = {spec.kind!r}; this is 'koopman'")
    try:
        return koopman_warm_start(
            plant,
            basis,
            game,
            omega_radius=spec.radius,
            n_traj=spec.trajectories,
            horizon=spec.horizon,
            dt=sc.simulation.dt,
            seed=sc.seed,
            proceed_without_certificate=spec.proceed_without_certificate,
        )
    except CertificateError as exc:
        failed = "; ".join(exc.certificate.failures)
        raise ScenarioError(
            f"App. B certificate does not hold on ‖x‖ <= {spec.radius:g}: {failed}; {proceed_hint}"
        ) from None


@dataclass(frozen=True)
class KoopmanWarmStart(Stage):
    """``kind = "koopman"`` (App. B): the weights fit ψᵀPψ, and the Koopman feedback acts
    in the online run until ``policy_until`` (default ``T_E``)."""

    spec: KoopmanSpec
    phase: ClassVar[str] = "the Koopman warm start (App. B)"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        sc, spec, built = ctx.scenario, self.spec, ctx.built
        ctx.say(
            f"Koopman warm start: {spec.trajectories} excitation trajectories "
            f"of {spec.horizon:g} s in ‖x‖ <= {spec.radius:g}"
        )
        koop = koopman_for_scenario(sc, built.plant, built.basis, built.game)
        until = sc.design.informativity_time if spec.policy_until is None else spec.policy_until
        return replace(
            ctx,
            weights=jnp.asarray(koop.weights),
            info=ctx.noted("warm_start", koop.summary()),
            data_time=ctx.data_time + koop.data_time,
            controller=replace(
                ctx.controller, initial_policy=koop.policy, initial_policy_until=until
            ),
            bank_controller=replace(
                ctx.bank_controller, initial_policy=koop.policy, initial_policy_until=0.0
            ),
        )

    def online_policy(self) -> str | None:
        """The key of the policy acting online, unless it is set to 0."""
        if self.spec.policy_until == 0.0:
            return None
        return "learner.warm_start.policy_until (the Koopman feedback acts online until then)"


# --------------------------------------------------------------------------- offline rounds


@dataclass(frozen=True)
class PolicyIteration(Stage):
    """``learner.policy_iterations`` rounds {bank under the current policy -> critic} with
    the game's λx, in the ball of ``learner.bank.radius``."""

    rounds: int
    phase: ClassVar[str] = "policy iteration"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        sc, built = ctx.scenario, ctx.built
        whose = "the design's" if sc.game.lambda_x == "design" else "the scenario's"
        ctx.say(
            f"{self.rounds} policy-iteration rounds with {whose} λx = {built.game.lambda_x:.4g}"
        )
        w, _, _ = policy_iteration(
            built.plant,
            ctx.bank_controller,
            ctx.weights,
            rounds=self.rounds,
            radius=sc.learner.bank.radius,
            **ctx.bank_arguments(),
        )
        spent = self.rounds * sc.learner.bank.windows * sc.design.window
        return replace(ctx, weights=w, data_time=ctx.data_time + spent)


def deadline_term_acts(sc: Scenario) -> bool:
    """True when the policy search of ``sc`` charges the deadline term: a weight ``> 0`` and
    experiments that last until ``design.deadline`` (the term is empty otherwise)."""
    spec = sc.learner.search
    if not isinstance(spec, FiniteDifferenceSpec):
        return False
    return spec.deadline_weight > 0.0 and deadline_sample(sc.design.deadline, spec.dt) <= round(
        spec.horizon / spec.dt
    )


@dataclass(frozen=True)
class PolicySearch(Stage):
    """``[learner.search] kind = "finite-difference"``: the measured-cost policy search from
    the current weights; the searched policy then acts until ``until`` (default: the whole
    run) while the online critic learns alongside. The experiments start uniform in the
    bank's ball; the learner sees only their costs."""

    spec: FiniteDifferenceSpec
    phase: ClassVar[str] = "the policy search"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        sc, spec, say, built = ctx.scenario, self.spec, ctx.say, ctx.built
        n, H, radius = spec.starts, spec.horizon, sc.learner.bank.radius
        say(
            f"policy search: at most {spec.iterations} iterations on the measured cost "
            f"of {n} experiments of {H:g} s in ‖x‖ <= {radius:g}"
        )
        beta, T_p, r_x = spec.deadline_weight, sc.design.deadline, sc.simulation.r_x
        deadline_term = deadline_term_acts(sc)
        if beta > 0.0:
            say(
                f"policy search: deadline term {beta:g} ∫ log(1 + ‖x‖²/r_x²) dt over "
                f"[{T_p:g}, {H:g}] s added to each experiment's cost"
                if deadline_term
                else f"policy search: no deadline term: the experiments end at {H:g} s, before "
                f"T_p = {T_p:g} s"
            )
        x0s = sample_ball(n, built.plant.n_state, radius, ctx.rng)
        measure = closed_loop_costs(
            built.plant,
            built.basis,
            built.game,
            x0s,
            horizon=H,
            dt=spec.dt,
            deadline=T_p,
            r_x=r_x,
            deadline_weight=beta,  # an empty term is dropped there
        )
        found = measured_cost_search(
            measure,
            np.asarray(ctx.weights),
            step=spec.step,
            maxiter=spec.iterations,
            progress=say,
        )
        info = found.summary()
        info.update(
            experiments=found.evaluations * n,
            plant_time_s=found.evaluations * n * H,
            deadline_weight=beta if deadline_term else 0.0,
            until=spec.until,
        )
        say(
            f"policy search: measured J {found.start_cost:.5g} -> {found.cost:.5g} in "
            f"{found.iterations} iterations ({found.message})"
        )
        return replace(
            ctx,
            weights=jnp.asarray(found.weights),
            info=ctx.noted("policy_search", info),
            data_time=ctx.data_time + info["plant_time_s"],
            controller=_acting(ctx, found.weights, spec.until),
        )

    def online_policy(self) -> str | None:
        """The key of the policy acting online, unless it is set to 0."""
        if self.spec.until == 0.0:
            return None
        return "learner.search.until (the searched policy acts online until then)"


def _acting(ctx: Context, weights: Any, until: float | None) -> IRLController:
    """The online controller with the critic policy of ``weights`` acting until ``until``
    (unset: the whole run) while the critic learns alongside."""
    applied, learned = jnp.asarray(weights), ctx.controller.policy
    return replace(
        ctx.controller,
        initial_policy=lambda x: learned(applied, x)[0],
        initial_policy_until=math.inf if until is None else until,
    )


@dataclass(frozen=True)
class ModelBasedSearch(Stage):
    """``[learner.search] kind = "model-based"``: a drift model from measured windows, the
    critic's policy optimised on it for the deadline over random starts and bounded signals,
    measured on the plant (:mod:`ptirl.experiments.model_based`); the found policy then acts
    until ``until`` (default: the whole run) while the online critic learns alongside."""

    spec: ModelBasedSpec
    phase: ClassVar[str] = "the model-based policy search"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        from ptirl.experiments import model_based  # imports SciPy (through the references)

        sc, spec, built = ctx.scenario, self.spec, ctx.built
        plant, m, s = built.plant, built.plant.n_input, built.plant.n_disturbance
        attacks, disturbances, unset = model_based.bounded_signals(sc, m, s)
        for key in unset:
            ctx.say(
                f"model-based search: signals.{key} is unset for a user's signal: the "
                "training draws have none; declare the bound to train against it"
            )
        ctx.say(
            f"model-based search: {spec.rounds} rounds, {spec.starts} training draws on the "
            f"learned model, deadline term {spec.deadline_weight:g} over "
            f"[{sc.design.deadline:g}, {sc.design.deadline + spec.tail:g}] s"
        )
        found = model_based.model_based_search(
            plant,
            built.basis,
            built.game,
            spec,
            deadline=sc.design.deadline,
            r_x=sc.simulation.r_x,
            radius=sc.learner.bank.radius,
            model_radius=sc.simulation.omega_radius,
            attacks=attacks,
            disturbances=disturbances,
            rng=ctx.rng,
            progress=ctx.say,
            x0=sc.simulation.x0,
        )
        info = found.summary()
        info.update(until=spec.until, deadline_weight=spec.deadline_weight)
        return replace(
            ctx,
            weights=jnp.asarray(found.weights),
            info=ctx.noted("policy_search", info),
            data_time=ctx.data_time + found.plant_time,
            controller=_acting(ctx, found.weights, spec.until),
        )

    def online_policy(self) -> str | None:
        """The key of the policy acting online, unless it is set to 0."""
        if self.spec.until == 0.0:
            return None
        return "learner.search.until (the found policy acts online until then)"


# --------------------------------------------------------------------------- the bank


def _informative(ctx: Context, stack: ReplayStack) -> tuple[float, float]:
    """``(σ_min, cond)`` of the stack; :class:`ScenarioError` below ``design.sigma_req``."""
    params = ctx.scenario.design
    smin, cond = (float(v) for v in informativity(stack))
    if smin < params.sigma_req:
        raise ScenarioError(
            f"uninformative replay stack: σ_min = {smin:.3g} < σ_req = {params.sigma_req:g} "
            f"after the data bank (cond = {cond:.3g}); use more or wider bank windows or a "
            f"smaller basis"
        )
    return smin, cond


@dataclass(frozen=True)
class Bank(Stage):
    """The data bank of ``[learner.bank]`` under the current policy, and the
    ``σ_min``-maximising selection of ``design.stack_size`` windows from it."""

    spec: BankSpec
    phase: ClassVar[str] = "the data bank"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        sc, spec = ctx.scenario, self.spec
        ctx.say(f"collecting a data bank of {spec.windows} windows in ‖x‖ <= {spec.radius:g}")
        stack = build_stack(
            ctx.built.plant,
            ctx.bank_controller,
            ctx.weights,
            radius=spec.radius,
            **{**ctx.bank_arguments(), "n_windows": spec.windows},
        )
        return replace(
            ctx,
            stack=stack,
            data_time=ctx.data_time + spec.windows * sc.design.window,
            stack_sigma=_informative(ctx, stack),
        )


@dataclass(frozen=True)
class SharedBank(Stage):
    """:class:`Bank` measured with λx = 0 and λx = 1 on the same windows (the same draws):
    the stack holds the λx = 0 targets and ``target1`` the difference, so that the targets
    at any λx are ``target + λx · target1`` (the sweep's shared protocol). The selection
    looks at ω only, so both keep the same windows."""

    spec: BankSpec
    phase: ClassVar[str] = "the data bank"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        sc, spec, plant = ctx.scenario, self.spec, ctx.built.plant
        k = sc.design.stack_size
        ctx.say(
            f"collecting a data bank of {spec.windows} windows in ‖x‖ <= {spec.radius:g}, "
            "with λx = 0 and λx = 1"
        )
        x0s = sample_ball(spec.windows, plant.n_state, spec.radius, ctx.rng)
        stacks = []
        omega0 = None
        for lam_probe in (0.0, 1.0):
            ctrl = replace(ctx.bank_controller, game=build_game(sc, plant, lam_probe))
            om, tg = collect_bank(plant, ctrl, ctx.weights, x0s)
            finite = np.all(np.isfinite(np.asarray(om)), axis=1) & np.isfinite(np.asarray(tg))
            if not np.all(finite):
                raise ScenarioError(
                    f"the plant returned non-finite values in {int(np.sum(~finite))} of "
                    f"{spec.windows} data-bank windows; check the plant model on the ball "
                    f"of radius {spec.radius:g}"
                )
            omega0 = om if omega0 is None else omega0
            stacks.append(select_informative(omega0, tg, k))
        stack = stacks[0]
        return replace(
            ctx,
            stack=stack,
            target1=np.asarray(stacks[1].target) - np.asarray(stack.target),
            data_time=ctx.data_time + spec.windows * sc.design.window,
            stack_sigma=_informative(ctx, stack),
        )


@dataclass(frozen=True)
class SigmaFromStack(Stage):
    """``learner.sigma_min_source = "stack"``: the gains from the design with the stack's
    measured ``σ_min`` (λx does not depend on it, so the game is unchanged)."""

    phase: ClassVar[str] = "the design from the stack's σ_min"

    def run(self, ctx: Context) -> Context:
        """The context after this step (see the class docstring)."""
        sc = ctx.scenario
        res = design_for(sc.design, n_basis=ctx.built.basis.size, sigma_min=ctx.stack_sigma[0])
        return replace(
            ctx, design=res, controller=replace(ctx.controller, critic=build_critic(sc, res))
        )


# --------------------------------------------------------------------------- the list


def stages_for(
    sc: Scenario, *, warm_start: WarmStart | None = None, shared_bank: bool = False
) -> tuple[Stage, ...]:
    """The data protocol of ``sc`` as stages, in order of work. ``warm_start``: a
    :class:`WarmStart` to reuse in the quadratic-pi stage; ``shared_bank``: the bank as
    :class:`SharedBank` (the sweep's shared protocol). ``learner.data = "online"`` has no
    protocol before the run: only the initial weights."""
    lrn = sc.learner
    stages: list[Stage] = [InitialWeights()]
    if lrn.data != "bank":
        return tuple(stages)
    if not isinstance(lrn.warm_start, KoopmanSpec):  # the first bank is under W0
        first = lrn.warm_start if isinstance(lrn.warm_start, QuadraticPISpec) else lrn.bank
        stages.append(AdmissibleStart(first.radius))
    if isinstance(lrn.warm_start, QuadraticPISpec):
        stages.append(QuadraticPIWarmStart(lrn.warm_start, reuse=warm_start))
    elif isinstance(lrn.warm_start, KoopmanSpec):
        stages.append(KoopmanWarmStart(lrn.warm_start))
    if lrn.policy_iterations > 0:
        stages.append(PolicyIteration(lrn.policy_iterations))
    if isinstance(lrn.search, FiniteDifferenceSpec):
        stages.append(PolicySearch(lrn.search))
    elif isinstance(lrn.search, ModelBasedSpec):
        stages.append(ModelBasedSearch(lrn.search))
    stages.append(SharedBank(lrn.bank) if shared_bank else Bank(lrn.bank))
    if lrn.sigma_min_source == "stack":
        stages.append(SigmaFromStack())
    return tuple(stages)
