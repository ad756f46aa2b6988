"""Build every object of a scenario, run it, and measure the outcome.

Order of work (the data flow of ARCHITECTURE.md):
scenario → design (λx, α_c from the deadline) → game, basis, controller → data protocol
(bank / online) → compiled simulation → metrics and status.

When ``learner.sigma_min_source = "stack"`` the gains are recomputed with the σ_min of the
recorded stack (λx does not depend on σ_min, so the game is unchanged).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax.numpy as jnp
import numpy as np

from ptirl.basis import Basis, PolynomialBasis, RBFBasis, check_vanishes_at_origin
from ptirl.design import DesignParameters, DesignResult, design
from ptirl.experiments.protocol import build_stack, policy_iteration
from ptirl.experiments.scenario import Scenario
from ptirl.game import Game
from ptirl.learner import (
    FixedTimeCritic,
    GradientCritic,
    IRLController,
    PredefinedTimeCritic,
    ReplayStack,
    informativity,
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


class ScenarioError(ValueError):
    """A scenario that cannot be run as written (bad plant, shapes, infeasible design)."""


@dataclass
class RunResult:
    """Everything one run produced. ``status`` is ``"ok"`` or ``"failed"`` (with ``reason``)."""

    scenario: Scenario
    design: DesignResult
    basis_labels: tuple[str, ...]
    weights_initial: np.ndarray
    trajectory: Trajectory
    metrics: dict[str, Any]
    status: str = "ok"
    reason: str | None = None
    timings: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The JSON-ready summary (``summary.json``)."""
        w = self.trajectory.weights
        return {
            "scenario": self.scenario.name,
            "status": self.status,
            "reason": self.reason,
            "design": self.design.to_dict(),
            "metrics": self.metrics,
            "critic": {
                "basis_labels": list(self.basis_labels),
                "weights_initial": [float(v) for v in self.weights_initial],
                "weights_final": [float(v) for v in w[-1]] if len(w) else [],
            },
            "timings_s": self.timings,
        }


def _matrix(name: str, v: Any, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n):
        raise ScenarioError(f"{name} has shape {a.shape}; the plant needs ({n}, {n})")
    return a


def build_plant(sc: Scenario) -> ControlAffinePlant:
    spec = sc.plant
    params = dict(spec.params)
    if spec.model in _PLANTS:
        if spec.model == "linear":
            params = {key: np.asarray(val, dtype=float) for key, val in params.items()}
        try:
            plant = _PLANTS[spec.model](**params)
        except TypeError as exc:
            raise ScenarioError(f"plant.params for {spec.model!r}: {exc}") from None
    else:
        plant = load_plant(spec.model, **params)
    x0 = np.asarray(sc.simulation.x0, dtype=float)
    if x0.shape != (plant.n_state,):
        raise ScenarioError(
            f"simulation.x0 has {x0.size} entries; plant {spec.model!r} has "
            f"n_state = {plant.n_state}"
        )
    validate_plant(plant, x0)
    return plant


def _signal(kind: str, dim: int, paper: Callable[[], Any], what: str) -> Any:
    if kind == "zero":
        return ZeroSignal(dim)
    sig = paper() if kind == "paper" else load_signal(kind)
    if int(np.asarray(sig(jnp.asarray(0.0))).size) != dim:
        raise ScenarioError(
            f"signals.{what} = {kind!r} has the wrong dimension; the plant needs {dim}"
        )
    return sig


def build_game(sc: Scenario, plant: ControlAffinePlant, lambda_x: float) -> Game:
    g = sc.game
    n, m, s = plant.n_state, plant.n_input, plant.n_disturbance
    for name, vec, dim in (("game.R", g.R, m), ("game.u_bar", g.u_bar, m)):
        if len(vec) != dim:
            raise ScenarioError(f"{name} has {len(vec)} entries; the plant has {dim} inputs")
    p = sc.design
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


def build_basis(sc: Scenario, n_state: int) -> Basis:
    b = sc.basis
    if b.family == "polynomial":
        basis: Basis = PolynomialBasis(n_state, degrees=tuple(b.degrees))
    else:
        basis = RBFBasis.random_in_ball(n_state, b.n_rbf, b.radius, b.width, b.seed)
    check_vanishes_at_origin(basis)
    return basis


def build_critic(sc: Scenario, res: DesignResult) -> CriticLaw:
    lrn, p = sc.learner, sc.design
    if lrn.law == "predefined_time":
        return PredefinedTimeCritic.from_design(res)
    if lrn.gain is None:  # the schema rejects this already; keep the message if built by hand
        raise ScenarioError(f"learner.gain is required for law = {lrn.law!r}")
    if lrn.law == "fixed_time":
        return FixedTimeCritic(gain=lrn.gain, gamma1=p.gamma1, gamma2=p.gamma2)
    return GradientCritic(gain=lrn.gain)


def _design(params: DesignParameters, **update: Any) -> DesignResult:
    try:
        return design(DesignParameters.model_validate({**params.model_dump(), **update}))
    except ValueError as exc:
        raise ScenarioError(f"design: {exc}") from None


