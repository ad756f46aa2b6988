"""Data protocols: the data bank of short excitation windows and offline policy iteration.

The paper's App. B allows a bank of measured windows collected *before* online learning
across the operating domain Ω. Here each bank window is a short experiment of length
``T`` started from a state sampled in Ω, run under the current learned policy plus a
bounded probing signal, with no attack or disturbance acting (a controlled experiment);
its normalised tuple ``(ω, c)`` is what the learner would have measured. The stack keeps
the ``k`` windows that maximise ``σ_min(Ω̄)``.

Offline policy iteration repeats {collect a bank under the current policy → run the
critic law on it until the weights stop moving}; with the ``"full"`` off-policy
correction each round is an exact policy evaluation of the learned saddle triple, so the
rounds are the policy-iteration scheme of zero-sum games (Kleinman-like for the LQ game).
"""

from __future__ import annotations

import functools
import math
import threading
import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import ptirl._jax  # noqa: F401  (float64)
from ptirl._checks import check_int, check_positive
from ptirl.game import Game, control_penalty, saddle_policies, state_penalty
from ptirl.learner import IRLController, ReplayStack, select_informative
from ptirl.learner.critic import CriticLaw
from ptirl.plants.base import ControlAffinePlant
from ptirl.signals import ZeroSignal
from ptirl.simulate import Sample, closed_loop, make_simulator


def sample_ball(n: int, dim: int, radius: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform in the ball of ``radius`` in R^dim (rows)."""
    check_int("n", n, low=1)
    check_positive("radius", radius)
    z = rng.standard_normal((n, dim))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    r = radius * rng.uniform(size=(n, 1)) ** (1.0 / dim)
    return z * r


# Compiled bank programs, keyed by the identity of (plant, controller): the weights and the
# start states are arguments, so the rounds of a policy iteration (and the banks of a
# reproduction) compile once instead of once per round. The entries hold the objects, so
# an id is never reused while its entry lives; the cache is small and evicts the oldest.
_BANKS: dict[tuple[int, int], tuple[Any, Any, IRLController, Callable[..., Any]]] = {}
_BANKS_LOCK = threading.Lock()
_BANKS_MAX = 8


def _bank_program(
    plant: ControlAffinePlant, controller: IRLController
) -> tuple[IRLController, Callable[..., Any]]:
    key = (id(plant), id(controller))
    with _BANKS_LOCK:
        hit = _BANKS.get(key)
        if hit is not None and hit[0] is plant and hit[1] is controller:
            return hit[2], hit[3]
    frozen = replace(controller, critic=None, recording="none", probe_until=np.inf)
    run = make_simulator(
        plant,
        frozen,
        attack=ZeroSignal(plant.n_input),
        disturbance=ZeroSignal(plant.n_disturbance),
        n_steps=frozen.window_steps,
    )

    def windows(x0s: jnp.ndarray, state0: Any) -> tuple[jnp.ndarray, ...]:
        recs = jax.vmap(lambda x0: run(x0, state0)[1])(x0s)
        norm = jnp.linalg.norm(recs.x, axis=-1)
        return recs.omega[:, -1], recs.target[:, -1], norm[:, -1], jnp.max(norm, axis=1)

    program = jax.jit(windows)
    with _BANKS_LOCK:
        if len(_BANKS) >= _BANKS_MAX:
            _BANKS.pop(next(iter(_BANKS)))
        _BANKS[key] = (plant, controller, frozen, program)
    return frozen, program


def collect_bank(
    plant: ControlAffinePlant,
    controller: IRLController,
    weights: jnp.ndarray,
    x0s: np.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Measure one window of length ``T`` from each row of ``x0s``; return ``(ω, c)``.

    The controller's critic and recording are switched off for the bank (the policy is
    frozen at ``weights``); its probing signal and off-policy mode are kept. The program
    is compiled once per ``(plant, controller)`` and bank size; ``weights`` and ``x0s``
    are its arguments.
    """
    omega, target, _, _ = bank_windows(plant, controller, weights, x0s)
    return omega, target


def bank_windows(
    plant: ControlAffinePlant,
    controller: IRLController,
    weights: jnp.ndarray,
    x0s: np.ndarray,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """:func:`collect_bank` with, per window, ``‖x(T)‖`` and the largest ``‖x(t)‖`` on
    ``[0, T]``: ``(ω, c, end_norm, peak_norm)`` (the same program, ω and c the same)."""
    frozen, program = _bank_program(plant, controller)
    state0 = frozen.init(weights, k=1)
    return program(jnp.asarray(x0s, dtype=jnp.float64), state0)


#: A start policy is refused when any window leaves Ω, or when the median window ends with
#: ``‖x(T)‖`` above this factor times ``‖x(0)‖``: most windows grow, as under an unstable
#: loop (the paper's damping start: median 0.89, largest 1.04, on its 600 windows of 0.05 s).
GROWTH_LIMIT = 1.0


def admissibility(
    plant: ControlAffinePlant,
    controller: IRLController,
    weights: jnp.ndarray,
    x0s: np.ndarray,
    omega_radius: float,
) -> str | None:
    """Whether ``weights`` is an admissible (stabilising) start, judged on windows from
    ``x0s``: ``None`` when it is, else what failed (a window left Ω, or the median window
    grew by more than :data:`GROWTH_LIMIT`). The windows run without the probing signal
    (which would dominate the growth of windows from small states)."""
    quiet = replace(controller, probe=None)
    _, _, end_norm, peak_norm = bank_windows(plant, quiet, weights, x0s)
    start = np.linalg.norm(np.asarray(x0s), axis=1)
    end, peak = np.asarray(end_norm), np.asarray(peak_norm)
    # Non-finite windows are the plant's fault, named by the bank itself: not judged here.
    finite = np.isfinite(end) & np.isfinite(peak)
    start, end, peak = start[finite], end[finite], peak[finite]
    if not start.size:
        return None
    left = peak > omega_radius
    if np.any(left):
        return (
            f"{int(np.sum(left))} of {len(start)} windows of length T left Ω (‖x‖ > "
            f"{omega_radius:g}) under the initial policy"
        )
    growth = float(np.median(end / np.maximum(start, 1e-300)))
    if not growth <= GROWTH_LIMIT:
        return (
            f"under the initial policy the median window grows ‖x‖ by a factor {growth:.3g} "
            f"> {GROWTH_LIMIT:g} in T"
        )
    return None


#: Implicit steps a critic fit may take. The slowest fit measured on the paper's protocols,
#: the first warm-start round from W0 = 0 (its bank recorded under W = 0, the start before
#: the damping start) at T_p = 10 s (α_c = 2.9e3), converges in 6591 steps; 2000, the
#: earlier limit, stopped it before it converged, and the warm starts of the two deadlines
#: differed by 0.17 in the weights (2 % of the largest).
FIT_MAX_STEPS = 20000


@functools.lru_cache(maxsize=16)
def _fit_program(critic: CriticLaw, dt: float, max_steps: int, tol: float) -> Callable[..., Any]:
    """The compiled fixed-point iteration of :func:`fit_weights` (stack as arguments)."""

    def fit(
        w0: jnp.ndarray, omega: jnp.ndarray, target: jnp.ndarray, filled: jnp.ndarray
    ) -> tuple[jnp.ndarray, jnp.ndarray]:
        def cond(c: tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]) -> jnp.ndarray:
            _, n, moved = c
            return (n < max_steps) & moved

        def body(
            c: tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray],
        ) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
            w, n, _ = c
            w_new = critic.step(w, omega, target, filled, dt)
            moved = jnp.max(jnp.abs(w_new - w)) > tol * (1.0 + jnp.max(jnp.abs(w_new)))
            return w_new, n + 1, moved

        w, n, _ = jax.lax.while_loop(cond, body, (w0, jnp.asarray(0), jnp.asarray(True)))
        return w, n

    return jax.jit(fit)


