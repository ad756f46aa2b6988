"""Measured-cost policy search (``ptirl.learner.search``) against known minimisers."""

from __future__ import annotations

import numpy as np
import pytest

from ptirl.basis import PolynomialBasis
from ptirl.experiments.protocol import closed_loop_costs
from ptirl.game import Game
from ptirl.learner.search import central_difference, measured_cost_search
from ptirl.plants import VamvoudakisLewis2010

A = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]])
C = np.array([1.0, -2.0, 0.5])


class Bowl:
    """``J(W) = (W − c)ᵀA(W − c) + 3``, recording the batch size of every call."""

    def __init__(self) -> None:
        self.batches: list[int] = []

    def __call__(self, W: np.ndarray) -> np.ndarray:
        self.batches.append(W.shape[0])
        D = W - C
        return np.einsum("bi,ij,bj->b", D, A, D) + 3.0


def test_search_finds_the_minimiser_of_a_quadratic_bowl() -> None:
    bowl = Bowl()
    lines: list[str] = []
    res = measured_cost_search(bowl, np.zeros(3), step=0.3, maxiter=50, progress=lines.append)
    # central differences are exact for a quadratic at any step
    np.testing.assert_allclose(res.weights, C, atol=1e-6)
    assert res.cost == pytest.approx(3.0, abs=1e-10)
    assert res.start_cost == pytest.approx(C @ A @ C + 3.0)
    assert res.converged
    assert set(bowl.batches) == {2 * 3 + 1}  # one batch per gradient, all 2N + 1 closed loops
    assert res.evaluations == 7 * len(bowl.batches)
    assert len(lines) == res.iterations == len(res.history) - 1
    assert np.all(np.diff(res.history) <= 1e-12)  # every accepted iterate is measured lower
    assert res.weights.dtype == np.float64


def test_search_finds_the_rosenbrock_minimum() -> None:
    def rosen(W: np.ndarray) -> np.ndarray:
        return 100.0 * (W[:, 1] - W[:, 0] ** 2) ** 2 + (1.0 - W[:, 0]) ** 2

    res = measured_cost_search(rosen, np.array([-1.2, 1.0]), step=1e-5, maxiter=500)
    np.testing.assert_allclose(res.weights, [1.0, 1.0], atol=1e-4)


def test_central_difference_error_is_second_order() -> None:
    def cubic(W: np.ndarray) -> np.ndarray:
        return W[:, 0] ** 3 + 2.0 * W[:, 0] * W[:, 1] ** 2

    w = np.array([0.7, -0.4])
    exact = np.array([3 * 0.7**2 + 2 * 0.16, 4 * 0.7 * -0.4])
    errs = [np.linalg.norm(central_difference(cubic, w, h)[1] - exact) for h in (0.1, 0.05)]
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=1e-6)


def test_search_never_returns_a_worse_policy_than_its_start() -> None:
    res = measured_cost_search(Bowl(), C.copy(), step=0.1, maxiter=5)
    np.testing.assert_allclose(res.weights, C, atol=1e-12)
    assert res.cost <= res.start_cost


