"""Model-based references (open-loop optimal inputs) against known-value problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptirl.experiments.references import optimal_input
from ptirl.game import Game
from ptirl.plants import LinearPlant
from ptirl.signals import FunctionSignal, ZeroSignal

INTEGRATOR = LinearPlant(A=[[0.0]], B=[[1.0]], E=[[1.0]])


def _terminal(u_bar: float, attack: float, horizon: float = 2.0) -> float:
    ref = optimal_input(
        INTEGRATOR,
        [1.0],
        u_bar=u_bar,
        attack=FunctionSignal(lambda t: attack * np.ones(1), dim=1),
        disturbance=ZeroSignal(1),
        horizon=horizon,
        hold=0.05,
        substeps=2,
    )
    assert ref.max_abs_u < u_bar  # |u| < ū by construction
    return float(abs(ref.x[-1, 0]))


@pytest.mark.parametrize(
    ("u_bar", "attack"),
    [(0.3, 0.0), (0.3, 0.1), (0.2, -0.05)],
)
def test_terminal_optimum_of_a_saturated_integrator(u_bar: float, attack: float) -> None:
    # ẋ = u + a, |u| < ū, x(0) = 1: the best reachable |x(T)| is 1 + aT − ūT (full braking)
    exact = 1.0 + attack * 2.0 - u_bar * 2.0
    assert exact > 0.1
    got = _terminal(u_bar, attack)
    assert got >= exact - 1e-9  # nothing beats full braking
    assert got - exact < 1e-3


def test_terminal_optimum_reaches_the_origin_when_it_is_reachable() -> None:
    assert _terminal(1.0, 0.0) < 1e-6


def _lq_cost(hold: float, horizon: float = 3.0) -> tuple[float, np.ndarray]:
    game = Game.create(
        u_bar=100.0, r=1.0, T=[[1.0]], S=[[1.0]], gamma_a=1.0, gamma_d=1.0, Qx=[[1.0]]
    )
    ref = optimal_input(
        INTEGRATOR,
        [1.0],
        u_bar=100.0,
        attack=ZeroSignal(1),
        disturbance=ZeroSignal(1),
        horizon=horizon,
        objective="cost",
        game=game,
        hold=hold,
        substeps=4,
    )
    return ref.objective_value, ref.x[:, 0]


def test_cost_optimum_matches_the_finite_horizon_riccati_value() -> None:
    # ẋ = u, ∫_0^H x² + u² dt: p(t) = tanh(H − t), so J* = tanh(H) x0²; U(u) = r u² (1 + O(u²/ū²))
    exact = math.tanh(3.0)
    coarse, _ = _lq_cost(0.04)
    fine, x = _lq_cost(0.02)
    assert abs(fine - exact) < 1e-3 * exact
    # a piecewise-constant input is a restriction: its cost is above J* and falls with the hold
    assert coarse >= fine >= exact - 1e-6
    # the optimal state is x(t) = cosh(H − t)/cosh(H) (Riccati feedback u = −tanh(H − t) x)
    t = np.linspace(0.0, 3.0, len(x))
    assert np.max(np.abs(x - np.cosh(3.0 - t) / np.cosh(3.0))) < 2e-3


def test_results_are_float64_and_the_grid_is_consistent() -> None:
    ref = optimal_input(
        INTEGRATOR,
        [1.0],
        u_bar=1.0,
        attack=ZeroSignal(1),
        disturbance=ZeroSignal(1),
        horizon=1.0,
        hold=0.1,
        substeps=3,
        maxiter=5,
    )
    assert ref.x.dtype == np.float64
    assert ref.u.dtype == np.float64
    assert ref.x.shape == (31, 1)
    assert ref.t.shape == (31,)
    assert ref.u.shape == (10, 1)
    assert ref.t[-1] == pytest.approx(1.0)
    assert ref.state_norm_at(1.0) == pytest.approx(abs(ref.x[-1, 0]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"horizon": 1.05, "hold": 0.1}, "whole number"),
        ({"objective": "cost"}, "needs the game"),
        ({"objective": "energy"}, "allowed: 'terminal' or 'cost'"),
        ({"x0": [1.0, 2.0]}, "x0 has shape"),
        ({"v0": np.zeros((3, 1))}, "v0 has shape"),
    ],
)
def test_bad_inputs_are_refused_with_a_clear_message(kwargs: dict, match: str) -> None:
    args = {
        "x0": [1.0],
        "u_bar": 1.0,
        "attack": ZeroSignal(1),
        "disturbance": ZeroSignal(1),
        "horizon": 1.0,
        "hold": 0.1,
    }
    args.update(kwargs)
    x0 = args.pop("x0")
    with pytest.raises(ValueError, match=match):
        optimal_input(INTEGRATOR, x0, **args)