def fit_weights(
    critic: CriticLaw,
    stack: ReplayStack,
    weights: jnp.ndarray,
    *,
    dt: float,
    max_steps: int = FIT_MAX_STEPS,
    tol: float = 1e-10,
) -> tuple[jnp.ndarray, int]:
    """Run the critic law on a frozen stack until ``‖ΔW‖∞ ≤ tol (1 + ‖W‖∞)``.

    Returns the weights and the number of implicit steps taken (``max_steps`` when the fit
    stopped there without converging).
    """

    try:
        program = _fit_program(critic, float(dt), int(max_steps), float(tol))
    except TypeError:  # a critic law that cannot be hashed: compile for this call
        program = _fit_program.__wrapped__(critic, float(dt), int(max_steps), float(tol))
    w, n = program(jnp.asarray(weights, dtype=jnp.float64), stack.omega, stack.target, stack.filled)
    return w, int(n)


def build_stack(
    plant: ControlAffinePlant,
    controller: IRLController,
    weights: jnp.ndarray,
    *,
    k: int,
    n_windows: int,
    radius: float,
    rng: np.random.Generator,
) -> ReplayStack:
    """Collect a bank of ``n_windows`` windows in the ball of ``radius``; keep ``k``."""
    x0s = sample_ball(n_windows, plant.n_state, radius, rng)
    omega, target = collect_bank(plant, controller, weights, x0s)
    finite = np.all(np.isfinite(np.asarray(omega)), axis=1) & np.isfinite(np.asarray(target))
    if not np.all(finite):
        first = x0s[int(np.argmin(finite))]
        raise ValueError(
            f"the plant returned non-finite values in {int(np.sum(~finite))} of {n_windows} "
            f"data-bank windows (e.g. the window from x0 = {np.round(first, 4).tolist()}); "
            f"check the plant model on the ball of radius {radius:g}"
        )
    return select_informative(omega, target, k)