def entry_time(t: np.ndarray, norm: np.ndarray, r_x: float) -> float | None:
    """First time after which ``‖x‖ ≤ r_x`` for the rest of the run (``None`` if never)."""
    outside = np.nonzero(norm > r_x)[0]
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def prepare_scenario(
    sc: Scenario, *, progress: Callable[[str], None] | None = None
) -> PreparedScenario:
    """Everything before the online run: objects, gains and the data protocol.

    Raises :class:`ScenarioError` for inputs that cannot run. Several runs (initial states,
    critic laws) can share one preparation: see :func:`run_prepared`.
    """
    say = progress or (lambda msg: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    plant = build_plant(sc)
    basis = build_basis(sc, plant.n_state)
    params = sc.design
    res = _design(params, n_basis=basis.size)
    game = build_game(sc, plant, res.lambda_x if sc.game.lambda_x == "design" else sc.game.lambda_x)
    attack = _signal(sc.signals.attack, plant.n_input, PaperAttack, "attack")
    disturbance = _signal(
        sc.signals.disturbance, plant.n_disturbance, PaperDisturbance, "disturbance"
    )
    lrn, sim = sc.learner, sc.simulation
    dt = sim.dt
    window_steps = round(params.window / dt)
    k = params.stack_size
    rng = np.random.default_rng(sc.seed)

    if lrn.initial_weights == "zero":
        w0 = np.zeros(basis.size)
    else:
        w0 = np.asarray(lrn.initial_weights, dtype=float)
        if w0.shape != (basis.size,):
            raise ScenarioError(
                f"learner.initial_weights has {w0.size} entries; the basis has {basis.size}"
            )

    probe = (
        MultiSineProbe(
            amplitude=lrn.probe_amplitude, freqs=PROBE_FREQUENCIES, dim=plant.n_input, seed=sc.seed
        )
        if lrn.probe_amplitude > 0
        else None
    )

    controller = IRLController(
        basis=basis,
        game=game,
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=build_critic(sc, res),
        dt=dt,
        window_steps=window_steps,
        recording="none" if lrn.data == "bank" else lrn.recording,
        record_until=params.informativity_time,
        record_every=lrn.record_every,
        learn_from=lrn.learn_from,
        probe=probe,
        probe_until=params.informativity_time,
        off_policy="off",
        online_term=lrn.online_term,
    )
    timings["build"] = time.perf_counter() - t0

    t1 = time.perf_counter()
    data_time = 0.0
    if lrn.data == "bank":
        bank_ctrl = replace(controller, off_policy=lrn.off_policy)
        bank: dict[str, Any] = {"k": k, "n_windows": lrn.bank_windows, "rng": rng}
        w = jnp.asarray(w0)
        if lrn.warm_start == "quadratic-pi":
            # An admissible start from data alone: policy iteration on the game without the
            # predefined-time penalty (λx = 0), whose value a quadratic basis represents well.
            say(
                f"warm start: {lrn.warm_start_rounds} policy-iteration rounds with λx = 0 "
                f"(banks of {lrn.bank_windows} windows in ‖x‖ <= {lrn.warm_start_radius:g})"
            )
            warm_ctrl = replace(bank_ctrl, game=build_game(sc, plant, 0.0))
            w, _, _ = policy_iteration(
                plant,
                warm_ctrl,
                w,
                rounds=lrn.warm_start_rounds,
                radius=lrn.warm_start_radius,
                **bank,
            )
            data_time += lrn.warm_start_rounds * lrn.bank_windows * params.window
        if lrn.policy_iterations > 0:
            say(
                f"{lrn.policy_iterations} policy-iteration rounds with the design's λx = "
                f"{game.lambda_x:.4g}"
            )
            w, _, _ = policy_iteration(
                plant, bank_ctrl, w, rounds=lrn.policy_iterations, radius=lrn.bank_radius, **bank
            )
            data_time += lrn.policy_iterations * lrn.bank_windows * params.window
        say(f"collecting a data bank of {lrn.bank_windows} windows in ‖x‖ <= {lrn.bank_radius:g}")
        stack = build_stack(plant, bank_ctrl, w, radius=lrn.bank_radius, **bank)
        data_time += lrn.bank_windows * params.window
        w0 = np.asarray(w)
        smin, cond = (float(v) for v in informativity(stack))
        if smin < params.sigma_req:
            raise ScenarioError(
                f"uninformative replay stack: σ_min = {smin:.3g} < σ_req = {params.sigma_req:g} "
                f"after the data bank (cond = {cond:.3g}); use more or wider bank windows or a "
                f"smaller basis"
            )
    else:
        stack = ReplayStack.empty(k, basis.size)
        smin = cond = float("nan")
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
    return RunResult(sc, res, prep.basis.labels, w0, traj, metrics, status, reason, timings)


def run_scenario(sc: Scenario, *, progress: Callable[[str], None] | None = None) -> RunResult:
    """Run one scenario end to end (:func:`prepare_scenario` then :func:`run_prepared`).

    Raises :class:`ScenarioError` before any simulation for inputs that cannot run; a run
    that fails part-way returns ``status = "failed"``.
    """
    return run_prepared(prepare_scenario(sc, progress=progress), progress=progress)


def replace_critic(controller: IRLController, critic: CriticLaw) -> IRLController:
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
