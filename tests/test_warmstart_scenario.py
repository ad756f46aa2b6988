"""``[learner.warm_start] kind = "koopman"`` in a scenario: certificate, data time, policy."""

from __future__ import annotations

import json

import pytest

from ptirl.experiments.runner import ScenarioError, run_scenario
from ptirl.experiments.scenario import BUILTIN, Scenario
from tests_support import linear_scenario_dict


@pytest.mark.slow
def test_linear_plant_koopman_warm_start_runs_and_reports_its_certificate() -> None:
    d = linear_scenario_dict()
    d["learner"]["warm_start"] = {"kind": "koopman", "trajectories": 10}
    res = run_scenario(Scenario.model_validate(d))
    assert res.status == "ok"
    ws = res.metrics["warm_start"]
    assert ws["certificate_holds"] is True
    assert res.metrics["data_collection_time"] >= ws["data_time"] > 0
    json.dumps(res.summary())  # the summary stays JSON-ready


@pytest.mark.slow
def test_manipulator_certificate_failure_stops_before_simulation_unless_asked() -> None:
    d = json.loads(BUILTIN["paper-tp2.2"].model_dump_json())
    d["learner"].update(
        {
            "warm_start": {"kind": "koopman", "trajectories": 20},
            "policy_iterations": 0,
            "bank": {"windows": 200, "radius": 2.0},
        }
    )
    d["simulation"].update({"horizon": 2.2})
    with pytest.raises(ScenarioError, match="proceed_without_certificate"):
        run_scenario(Scenario.model_validate(d))
    d["learner"]["warm_start"]["proceed_without_certificate"] = True
    res = run_scenario(Scenario.model_validate(d))
    assert res.metrics["warm_start"]["certificate_holds"] is False
    assert res.metrics["u_bound_respected"]
    assert res.status == "ok"
