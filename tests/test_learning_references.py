"""Learning asserted by outcomes on problems with known answers.

* The linear-quadratic zero-sum game: the learned weights equal the stabilising solution of
  the game algebraic Riccati equation (SciPy).
* The known-value problem of Vamvoudakis & Lewis (2010): ``W* = [0.5, 0, 1]``.

Both use the package's own data protocol (bank of windows with the off-policy correction,
policy iteration) and its two-power critic law; nothing here is model-based except the
reference answers.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax.numpy as jnp

from ptirl.basis import PolynomialBasis
from ptirl.experiments.protocol import policy_iteration
from ptirl.game import Game
from ptirl.learner import IRLController, PredefinedTimeCritic
from ptirl.plants import LinearPlant, VamvoudakisLewis2010


def _probe(t: jnp.ndarray) -> jnp.ndarray:
    # pre-activation units: with ū = 1e3 this is an input of about ±3
    return 0.003 * jnp.array([jnp.sin(7.3 * t) + jnp.sin(23.1 * t + 1.0)])


def _controller(plant, game, basis) -> IRLController:
    return IRLController(
        basis=basis,
        game=game,
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=PredefinedTimeCritic(gain=1e4),
        dt=1e-3,
        window_steps=50,
        probe=_probe,
        off_policy="full",
    )


def _quadratic_weights(P: np.ndarray) -> np.ndarray:
    """Weights of xᵀPx on the basis [x1², x1x2, x2²]."""
    return np.array([P[0, 0], 2 * P[0, 1], P[1, 1]])


@pytest.mark.slow
def test_lq_zero_sum_game_matches_game_riccati_equation() -> None:
    A = np.array([[0.0, 1.0], [-1.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    E = np.array([[0.0], [0.5]])
    r, t_w, s_w, ga, gd = 1.0, 1.0, 1.0, 3.0, 3.0
    plant = LinearPlant(A=A, B=B, E=E)
    game = Game.create(
        u_bar=np.array([1e3]),
        r=np.array([r]),
        T=np.array([[t_w]]),
        S=np.array([[s_w]]),
        gamma_a=ga,
        gamma_d=gd,
        Qx=np.eye(2),
        lambda_x=0.0,
        kappa1=0.0,
        kappa2=0.0,
        p_low=0.5,
        p_high=1.5,
    )
    # Game ARE: AᵀP + PA + Q − P B R⁻¹ Bᵀ P + P B (γa² T)⁻¹ Bᵀ P + P E (γd² S)⁻¹ Eᵀ P = 0
    P = sla.solve_continuous_are(
        A, np.hstack([B, B, E]), np.eye(2), np.diag([r, -(ga**2) * t_w, -(gd**2) * s_w])
    )
    basis = PolynomialBasis(2, degrees=(2,))
    w, _, history = policy_iteration(
        plant,
        _controller(plant, game, basis),
        jnp.zeros(3),
        rounds=6,
        k=30,
        n_windows=120,
        radius=1.0,
        rng=np.random.default_rng(0),
    )
    want = _quadratic_weights(P)
    # Tolerance: trapezoidal ρ and the window's Δφ are exact to O(dt²) ≈ 1e-6 relative;
    # U(u) = r u² (1 + O(u²/ū²)) with |u| < 5 and ū = 1e3.
    np.testing.assert_allclose(np.asarray(w), want, rtol=2e-4, atol=2e-4)
    # policy iteration converged (the last two rounds agree) and the first round did not
    # already have the answer (the test can fail).
    assert np.max(np.abs(history[-1] - history[-2])) < 1e-5
    assert np.max(np.abs(history[0] - want)) > 1e-2


def test_known_value_problem_vamvoudakis_lewis() -> None:
    plant = VamvoudakisLewis2010()
    big = 1e6  # no adversary: γ_a, γ_d so large that â, d̂ vanish
    game = Game.create(
        u_bar=np.array([1e3]),
        r=np.array([1.0]),
        T=np.eye(1),
        S=np.eye(1),
        gamma_a=big,
        gamma_d=big,
        Qx=np.eye(2),
        lambda_x=0.0,
        kappa1=0.0,
        kappa2=0.0,
        p_low=0.5,
        p_high=1.5,
    )
    basis = PolynomialBasis(2, degrees=(2,))
    w0 = jnp.array([0.3, 0.0, 1.5])  # an admissible start (W = 0 is not: the plant is unstable)
    w, _, _ = policy_iteration(
        plant,
        _controller(plant, game, basis),
        w0,
        rounds=6,
        k=30,
        n_windows=120,
        radius=1.0,
        rng=np.random.default_rng(1),
    )
    np.testing.assert_allclose(np.asarray(w), [0.5, 0.0, 1.0], atol=2e-4)


@pytest.mark.parametrize("bad", [np.zeros(3)])
def test_policy_iteration_needs_a_critic(bad: np.ndarray) -> None:
    from dataclasses import replace

    plant = VamvoudakisLewis2010()
    game = Game.create(
        u_bar=np.array([1e3]),
        r=np.array([1.0]),
        T=np.eye(1),
        S=np.eye(1),
        gamma_a=1e6,
        gamma_d=1e6,
        Qx=np.eye(2),
        lambda_x=0.0,
        kappa1=0.0,
        kappa2=0.0,
        p_low=0.5,
        p_high=1.5,
    )
    ctrl = replace(_controller(plant, game, PolynomialBasis(2, degrees=(2,))), critic=None)
    with pytest.raises(ValueError, match="critic"):
        policy_iteration(
            plant,
            ctrl,
            jnp.asarray(bad),
            rounds=1,
            k=5,
            n_windows=10,
            radius=1.0,
            rng=np.random.default_rng(0),
        )
