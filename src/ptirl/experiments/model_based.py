"""The model-based protocol: a drift model from measured windows, the critic's policy class
optimised on it for the deadline, robustly, then measured on the plant.

``[learner.search] kind = "model-based"`` (a protocol beyond the paper; docs/results.md, "The
deadline delivered"). Each round:

1. **Fit** ``f̂ = Θᵀψ`` to every measured trajectory so far, in the integral form
   ``Δx − ∫ g u = ∫ f̂`` (:func:`ptirl.learner.model.fit_drift`): measured states, held inputs
   and the known ``g`` only. The first round's data are open-loop multi-sine excitations
   (:func:`ptirl.warmstart.data.collect_excitation_data`); later rounds add the closed-loop
   experiments of the policy found in the round before, which put data where that policy
   goes. Each round's fit is also scored on the experiments its policy then led to (data it
   was not fitted on: ``held_out_residual``).
2. **Optimise** the critic weights ``W`` of the saddle policy
   ``u = −ū tanh(½R⁻¹Ū⁻¹gᵀ∇φᵀW)`` on the model (:class:`ptirl.plants.learned.LearnedPlant`)
   by Adam (:func:`minimise`) with ``jax.value_and_grad`` through the RK4 closed loop. The
   objective is the mean over training draws of
   ``∫₀^H Q + U dt + β ∫_{T_p}^H log(1 + ‖x‖²/r_x²) dt`` (``H = T_p + tail``): the game's
   cost plus the design's promise ``‖x(t)‖ ≤ r_x`` for
   ``t ≥ T_p`` priced by the relative miss. A draw is a start uniform in the ball and an attack
   and a disturbance drawn within the scenario's bounds ``ā``, ``d̄`` (decaying multi-sines,
   the sweep's ``"random"`` family): the feedback is chosen for every start and every bounded
   signal, not for the nominal run.
3. **Measure** the policy on the plant: closed-loop experiments from new starts, no attack;
   their share with ``‖x(t)‖ ≤ r_x`` on ``[T_p, H]`` is reported, and they are the next
   round's data.

Plant time: the excitation and every experiment, charged in full.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp

from ptirl.basis import Basis, PolynomialBasis
from ptirl.experiments.batch import SignalParams, multisine
from ptirl.experiments.metrics import assumed_bound
from ptirl.experiments.protocol import (
    deadline_sample,
    deadline_term,
    sample_ball,
    signal_loop_program,
)
from ptirl.experiments.references import lqr_weights
from ptirl.experiments.sweep_sampling import nominal_signal, sample_signal_params
from ptirl.game import Game, saddle_policies
from ptirl.learner.model import DriftFit, fit_drift, window_residual
from ptirl.plants.base import ControlAffinePlant
from ptirl.plants.learned import LearnedPlant
from ptirl.signals import DecayingMultiSine, PaperAttack, PaperDisturbance
from ptirl.warmstart.data import closed_loop_rollout, collect_excitation_data

__all__ = [
    "Minimum",
    "ModelBasedResult",
    "RandomSignals",
    "bounded_signals",
    "deadline_objective",
    "deadline_runs",
    "deadline_share",
    "drift_model",
    "excitation",
    "minimise",
    "model_based_search",
    "optimise_policy",
    "training_draws",
]


@dataclass(frozen=True)
class RandomSignals:
    """The draws of the attack (or disturbance): decaying multi-sines with the nominal
    signal's frequencies whose certified bound is ``bound · U(amplitude_range)``, decay rate
    ``U(decay_range)`` (the sweep's ``"random"`` family, :func:`sample_signal_params`)."""

    nominal: DecayingMultiSine
    bound: float
    amplitude_range: tuple[float, float] = (0.25, 1.0)
    decay_range: tuple[float, float] = (0.1, 0.5)
    kind: str = field(default="random", init=False)

    def draw(self, n: int, rng: np.random.Generator) -> SignalParams:
        """``n`` draws (leading axis)."""
        return sample_signal_params(self, self.nominal, n, rng)  # type: ignore[arg-type]


def bounded_signals(
    sc: Any, n_input: int, n_disturbance: int
) -> tuple[RandomSignals, RandomSignals, list[str]]:
    """The training attack and disturbance of scenario ``sc``: random within the design's
    bounds ā, d̄ (:func:`ptirl.experiments.metrics.assumed_bound`), and the keys whose bound is
    unset (a user's signal: no draws of it)."""
    out, unset = [], []
    for key, dim, paper in (
        ("attack_bound", n_input, PaperAttack),
        ("disturbance_bound", n_disturbance, PaperDisturbance),
    ):
        bound = assumed_bound(sc, key)[0]
        if bound is None:
            unset.append(key)
        out.append(RandomSignals(nominal_signal(dim, paper), bound or 0.0))
    return out[0], out[1], unset


def deadline_objective(
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    x0s: Any,
    attacks: SignalParams,
    disturbances: SignalParams,
    *,
    horizon: float,
    dt: float,
    deadline: float,
    r_x: float,
    deadline_weight: float,
    remat: bool = False,
) -> Callable[[jax.Array], tuple[jax.Array, jax.Array]]:
    """``value_and_grad(W)`` of the mean over the draws ``(x0s[i], attacks[i],
    disturbances[i])`` of ``∫₀^H Q + U dt + β ∫_{T_p}^H log(1 + ‖x‖²/r_x²) dt`` (module
    docstring; the same deadline term as :func:`ptirl.experiments.protocol.closed_loop_costs`),
    compiled. ``remat``: recompute the loop's steps in the gradient instead of storing them
    (:func:`ptirl.simulate.closed_loop`)."""
    n_steps, loop = signal_loop_program(plant, basis, game, horizon, dt, remat=remat)
    k0 = deadline_sample(deadline, dt)
    if k0 > n_steps:
        raise ValueError(f"horizon = {horizon:g} s ends before the deadline {deadline:g} s")
    X0 = jnp.asarray(x0s, dtype=jnp.float64)
    A = jax.tree.map(jnp.asarray, attacks)
    D = jax.tree.map(jnp.asarray, disturbances)
    beta = float(deadline_weight)

    def one(w: jax.Array, x0: jax.Array, ap: SignalParams, dp: SignalParams) -> jax.Array:
        xs, _, cost = loop(w, x0, lambda t: multisine(ap, t), lambda t: multisine(dp, t))
        return cost + deadline_term(xs, k0, r_x, beta, dt)

    def mean(w: jax.Array) -> jax.Array:
        return jnp.mean(jax.vmap(lambda x0, ap, dp: one(w, x0, ap, dp))(X0, A, D))

    return jax.jit(jax.value_and_grad(mean))


@dataclass(frozen=True)
class Minimum:
    """The best iterate of :func:`minimise`: weights, objective, iterations run."""

    x: np.ndarray
    fun: float
    start_fun: float
    nit: int


def minimise(
    value_and_grad: Callable[[jax.Array], tuple[jax.Array, jax.Array]],
    w0: np.ndarray,
    *,
    maxiter: int,
    step: float,
    progress: Callable[[str], None] | None = None,
    every: int = 50,
) -> Minimum:
    """Adam (Kingma & Ba 2015; β1 = 0.9, β2 = 0.999) from ``w0`` with step ``step`` [weight
    units], keeping the best iterate. L-BFGS-B stops here after 15–25 evaluations on
    "relative reduction of f" (the saturated closed loop's cost is piecewise smooth and its
    line searches fail; docs/results.md), while Adam's normalised steps keep going. Written
    out because it is a few lines. A non-finite value or gradient (a rollout that diverged)
    is never a candidate: the search goes back to the best iterate with its moments reset
    and half the step, so it does not step into the same region again."""
    x = np.array(w0, dtype=np.float64)
    m1, m2 = np.zeros_like(x), np.zeros_like(x)
    best_x, best_f, first = x.copy(), math.inf, math.nan
    lr, t = float(step), 0
    for it in range(1, maxiter + 1):
        v, g = value_and_grad(jnp.asarray(x))
        val, grad = float(v), np.asarray(g, dtype=np.float64)
        if it == 1:
            first = val
        if not (math.isfinite(val) and np.all(np.isfinite(grad))):
            x, lr, t = best_x.copy(), 0.5 * lr, 0
            m1, m2 = np.zeros_like(x), np.zeros_like(x)
            continue
        if val < best_f:
            best_x, best_f = x.copy(), val
        if progress is not None and it % every == 0:
            progress(f"  iteration {it}/{maxiter}: objective {val:.5g} (best {best_f:.5g})")
        t += 1
        m1 = 0.9 * m1 + 0.1 * grad
        m2 = 0.999 * m2 + 0.001 * grad * grad
        x = x - lr * (m1 / (1 - 0.9**t)) / (np.sqrt(m2 / (1 - 0.999**t)) + 1e-12)
    return Minimum(best_x, best_f, first, maxiter)


def optimise_policy(
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    draws: tuple[Any, SignalParams, SignalParams],
    w0: np.ndarray,
    spec: Any,
    *,
    deadline: float,
    r_x: float,
    progress: Callable[[str], None] | None = None,
) -> Minimum:
    """Step 2 of the module docstring on ``plant`` (the learned model; with the real plant,
    the true-model ceiling of the same policy class, a reference that uses ``f``):
    :func:`minimise` of :func:`deadline_objective` over ``draws = (x0s, attacks,
    disturbances)`` from ``w0``, with ``spec``'s horizon ``T_p + tail``, step, weight,
    iterations and ``remat``."""
    n_steps = round((deadline + spec.tail) / spec.dt)
    objective = deadline_objective(
        plant,
        basis,
        game,
        *draws,
        horizon=n_steps * spec.dt,
        dt=spec.dt,
        deadline=deadline,
        r_x=r_x,
        deadline_weight=spec.deadline_weight,
        remat=spec.remat,
    )
    return minimise(objective, w0, maxiter=spec.iterations, step=spec.step, progress=progress)


def training_draws(
    spec: Any,
    n_state: int,
    radius: float,
    attacks: RandomSignals,
    disturbances: RandomSignals,
    rng: np.random.Generator,
    x0: Any = None,
) -> tuple[np.ndarray, SignalParams, SignalParams]:
    """``spec.starts`` training draws: starts uniform in the ball of ``radius``, an attack
    and a disturbance each, in this order from ``rng``. ``x0`` (the run's start) replaces
    the first ``spec.nominal_draws`` starts when ``spec.nominal_start``; the draws from
    ``rng`` are the same."""
    starts = sample_ball(spec.starts, n_state, radius, rng)
    if x0 is not None and getattr(spec, "nominal_start", False):
        starts[: getattr(spec, "nominal_draws", 1)] = np.asarray(x0, dtype=np.float64)
    return starts, attacks.draw(spec.starts, rng), disturbances.draw(spec.starts, rng)


def drift_model(
    features: Basis,
    plant: ControlAffinePlant,
    data: list[tuple[np.ndarray, np.ndarray]],
    spec: Any,
    *,
    model_radius: float,
) -> tuple[DriftFit, LearnedPlant]:
    """Step 1 of the module docstring: ``f̂`` fitted with ``features`` to the windows of the
    experiments ``data`` (pairs ``(X, U)``; ``spec``'s dt and ridge, trusted in the ball of
    ``model_radius``), and the learned plant with ``plant``'s known g and k. ``plant`` is
    only asked for its known maps and sizes, never its drift."""
    g, k = plant.input_map, plant.disturbance_map
    fit = fit_drift(features, g, data, dt=spec.dt, radius=model_radius, ridge=spec.ridge)
    return fit, LearnedPlant(fit, g, k, plant.n_state, plant.n_input, plant.n_disturbance)


def deadline_runs(
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    weights: Any,
    draws: tuple[Any, SignalParams, SignalParams],
    *,
    horizon: float,
    dt: float,
) -> np.ndarray:
    """``‖x(t_k)‖`` (runs, samples) of the saddle policy of fixed ``weights`` from each draw,
    RK4 at ``dt`` with the input held per step (the evaluation of a policy on held-out
    draws; on the real plant this runs the plant, as an experiment would)."""
    _, loop = signal_loop_program(plant, basis, game, horizon, dt)
    X0, A, D = (jax.tree.map(jnp.asarray, d) for d in draws)
    w = jnp.asarray(weights, dtype=jnp.float64)

    def one(x0: jax.Array, ap: SignalParams, dp: SignalParams) -> jax.Array:
        xs = loop(w, x0, lambda t: multisine(ap, t), lambda t: multisine(dp, t))[0]
        return jnp.linalg.norm(xs, axis=1)

    return np.asarray(jax.jit(jax.vmap(one))(X0, A, D))


def deadline_share(X: np.ndarray, dt: float, deadline: float, r_x: float) -> float:
    """Share of the measured trajectories ``X`` (T, K+1, n) with ``‖x(t)‖ ≤ r_x`` for every
    sample at ``t ≥ deadline``."""
    k0 = deadline_sample(deadline, dt)
    norms = np.linalg.norm(np.asarray(X), axis=2)[:, k0:]
    return float(np.mean(np.all(np.isfinite(norms) & (norms <= r_x), axis=1)))


@dataclass(frozen=True)
class ModelBasedResult:
    """What :func:`model_based_search` found: the weights, the fits, the plant time."""

    weights: np.ndarray
    start_weights: np.ndarray
    fits: tuple[DriftFit, ...]
    rounds: tuple[dict[str, Any], ...]
    plant_time: float
    wall_time_s: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers: per round the fit's residual, its residual on the experiments
        its policy then led to (held out), the objective, the iterations and the measured
        share of those experiments within ``r_x`` after ``T_p``."""
        return {
            "weights": [float(v) for v in self.weights],
            "start_weights": [float(v) for v in self.start_weights],
            "rounds": [dict(r) for r in self.rounds],
            "plant_time_s": self.plant_time,
            "wall_time_s": self.wall_time_s,
        }


def excitation(
    plant: ControlAffinePlant,
    spec: Any,
    radius: float,
    u_bar: np.ndarray,
    rng: np.random.Generator,
) -> Any:
    """The first round's data: ``spec.excitation_trajectories`` open-loop multi-sine
    experiments from starts uniform in the ball of ``radius`` (no attack, no disturbance),
    amplitude ``spec.excitation_amplitude · min ū``
    (:func:`ptirl.warmstart.data.collect_excitation_data`)."""
    dt = spec.dt
    return collect_excitation_data(
        plant,
        sample_ball(spec.excitation_trajectories, plant.n_state, radius, rng),
        dt=dt,
        n_steps=round(spec.excitation_horizon / dt),
        amplitude=spec.excitation_amplitude * float(u_bar.min()),
        seed=int(rng.integers(2**31)),
        u_bar=u_bar,
        freq_band=(float(spec.excitation_band[0]), float(spec.excitation_band[1])),
    )


def model_based_search(
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    spec: Any,
    *,
    deadline: float,
    r_x: float,
    radius: float,
    model_radius: float,
    attacks: RandomSignals,
    disturbances: RandomSignals,
    rng: np.random.Generator,
    progress: Callable[[str], None] = lambda _: None,
    x0: Any = None,
) -> ModelBasedResult:
    """The protocol of the module docstring with the settings of ``spec``
    (:class:`ptirl.experiments.scenario.ModelBasedSpec`). ``plant`` is only *run*
    (experiments: states in, inputs out); its drift is never read. ``radius``: the ball of
    the starts; ``model_radius``: where the fit is trusted (``Ω``). Draws come from ``rng``
    in a fixed order. ``x0``: the run's start, the first ``spec.nominal_draws`` training
    starts when ``spec.nominal_start``."""
    t_wall = time.perf_counter()
    n, dt = plant.n_state, spec.dt
    u_bar = np.asarray(game.u_bar, dtype=np.float64)
    horizon = deadline + spec.tail
    n_steps = round(horizon / dt)
    horizon = n_steps * dt
    g, k = plant.input_map, plant.disturbance_map  # the known maps

    ex = excitation(plant, spec, radius, u_bar, rng)
    data: list[tuple[np.ndarray, np.ndarray]] = [(ex.X, ex.U)]
    plant_time = ex.duration
    progress(
        f"model-based: {spec.excitation_trajectories} excitation experiments of "
        f"{spec.excitation_horizon:g} s"
    )
    if getattr(spec, "nominal_start", False) and x0 is None:
        raise ValueError("nominal_start needs the run's start x0")
    train_x0, train_a, train_d = training_draws(spec, n, radius, attacks, disturbances, rng, x0=x0)
    features = PolynomialBasis(n, degrees=tuple(spec.model_degrees))

    def policy(w: np.ndarray) -> Callable[[jax.Array], jax.Array]:
        wj = jnp.asarray(w)
        return lambda x: saddle_policies(basis.jacobian(x).T @ wj, g(x), k(x), game).u

    fits: list[DriftFit] = []
    rounds: list[dict[str, Any]] = []
    w: np.ndarray | None = None
    start: np.ndarray | None = None
    for r in range(spec.rounds):
        fit, model = drift_model(features, plant, data, spec, model_radius=model_radius)
        if w is None:  # the LQR weights of the model's linearisation
            w = start = np.asarray(lqr_weights(model, basis, game), dtype=np.float64)
        sol = optimise_policy(
            model,
            basis,
            game,
            (train_x0, train_a, train_d),
            w,
            spec,
            deadline=deadline,
            r_x=r_x,
            progress=progress,
        )
        w = np.asarray(sol.x, dtype=np.float64)
        x0r = sample_ball(spec.rollouts, n, radius, rng)
        Xr, Ur = closed_loop_rollout(plant, policy(w), x0r, dt=dt, n_steps=n_steps)
        plant_time += spec.rollouts * horizon
        row = {
            "round": r,
            "windows": fit.n_windows,
            "fit_residual": fit.residual,
            "held_out_residual": window_residual(fit, g, [(Xr, Ur)], dt=dt),
            "start_objective": sol.start_fun,
            "objective": sol.fun,
            "iterations": sol.nit,
            "measured_share": deadline_share(Xr, dt, deadline, r_x),
        }
        progress(
            f"model-based round {r + 1}/{spec.rounds}: fit residual {fit.residual:.3g} "
            f"(held out {row['held_out_residual']:.3g}), objective {sol.fun:.5g} in "
            f"{sol.nit} iterations; on the plant {row['measured_share']:.0%} of "
            f"{spec.rollouts} experiments within r_x after T_p"
        )
        data.append((Xr, Ur))
        fits.append(fit)
        rounds.append(row)
    assert w is not None  # spec.rounds >= 1
    assert start is not None
    return ModelBasedResult(
        weights=w,
        start_weights=start,
        fits=tuple(fits),
        rounds=tuple(rounds),
        plant_time=plant_time,
        wall_time_s=time.perf_counter() - t_wall,
    )