def policy_iteration(
    plant: ControlAffinePlant,
    controller: IRLController,
    weights: jnp.ndarray,
    *,
    rounds: int,
    k: int,
    n_windows: int,
    radius: float,
    rng: np.random.Generator,
) -> tuple[jnp.ndarray, ReplayStack, list[jnp.ndarray]]:
    """``rounds`` rounds of {bank under the current policy → critic to convergence}.

    Returns the final weights, the last stack and the weights after each round.
    """
    check_int("rounds", rounds, low=1)
    if controller.critic is None:
        raise ValueError("policy iteration needs a critic law; controller.critic is None")
    history = []
    w = jnp.asarray(weights, dtype=jnp.float64)
    for i in range(rounds):
        stack = build_stack(plant, controller, w, k=k, n_windows=n_windows, radius=radius, rng=rng)
        w, steps = fit_weights(controller.critic, stack, w, dt=controller.dt)
        if steps >= FIT_MAX_STEPS:
            warnings.warn(
                f"policy iteration round {i + 1}: the critic fit stopped after {steps} implicit "
                "steps without converging; its weights are where it stopped (a larger gain "
                "converges faster)",
                RuntimeWarning,
                stacklevel=2,
            )
        history.append(w)
    return w, stack, history


def start_states(x0s: Any, n_state: int) -> jax.Array:
    """``x0s`` as a float64 array of shape ``(n_starts, n_state)`` (one start may be 1-D)."""
    X0 = jnp.atleast_2d(jnp.asarray(x0s, dtype=jnp.float64))
    if X0.ndim != 2 or X0.shape[1] != n_state:
        raise ValueError(f"x0s has shape {X0.shape}; expected (n_starts, {n_state})")
    return X0


def closed_loop_program(
    plant: ControlAffinePlant,
    basis: Any,
    game: Game,
    attack: Callable[[Any], jax.Array],
    disturbance: Callable[[Any], jax.Array],
    horizon: float,
    dt: float,
) -> tuple[int, Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array, jax.Array]]]:
    """``(n_steps, closed_loop)``: ``closed_loop(W, x0) -> (x, u, ∫ Q + U dt)``, checked.

    The saddle policy of the critic weights ``W`` in closed loop from ``x0`` over ``horizon``,
    RK4 at ``dt`` with the input held per step, under the given attack and disturbance; the
    cost is the game's ``Q(x) + U(u)`` by the rectangle rule. Differentiable in ``W``.
    """
    n_steps, loop = signal_loop_program(plant, basis, game, horizon, dt)
    return n_steps, lambda w, x0: loop(w, x0, attack, disturbance)


def signal_loop_program(
    plant: ControlAffinePlant,
    basis: Any,
    game: Game,
    horizon: float,
    dt: float,
    *,
    remat: bool = False,
) -> tuple[int, Callable[..., tuple[jax.Array, jax.Array, jax.Array]]]:
    """:func:`closed_loop_program` with the signals as arguments:
    ``closed_loop(W, x0, attack, disturbance)``, so that each run of a batch can have its
    own (e.g. :func:`ptirl.experiments.batch.multisine` of traced parameters). ``remat``:
    as in :func:`ptirl.simulate.closed_loop`."""
    check_positive("horizon", horizon)
    check_positive("dt", dt)
    if basis.n_state != plant.n_state:
        raise ValueError(f"the basis is on {basis.n_state} states; the plant has {plant.n_state}")
    n_steps = round(horizon / dt)
    if n_steps < 1 or not math.isclose(n_steps * dt, horizon, rel_tol=1e-9):
        raise ValueError(f"horizon = {horizon:g} s is not a whole number of dt = {dt:g} s steps")

    def policy(w: jax.Array, x: jax.Array) -> jax.Array:
        grad_v = basis.jacobian(x).T @ w
        return saddle_policies(grad_v, plant.input_map(x), plant.disturbance_map(x), game).u

    def record(s: Sample) -> tuple[jax.Array, jax.Array, jax.Array]:
        return s.x_next, s.u, s.out

    def loop(
        w: jax.Array,
        x0: jax.Array,
        attack: Callable[[Any], jax.Array],
        disturbance: Callable[[Any], jax.Array],
    ) -> tuple[jax.Array, jax.Array, jax.Array]:
        def law(state: Any, t: jax.Array, x: jax.Array, inp: Any) -> tuple[Any, jax.Array, Any]:
            # the running cost with the input, before the step (the order of a gradient's sums)
            u = policy(w, x)
            return state, u, state_penalty(x, game) + control_penalty(u, game)

        res = closed_loop(
            plant,
            law,
            x0,
            dt=dt,
            n_samples=n_steps,
            attack=attack,
            disturbance=disturbance,
            t0=jnp.zeros(()),
            clock="sum",
            record=record,
            remat=remat,
        )
        xs, us, rates = res.records
        return jnp.concatenate([x0[None], xs]), us, jnp.sum(rates) * dt

    return n_steps, loop


