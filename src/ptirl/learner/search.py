"""Policy search on measured closed-loop cost: a model-free learner of the critic weights.

Policy iteration improves ``W`` through the Bellman projection of the basis. When the basis
cannot represent ``V*``, the projected fixed point can be a *worse* policy than the one it
started from: ``docs/results.md`` measures this on the paper's manipulator. This learner
improves ``W`` by what the experiments measure instead: the closed-loop cost

    ``J(W) = mean_i ∫_0^H [Q(x) + U(u)] dt``,   ``u = −ū tanh(½R⁻¹Ū⁻¹ gᵀ∇φᵀW)``,

over a set of controlled experiments from fixed initial states. ``J`` is a sum of the
reinforcement integrals ``ρ`` that IRL measures (``eq:rho``), so it needs the measured state
and input only. The drift ``f`` never enters: the caller supplies ``measure``, which runs the
experiments, and this module sees only the numbers it returns.

The gradient is a central difference with a fixed step in weight units. All ``2N + 1``
closed loops of one gradient go to ``measure`` as one batch, so a simulated plant runs them
vectorised. SciPy's L-BFGS-B takes the steps. ``scipy.optimize.approx_fprime`` is not used
because it calls the objective once per perturbation, and the batch is the point.

The step is not a small number on purpose: the measured ``J`` of a saturated policy is rough
at small scales (input clipping, the held input per step), and a difference over a step of
0.05 sees the slope of the basin rather than of that ripple. Deterministic experiments are
assumed; a real plant's measurement noise would need repeated experiments per point.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize

from ptirl._checks import check_int, check_positive

__all__ = ["SearchResult", "central_difference", "measured_cost_search"]

#: ``measure(W)`` with ``W`` of shape ``(B, N)`` returns the ``B`` measured costs.
Measure = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class SearchResult:
    """The result of :func:`measured_cost_search`.

    ``evaluations`` counts the closed-loop cost measurements (rows given to ``measure``);
    ``history`` holds the measured cost at the start and after each iteration.
    """

    weights: np.ndarray
    start_weights: np.ndarray
    cost: float
    start_cost: float
    iterations: int
    evaluations: int
    converged: bool
    message: str
    history: np.ndarray

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers (no arrays but the weights)."""
        return {
            "start_cost": self.start_cost,
            "cost": self.cost,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "converged": self.converged,
            "message": self.message,
            "weights": [float(v) for v in self.weights],
        }


def _measured(measure: Measure, W: np.ndarray) -> np.ndarray:
    costs = np.asarray(measure(W), dtype=np.float64)
    if costs.shape != (W.shape[0],):
        raise ValueError(
            f"measure returned shape {costs.shape} for {W.shape[0]} weight vectors; "
            f"expected ({W.shape[0]},)"
        )
    if not np.all(np.isfinite(costs)):
        bad = int(np.flatnonzero(~np.isfinite(costs))[0])
        raise ValueError(
            f"measure returned a non-finite cost ({costs[bad]}) for weights {W[bad].tolist()}: "
            "the closed loop of that policy diverged; start from an admissible policy"
        )
    return costs


def central_difference(measure: Measure, w: np.ndarray, step: float) -> tuple[float, np.ndarray]:
    """``(J(w), ∇J(w))`` from one batch ``[w, w + h e_i, w − h e_i]`` of ``2N + 1`` rows."""
    n = w.size
    E = step * np.eye(n)
    J = _measured(measure, np.vstack([w[None], w + E, w - E]))
    return float(J[0]), (J[1 : n + 1] - J[n + 1 :]) / (2.0 * step)


def measured_cost_search(
    measure: Measure,
    w0: Any,
    *,
    step: float = 0.05,
    maxiter: int = 100,
    progress: Callable[[str], None] | None = None,
) -> SearchResult:
    """Critic weights that minimise the measured closed-loop cost, from ``w0``.

    ``measure(W)`` (``W`` of shape ``(B, N)``) must return the measured cost of each row's
    policy. L-BFGS-B with :func:`central_difference` gradients (``step`` in weight units), at
    most ``maxiter`` iterations; ``progress`` gets one line per iteration. The search is local:
    start from an admissible policy (a warm start), and expect the basin it is in.
    """
    w_start = np.asarray(w0, dtype=np.float64)
    if w_start.ndim != 1 or w_start.size == 0 or not np.all(np.isfinite(w_start)):
        raise ValueError(f"w0 must be a non-empty finite vector; got shape {w_start.shape}")
    check_positive("step", step)
    check_int("maxiter", maxiter, low=1)
    say = progress or (lambda msg: None)
    evaluations = 0
    last: dict[bytes, float] = {}

    def fun(w: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal evaluations
        cost, grad = central_difference(measure, w, step)
        evaluations += 2 * w.size + 1
        last[w.tobytes()] = cost
        return cost, grad

    start_cost = fun(w_start)[0]
    history = [start_cost]

    def callback(w: np.ndarray) -> None:
        history.append(last.get(w.tobytes(), math.nan))
        say(
            f"policy search: iteration {len(history) - 1}/{maxiter}, measured J = {history[-1]:.5g}"
        )

    sol = scipy.optimize.minimize(
        fun, w_start, jac=True, method="L-BFGS-B", options={"maxiter": maxiter}, callback=callback
    )
    w = np.asarray(sol.x, dtype=np.float64)
    cost = last[w.tobytes()] if w.tobytes() in last else fun(w)[0]
    if cost > start_cost:  # its line search accepts decreases only; the guarantee is explicit
        w, cost = w_start.copy(), start_cost
    return SearchResult(
        weights=w,
        start_weights=w_start,
        cost=float(cost),
        start_cost=float(start_cost),
        iterations=int(sol.nit),
        evaluations=evaluations,
        converged=bool(sol.success),
        message=str(sol.message),
        history=np.asarray(history, dtype=np.float64),
    )
