"""Koopman/EDMD warm start (paper App. B, ``app:koopman_warm_start``).

Evidence: exact recovery of a linear plant, lifted LQR = SciPy LQR with a certificate on
the linear plant, held-out prediction and a stabilising constrained policy on the
manipulator (whose certificate is reported honestly), and clear errors for bad input.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import scipy.linalg as sla

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax
import jax.numpy as jnp

from ptirl.basis import Basis, PolynomialBasis
from ptirl.game import Game
from ptirl.plants import LinearPlant, TwoLinkManipulator
from ptirl.warmstart import (
    CertificateError,
    Lifting,
    WarmStart,
    certify,
    closed_loop_rollout,
    collect_excitation_data,
    fit_edmd,
    koopman_warm_start,
    lifted_lqr,
    sample_ball,
    scale_gain,
    warm_start_policy,
    warm_start_weights,
)

A_LIN = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -1.5]])
B_LIN = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
DT = 0.01


def _zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    M = sla.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    return M[:n, :n], M[:n, n:]


def _exact_linear_data(
    A: np.ndarray, B: np.ndarray, n_traj: int, n_steps: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free samples of ``ẋ = Ax + Bu`` with ``u`` held: ``x⁺ = A_d x + B_d u`` exactly."""
    Ad, Bd = _zoh(A, B, DT)
    rng = np.random.default_rng(seed)
    U = rng.uniform(-1.0, 1.0, size=(n_traj, n_steps, B.shape[1]))
    X = np.zeros((n_traj, n_steps + 1, A.shape[0]))
    X[:, 0] = rng.uniform(-1.0, 1.0, size=(n_traj, A.shape[0]))
    for k in range(n_steps):
        X[:, k + 1] = X[:, k] @ Ad.T + U[:, k] @ Bd.T
    return X, U


def _linear_game(u_bar: float = 5.0) -> Game:
    return Game.create(
        u_bar=u_bar, r=1.0, T=np.eye(2), S=np.eye(1), gamma_a=2.0, gamma_d=2.0, Qx=np.eye(3)
    )


# --------------------------------------------------------------------------------------
# Lifting
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class _NoX2(Basis):
    """ψ = [x1, x1·x2]: vanishes at 0 but lacks the state coordinate x2."""

    labels: tuple[str, ...] = ("x1", "x1*x2")
    n_state: int = 2

    def _evaluate(self, x: jax.Array) -> jax.Array:
        return jnp.stack([x[0], x[0] * x[1]])


@dataclasses.dataclass(frozen=True, eq=False)
class _Offset(Basis):
    """ψ = [x1, x2, 1 + x1]: contains the state but ψ(0) ≠ 0."""

    labels: tuple[str, ...] = ("x1", "x2", "1+x1")
    n_state: int = 2

    def _evaluate(self, x: jax.Array) -> jax.Array:
        return jnp.stack([x[0], x[1], 1.0 + x[0]])


@pytest.mark.slow
def test_liftings_contain_the_state_and_vanish_at_origin() -> None:
    poly = Lifting.polynomial(4, (3,))
    assert poly.size == 4 + 20
    np.testing.assert_array_equal(poly.C_x, np.hstack([np.eye(4), np.zeros((4, 20))]))
    rbf = Lifting.rbf(4, 6, radius=1.0, width=0.8, seed=1)
    assert rbf.size == 10
    assert rbf.state_index == (0, 1, 2, 3)
    x = sample_ball(4, 1.5, 50, 0)
    for lift in (poly, rbf, Lifting.identity(4)):
        z = np.asarray(lift(x))
        assert z.dtype == np.float64
        np.testing.assert_array_equal(z @ lift.C_x.T, x)
        np.testing.assert_array_equal(np.asarray(lift(np.zeros(4))), np.zeros(lift.size))


def test_lifting_without_the_state_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"does not contain the state: .*x2"):
        Lifting(_NoX2())
    with pytest.raises(ValueError, match=r"does not contain the state: .*x1, x2"):
        Lifting(PolynomialBasis(2, (2,)))
    with pytest.raises(ValueError, match=r"ψ\(0\) = 0"):
        Lifting(_Offset())
    with pytest.raises(ValueError, match=r"degrees\[i\] = 1 is outside"):
        Lifting.polynomial(2, (1, 3))


# --------------------------------------------------------------------------------------
# EDMD on a linear plant
# --------------------------------------------------------------------------------------


