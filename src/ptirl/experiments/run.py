"""Prepare a scenario (objects, gains, the data protocol as a fold over its stages), run
it, and keep what a stopped run computed.

Order of work (the data flow of ARCHITECTURE.md): scenario → design (λx, α_c from the
deadline) → game, basis, controller (:mod:`ptirl.experiments.build`) → data protocol
(:mod:`ptirl.experiments.stages`) → compiled simulation → metrics and status
(:mod:`ptirl.experiments.metrics`).

Failures, by when they happen:

* before any data: :func:`ptirl.experiments.build.check_scenario` builds the plant, basis,
  design, game and signals and raises :class:`ScenarioError` listing *every* problem with
  its key path;
* during the data protocol or the simulation, an exception raised by the plant or a
  signal, non-finite values, or the state leaving Ω: a :class:`RunResult` with ``status =
  "failed"``, the reason (naming the stage's phase) and everything computed until then (the
  trajectory cut at the failure; empty when the compiled loop never returned);
* Ctrl-C during the data protocol or the simulation: :class:`RunInterrupted` (a
  ``KeyboardInterrupt``) whose ``partial`` is that result with ``status = "interrupted"``;
  the simulation runs in compiled calls of about a thousand samples
  (:func:`ptirl.simulate.simulate`), so a stop there keeps the trajectory until the last
  call that finished.
"""

from __future__ import annotations

import json
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import Any

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax.numpy as jnp
import numpy as np

from ptirl.basis import Basis
from ptirl.design import DesignResult
from ptirl.experiments import stages
from ptirl.experiments.build import ScenarioError, build_scenario, one_line
from ptirl.experiments.metrics import (
    check_trajectory,
    compute_metrics,
    deadline_verdict,
    exogenous_assumptions,
)
from ptirl.experiments.scenario import QuadraticPISpec, Scenario
from ptirl.experiments.stages import WarmStart, deadline_term_acts, warm_start_key
from ptirl.learner import IRLController, ReplayStack
from ptirl.learner.critic import CriticLaw
from ptirl.plants.base import ControlAffinePlant
from ptirl.simulate import SimulationInterrupted, Trajectory, simulate

__all__ = [
    "PreparedScenario",
    "RunFailed",
    "RunInterrupted",
    "RunResult",
    "at_deadline",
    "compute_warm_start",
    "describe",
    "prepare_scenario",
    "replace_critic",
    "run_key",
    "run_prepared",
    "run_scenario",
]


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


def run_key(sc: Scenario) -> str:
    """A fingerprint of everything a run of ``sc`` depends on (JSON text): the scenario
    without its name and description, and with a deadline term that cannot act set to 0."""
    data = sc.model_dump(mode="json")
    data.pop("name", None)
    data.pop("description", None)
    search = data["learner"]["search"]
    if "deadline_weight" in search and not deadline_term_acts(sc):
        search["deadline_weight"] = 0.0
    return json.dumps(data, sort_keys=True)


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


def compute_warm_start(sc: Scenario, *, progress: Callable[[str], None] | None = None) -> WarmStart:
    """The scenario's ``"quadratic-pi"`` warm start alone: what
    ``prepare_scenario(sc).reusable_warm_start`` gives, bit for bit, without the protocol
    steps and the data bank that follow it. Hand it to :func:`prepare_scenario`
    (``warm_start=``) of every scenario with the same :func:`warm_start_key`."""
    lrn = sc.learner
    if lrn.data != "bank" or not isinstance(lrn.warm_start, QuadraticPISpec):
        raise ScenarioError(
            "compute_warm_start needs learner.data = 'bank' and learner.warm_start.kind = "
            f"'quadratic-pi'; got {lrn.data!r} and {lrn.warm_start.kind!r}"
        )
    ctx = stages.start(sc, build_scenario(sc), progress=progress)
    return stages.QuadraticPIWarmStart(lrn.warm_start).compute(ctx)


def _check_reuse(sc: Scenario, warm_start: WarmStart) -> None:
    kind = sc.learner.warm_start.kind
    if kind != "quadratic-pi":
        raise ScenarioError(
            f"a warm start to reuse was given, but learner.warm_start.kind = {kind!r}; "
            "only the 'quadratic-pi' warm start is reusable"
        )
    if warm_start.key != warm_start_key(sc):
        raise ScenarioError(
            "the warm start to reuse comes from a scenario whose warm-start inputs differ "
            "from this one's (see ptirl.experiments.stages.WARM_START_INDEPENDENT for the "
            "fields that may differ)"
        )


