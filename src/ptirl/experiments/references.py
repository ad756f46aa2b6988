"""Model-based references: what the deadline allows, computed *with* the drift ``f``.

These are **not learners**. They use the plant model, and the attack and disturbance known in
advance, to answer one question of the reproduction: when a learned controller misses
``‖x(T_p)‖ < r_x``, is that the physics (no input with ``|u| < ū`` can do it), the critic's
basis (no weights of it give a policy that does), or the learning?

Two open-loop optimal-control problems over a piecewise-constant input
``u_k = ū ⊙ tanh(v_k)`` (so ``|u| < ū`` holds by construction), held for ``hold`` seconds and
integrated by classical RK4 with ``substeps`` steps per hold:

``"terminal"``
    minimise ``‖x(T_p)‖²``: the best any admissible input can do at the deadline.
``"cost"``
    minimise ``∫_0^H [Q(x) + U(u)] dt`` with the game's ``Q`` (the design's ``λx``) and ``U``,
    the attack and disturbance acting as the known signals (they are not players here): the
    trajectory the game's own running cost asks for.

A third reference asks what the critic's *policy class* allows: :func:`best_policy_weights`
optimises the weights ``W`` of a basis directly, so that the saddle policy
``u = −ū tanh(½R⁻¹Ū⁻¹ gᵀ∇φᵀW)`` (the only policy a critic of that basis can produce) minimises
the same cost in closed loop. A learner that converged to the best weights of its basis would
do this well; one that does worse is limited by learning, one that cannot do better by the
basis.

The gradient comes from ``jax.value_and_grad`` through the RK4 scan, the optimiser is SciPy's
L-BFGS-B. The problems are non-convex; L-BFGS-B finds a local optimum, which is an *upper
bound* on the best achievable ``‖x(T_p)‖`` (and on ``J*``): enough to show that a claim is
reachable, never that it is not.

The closed loops are :func:`ptirl.simulate.closed_loop` (the simulator's loop and RK4 step)
with a held input or a static policy, because they must be differentiable end to end and
carry no learner state; the policy reference uses
:func:`ptirl.experiments.protocol.closed_loop_program`, which holds the input over each step
of ``dt`` like the simulator does.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import ptirl._jax  # noqa: F401  (float64)
from ptirl._checks import check_int, check_positive
from ptirl.experiments.protocol import closed_loop_program, sample_ball, start_states
from ptirl.game import Game, control_penalty, state_penalty
from ptirl.plants.base import ControlAffinePlant
from ptirl.simulate import Sample, closed_loop, held_input

__all__ = [
    "BestPolicy",
    "OptimalInput",
    "PolicyRun",
    "best_policy_weights",
    "evaluate_policy",
    "lqr_weights",
    "optimal_input",
]

Objective = Literal["terminal", "cost"]


class _Path:
    """Norms of a sampled path: ``t`` (samples), ``x`` (one row per sample), ``u``."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray

    def state_norm_at(self, time_s: float) -> float:
        """``‖x(time_s)‖`` at the nearest sample."""
        i = int(np.argmin(np.abs(self.t - time_s)))
        return float(np.linalg.norm(self.x[i]))

    @property
    def state_norm(self) -> np.ndarray:
        """``‖x(t_j)‖`` at the samples."""
        return np.asarray(np.linalg.norm(self.x, axis=1))

    @property
    def max_abs_u(self) -> float:
        """``max_{j,l} |u_{j,l}|``."""
        return float(np.max(np.abs(self.u)))


@dataclass(frozen=True)
class OptimalInput(_Path):
    """The result of :func:`optimal_input`: the input, its trajectory and the optimiser's report.

    ``t`` and ``x`` are on the RK4 grid (``len(t) = n_holds · substeps + 1``); ``u`` holds one
    row per hold interval. ``objective_value`` is ``‖x(T)‖²`` or ``J``.
    """

    objective: str
    horizon: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    objective_value: float
    iterations: int
    converged: bool
    message: str
    wall_time_s: float


