"""Layer 4: the fixed-step, float64, JAX-compiled closed-loop simulator.

The plant ``ẋ = f(x) + g(x)(u + a) + k(x)d`` is integrated with classical RK4 over each
sample interval while the controller's input is held (zero-order hold); the attack ``a(t)``
and disturbance ``d(t)`` are continuous signals evaluated at the RK4 stage times. Only this
module evaluates the drift ``f``. The loop is one ``lax.scan`` inside ``jax.jit``.

:func:`make_simulator` compiles once for a given plant, controller, signals, step and
horizon and returns a function of ``(x0, controller_state)`` that can be called again (or
``vmap``-ed over initial states) without recompiling.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import ptirl._jax  # noqa: F401  (float64)
from ptirl._checks import check_positive
from ptirl.learner.controller import ControllerState, IRLController
from ptirl.plants.base import ControlAffinePlant

Signal = Callable[[jnp.ndarray], jnp.ndarray]


class StepRecord(NamedTuple):
    """Per-sample outputs of the compiled loop."""

    x: jnp.ndarray
    u: jnp.ndarray
    u_learned: jnp.ndarray
    a: jnp.ndarray
    d: jnp.ndarray
    weights: jnp.ndarray
    residual: jnp.ndarray
    sigma_min: jnp.ndarray
    cond: jnp.ndarray
    cost_rate: jnp.ndarray
    omega: jnp.ndarray
    target: jnp.ndarray
    window_valid: jnp.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A simulated run: arrays over the sample times ``t`` (length ``n_steps + 1``).

    ``weights[j]`` are the critic weights *after* the update at ``t[j]``; ``u[j]`` is the
    input held over ``[t[j], t[j+1])``.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_learned: np.ndarray
    a: np.ndarray
    d: np.ndarray
    weights: np.ndarray
    residual: np.ndarray
    sigma_min: np.ndarray
    cond: np.ndarray
    cost_rate: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        """The fields as a name -> array dict (for ``np.savez``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def state_norm(self) -> np.ndarray:
        """``‖x(t_j)‖`` at every sample, shape ``(n_steps + 1,)``."""
        return np.linalg.norm(self.x, axis=1)


def _rk4(
    rhs: Callable[[jnp.ndarray, jnp.ndarray], jnp.ndarray], t: jnp.ndarray, x: jnp.ndarray, h: float
) -> jnp.ndarray:
    k1 = rhs(t, x)
    k2 = rhs(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = rhs(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = rhs(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def make_simulator(
    plant: ControlAffinePlant,
    controller: IRLController,
    *,
    attack: Signal,
    disturbance: Signal,
    n_steps: int,
) -> Callable[[jnp.ndarray, ControllerState], tuple[ControllerState, StepRecord]]:
    """Compile the closed loop for ``n_steps`` samples of length ``controller.dt``.

    Returns ``run(x0, state0) -> (final_state, records)`` where ``records`` has a leading
    axis of length ``n_steps + 1`` (the samples ``t_0 … t_n``).
    """
    h = check_positive("dt", controller.dt)

    def loop(x0: jnp.ndarray, state0: ControllerState) -> tuple[ControllerState, StepRecord]:
        def body(carry: tuple[jnp.ndarray, ControllerState], j: jnp.ndarray) -> Any:
            x, cstate = carry
            t = j * h
            cstate, out = controller.step(cstate, t, x)
            u = out.u

            def rhs(tau: jnp.ndarray, z: jnp.ndarray) -> jnp.ndarray:
                return (
                    plant.drift(z)
                    + plant.input_map(z) @ (u + attack(tau))
                    + plant.disturbance_map(z) @ disturbance(tau)
                )

            x_next = _rk4(rhs, t, x, h)
            rec = StepRecord(
                x=x,
                u=u,
                u_learned=out.u_learned,
                a=attack(t),
                d=disturbance(t),
                weights=cstate.weights,
                residual=out.residual,
                sigma_min=out.sigma_min,
                cond=out.cond,
                cost_rate=out.cost_rate,
                omega=out.omega,
                target=out.target,
                window_valid=out.window_valid,
            )
            return (x_next, cstate), rec

        (_, final), recs = jax.lax.scan(
            body, (jnp.asarray(x0, dtype=jnp.float64), state0), jnp.arange(n_steps + 1)
        )
        return final, recs

    return jax.jit(loop)


def simulate(
    plant: ControlAffinePlant,
    controller: IRLController,
    x0: Any,
    state0: ControllerState,
    *,
    attack: Signal,
    disturbance: Signal,
    t_final: float,
) -> tuple[ControllerState, Trajectory]:
    """Run the closed loop from ``x0`` over ``[0, t_final]`` (``t_final/dt`` samples)."""
    check_positive("t_final", t_final)
    n_steps = round(t_final / controller.dt)
    run = make_simulator(plant, controller, attack=attack, disturbance=disturbance, n_steps=n_steps)
    final, recs = run(jnp.asarray(x0, dtype=jnp.float64), state0)
    return final, to_trajectory(recs, controller.dt)


def to_trajectory(recs: StepRecord, dt: float) -> Trajectory:
    """Convert the compiled loop's records to a NumPy :class:`Trajectory`."""
    n = recs.x.shape[0]
    return Trajectory(
        t=np.arange(n) * dt,
        x=np.asarray(recs.x),
        u=np.asarray(recs.u),
        u_learned=np.asarray(recs.u_learned),
        a=np.asarray(recs.a),
        d=np.asarray(recs.d),
        weights=np.asarray(recs.weights),
        residual=np.asarray(recs.residual),
        sigma_min=np.asarray(recs.sigma_min),
        cond=np.asarray(recs.cond),
        cost_rate=np.asarray(recs.cost_rate),
    )
