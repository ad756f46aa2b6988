"""The model-based protocol: the drift fit, the learned plant, the deadline objective, Adam,
the sliding basis, the schema and the stage (``[learner.search] kind = "model-based"``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

import ptirl
from ptirl.basis import PolynomialBasis
from ptirl.experiments import build
from ptirl.experiments.batch import SignalParams
from ptirl.experiments.model_based import (
    RandomSignals,
    deadline_objective,
    deadline_share,
    minimise,
)
from ptirl.experiments.protocol import closed_loop_costs, sample_ball
from ptirl.experiments.scenario import updated
from ptirl.game import Game
from ptirl.learner.model import fit_drift, integral_windows, window_residual
from ptirl.plants import ControlAffinePlant, LinearPlant
from ptirl.plants.learned import LearnedPlant
from ptirl.signals import PaperAttack
from ptirl.warmstart.data import collect_excitation_data

import jax  # isort: skip
import jax.numpy as jnp  # isort: skip


class CubicPlant(ControlAffinePlant):
    """``ẋ = A x + c (x1³, 0)`` with ``g = [0; 1]``: a drift inside the span of cubic
    monomials, so the fit must recover it."""

    n_state, n_input, n_disturbance = 2, 1, 1

    def drift(self, x):
        return jnp.array([x[1], -x[0] - 0.5 * x[1] - 0.3 * x[0] ** 3])

    def input_map(self, x):
        return jnp.array([[0.0], [1.0]])

    def disturbance_map(self, x):
        return jnp.array([[0.0], [1.0]])


def _excitation(plant, n=8, seed=0, dt=1e-3, steps=1500):
    x0 = sample_ball(n, plant.n_state, 1.0, np.random.default_rng(seed))
    ex = collect_excitation_data(
        plant, x0, dt=dt, n_steps=steps, amplitude=0.8, seed=seed, freq_band=(0.5, 10.0)
    )
    return [(ex.X, ex.U)]


def _cubic_fit(plant, radius):
    """The cubic-feature fit of ``plant``'s excitation data, trusted in ``‖x‖ <= radius``."""
    feats = PolynomialBasis(2, degrees=(1, 2, 3))
    return fit_drift(feats, plant.input_map, _excitation(plant), dt=1e-3, radius=radius)


# --------------------------------------------------------------------------- the drift fit


def test_fit_recovers_a_drift_in_the_span_of_the_features() -> None:
    plant = CubicPlant()
    feats = PolynomialBasis(2, degrees=(1, 2, 3))
    fit = fit_drift(feats, plant.input_map, _excitation(plant), dt=1e-3, radius=10.0)
    # the true coefficients, column by column, by the features' labels
    truth = np.zeros((feats.size, 2))
    labels = list(feats.labels)
    truth[labels.index("x2"), 0] = 1.0
    truth[labels.index("x1"), 1] = -1.0
    truth[labels.index("x2"), 1] = -0.5
    truth[labels.index("x1^3"), 1] = -0.3
    np.testing.assert_allclose(fit.theta, truth, atol=2e-4)
    assert fit.residual < 1e-4
    # and on other trajectories (held out) the windows are predicted as well
    held = _excitation(plant, seed=5)
    assert window_residual(fit, plant.input_map, held, dt=1e-3) < 1e-4


def test_a_feature_set_that_misses_the_drift_shows_in_the_residual() -> None:
    plant = CubicPlant()
    fit = fit_drift(
        PolynomialBasis(2, degrees=(2,)), plant.input_map, _excitation(plant), dt=1e-3, radius=10
    )
    assert fit.residual > 0.1


def test_windows_subtract_the_known_input_exactly_for_a_linear_plant() -> None:
    """``Y = Δx − ∫ g u``: for ẋ = A x + B u the trapezoid sums give ``Y ≈ A ∫x`` to O(dt²)
    per window, independent of the input."""
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    plant = LinearPlant(A, B, B)
    feats = PolynomialBasis(2, degrees=(1,))
    Aw, Y = integral_windows(feats, plant.input_map, _excitation(plant), dt=1e-3, window=5)
    np.testing.assert_allclose(Y, Aw @ A.T, atol=1e-7)