def _open_loop_program(
    plant: ControlAffinePlant,
    attack: Callable[[Any], jax.Array],
    disturbance: Callable[[Any], jax.Array],
    u_bar: jax.Array,
    n_holds: int,
    hold: float,
    substeps: int,
    running: Callable[[jax.Array, jax.Array], jax.Array] | None,
) -> Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]:
    """``(x0, v) -> (x on the RK4 grid, ∫ running dt)`` for ``u_k = ū tanh(v_k)``."""
    h = hold / substeps

    def cost_rate(x: jax.Array, u: jax.Array) -> jax.Array:
        return jnp.zeros(()) if running is None else running(x, u)

    def trapezoid(acc: jax.Array, s: Sample) -> tuple[jax.Array, jax.Array, Any, jax.Array]:
        # trapezoidal rule for the running cost on the RK4 grid
        acc = acc + 0.5 * h * (cost_rate(s.x, s.u) + cost_rate(s.x_next, s.u))
        return acc, s.x_next, s.state_next, s.x_next

    def per_hold(carry: tuple[jax.Array, jax.Array, jax.Array], v: jax.Array) -> Any:
        x, t, acc = carry
        res = closed_loop(
            plant,
            held_input(u_bar * jnp.tanh(v)),
            x,
            dt=h,
            n_samples=substeps,
            attack=attack,
            disturbance=disturbance,
            t0=t,
            clock="sum",
            monitor=trapezoid,
            monitor0=acc,
        )
        return (res.x, res.t, res.monitor), res.records

    def program(x0: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array]:
        init = (x0, jnp.zeros(()), jnp.zeros(()))
        (_, _, acc), xs = jax.lax.scan(per_hold, init, v)
        xs = jnp.concatenate([x0[None], xs.reshape(n_holds * substeps, -1)])
        return xs, acc

    return program


def optimal_input(
    plant: ControlAffinePlant,
    x0: Any,
    *,
    u_bar: Any,
    attack: Callable[[Any], jax.Array],
    disturbance: Callable[[Any], jax.Array],
    horizon: float,
    objective: Objective = "terminal",
    game: Game | None = None,
    hold: float = 0.01,
    substeps: int = 5,
    maxiter: int = 3000,
    v0: np.ndarray | None = None,
) -> OptimalInput:
    """Open-loop optimal input on ``[0, horizon]`` for ``objective`` (module docstring).

    ``horizon`` must be a whole number of ``hold`` intervals (``T_p`` for ``"terminal"``).
    ``game`` (required for ``"cost"``) supplies ``Q(x)`` and ``U(u)``. ``v0``: initial
    pre-activations, shape ``(n_holds, m)`` (default 0, i.e. ``u = 0``).
    """
    check_positive("horizon", horizon)
    check_positive("hold", hold)
    check_int("substeps", substeps, low=1)
    check_int("maxiter", maxiter, low=1)
    n_holds = round(horizon / hold)
    if n_holds < 1 or not math.isclose(n_holds * hold, horizon, rel_tol=1e-9):
        raise ValueError(
            f"horizon = {horizon:g} s is not a whole number of hold = {hold:g} s intervals"
        )
    if objective not in ("terminal", "cost"):
        raise ValueError(f"objective = {objective!r}; allowed: 'terminal' or 'cost'")
    if objective == "cost" and game is None:
        raise ValueError("objective = 'cost' needs the game (its Q(x) and U(u))")
    m = plant.n_input
    ub = jnp.broadcast_to(jnp.asarray(u_bar, dtype=jnp.float64), (m,))
    x0 = jnp.asarray(x0, dtype=jnp.float64)
    if x0.shape != (plant.n_state,):
        raise ValueError(f"x0 has shape {x0.shape}; the plant has {plant.n_state} states")

    running = None
    if objective == "cost":
        assert game is not None
        g = game

        def running(x: jax.Array, u: jax.Array) -> jax.Array:
            return state_penalty(x, g) + control_penalty(u, g)

    program = _open_loop_program(plant, attack, disturbance, ub, n_holds, hold, substeps, running)

    def loss(v: jax.Array) -> jax.Array:
        xs, acc = program(x0, v)
        return jnp.sum(xs[-1] ** 2) if objective == "terminal" else acc

    value_and_grad = jax.jit(jax.value_and_grad(loss))

    def fun(flat: np.ndarray) -> tuple[float, np.ndarray]:
        val, grad = value_and_grad(jnp.asarray(flat.reshape(n_holds, m)))
        return float(val), np.asarray(grad, dtype=np.float64).ravel()

    start = np.zeros((n_holds, m)) if v0 is None else np.asarray(v0, dtype=np.float64)
    if start.shape != (n_holds, m):
        raise ValueError(f"v0 has shape {start.shape}; expected ({n_holds}, {m})")
    t0 = time.perf_counter()
    sol = scipy.optimize.minimize(
        fun,
        start.ravel(),
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": maxiter, "ftol": 0.0, "gtol": 1e-14, "maxcor": 30},
    )
    wall = time.perf_counter() - t0
    v = jnp.asarray(sol.x.reshape(n_holds, m))
    xs, acc = jax.jit(program)(x0, v)
    xs_np = np.asarray(xs)
    value = float(np.sum(xs_np[-1] ** 2)) if objective == "terminal" else float(acc)
    return OptimalInput(
        objective=objective,
        horizon=float(horizon),
        t=np.linspace(0.0, n_holds * hold, n_holds * substeps + 1),
        x=xs_np,
        u=np.asarray(ub * jnp.tanh(v)),
        objective_value=value,
        iterations=int(sol.nit),
        converged=bool(sol.success),
        message=str(sol.message),
        wall_time_s=wall,
    )


