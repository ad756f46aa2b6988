"""``[learner.search] kind = "finite-difference"``: the search, its data time, the policy."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
from pydantic import ValidationError

from ptirl.experiments.runner import run_scenario
from ptirl.experiments.scenario import Scenario, format_validation_error
from tests_support import linear_scenario_dict

SEARCH = {
    "kind": "finite-difference",
    "iterations": 40,
    "starts": 8,
    "horizon": 10.0,
    "dt": 0.01,
    "step": 0.01,
}


def _scenario(learner: dict | None = None, **search: object) -> Scenario:
    """The linear scenario with the search of ``SEARCH | search`` (``iterations = 0``: none)."""
    d = linear_scenario_dict()
    table = SEARCH | search
    d["learner"].update(learner or {})
    d["learner"]["search"] = table if table["iterations"] else {"kind": "none"}
    return Scenario.model_validate(d)


@pytest.mark.slow
def test_search_reaches_the_riccati_policy_and_that_policy_acts() -> None:
    res = run_scenario(_scenario())
    assert res.status == "ok"
    ps = res.metrics["policy_search"]
    assert ps["cost"] < ps["start_cost"]  # measured improvement from W0 = 0 (u = 0)
    # λx = 0 and ū = 50 ≫ |u|: the optimum is LQR; the policy reads ∂V/∂x2 = W1 x1 + 2 W2 x2
    d = linear_scenario_dict()
    A = np.array(d["plant"]["params"]["A"])
    B = np.array(d["plant"]["params"]["B"])
    P = scipy.linalg.solve_continuous_are(A, B, np.eye(2), np.eye(1))
    w = np.array(ps["weights"])
    np.testing.assert_allclose(w[1:], [2 * P[0, 1], P[1, 1]], rtol=2e-2)
    # the searched policy is the applied one (learner.search.until unset: the whole run)
    x, u = res.trajectory.x, res.trajectory.u
    for j in (0, len(u) // 2):
        s = (w[1] * x[j, 0] + 2 * w[2] * x[j, 1]) / (2 * 1.0 * 50.0)
        assert u[j, 0] == pytest.approx(-50.0 * np.tanh(s), rel=1e-9, abs=1e-12)
    # every experiment is charged to the data time
    assert ps["plant_time_s"] == ps["evaluations"] * 8 * 10.0
    assert res.metrics["data_collection_time"] > ps["plant_time_s"]
    json.dumps(res.summary())


@pytest.mark.slow
def test_until_hands_over_to_the_critic() -> None:
    res = run_scenario(_scenario(until=0.0, iterations=2))
    w = np.array(res.metrics["policy_search"]["weights"])
    x, u = res.trajectory.x, res.trajectory.u
    s = (w[1] * x[0, 0] + 2 * w[2] * x[0, 1]) / 100.0
    assert abs(u[0, 0] + 50.0 * np.tanh(s)) > 1e-6  # the critic's (probed) policy acts at t = 0
    # after the probing ends (T_E < horizon) the applied input is the critic's policy û
    assert res.trajectory.t[-2] > res.design.T_E
    assert u[-1, 0] == res.trajectory.u_learned[-1, 0]


@pytest.mark.parametrize(
    ("learner", "match"),
    [
        ({"learner": {"data": "online"}}, "needs learner.data = 'bank'"),
        ({"horizon": 1.005}, "whole number of learner.search.dt"),
        ({"starts": 0}, "learner.search.starts"),
    ],
)
def test_inconsistent_search_settings_are_refused(learner: dict, match: str) -> None:
    with pytest.raises(ValidationError) as info:
        _scenario(**learner)
    assert match in format_validation_error(info.value)  # the user's key path, in one line


@pytest.mark.slow
def test_deadline_term_buys_a_faster_loop_after_the_deadline() -> None:
    # the design promises ‖x(t)‖ <= r_x for t >= T_p; with the term in its measured objective
    # the search trades cost for a loop that is smaller after T_p on fresh starts too
    from ptirl.experiments.protocol import closed_loop_costs, sample_ball
    from ptirl.experiments.runner import prepare_scenario

    plain = run_scenario(_scenario(iterations=20))
    charged = run_scenario(_scenario(iterations=20, deadline_weight=10.0))
    assert plain.metrics["policy_search"]["deadline_weight"] == 0.0
    assert charged.metrics["policy_search"]["deadline_weight"] == 10.0
    prep = prepare_scenario(_scenario(iterations=0))
    plant, basis, game = prep.plant, prep.basis, prep.controller.game
    starts = sample_ball(32, 2, 2.0, np.random.default_rng(123))  # not the search's own
    common = {"horizon": 10.0, "dt": 0.01, "deadline": 1.0, "r_x": 0.04}
    cost = closed_loop_costs(plant, basis, game, starts, **common)
    with_term = closed_loop_costs(plant, basis, game, starts, **common, deadline_weight=1.0)
    W = np.array(
        [plain.metrics["policy_search"]["weights"], charged.metrics["policy_search"]["weights"]]
    )
    j, total = cost(W), with_term(W)
    term = total - j
    assert term[1] < 0.8 * term[0]  # the deadline is met better ...
    assert j[1] > j[0]  # ... at a price in the game's cost, which the plain search minimises


def test_negative_or_infinite_deadline_weights_are_refused() -> None:
    for bad in (-1.0, float("inf")):
        with pytest.raises(ValidationError) as info:
            _scenario(deadline_weight=bad)
        assert "learner.search.deadline_weight" in format_validation_error(info.value)
