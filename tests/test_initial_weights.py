"""The damping-injection start (``learner.initial_weights = "damping"``,
:func:`ptirl.learner.damping_weights`): the fit against the projector computed by QR, the
policy it gives on the manipulator, the scenario option, and the warm start it repairs."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.basis import PolynomialBasis, RBFBasis
from ptirl.experiments import protocol, runner
from ptirl.experiments.references import evaluate_policy
from ptirl.experiments.scenario import BUILTIN, Scenario, updated
from ptirl.game import saddle_policies
from ptirl.learner import damping_weights
from ptirl.studies.paper.config import scenario_for
from tests_support import linear_scenario_dict


def _quadratic_form(basis: PolynomialBasis, w: np.ndarray) -> np.ndarray:
    """The symmetric P with φ(x)ᵀw = xᵀPx, read off the labels ``xi^2`` and ``xi*xj``."""
    n = basis.n_state
    P = np.zeros((n, n))
    for label, value in zip(basis.labels, w, strict=True):
        if "*" in label:
            i, j = (int(t[1:]) - 1 for t in label.split("*"))
            P[i, j] = P[j, i] = value / 2
        else:
            i = int(label[1:].split("^")[0]) - 1
            P[i, i] = value
    return P


@pytest.mark.parametrize(("n", "m"), [(4, 2), (3, 1), (5, 3)])
def test_the_fit_is_the_projector_onto_the_range_of_g0(n: int, m: int) -> None:
    rng = np.random.default_rng(n + m)
    B = rng.standard_normal((n, m))
    basis = PolynomialBasis(n, degrees=(2,))
    w = damping_weights(basis, B, radius=1.0, scale=2.5)
    Q, _ = np.linalg.qr(B)  # an orthonormal basis of range(B), computed independently
    np.testing.assert_allclose(_quadratic_form(basis, w), 2.5 * Q @ Q.T, atol=1e-10)


def test_on_the_manipulator_it_weighs_the_joint_velocities() -> None:
    built = runner.build_scenario(BUILTIN["paper-tp2.2"])
    labels = built.basis.labels
    expected = np.array([1.0 if lab in ("x3^2", "x4^2") else 0.0 for lab in labels])
    np.testing.assert_array_equal(built.weights, expected)  # exact, no rounding noise
    assert built.weights.dtype == np.float64


def test_its_policy_is_damping_injection_through_the_input_map() -> None:
    """u = −ū tanh(R⁻¹M⁻¹q̇/ū): no position feedback, and u·q̇ < 0 near the origin."""
    built = runner.build_scenario(BUILTIN["paper-tp2.2"])
    plant, basis, game = built.plant, built.basis, built.game
    w = jnp.asarray(built.weights)
    rng = np.random.default_rng(3)
    for x in rng.uniform(-0.3, 0.3, size=(20, 4)):
        x = jnp.asarray(x)
        grad_v = basis.jacobian(x).T @ w
        u = np.asarray(
            saddle_policies(grad_v, plant.input_map(x), plant.disturbance_map(x), game).u
        )
        Minv = np.asarray(plant.input_map(x))[2:]
        r, ubar = np.asarray(game.r), np.asarray(game.u_bar)
        np.testing.assert_allclose(
            u, -ubar * np.tanh((Minv.T @ np.asarray(x[2:])) / r / ubar), atol=1e-12
        )
        assert float(u @ np.asarray(x[2:])) < 0.0
    # positions alone give no input
    grad_v = basis.jacobian(jnp.array([0.4, -0.2, 0.0, 0.0])).T @ w
    x = jnp.array([0.4, -0.2, 0.0, 0.0])
    u = saddle_policies(grad_v, plant.input_map(x), plant.disturbance_map(x), game).u
    np.testing.assert_array_equal(np.asarray(u), 0.0)


def test_a_basis_that_cannot_represent_it_warns_with_the_residual() -> None:
    basis = RBFBasis.random_in_ball(4, 8, 2.0, 1.0, 0)
    B = np.vstack([np.zeros((2, 2)), np.eye(2)])
    with pytest.warns(RuntimeWarning, match="relative residual"):
        w = damping_weights(basis, B, radius=1.0)
    assert w.shape == (8,)
    assert np.all(np.isfinite(w))


@pytest.mark.parametrize(
    ("B", "radius", "match"),
    [
        (np.zeros((3, 2)), 1.0, "input_map_at_origin has shape"),
        (np.zeros((4, 2)), 1.0, "finite and nonzero"),
        (np.full((4, 2), np.nan), 1.0, "finite and nonzero"),
        (np.ones((4, 2)), 0.0, "radius"),
        (np.ones((4, 2)), np.inf, "radius"),
    ],
)
def test_bad_inputs_are_refused(B: np.ndarray, radius: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        damping_weights(PolynomialBasis(4, degrees=(2,)), B, radius=radius)


def test_the_scenario_option() -> None:
    assert BUILTIN["paper-tp2.2"].learner.initial_weights == "damping"
    assert BUILTIN["paper-tp10"].learner.initial_weights == "damping"
    d = linear_scenario_dict()
    assert Scenario.model_validate(d).learner.initial_weights == "zero"  # the schema default
    d["learner"]["initial_weights"] = "damping"
    sc = Scenario.model_validate(d)
    built = runner.build_scenario(sc)
    B = np.asarray(built.plant.input_map(jnp.zeros(built.plant.n_state)))
    np.testing.assert_allclose(
        built.weights,
        damping_weights(built.basis, B, radius=sc.learner.warm_start.radius),
        atol=0,
    )
    d["plant"]["params"]["B"] = [[0.0], [0.0]]  # g(0) = 0: nothing to damp
    with pytest.raises(runner.ScenarioError, match='"damping": input_map_at_origin must be'):
        runner.build_scenario(Scenario.model_validate(d))
    d = linear_scenario_dict()
    d["learner"]["initial_weights"] = "dampin"
    with pytest.raises(ValueError, match="initial_weights"):
        Scenario.model_validate(d)
    d["learner"]["initial_weights"] = [0.3]
    with pytest.raises(runner.ScenarioError, match="initial_weights has 1 entries"):
        runner.build_scenario(Scenario.model_validate(d))


def _warm_start_policy_run(seed: int, initial_weights: str) -> np.ndarray:
    """‖x(t)‖ of the warm start's frozen policy from the nominal x0, 4 s, no attack."""
    sc = updated(
        scenario_for(2.2, "warm-start", seed=seed),
        {"learner": {"initial_weights": initial_weights}},
    )
    ws = runner.compute_warm_start(sc)
    built = runner.build_scenario(sc)
    plant = built.plant
    run = evaluate_policy(
        plant,
        built.basis,
        built.game,
        np.asarray(sc.simulation.x0)[None],
        ws.weights,
        attack=protocol._zero(plant.n_input),
        disturbance=protocol._zero(plant.n_disturbance),
        horizon=4.0,
        dt=1e-3,
    )
    return np.linalg.norm(run.x, axis=1)


@pytest.mark.slow
def test_the_damping_start_makes_the_warm_start_admissible_where_zero_does_not() -> None:
    """Seed 8: from W = 0 the warm start's policy leaves Ω (‖x‖ > 4) from the nominal x0;
    from the damping start it stays inside and ends below 0.1 within 4 s without attack."""
    zero = _warm_start_policy_run(8, "zero")
    assert np.max(zero) > 4.0
    damping = _warm_start_policy_run(8, "damping")
    assert np.max(damping) < 4.0
    assert damping[-1] < 0.1


def test_dataclass_round_trip_keeps_the_option() -> None:
    sc = BUILTIN["paper-tp2.2"]
    again = Scenario.model_validate(sc.model_dump())
    assert again.learner.initial_weights == "damping"
