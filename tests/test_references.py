"""Model-based references (open-loop optimal inputs) against known-value problems."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ptirl.basis import PolynomialBasis
from ptirl.experiments.references import (
    BestPolicy,
    best_policy_weights,
    evaluate_policy,
    lqr_weights,
    optimal_input,
)
from ptirl.game import Game
from ptirl.plants import LinearPlant, VamvoudakisLewis2010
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


@pytest.mark.slow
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


# --------------------------------------------------------------------------- best policy of a basis


def _vl_game() -> Game:
    return Game.create(
        u_bar=1e3, r=1.0, T=np.eye(1), S=np.eye(1), gamma_a=1e6, gamma_d=1e6, Qx=np.eye(2)
    )


VL_STARTS = np.array([[1.0, -0.5], [-0.6, 0.8], [0.3, 0.9]])


def _vl_best(weights0: np.ndarray, maxiter: int, dt: float = 0.01) -> BestPolicy:
    return best_policy_weights(
        VamvoudakisLewis2010(),
        PolynomialBasis(2, degrees=(2,)),
        _vl_game(),
        VL_STARTS,
        attack=ZeroSignal(1),
        disturbance=ZeroSignal(1),
        horizon=10.0,
        dt=dt,
        weights0=weights0,
        maxiter=maxiter,
    )


@pytest.mark.slow
def test_best_policy_of_the_known_value_problem_is_its_optimal_value() -> None:
    # V* = ½x1² + x2² (W* = [0.5, 0, 1]); the policy reads ∂V/∂x2 = W2 x1 + 2 W3 x2 only
    w_star = np.array([0.5, 0.0, 1.0])
    at_star = _vl_best(w_star, maxiter=1)
    v_star = np.mean(0.5 * VL_STARTS[:, 0] ** 2 + VL_STARTS[:, 1] ** 2)
    # the closed-loop cost of u* from each start is V*(x0) (the tail after 10 s is negligible);
    # the input held per step and the rectangle rule are first order in dt: halving dt halves
    # the error
    evaluated = evaluate_policy(
        VamvoudakisLewis2010(),
        PolynomialBasis(2, degrees=(2,)),
        _vl_game(),
        VL_STARTS,
        w_star,
        attack=ZeroSignal(1),
        disturbance=ZeroSignal(1),
        horizon=10.0,
        dt=0.01,
    )
    assert evaluated.objective_value == pytest.approx(at_star.start_objective, rel=1e-12)
    np.testing.assert_allclose(evaluated.x, at_star.x, rtol=0, atol=1e-12)
    err = abs(at_star.start_objective - v_star)
    err_half = abs(_vl_best(w_star, maxiter=1, dt=0.005).start_objective - v_star)
    assert 1.7 < err / err_half < 2.3
    assert err_half < 5e-3 * v_star
    best = _vl_best(np.array([0.5, 0.4, 1.6]), maxiter=200)
    assert best.start_objective > v_star * 1.001  # the start is measurably worse
    assert best.objective_value <= at_star.start_objective + 1e-6
    np.testing.assert_allclose(best.weights[1:], [0.0, 1.0], atol=2e-2)
    assert best.weights[0] == 0.5  # no gradient: x1² does not enter the policy


def test_lqr_weights_solve_the_riccati_equation_of_the_linearisation() -> None:
    plant = LinearPlant(A=[[0.0, 1.0], [-2.0, -0.3]], B=[[0.0], [1.0]])
    game = Game.create(
        u_bar=1.0, r=0.5, T=np.eye(1), S=np.eye(1), gamma_a=1.0, gamma_d=1.0, Qx=np.diag([3.0, 1.0])
    )
    basis = PolynomialBasis(2, degrees=(2,))  # x1², x1x2, x2²
    w = lqr_weights(plant, basis, game)
    P = np.array([[w[0], w[1] / 2], [w[1] / 2, w[2]]])
    A, B = np.array(plant.A), np.array(plant.B)
    residual = A.T @ P + P @ A - P @ B @ B.T @ P / 0.5 + np.diag([3.0, 1.0])
    assert np.max(np.abs(residual)) < 1e-9
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_best_policy_refuses_mismatched_inputs() -> None:
    kw = {"attack": ZeroSignal(1), "disturbance": ZeroSignal(1), "horizon": 1.0, "dt": 0.1}
    plant, basis, game = VamvoudakisLewis2010(), PolynomialBasis(2, degrees=(2,)), _vl_game()
    with pytest.raises(ValueError, match="x0s has shape"):
        best_policy_weights(plant, basis, game, np.zeros((2, 3)), **kw)
    with pytest.raises(ValueError, match="weights0 has shape"):
        best_policy_weights(plant, basis, game, np.ones((1, 2)), weights0=np.zeros(2), **kw)
    with pytest.raises(ValueError, match="whole number"):
        best_policy_weights(plant, basis, game, np.ones((1, 2)), **dict(kw, horizon=1.05))
    with pytest.raises(ValueError, match="the basis is on 1 states"):
        best_policy_weights(plant, PolynomialBasis(1, degrees=(2,)), game, np.ones((1, 2)), **kw)
