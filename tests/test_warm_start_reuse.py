"""One warm start shared by preparations with the same inputs (``stages.WarmStart``), the
warm start's own fit law, and a run measured against another deadline (``at_deadline``)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ptirl.experiments.runner import (
    ScenarioError,
    at_deadline,
    build_scenario,
    compute_warm_start,
    prepare_scenario,
    run_prepared,
    warm_start_key,
)
from ptirl.experiments.scenario import Scenario, merged
from tests_support import linear_scenario_dict


def _scenario(**updates: dict[str, Any]) -> Scenario:
    d = linear_scenario_dict()
    d["learner"]["warm_start"] = {"kind": "quadratic-pi", "rounds": 2}
    return Scenario.model_validate(merged(d, updates))


def _same_preparation(a: Any, b: Any) -> None:
    """Bit for bit: the initial weights, the stack and the data time."""
    np.testing.assert_array_equal(np.asarray(a.weights), np.asarray(b.weights))
    np.testing.assert_array_equal(np.asarray(a.stack.omega), np.asarray(b.stack.omega))
    np.testing.assert_array_equal(np.asarray(a.stack.target), np.asarray(b.stack.target))
    assert a.data_time == b.data_time


@pytest.mark.slow
def test_a_reused_warm_start_gives_the_same_preparation() -> None:
    first = prepare_scenario(_scenario())  # warm start, then the bank
    warm = first.reusable_warm_start
    assert warm is not None
    assert warm.data_time == 2 * 60 * 0.05
    # a later protocol step (two PI rounds with another λx) after the same warm start
    later = _scenario(learner={"policy_iterations": 2}, game={"lambda_x": 3.0})
    fresh = prepare_scenario(later)
    reused = prepare_scenario(later, warm_start=warm)
    np.testing.assert_array_equal(warm.weights, fresh.reusable_warm_start.weights)
    _same_preparation(fresh, reused)
    # the PI rounds moved the weights away from the warm start: the test compares something
    assert not np.allclose(np.asarray(reused.weights), warm.weights)


@pytest.mark.slow
def test_the_warm_start_alone_is_the_preparation_s_bit_for_bit() -> None:
    """``compute_warm_start`` skips the data bank after the warm start, nothing else: the
    weights, the generator's state (the later banks draw from it), the plant time and the key
    are the full preparation's, and a preparation from it equals one without it."""
    sc = _scenario(learner={"policy_iterations": 1})
    full = prepare_scenario(sc)
    messages: list[str] = []
    alone = compute_warm_start(sc, progress=messages.append)
    ref = full.reusable_warm_start
    assert ref is not None
    np.testing.assert_array_equal(alone.weights, ref.weights)
    assert alone.rng_state == ref.rng_state
    assert (alone.data_time, alone.key) == (ref.data_time, ref.key)
    assert messages
    assert "2 policy-iteration rounds with λx = 0" in messages[0]
    _same_preparation(full, prepare_scenario(sc, warm_start=alone))
    # the warm start moved the weights from W0: the comparison is not of two untouched starts
    assert not np.allclose(alone.weights, build_scenario(sc).weights)


@pytest.mark.parametrize(
    "learner",
    [{"warm_start": {"kind": "none"}}, {"data": "online", "warm_start": {"kind": "quadratic-pi"}}],
)
def test_the_warm_start_alone_needs_a_bank_warm_start(learner: dict[str, Any]) -> None:
    with pytest.raises(ScenarioError, match="compute_warm_start needs"):
        compute_warm_start(_scenario(learner=learner))


@pytest.mark.slow
def test_the_warm_start_does_not_depend_on_the_online_law() -> None:
    pt = prepare_scenario(_scenario())
    grad = prepare_scenario(_scenario(learner={"law": "gradient", "gain": 100.0}))
    np.testing.assert_array_equal(pt.reusable_warm_start.weights, grad.reusable_warm_start.weights)
    # ... but the later steps do use the scenario's law and cost
    assert warm_start_key(_scenario()) == warm_start_key(
        _scenario(learner={"law": "gradient", "gain": 100.0}, game={"lambda_x": 2.0})
    )
    # nor on the steps after it: the search and the later banks' ball
    later = {"bank": {"radius": 0.5}, "search": {"kind": "finite-difference", "iterations": 3}}
    assert warm_start_key(_scenario()) == warm_start_key(_scenario(learner=later))


@pytest.mark.slow
@pytest.mark.parametrize(
    "changed",
    [
        {"learner": {"bank": {"windows": 61}}},
        {"learner": {"warm_start": {"rounds": 1}}},
        {"learner": {"warm_start": {"radius": 0.5}}},
        {"design": {"deadline": 2.0}, "simulation": {"horizon": 2.0}},  # the fit law's α_c
        {"game": {"Qx": [2.0, 1.0]}},
        {"simulation": {"dt": 5e-4}},
    ],
)
def test_a_warm_start_from_other_inputs_is_refused(changed: dict[str, Any]) -> None:
    warm = prepare_scenario(_scenario()).reusable_warm_start
    other = _scenario(**changed)
    assert warm_start_key(other) != warm.key
    with pytest.raises(ScenarioError, match="warm-start inputs differ"):
        prepare_scenario(other, warm_start=warm)


def test_seed_is_part_of_the_key() -> None:
    d = linear_scenario_dict()
    d["learner"]["warm_start"] = {"kind": "quadratic-pi"}
    a = Scenario.model_validate(d)
    d["seed"] = 12345
    assert warm_start_key(a) != warm_start_key(Scenario.model_validate(d))


@pytest.mark.slow
def test_a_warm_start_for_a_scenario_without_one_is_refused() -> None:
    warm = prepare_scenario(_scenario()).reusable_warm_start
    with pytest.raises(ScenarioError, match="only the 'quadratic-pi' warm start"):
        prepare_scenario(_scenario(learner={"warm_start": {"kind": "none"}}), warm_start=warm)
    none = _scenario(learner={"warm_start": {"kind": "none"}})
    assert prepare_scenario(none).reusable_warm_start is None


@pytest.mark.slow
def test_at_deadline_measures_the_same_run_at_another_deadline() -> None:
    sc = _scenario(simulation={"horizon": 3.0})
    prep = prepare_scenario(sc)
    result = run_prepared(prep)
    later = prepare_scenario(_scenario(design={"deadline": 2.5}, simulation={"horizon": 3.0}))
    moved = at_deadline(result, later.design)
    tr = result.trajectory
    j = int(np.argmin(np.abs(tr.t - 2.5)))
    assert tr.t[j] == pytest.approx(2.5)
    assert moved.metrics["state_norm_at_deadline"] == float(np.linalg.norm(tr.x[j]))
    assert moved.metrics["deadline"] == 2.5
    assert result.metrics["deadline"] == 1.0
    assert moved.metrics["state_norm_at_deadline"] != result.metrics["state_norm_at_deadline"]
    # what does not depend on the deadline is unchanged
    for key in ("max_abs_u", "entry_time", "final_state_norm", "data_collection_time"):
        assert moved.metrics[key] == result.metrics[key]
    assert moved.trajectory is result.trajectory