@dataclass(frozen=True)
class PolicyRun(_Path):
    """The saddle policy of critic weights in closed loop (:func:`evaluate_policy`).

    ``t``, ``x`` and ``u`` are the closed loop from the first initial state over the horizon
    (``x`` on the samples, ``u`` held per step); ``objective_value`` is the mean cost
    ``∫_0^H [Q(x) + U(u)] dt`` over the initial states.
    """

    weights: np.ndarray
    horizon: float
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    objective_value: float


@dataclass(frozen=True)
class BestPolicy(PolicyRun):
    """The result of :func:`best_policy_weights`: a :class:`PolicyRun` at the optimised weights,
    with the start (``start_weights``, ``start_objective``) and the optimiser's report."""

    start_weights: np.ndarray
    start_objective: float
    iterations: int
    converged: bool
    message: str
    wall_time_s: float


def lqr_weights(
    plant: ControlAffinePlant,
    basis: Any,
    game: Game,
    *,
    radius: float = 1.0,
    n_points: int = 2000,
    seed: int = 0,
) -> np.ndarray:
    """Weights whose ``Wᵀφ`` fits the LQR value ``xᵀPx`` of the linearisation at 0.

    ``P`` solves the Riccati equation of ``(A, B) = plant.linearization()`` with ``Qx`` and
    ``R = diag(r)`` (SciPy); the fit is least squares on ``n_points`` states uniform in the
    ball of ``radius``. A model-based, basis-independent start for :func:`best_policy_weights`.
    """
    import scipy.linalg

    A, B = plant.linearization()
    P = scipy.linalg.solve_continuous_are(A, B, np.asarray(game.Qx), np.diag(np.asarray(game.r)))
    X = sample_ball(n_points, plant.n_state, radius, np.random.default_rng(seed))
    Phi = np.asarray(basis(X))
    target = np.einsum("ij,jk,ik->i", X, P, X)
    return np.asarray(np.linalg.lstsq(Phi, target, rcond=None)[0], dtype=np.float64)


def _weights(name: str, weights: Any, basis: Any) -> np.ndarray:
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (basis.size,):
        raise ValueError(f"{name} has shape {w.shape}; the basis has {basis.size}")
    return w