def test_edmd_recovers_linear_plant_to_rounding_error() -> None:
    """Exact ZOH samples, identity lifting, λ = 0: (A, B) to ~1e-13.

    The discrete fit is exact up to rounding (≈ 1e-16 times the data condition number,
    here ≈ 2); the matrix logarithm divides by dt = 0.01, so ≈ 1e-14 is expected and 1e-11
    leaves three orders of margin. The default ridge λ = 1e-10 biases A_K by
    O(λ / (σ_min² dt)), measured ≈ 1e-7.
    """
    X, U = _exact_linear_data(A_LIN, B_LIN, n_traj=4, n_steps=200, seed=0)
    lift = Lifting.identity(3)
    model = fit_edmd(lift, X, U, DT, regularization=0.0)
    assert model.rank == model.n_unknowns == 5
    assert np.max(np.abs(model.A_K - A_LIN)) < 1e-11
    assert np.max(np.abs(model.B_K - B_LIN)) < 1e-11
    assert model.train.state_relative_error < 1e-11
    assert model.logm_roundtrip_error < 1e-13
    for a in (model.A_K, model.B_K, model.A_d, model.B_d):
        assert a.dtype == np.float64
    ridge = fit_edmd(lift, X, U, DT)  # default λ = 1e-10
    assert 0.0 < np.max(np.abs(ridge.A_K - A_LIN)) < 1e-5


def test_simulated_linear_data_recovered_to_rk4_truncation() -> None:
    """collect_excitation_data integrates by RK4 (local error ≈ (h‖A‖)⁵/120 per step)."""
    plant = LinearPlant(A_LIN, B_LIN)
    x0 = sample_ball(3, 1.0, 4, 0)
    data = collect_excitation_data(
        plant, x0, dt=DT, n_steps=200, amplitude=1.0, seed=0, substeps=4, u_bar=5.0
    )
    assert data.X.shape == (4, 201, 3)
    assert data.U.shape == (4, 200, 2)
    assert data.X.dtype == data.U.dtype == np.float64
    assert np.max(np.abs(data.U)) <= 1.0
    assert data.duration == pytest.approx(8.0)
    model = fit_edmd(Lifting.identity(3), data.X, data.U, DT, regularization=0.0)
    assert np.max(np.abs(model.A_K - A_LIN)) < 1e-9
    assert np.max(np.abs(model.B_K - B_LIN)) < 1e-9


@pytest.mark.slow
def test_lifted_lqr_equals_scipy_lqr_and_certificate_holds_on_linear_plant() -> None:
    plant = LinearPlant(A_LIN, B_LIN)
    game = _linear_game()
    basis = PolynomialBasis(3, (2,))
    ws = koopman_warm_start(
        plant,
        basis,
        game,
        omega_radius=1.0,
        n_traj=8,
        horizon=1.0,
        dt=DT,
        seed=0,
        regularization=0.0,
    )
    assert isinstance(ws, WarmStart)
    Q, R = np.eye(3), np.eye(2)
    P = sla.solve_continuous_are(A_LIN, B_LIN, Q, R)
    K_ref = -np.linalg.solve(R, B_LIN.T @ P)
    # Model error ≈ 3e-10 (RK4 data): the gain follows it.
    np.testing.assert_allclose(ws.lqr.K, K_ref, atol=1e-8)
    np.testing.assert_allclose(ws.lqr.P_are, P, atol=1e-8)
    cert = ws.certificate
    assert cert.holds
    assert cert.failures == ()
    assert cert.scale == 1.0
    assert cert.constraint_ratio < 0.95
    assert cert.lyapunov_residual < 1e-12
    assert cert.P_min_eig > 0.0
    assert cert.c_K < 1e-10  # a linear plant is its own Koopman model
    assert cert.lhs < cert.lambda_min_Q
    A_cl = ws.model.A_K + ws.model.B_K @ cert.gain
    res = A_cl.T @ cert.P + cert.P @ A_cl + cert.Q
    assert np.max(np.abs(res)) < 1e-12
    # Critic weights: V̂ = xᵀPx is exactly quadratic, and with s = 1 the policy-cost
    # Lyapunov solution is the Riccati solution.
    assert ws.weight_fit.relative_residual < 1e-12
    W_ref = [P[0, 0], 2 * P[0, 1], 2 * P[0, 2], P[1, 1], 2 * P[1, 2], P[2, 2]]
    np.testing.assert_allclose(ws.weights, W_ref, atol=1e-8)
    # The policy is the linear feedback on Ω.
    x = sample_ball(3, 1.0, 20, 3)
    np.testing.assert_allclose(np.asarray(ws.policy(x)), x @ cert.gain.T, rtol=0, atol=1e-14)
    # Fitting 8, held-out excitation 2 and closed-loop validation 2 trajectories of 1 s.
    assert ws.data_time == pytest.approx(12.0)
    summary = ws.summary()
    json.dumps(summary)
    assert summary["certificate_holds"] is True
    assert ws.weights.dtype == np.float64