def test_the_model_is_held_at_the_boundary_of_its_ball() -> None:
    plant = CubicPlant()
    fit = _cubic_fit(plant, radius=1.5)
    far = jnp.array([30.0, -40.0])
    edge = far * (1.5 / 50.0)
    np.testing.assert_allclose(fit.drift(far), fit.drift(edge), rtol=1e-12)
    inside = jnp.array([0.3, -0.2])
    np.testing.assert_allclose(fit.drift(inside), plant.drift(inside), atol=1e-3)


def test_fit_refuses_too_few_windows_and_bad_shapes() -> None:
    plant = CubicPlant()
    data = _excitation(plant, n=1, steps=12)
    with pytest.raises(ValueError, match="data windows"):
        fit_drift(PolynomialBasis(2, degrees=(1, 2, 3)), plant.input_map, data, dt=1e-3, radius=5)
    X, U = data[0]
    with pytest.raises(ValueError, match="expected"):
        integral_windows(
            PolynomialBasis(2, degrees=(1,)), plant.input_map, [(X, U[:, :-1])], dt=1e-3
        )


def test_learned_plant_has_the_fit_and_the_known_maps() -> None:
    plant = CubicPlant()
    fit = _cubic_fit(plant, radius=10.0)
    model = LearnedPlant(fit, plant.input_map, plant.disturbance_map, 2, 1, 1)
    x = jnp.array([0.4, -0.1])
    np.testing.assert_array_equal(model.drift(x), fit.drift(x))
    np.testing.assert_array_equal(model.input_map(x), plant.input_map(x))
    ptirl.plants.validate_plant(model)


# --------------------------------------------------------------------------- the objective


def _lq_problem():
    A = np.array([[0.0, 1.0], [-1.0, 0.5]])  # open-loop unstable
    B = np.array([[0.0], [1.0]])
    plant = LinearPlant(A, B, B)
    basis = PolynomialBasis(2, degrees=(2,))
    game = Game.create(
        u_bar=3.0, r=1.0, T=np.eye(1), S=np.eye(1), gamma_a=5.0, gamma_d=5.0, Qx=np.eye(2)
    )
    return plant, basis, game


@pytest.mark.slow
def test_deadline_objective_with_zero_signals_is_the_measured_cost_with_its_deadline_term() -> None:
    """Zero-amplitude draws: the objective is ``closed_loop_costs`` with the same deadline
    term (another path through the cost), and its gradient matches central differences."""
    plant, basis, game = _lq_problem()
    x0s = sample_ball(3, 2, 1.0, np.random.default_rng(1))
    zero = SignalParams(np.zeros((3, 1, 2)), np.ones((3, 1, 2)), np.zeros((3, 1, 2)), np.zeros(3))
    kw = dict(horizon=2.0, dt=0.01, deadline=1.0, r_x=0.1)
    vg = deadline_objective(plant, basis, game, x0s, zero, zero, deadline_weight=3.0, **kw)
    measure = closed_loop_costs(plant, basis, game, x0s, deadline_weight=3.0, **kw)
    w = np.array([2.0, 0.5, 2.0])
    value, grad = vg(jnp.asarray(w))
    assert float(value) == pytest.approx(float(measure(w)[0]), rel=1e-12)
    h = 1e-6
    fd = [
        (float(measure(w + h * e)[0]) - float(measure(w - h * e)[0])) / (2 * h) for e in np.eye(3)
    ]
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-5)