def deadline_term(xs: jax.Array, k0: int, r_x: float, beta: float, dt: float) -> jax.Array:
    """``β ∫_{T_p}^H log(1 + ‖x‖²/r_x²) dt`` by the rectangle rule over the samples
    ``xs[k0:]`` (``k0 = deadline_sample(T_p, dt)``): the promise ``‖x(t)‖ ≤ r_x`` for
    ``t ≥ T_p`` priced by the relative miss."""
    z = jnp.linalg.norm(xs[k0:], axis=1) / r_x
    return beta * jnp.sum(jnp.log1p(z * z)) * dt


def deadline_sample(deadline: float, dt: float) -> int:
    """Index of the first sample at ``t ≥ deadline`` on the grid ``t_k = k dt``."""
    return math.ceil(deadline / dt - 1e-9)


def closed_loop_costs(
    plant: ControlAffinePlant,
    basis: Any,
    game: Game,
    x0s: Any,
    *,
    horizon: float,
    dt: float,
    deadline: float | None = None,
    r_x: float | None = None,
    deadline_weight: float = 0.0,
) -> Callable[[np.ndarray], np.ndarray]:
    """``measure(W)``: the measured closed-loop cost of each row of ``W``, for the learner.

    Each row's saddle policy runs one controlled experiment from every row of ``x0s`` over
    ``horizon`` (no attack, no disturbance, like the bank windows); ``measure`` returns the
    mean ``∫ Q(x) + U(u) dt`` per row, all of them in one compiled, vectorised call. This is
    what :func:`ptirl.learner.search.measured_cost_search` gets: numbers, never ``f``.

    With ``deadline_weight = β > 0`` each experiment is also charged the measured deadline
    term ``β ∫_{T_p}^{H} log(1 + ‖x‖²/r_x²) dt`` (``T_p = deadline``, ``H = horizon``; the
    rectangle rule over the samples at ``t ≥ T_p``; empty when ``T_p ≥ H``): the design's
    promise ``‖x(t)‖ ≤ r_x`` for ``t ≥ T_p`` (``eq:pointwise_x``), priced by the relative
    miss ``‖x‖/r_x``, so that a start that misses by a factor 2 weighs the same whether it
    is near ``r_x`` or far from it. It needs the measured state only.
    """
    beta = float(deadline_weight)
    if not (math.isfinite(beta) and beta >= 0.0):
        raise ValueError(f"deadline_weight = {deadline_weight!r}; allowed: finite and >= 0")
    n_steps, closed_loop = closed_loop_program(
        plant, basis, game, ZeroSignal(plant.n_input), ZeroSignal(plant.n_disturbance), horizon, dt
    )
    X0 = start_states(x0s, plant.n_state)
    k0 = n_steps + 1
    if beta > 0.0:
        if deadline is None or r_x is None:
            raise ValueError("deadline_weight > 0 needs the deadline and r_x")
        check_positive("deadline", deadline)
        check_positive("r_x", r_x)
        k0 = deadline_sample(deadline, dt)
    if k0 <= n_steps and r_x is not None:  # else no term, or the experiments end before T_p
        radius = r_x

        def one(w: jax.Array, x0: jax.Array) -> jax.Array:
            xs, _, cost = closed_loop(w, x0)
            return cost + deadline_term(xs, k0, radius, beta, dt)

    else:

        def one(w: jax.Array, x0: jax.Array) -> jax.Array:
            return closed_loop(w, x0)[2]

    def mean_cost(w: jax.Array) -> jax.Array:
        return jnp.mean(jax.vmap(lambda x0: one(w, x0))(X0))

    batch = jax.jit(jax.vmap(mean_cost))

    def measure(W: np.ndarray) -> np.ndarray:
        W = np.atleast_2d(np.asarray(W, dtype=np.float64))
        if W.shape[1] != basis.size:
            raise ValueError(f"W has {W.shape[1]} columns; the basis has {basis.size}")
        return np.asarray(batch(jnp.asarray(W)), dtype=np.float64)

    return measure