# --------------------------------------------------------------------------------------
# The manipulator
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def manipulator_poly() -> tuple[CertificateError, TwoLinkManipulator, Game]:
    """Cubic polynomial lifting, Carleman closure, Ω = {‖x‖ ≤ 1}, ū = 8: certificate fails."""
    plant = TwoLinkManipulator()
    game = Game.paper(lambda_x=7.931245)
    with pytest.raises(CertificateError) as info:
        koopman_warm_start(
            plant,
            PolynomialBasis(4, (2,)),
            game,
            omega_radius=1.0,
            n_traj=40,
            horizon=1.0,
            dt=DT,
            seed=0,
            lifting=Lifting.polynomial(4, (3,)),
            closure="carleman",
            excitation=0.3,
        )
    return info.value, plant, game


@pytest.mark.slow
def test_manipulator_heldout_prediction(
    manipulator_poly: tuple[CertificateError, TwoLinkManipulator, Game],
) -> None:
    """Held-out one-step error relative to the one-step motion: measured 0.032 (≤ 0.06)."""
    err, _, _ = manipulator_poly
    ws = err.warm_start
    assert ws is not None
    pred = ws.prediction
    assert pred.n_samples == 10 * 100
    assert pred.state_relative_error < 0.06
    assert pred.state_rmse < 2e-3  # measured 8.7e-4 (states up to ≈ 3)
    assert ws.model.closure == "carleman"
    assert ws.model.closure_residual < 1e-10


def test_manipulator_policy_stabilises_within_input_bounds(
    manipulator_poly: tuple[CertificateError, TwoLinkManipulator, Game],
) -> None:
    err, plant, game = manipulator_poly
    ws = err.warm_start
    assert ws is not None
    x0 = sample_ball(4, 1.0, 4, 11, boundary_fraction=1.0)  # on the boundary of Ω
    X, U = closed_loop_rollout(plant, ws.policy, x0, dt=DT, n_steps=500)
    norms = np.linalg.norm(X, axis=2)
    assert np.all(norms[:, -1] < 0.1 * norms[:, 0])  # measured ≤ 0.03
    assert np.max(np.abs(U)) < float(game.u_bar[0])
    assert ws.certificate.scale < 1.0  # the LQR gain had to be scaled into U on Ω


def test_manipulator_certificate_reported_as_failing(
    manipulator_poly: tuple[CertificateError, TwoLinkManipulator, Game],
) -> None:
    err, _, _ = manipulator_poly
    assert isinstance(err, ValueError)
    cert = err.certificate
    assert not cert.holds
    assert cert.lhs >= cert.lambda_min_Q
    assert cert.c_K > cert.c_K_allowed
    assert any("2‖P‖c_K" in f for f in cert.failures)
    msg = str(err)
    assert "2‖P‖c_K" in msg
    assert f"{cert.lhs:.4g}" in msg
    assert f"{cert.lambda_min_Q:.4g}" in msg
    assert "proceed_without_certificate" in msg
    assert err.warm_start is not None
    assert err.warm_start.certificate is cert


def test_carleman_closure_removes_spurious_input_driven_modes(
    manipulator_poly: tuple[CertificateError, TwoLinkManipulator, Game],
) -> None:
    """Full EDMD gives the cubic observables an input gain and unstable modes; the closure
    keeps the fitted state rows and makes the observables' block the stable Lie derivative."""
    err, _, _ = manipulator_poly
    ws = err.warm_start
    assert ws is not None
    lift = ws.model.lifting
    full = fit_edmd(lift, ws.data.X, ws.data.U, DT, closure="edmd")
    closed = ws.model
    assert np.max(np.abs(full.B_K[4:])) > 0.1
    assert np.max(np.linalg.eigvals(full.A_K).real) > 0.1
    assert np.max(np.abs(closed.B_K[4:])) == 0.0
    assert np.max(np.linalg.eigvals(closed.A_K).real) < 0.0
    # The discrete state rows reproduce the least-squares fit.
    np.testing.assert_allclose(closed.A_d[:4], full.A_d[:4], atol=1e-12)
    np.testing.assert_allclose(closed.B_d[:4], full.B_d[:4], atol=1e-12)