def test_remat_gives_the_same_objective_and_gradient_and_stores_less() -> None:
    """``remat`` (jax.checkpoint of the loop's step) under non-zero attacks and disturbances:
    the same value, the gradient to rounding, and the compiled objective keeps fewer bytes
    of intermediates (what the option is for, and that ``deadline_objective`` passes it on)."""
    plant, basis, game = _lq_problem()
    rng = np.random.default_rng(2)
    x0s = sample_ball(3, 2, 1.0, rng)
    signals = SignalParams(
        rng.uniform(0.2, 0.6, (3, 1, 2)),
        np.ones((3, 1, 2)) * [1.0, 3.0],
        rng.uniform(0.0, 6.0, (3, 1, 2)),
        np.full(3, 0.3),
    )
    kw = dict(horizon=2.0, dt=0.01, deadline=1.0, r_x=0.1, deadline_weight=3.0)
    w = jnp.array([2.0, 0.5, 2.0])
    plain, remat = (
        deadline_objective(plant, basis, game, x0s, signals, signals, remat=r, **kw)
        for r in (False, True)
    )
    value, grad = plain(w)
    rvalue, rgrad = remat(w)
    assert float(rvalue) == pytest.approx(float(value), rel=1e-14)
    np.testing.assert_allclose(np.asarray(rgrad), np.asarray(grad), rtol=1e-12, atol=1e-14)
    stats = [f.lower(w).compile().memory_analysis() for f in (plain, remat)]
    if any(m is None for m in stats):  # "None if unavailable" (jax.stages.Compiled)
        pytest.skip("this JAX build reports no memory analysis")
    assert stats[1].temp_size_in_bytes < stats[0].temp_size_in_bytes / 2