@pytest.mark.parametrize(
    ("measure", "w0", "kwargs", "match"),
    [
        (lambda W: np.zeros(2), np.zeros(3), {}, "measure returned shape"),
        (lambda W: np.full(W.shape[0], np.nan), np.zeros(3), {}, "non-finite cost"),
        (Bowl(), np.zeros((2, 2)), {}, "non-empty finite vector"),
        (Bowl(), np.array([0.0, np.inf, 0.0]), {}, "non-empty finite vector"),
        (Bowl(), np.zeros(3), {"step": 0.0}, "step"),
        (Bowl(), np.zeros(3), {"maxiter": 0}, "maxiter"),
    ],
)
def test_bad_inputs_are_refused_with_a_clear_message(measure, w0, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        measured_cost_search(measure, w0, **kwargs)


# ------------------------------------------- measured closed-loop cost of a known-value problem


def _vl_measure(dt: float = 0.01):
    game = Game.create(
        u_bar=1e3, r=1.0, T=np.eye(1), S=np.eye(1), gamma_a=1e6, gamma_d=1e6, Qx=np.eye(2)
    )
    starts = np.array([[1.0, -0.5], [-0.6, 0.8], [0.3, 0.9]])
    measure = closed_loop_costs(
        VamvoudakisLewis2010(), PolynomialBasis(2, degrees=(2,)), game, starts, horizon=10.0, dt=dt
    )
    return measure, float(np.mean(0.5 * starts[:, 0] ** 2 + starts[:, 1] ** 2))


@pytest.mark.slow
def test_measured_cost_of_the_optimal_policy_is_its_value() -> None:
    # V* = ½x1² + x2², W* = [0.5, 0, 1]: the closed-loop cost of u* from x0 is V*(x0)
    measure, v_star = _vl_measure()
    w_star = np.array([0.5, 0.0, 1.0])
    err = abs(measure(w_star)[0] - v_star)
    err_half = abs(_vl_measure(0.005)[0](w_star)[0] - v_star)
    assert 1.7 < err / err_half < 2.3  # input held per step: first order in dt
    assert err_half < 5e-3 * v_star
    W = np.array([w_star, [0.5, 0.4, 1.6]])
    both = measure(W)
    assert both[0] == pytest.approx(measure(W[0])[0], rel=1e-13)  # rows are independent
    assert both[1] > both[0] * 1.001
    with pytest.raises(ValueError, match="columns"):
        measure(np.zeros((1, 2)))


def test_search_on_measured_cost_finds_the_known_optimal_weights() -> None:
    measure, _ = _vl_measure()
    res = measured_cost_search(measure, np.array([0.5, 0.4, 1.6]), step=0.01, maxiter=100)
    assert res.cost < res.start_cost
    np.testing.assert_allclose(res.weights[1:], [0.0, 1.0], atol=2e-2)
    assert res.weights[0] == 0.5  # x1² does not enter the policy: no measured slope


# ------------------------------------------------ the measured deadline term (deadline-search)


def _linear_deadline_measure(dt: float, **deadline):
    """A stable linear plant under W = 0 (u = 0): ``x(t) = e^{At} x0`` is known in closed form."""
    from ptirl.plants.linear import LinearPlant

    plant = LinearPlant(A=np.array([[-0.8, 1.0], [-1.0, -0.8]]), B=np.array([[0.0], [1.0]]))
    game = Game.create(
        u_bar=5.0, r=1.0, T=np.eye(1), S=np.eye(1), gamma_a=3.0, gamma_d=3.0, Qx=np.eye(2)
    )
    starts = np.array([[1.0, -0.5], [0.2, 0.9]])
    basis = PolynomialBasis(2, degrees=(2,))
    measure = closed_loop_costs(plant, basis, game, starts, horizon=4.0, dt=dt, **deadline)
    return measure, plant, starts


@pytest.mark.slow
def test_deadline_term_matches_quadrature_of_the_known_trajectory() -> None:
    from scipy.integrate import quad
    from scipy.linalg import expm

    beta, T_p, H, r_x = 10.0, 2.2, 4.0, 0.04
    _, plant, starts = _linear_deadline_measure(0.01)
    A = np.asarray(plant.A)

    def rate(t: float, x0: np.ndarray) -> float:
        z = np.linalg.norm(expm(A * t) @ x0) / r_x
        return float(np.log1p(z * z))

    exact = beta * float(
        np.mean([quad(rate, T_p, H, args=(x0,), limit=200, epsabs=1e-12)[0] for x0 in starts])
    )
    ends = beta * float(np.mean([rate(T_p, x0) + rate(H, x0) for x0 in starts]))
    assert exact > 10.0  # the state is still outside r_x after T_p: the term matters
    w0 = np.zeros((1, 3))  # u = 0: the trajectory is e^{At} x0
    errs = []
    for dt in (0.01, 0.005):
        plain = _linear_deadline_measure(dt)[0](w0)[0]
        charged = _linear_deadline_measure(dt, deadline=T_p, r_x=r_x, deadline_weight=beta)[0]
        term = float(charged(w0)[0] - plain)
        # the rectangle rule over the samples t_k in [T_p, H], both ends included, is the
        # trapezoid rule plus dt (f(T_p) + f(H)) / 2: take that off and O(dt²) is left
        errs.append(abs(term - 0.5 * dt * ends - exact))
        assert abs(term - exact) < dt * ends  # the raw sum is first-order close
    assert errs[1] < 1e-5 * exact
    assert 3.5 < errs[0] / errs[1] < 4.5  # second order once the ends are corrected


@pytest.mark.slow
def test_deadline_term_is_absent_at_zero_weight_and_after_the_horizon() -> None:
    W = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.7]])
    plain = _linear_deadline_measure(0.01)[0](W)
    zero = _linear_deadline_measure(0.01, deadline=2.2, r_x=0.04, deadline_weight=0.0)[0](W)
    late = _linear_deadline_measure(0.01, deadline=5.0, r_x=0.04, deadline_weight=10.0)[0](W)
    np.testing.assert_array_equal(zero, plain)  # bit for bit: β = 0 is the paper's objective
    np.testing.assert_array_equal(late, plain)  # T_p after the experiments' end: empty term
    on = _linear_deadline_measure(0.01, deadline=2.2, r_x=0.04, deadline_weight=10.0)[0](W)
    assert np.all(on > plain + 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"deadline_weight": -1.0, "deadline": 2.2, "r_x": 0.04}, "deadline_weight"),
        ({"deadline_weight": float("nan"), "deadline": 2.2, "r_x": 0.04}, "deadline_weight"),
        ({"deadline_weight": 1.0}, "needs the deadline and r_x"),
        ({"deadline_weight": 1.0, "deadline": 2.2, "r_x": 0.0}, "r_x"),
    ],
)
def test_deadline_term_refuses_bad_settings(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        _linear_deadline_measure(0.01, **kwargs)