@pytest.mark.slow
def test_manipulator_identity_lifting_certified_on_small_omega() -> None:
    """On ‖x‖ ≤ 0.3 the identity lifting's certificate holds (c_K ≈ 0.17 < 0.32)."""
    ws = koopman_warm_start(
        TwoLinkManipulator(),
        PolynomialBasis(4, (2,)),
        Game.paper(lambda_x=7.931245),
        omega_radius=0.3,
        n_traj=40,
        horizon=0.5,
        dt=DT,
        seed=0,
        excitation=0.1,
    )
    cert = ws.certificate
    assert cert.holds, cert.failures
    assert cert.lhs < cert.lambda_min_Q
    assert 0.0 < cert.c_K < cert.c_K_allowed


# --------------------------------------------------------------------------------------
# Policy and weights
# --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_policy_is_linear_inside_and_smoothly_saturated_outside() -> None:
    lift = Lifting.identity(2)
    gain = np.array([[-3.0, -1.0]])
    policy = warm_start_policy(lift, gain, 2.0, linear_limit=0.9)
    inside = np.array([[0.3, 0.2], [-0.1, 0.5]])
    np.testing.assert_allclose(np.asarray(policy(inside)), inside @ gain.T, rtol=0, atol=1e-15)
    far = np.array([[1e3, 1e3], [-1e6, 0.0], [0.7, -0.3]])
    u = np.asarray(policy(far))
    assert np.all(np.abs(u) < 2.0)
    assert u.dtype == np.float64
    assert u[0, 0] < 0.0 < u[1, 0]
    # C¹ at the knee |v| = 1.8: derivative 1 on both sides.
    d = jax.grad(lambda s: policy(jnp.array([s, 0.0]))[0])
    np.testing.assert_allclose([d(-0.6 + 1e-9), d(-0.6 - 1e-9)], [-3.0, -3.0], rtol=1e-6)
    assert np.isfinite(np.asarray(jax.jit(policy)(jnp.zeros(2)))).all()


def test_weights_recover_quadratic_form() -> None:
    lift = Lifting.identity(2)
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    fit = warm_start_weights(PolynomialBasis(2, (2,)), lift, P, 1.0, 100, 0)
    np.testing.assert_allclose(fit.weights, [2.0, 1.0, 1.0], atol=1e-12)
    assert fit.relative_residual < 1e-12
    with pytest.raises(ValueError, match="below the 3 critic basis functions"):
        warm_start_weights(PolynomialBasis(2, (2,)), lift, P, 1.0, 2, 0)


# --------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------


def test_too_little_data() -> None:
    X, U = _exact_linear_data(A_LIN, B_LIN, n_traj=1, n_steps=3, seed=0)
    with pytest.raises(ValueError, match=r"too little data: 3 transitions .* 5 unknowns"):
        fit_edmd(Lifting.identity(3), X, U, DT)


def test_rank_deficient_data() -> None:
    # Zero excitation from a single initial state: the inputs never move.
    X, U = _exact_linear_data(A_LIN, B_LIN, n_traj=1, n_steps=100, seed=0)
    Ad, _ = _zoh(A_LIN, B_LIN, DT)
    U0 = np.zeros_like(U)
    X0 = X.copy()
    for k in range(100):
        X0[:, k + 1] = X0[:, k] @ Ad.T
    with pytest.raises(ValueError, match=r"rank-deficient data: u1, u2 is identically zero"):
        fit_edmd(Lifting.identity(3), X0, U0, DT)
    # Both channels driven by the same signal: rank 4 of 5.
    U_same = np.repeat(U[..., :1], 2, axis=-1)
    with pytest.raises(ValueError, match=r"rank-deficient data: .* has rank 4 of 5"):
        fit_edmd(Lifting.identity(3), X, U_same, DT)