def test_the_search_passes_its_remat_setting_to_the_objective(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from ptirl.experiments import model_based

    seen = []

    def objective(*args, remat, **kw):
        seen.append(remat)
        return lambda w: (jnp.sum(w * w), 2 * w)

    monkeypatch.setattr(model_based, "deadline_objective", objective)
    plant, basis, game = _lq_problem()
    draws = (np.zeros((1, 2)), None, None)
    for remat in (False, True):
        spec = _scenario(remat=remat, iterations=1).learner.search
        model_based.optimise_policy(
            plant, basis, game, draws, np.ones(3), spec, deadline=2.2, r_x=0.04
        )
    assert seen == [False, True]


def test_adam_finds_the_minimum_of_a_quadratic() -> None:
    target = np.array([1.0, -2.0, 0.5])

    def vg(w):
        d = w - target
        return jnp.sum(d * d * jnp.array([1.0, 10.0, 100.0])), 2 * d * jnp.array([1.0, 10.0, 100.0])

    res = minimise(vg, np.zeros(3), maxiter=2000, step=0.01)
    np.testing.assert_allclose(res.x, target, atol=1e-3)
    assert res.fun < res.start_fun


def test_adam_backs_off_from_a_non_finite_region() -> None:
    """The minimum (w = 1) lies where the objective is NaN (w > 0.5): the search must end at
    the boundary, with a bounded number of failed evaluations (it halves its step after each
    one instead of stepping into the region again)."""
    calls = {"bad": 0}

    def vg(w):
        if float(w[0]) > 0.5:
            calls["bad"] += 1
            return jnp.asarray(jnp.nan), jnp.full(1, jnp.nan)
        return jnp.sum((w - 1.0) ** 2), 2 * (w - 1.0)

    res = minimise(vg, np.zeros(1), maxiter=300, step=0.05)
    assert math.isfinite(res.fun)
    assert 0.45 < res.x[0] <= 0.5
    # each failure halves the step: about log2(0.05 / 1e-16) ≈ 50 of them at most, where a
    # search that repeated its step would fail on every return to the boundary (> 100)
    assert calls["bad"] <= 55


def test_deadline_share_counts_trajectories_inside_after_the_deadline() -> None:
    t = np.arange(11) * 0.1
    inside = np.stack([np.exp(-5 * t), np.zeros(11)], axis=1)  # ‖x(0.6)‖ = 0.05
    outside = inside.copy()
    outside[-1, 0] = 1.0
    X = np.stack([inside, outside])
    assert deadline_share(X, 0.1, 0.6, 0.06) == 0.5
    assert deadline_share(X, 0.1, 0.3, 0.06) == 0.0


def test_random_signals_respect_their_bound() -> None:
    nominal = PaperAttack()
    sig = RandomSignals(nominal, 2.0)
    p = sig.draw(50, np.random.default_rng(0))
    bound = np.linalg.norm(np.sum(np.abs(p.amplitudes), axis=2), axis=1)
    assert np.all(bound <= 2.0 * (1 + 1e-12))
    assert np.all(bound >= 0.25 * 2.0 * (1 - 1e-12))


# --------------------------------------------------------------------------- schema, basis


def _scenario(**search):
    sc = ptirl.load_scenario("paper-tp2.2")
    return updated(
        sc,
        {
            "basis": {"norm_powers": [1.0, 1.5], "sliding_factors": [1.0, 2.0]},
            "learner": {
                "warm_start": {"kind": "none"},
                "policy_iterations": 0,
                "search": {"kind": "model-based", **search},
            },
        },
    )


def test_sliding_basis_from_the_deadline() -> None:
    sc = _scenario()
    built = build.build_scenario(sc)
    assert built.basis.size == 16
    assert sc.design.n_basis == 16  # the schema counts the cones as the builder does
    slope = build.sliding_slope(sc)
    T_X = build.design_for(sc.design).T_X
    assert slope == pytest.approx(math.log(2.0 / 0.04) / T_X, rel=1e-12)
    # the cone of s1 = v1 + c q1 vanishes on the surface and grows off it
    cones = build.sliding_cones(sc, 4)
    on = np.array([1.0, 0.0, -slope, 0.0])
    assert float(cones(on)[0]) == pytest.approx(0.0, abs=1e-12)
    assert float(cones(np.array([1.0, 0.0, 0.0, 0.0]))[0]) == pytest.approx(
        math.sqrt(slope**2 + 0.03**2) - 0.03, rel=1e-12
    )


def test_sliding_basis_needs_an_even_state() -> None:
    sc = updated(
        ptirl.load_scenario("paper-tp2.2"),
        {"basis": {"sliding_factors": [1.0]}},
    )
    with pytest.raises(build.ScenarioError, match="even size"):
        build.sliding_cones(sc, 3)


def test_model_based_schema() -> None:
    with pytest.raises(ValueError, match="excitation_band"):
        _scenario(excitation_band=[10.0, 1.0])
    with pytest.raises(ValueError, match=r"learner\.data = 'bank'"):
        updated(_scenario(), {"learner": {"data": "online"}})
    with pytest.raises(ValueError, match="excitation_amplitude"):
        _scenario(excitation_amplitude=1.5)
    with pytest.raises(ValueError, match="model_degrees"):
        _scenario(model_degrees=[1, 1])
    with pytest.raises(ValueError, match="tail"):
        _scenario(tail=1.001)
    with pytest.raises(ValueError, match="sliding_factors"):
        updated(_scenario(), {"basis": {"sliding_factors": [1.0, 1.0]}})


# --------------------------------------------------------------------------- the stage


@pytest.mark.slow
def test_the_stage_acts_with_the_found_weights_and_charges_its_plant_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The stage optimises on the learned model only (never on the real plant), charges every
    experiment, and leaves the found weights acting for the whole run."""
    from ptirl.experiments import model_based

    seen = []
    real_optimise, real_lqr = model_based.optimise_policy, model_based.lqr_weights

    def optimise(plant, *a, **kw):
        seen.append(type(plant))
        return real_optimise(plant, *a, **kw)

    def lqr(plant, *a, **kw):
        seen.append(type(plant))
        return real_lqr(plant, *a, **kw)

    monkeypatch.setattr(model_based, "optimise_policy", optimise)
    monkeypatch.setattr(model_based, "lqr_weights", lqr)
    sc = _scenario(
        rounds=2,
        iterations=3,
        starts=2,
        rollouts=2,
        excitation_trajectories=4,
        model_degrees=[1, 2, 3],
    )
    sc = updated(sc, {"learner": {"bank": {"windows": 250}}, "simulation": {"horizon": 3.0}})
    prep = ptirl.prepare(sc)
    info = prep.policy_search
    assert len(info["rounds"]) == 2
    # excitation 4 × 2 s, 2 rounds × 2 experiments × (T_p + 2) s
    assert info["plant_time_s"] == pytest.approx(4 * 2.0 + 2 * 2 * 4.2, rel=1e-9)
    assert np.asarray(prep.weights).tolist() == info["weights"]
    assert info["weights"] != info["start_weights"]
    assert math.isfinite(info["rounds"][1]["held_out_residual"])
    assert prep.controller.initial_policy is not None
    assert prep.controller.initial_policy_until == math.inf
    assert seen == [LearnedPlant] * 3  # the LQR start and two rounds, all on the model
    x = jnp.array([0.3, -0.2, 0.1, 0.4])
    np.testing.assert_array_equal(
        prep.controller.initial_policy(x), prep.controller.policy(jnp.asarray(prep.weights), x)[0]
    )


class _Drawn(Exception):
    """Stops a preparation at its first optimisation, with the training draws."""


@pytest.mark.slow
def test_the_nominal_start_replaces_the_first_nominal_draws_training_starts_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from ptirl.experiments import model_based
    from ptirl.experiments.run import RunFailed

    def optimise(plant, basis, game, draws, *a, **kw):
        raise _Drawn(jax.tree.map(np.asarray, draws))

    monkeypatch.setattr(model_based, "optimise_policy", optimise)
    drawn = {}
    for nominal, count in ((False, 3), (True, 1), (True, 3)):
        sc = _scenario(
            starts=5, excitation_trajectories=4, nominal_start=nominal, nominal_draws=count
        )
        sc = updated(sc, {"learner": {"bank": {"windows": 250}}})
        with pytest.raises(RunFailed) as failed:
            ptirl.prepare(sc)
        cause = failed.value.__cause__
        assert isinstance(cause, _Drawn), cause
        drawn[nominal, count] = cause.args[0]
    x_rand, a_rand, d_rand = drawn[False, 3]  # nominal_draws alone changes nothing
    assert not np.any(np.all(x_rand == np.asarray(sc.simulation.x0), axis=1))
    for count in (1, 3):
        x_nom, a_nom, d_nom = drawn[True, count]
        np.testing.assert_array_equal(x_nom[:count], np.tile(sc.simulation.x0, (count, 1)))
        np.testing.assert_array_equal(x_nom[count:], x_rand[count:])
        for got, want in ((a_nom, a_rand), (d_nom, d_rand)):
            for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
                np.testing.assert_array_equal(g, w)
    # each nominal draw has its own attack: the signals of the first draws differ
    assert not np.allclose(jax.tree.leaves(a_rand)[0][0], jax.tree.leaves(a_rand)[0][1])


def test_nominal_draws_cannot_exceed_the_training_draws() -> None:
    with pytest.raises(ValidationError, match="nominal_draws = 9 exceeds starts = 8"):
        _scenario(starts=8, nominal_start=True, nominal_draws=9)
    assert _scenario(starts=8, nominal_draws=9).learner.search.nominal_draws == 9  # unused


def test_the_example_scenario_is_the_model_based_protocol() -> None:
    from pathlib import Path

    path = Path(__file__).parent.parent / "examples" / "model-based.toml"
    sc = ptirl.load_scenario(str(path))
    assert sc.learner.search.kind == "model-based"
    assert sc.basis.sliding_factors == [1.0, 2.0]
    assert build.build_scenario(sc).basis.size == 16
    from ptirl.experiments.scenario import scenario_to_toml
    from ptirl.studies.paper import scenario_for

    expected = updated(
        scenario_for(2.2, "model-based"),
        {"name": sc.name, "description": sc.description},
    )
    assert sc == expected
    assert scenario_to_toml(sc) in path.read_text(encoding="utf-8"), "regenerate the example"