def prepare_scenario(
    sc: Scenario,
    *,
    progress: Callable[[str], None] | None = None,
    warm_start: WarmStart | None = None,
    plant: ControlAffinePlant | None = None,
) -> PreparedScenario:
    """Everything before the online run: objects, gains and the data protocol (a fold over
    :func:`ptirl.experiments.stages.stages_for`).

    Raises :class:`ScenarioError` for inputs that cannot run, :class:`RunFailed` when the
    plant fails during the protocol and :class:`RunInterrupted` on Ctrl-C. Several runs
    (initial states, critic laws) can share one preparation: see :func:`run_prepared`.
    ``warm_start``: the :attr:`PreparedScenario.reusable_warm_start` of another
    preparation, used instead of computing it again; the result is the same as without it
    (its key must equal :func:`warm_start_key` of ``sc``, else :class:`ScenarioError`).
    ``plant``: a plant object instead of ``sc.plant`` (:func:`build_scenario`), e.g. an outside
    simulator as a :class:`ptirl.plants.host.MeasuredPlant`; every experiment of the protocol
    then runs on it. (A reused ``warm_start`` is keyed on ``sc`` only: pass one prepared on
    the same plant.)
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    built = build_scenario(sc, plant=plant)
    if warm_start is not None:
        _check_reuse(sc, warm_start)
    ctx = stages.start(sc, built, progress=progress)
    timings["build"] = time.perf_counter() - t0

    t1 = time.perf_counter()

    def stopped(
        at: stages.Context, phase: str, status: str, reason: str, exc: BaseException | None
    ) -> RunResult:
        timings["data"] = time.perf_counter() - t1
        metrics = {"data_collection_time": at.data_time, "stopped_during": phase}
        return stopped_result(
            sc,
            at.design,
            built.plant,
            built.basis,
            np.asarray(at.weights),
            metrics,
            timings,
            status,
            reason,
            exc,
        )

    try:
        ctx = stages.fold(stages.stages_for(sc, warm_start=warm_start), ctx)
    except stages.PipelineInterrupted as stop:
        raise RunInterrupted(
            stopped(
                stop.context,
                stop.phase,
                "interrupted",
                f"interrupted (Ctrl-C) during {stop.phase}, before the run: no trajectory "
                "exists (the compiled data loops keep no partial arrays)",
                None,
            )
        ) from None
    except stages.PipelineStopped as stop:
        reason = f"{stop.phase} stopped: {describe(stop.cause)}"
        failed = stopped(stop.context, stop.phase, "failed", reason, stop.cause)
        raise RunFailed(failed) from stop.cause
    timings["data"] = time.perf_counter() - t1
    return PreparedScenario(
        scenario=sc,
        plant=built.plant,
        basis=built.basis,
        design=ctx.design,
        controller=ctx.controller,
        stack=ctx.stack,
        weights=np.asarray(ctx.weights),
        attack=built.attack,
        disturbance=built.disturbance,
        stack_sigma=ctx.stack_sigma,
        data_time=ctx.data_time,
        timings=timings,
        warm_start=ctx.info.get("warm_start"),
        policy_search=ctx.info.get("policy_search"),
        reusable_warm_start=ctx.reusable_warm_start,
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
        return stopped_result(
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
    except SimulationInterrupted as stop:
        raise RunInterrupted(interrupted_run(prep, stop.trajectory, res, w0, timings, t2)) from None
    except KeyboardInterrupt:
        raise RunInterrupted(
            stopped(
                "interrupted",
                "interrupted (Ctrl-C) during the simulation: the compiled loop keeps no partial "
                "arrays, so no trajectory was saved; the scenario, design and data bank were",
            )
        ) from None
    except Exception as exc:  # the plant (user code) raised inside the compiled loop
        return stopped("failed", f"the simulation stopped: {describe(exc)}", exc)
    timings["simulate"] = time.perf_counter() - t2

    status, reason, traj = check_trajectory(traj, sim.omega_radius)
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
        complete=status == "ok",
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


def interrupted_run(
    prep: PreparedScenario,
    traj: Trajectory,
    res: DesignResult,
    w0: np.ndarray,
    timings: dict[str, float],
    t_start: float,
) -> RunResult:
    """The ``status = "interrupted"`` result of a simulation stopped between its compiled
    calls: the trajectory until the stop (cut further at a failure in it, as a complete run
    would be), its metrics measured as far as it went."""
    sc = prep.scenario
    sim = sc.simulation
    timings = {**timings, "simulate": time.perf_counter() - t_start}
    if not len(traj.t):
        traj = empty_trajectory(prep.plant, prep.basis.size)
    _, failure, traj = check_trajectory(traj, sim.omega_radius) if len(traj.t) else ("", None, traj)
    until = f"t = {traj.t[-1]:.4g} s of {sim.horizon:g} s" if len(traj.t) else "t = 0"
    reason = (
        f"interrupted (Ctrl-C) during the simulation at {until}: the trajectory until then "
        "is kept" + (f"; before the stop, {failure}" if failure else "")
    )
    smin, cond = prep.stack_sigma
    metrics: dict[str, Any] = {
        "data_collection_time": prep.data_time,
        "sigma_min": smin,
        "cond": cond,
        "stopped_during": "the simulation",
    }
    if len(traj.t):
        metrics.update(
            compute_metrics(
                traj,
                res,
                sim.r_x,
                sc.design.sigma_req,
                bank=sc.learner.data == "bank",
                stack_sigma=(smin, cond),
                u_bar=np.asarray(sc.game.u_bar),
                complete=False,
            )
        )
        metrics["stopped_during"] = "the simulation"
        metrics["entry_time"] = None  # not known: the run did not reach its end
    else:
        none = np.empty(0)
        metrics["deadline_verdict"] = deadline_verdict(none, none, sim.r_x, res.T_p, complete=False)
    return RunResult(
        sc,
        res,
        prep.basis.labels,
        w0,
        traj,
        metrics,
        "interrupted",
        reason,
        timings,
        assumptions=exogenous_assumptions(
            sc, prep.attack, prep.disturbance, traj if len(traj.t) else None
        ),
    )


def run_scenario(
    sc: Scenario,
    *,
    progress: Callable[[str], None] | None = None,
    plant: ControlAffinePlant | None = None,
) -> RunResult:
    """Run one scenario end to end (:func:`prepare_scenario` then :func:`run_prepared`), on
    ``plant`` instead of ``sc.plant`` when given.

    Raises :class:`ScenarioError` before any data collection for inputs that cannot run, and
    :class:`RunInterrupted` on Ctrl-C (its ``partial`` holds what was computed). A run that
    stops part-way (the plant raised or returned non-finite values, the state left Ω, the
    stack stayed uninformative) returns ``status = "failed"`` with the reason.
    """
    try:
        prep = prepare_scenario(sc, progress=progress, plant=plant)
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


def describe(exc: BaseException) -> str:
    """One line naming an exception. JAX wraps an error raised by host code inside the
    compiled loop (``jax.pure_callback``) in a message that carries its traceback; then the
    last line, the original ``TypeName: message``, is what the user needs."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    if len(lines) > 1 and any(
        line.startswith("Traceback") or "Traceback (" in line for line in lines
    ):
        return one_line(f"the plant's code raised {lines[-1]} ({type(exc).__name__})", 300)
    return one_line(f"{type(exc).__name__}: {lines[0] if lines else '(no message)'}", 300)


def empty_trajectory(plant: ControlAffinePlant, n_basis: int) -> Trajectory:
    n, m, s = plant.n_state, plant.n_input, plant.n_disturbance
    widths = {"x": n, "u": m, "u_learned": m, "a": m, "d": s, "weights": n_basis}
    return Trajectory(
        **{
            f.name: np.empty((0, widths[f.name]) if f.name in widths else (0,))
            for f in fields(Trajectory)
        }
    )


def stopped_result(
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
    none = np.empty(0)
    metrics = {
        **metrics,
        "deadline_verdict": deadline_verdict(
            none, none, sc.simulation.r_x, res.T_p, complete=False
        ),
    }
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
        empty_trajectory(plant, basis.size),
        metrics,
        status,
        reason,
        timings,
        assumptions=assumptions or {},
        error=error,
    )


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
                complete=result.complete,
            )
        )
    return replace(result, design=res, metrics=metrics)


def replace_critic(controller: IRLController, critic: CriticLaw) -> IRLController:
    """A copy of ``controller`` with another critic law (same basis, game, data and clock)."""
    return replace(controller, critic=critic)