@pytest.mark.slow
def test_fit_rejects_bad_shapes_closure_and_negative_real_eigenvalues() -> None:
    X, U = _exact_linear_data(A_LIN, B_LIN, n_traj=2, n_steps=50, seed=0)
    with pytest.raises(ValueError, match=r"U has shape \(2, 49, 2\); expected \(2, 50, 2\)"):
        fit_edmd(Lifting.identity(3), X, U[:, :-1], DT)
    with pytest.raises(ValueError, match="closure = 'bilinear'"):
        fit_edmd(Lifting.identity(3), X, U, DT, closure="bilinear")
    rbf = Lifting.rbf(3, 4, radius=1.0, width=1.0)
    with pytest.raises(ValueError, match="closure='carleman' needs extra observables"):
        fit_edmd(rbf, X, U, DT, closure="carleman")
    # x⁺ = −0.5 x + u: no real logarithm, hence no continuous-time model.
    rng = np.random.default_rng(0)
    Ug = rng.uniform(-1, 1, size=(1, 50, 1))
    Xg = np.zeros((1, 51, 1))
    Xg[0, 0] = 1.0
    for k in range(50):
        Xg[0, k + 1] = -0.5 * Xg[0, k] + Ug[0, k]
    with pytest.raises(ValueError, match="negative real axis"):
        fit_edmd(Lifting.identity(1), Xg, Ug, DT)


def test_excitation_and_chain_arguments_are_checked() -> None:
    plant = LinearPlant(A_LIN, B_LIN)
    with pytest.raises(ValueError, match=r"amplitude = 6 is outside .*\|u_j\| < ū_j"):
        collect_excitation_data(
            plant, np.zeros(3), dt=DT, n_steps=5, amplitude=6.0, seed=0, u_bar=5.0
        )
    with pytest.raises(ValueError, match=r"x0s has shape \(1, 2\)"):
        collect_excitation_data(plant, np.zeros(2), dt=DT, n_steps=5, amplitude=1.0, seed=0)
    game = _linear_game()
    basis = PolynomialBasis(3, (2,))
    common = {"omega_radius": 1.0, "n_traj": 4, "dt": DT, "seed": 0}
    with pytest.raises(ValueError, match=r"horizon = 0\.105 is not a positive multiple"):
        koopman_warm_start(plant, basis, game, horizon=0.105, **common)
    with pytest.raises(ValueError, match="residual_data = 'both'"):
        koopman_warm_start(
            plant,
            basis,
            game,
            horizon=0.5,
            residual_data="both",
            **common,
        )


@pytest.mark.slow
def test_failing_certificate_pieces_and_proceeding() -> None:
    """certify names each failed condition; proceed_without_certificate returns the start."""
    X, U = _exact_linear_data(A_LIN, B_LIN, n_traj=4, n_steps=200, seed=0)
    model = fit_edmd(Lifting.identity(3), X, U, DT, regularization=0.0)
    lqr = lifted_lqr(model, 100.0 * np.eye(3), 0.01 * np.eye(2))
    # A tight input bound forces scaling; a fake large residual breaks the inequality.
    scaling = scale_gain(model, lqr, u_bar=0.5, radius=1.0, n_check=500)
    assert scaling.scale < 1.0
    assert scaling.ratio <= 0.95 + 1e-12
    stats = dataclasses.replace(model.train, c_K=10.0)
    cert = certify(model, lqr, scaling, stats)
    assert not cert.holds
    (failure,) = cert.failures
    assert failure.startswith("2‖P‖c_K = 2·")
    assert "is not < λ_min(Q)" in failure
    with pytest.raises(ValueError, match="Q_z is not positive semidefinite"):
        lifted_lqr(model, -np.eye(3), np.eye(2))
    with pytest.raises(ValueError, match=r"R has shape \(1, 1\); expected \(2, 2\)"):
        lifted_lqr(model, np.eye(3), np.eye(1))
    # The chain: raises by default, returns the uncertified start when asked.
    plant = LinearPlant(A_LIN, B_LIN)
    game = _linear_game(u_bar=0.5)
    kwargs = {"omega_radius": 1.0, "n_traj": 4, "horizon": 0.5, "dt": DT, "seed": 0}
    # λ_min(Q)/‖P‖ ≈ 1e-10, below 2c_K ≈ 2e-7 (the default ridge's bias on a linear plant).
    bad_Q = np.diag([1e-10, 1.0, 1.0])
    with pytest.raises(CertificateError, match="certificate failed") as info:
        koopman_warm_start(plant, PolynomialBasis(3, (2,)), game, lyapunov_Q=bad_Q, **kwargs)
    assert not info.value.certificate.holds
    ws = koopman_warm_start(
        plant,
        PolynomialBasis(3, (2,)),
        game,
        lyapunov_Q=bad_Q,
        proceed_without_certificate=True,
        **kwargs,
    )
    assert not ws.certificate.holds
    assert ws.certificate.Q_choice == "user"
    assert ws.summary()["certificate_holds"] is False