def _policy_run(
    closed_loop: Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array, jax.Array]],
    n_steps: int,
    dt: float,
    w: np.ndarray,
    X0: jax.Array,
) -> PolicyRun:
    """All starts at once; the path of the first one and the mean cost."""
    xs, us, costs = jax.jit(jax.vmap(closed_loop, in_axes=(None, 0)))(jnp.asarray(w), X0)
    return PolicyRun(
        weights=w,
        horizon=float(n_steps * dt),
        t=np.arange(n_steps + 1) * dt,
        x=np.asarray(xs[0]),
        u=np.asarray(us[0]),
        objective_value=float(jnp.mean(costs)),
    )


def evaluate_policy(
    plant: ControlAffinePlant,
    basis: Any,
    game: Game,
    x0s: Any,
    weights: Any,
    *,
    attack: Callable[[Any], jax.Array],
    disturbance: Callable[[Any], jax.Array],
    horizon: float,
    dt: float = 2e-3,
) -> PolicyRun:
    """The closed loop of the saddle policy of ``weights`` and its mean cost over ``x0s``.

    The same closed loop and cost as :func:`best_policy_weights`, at given weights (e.g. the
    learned ones), so their costs compare on one problem. Uses f.
    """
    n_steps, closed_loop = closed_loop_program(plant, basis, game, attack, disturbance, horizon, dt)
    X0 = start_states(x0s, plant.n_state)
    return _policy_run(closed_loop, n_steps, dt, _weights("weights", weights, basis), X0)


def best_policy_weights(
    plant: ControlAffinePlant,
    basis: Any,
    game: Game,
    x0s: Any,
    *,
    attack: Callable[[Any], jax.Array],
    disturbance: Callable[[Any], jax.Array],
    horizon: float,
    dt: float = 2e-3,
    weights0: Any = None,
    maxiter: int = 300,
) -> BestPolicy:
    """Critic weights whose saddle policy minimises the game's cost in closed loop.

    Minimises the mean over the rows of ``x0s`` of ``∫_0^H [Q(x) + U(u)] dt`` for
    ``u = saddle_policies(∇φ(x)ᵀW, g(x), k(x), game).u`` held over each step of ``dt``, RK4,
    the attack and disturbance acting as the given signals. Starts at ``weights0`` (default
    :func:`lqr_weights`). Uses f: a reference for what the basis allows, not a learner.
    """
    check_int("maxiter", maxiter, low=1)
    n_steps, closed_loop = closed_loop_program(plant, basis, game, attack, disturbance, horizon, dt)
    X0 = start_states(x0s, plant.n_state)
    w_start = (
        lqr_weights(plant, basis, game)
        if weights0 is None
        else _weights("weights0", weights0, basis)
    )

    def loss(w: jax.Array) -> jax.Array:
        return jnp.mean(jax.vmap(lambda x0: closed_loop(w, x0)[2])(X0))

    value_and_grad = jax.jit(jax.value_and_grad(loss))

    def fun(flat: np.ndarray) -> tuple[float, np.ndarray]:
        val, grad = value_and_grad(jnp.asarray(flat))
        return float(val), np.asarray(grad, dtype=np.float64)

    start_value = fun(w_start)[0]
    t0 = time.perf_counter()
    sol = scipy.optimize.minimize(
        fun, w_start, jac=True, method="L-BFGS-B", options={"maxiter": maxiter}
    )
    wall = time.perf_counter() - t0
    run = _policy_run(closed_loop, n_steps, dt, np.asarray(sol.x, dtype=np.float64), X0)
    return BestPolicy(
        weights=run.weights,
        start_weights=w_start,
        horizon=run.horizon,
        t=run.t,
        x=run.x,
        u=run.u,
        objective_value=float(sol.fun),
        start_objective=float(start_value),
        iterations=int(sol.nit),
        converged=bool(sol.success),
        message=str(sol.message),
        wall_time_s=wall,
    )
