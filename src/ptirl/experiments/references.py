"""Model-based references: what the deadline allows, computed *with* the drift ``f``.

These are **not learners**. They use the plant model, and the attack and disturbance known in
advance, to answer one question of the reproduction: when a learned controller misses
``‖x(T_p)‖ < r_x``, is that the physics (no input with ``|u| < ū`` can do it) or the learning?

Two open-loop optimal-control problems over a piecewise-constant input
``u_k = ū ⊙ tanh(v_k)`` (so ``|u| < ū`` holds by construction), held for ``hold`` seconds and
integrated by classical RK4 with ``substeps`` steps per hold:

``"terminal"``
    minimise ``‖x(T_p)‖²``: the best any admissible input can do at the deadline.
``"cost"``
    minimise ``∫_0^H [Q(x) + U(u)] dt`` with the game's ``Q`` (the design's ``λx``) and ``U``,
    the attack and disturbance acting as the known signals (they are not players here): the
    trajectory the game's own running cost asks for.

The gradient comes from ``jax.value_and_grad`` through the RK4 scan, the optimiser is SciPy's
L-BFGS-B. The problems are non-convex; L-BFGS-B finds a local optimum, which is an *upper
bound* on the best achievable ``‖x(T_p)‖`` (and on ``J*``): enough to show that a claim is
reachable, never that it is not.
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
from ptirl.game import Game, control_penalty, state_penalty
from ptirl.plants.base import ControlAffinePlant

__all__ = ["OptimalInput", "optimal_input"]

Objective = Literal["terminal", "cost"]


@dataclass(frozen=True)
class OptimalInput:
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

    def state_norm_at(self, time_s: float) -> float:
        """``‖x(time_s)‖`` at the nearest grid time."""
        i = int(np.argmin(np.abs(self.t - time_s)))
        return float(np.linalg.norm(self.x[i]))

    @property
    def state_norm(self) -> np.ndarray:
        """``‖x(t_j)‖`` on the RK4 grid."""
        return np.asarray(np.linalg.norm(self.x, axis=1))

    @property
    def max_abs_u(self) -> float:
        """``max_{k,l} |u_{k,l}|``."""
        return float(np.max(np.abs(self.u)))


def _rk4_program(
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

    def rhs(x: jax.Array, u: jax.Array, t: jax.Array) -> jax.Array:
        return plant.dynamics(x, u, attack(t), disturbance(t))

    def cost_rate(x: jax.Array, u: jax.Array) -> jax.Array:
        return jnp.zeros(()) if running is None else running(x, u)

    def sub(carry: tuple[jax.Array, jax.Array, jax.Array], u: jax.Array) -> Any:
        x, t, acc = carry
        k1 = rhs(x, u, t)
        k2 = rhs(x + 0.5 * h * k1, u, t + 0.5 * h)
        k3 = rhs(x + 0.5 * h * k2, u, t + 0.5 * h)
        k4 = rhs(x + h * k3, u, t + h)
        x_new = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        # trapezoidal rule for the running cost on the same grid
        acc = acc + 0.5 * h * (cost_rate(x, u) + cost_rate(x_new, u))
        return (x_new, t + h, acc), x_new

    def per_hold(carry: tuple[jax.Array, jax.Array, jax.Array], v: jax.Array) -> Any:
        u = u_bar * jnp.tanh(v)
        return jax.lax.scan(lambda c, _: sub(c, u), carry, None, length=substeps)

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

    program = _rk4_program(plant, attack, disturbance, ub, n_holds, hold, substeps, running)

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
