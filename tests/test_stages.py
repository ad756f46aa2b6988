"""The data protocol as stages: which stages a scenario's ``[learner]`` table gives, and what
the fold says when a stage stops."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
import pytest

from ptirl.experiments import stages
from ptirl.experiments.build import build_scenario
from ptirl.experiments.scenario import BUILTIN, Scenario, merged
from tests_support import linear_scenario_dict


def _names(sc: Scenario, **kwargs: Any) -> list[str]:
    return [type(s).__name__ for s in stages.stages_for(sc, **kwargs)]


@pytest.mark.parametrize(
    ("learner", "expected"),
    [
        (
            {},
            [
                "InitialWeights",
                "AdmissibleStart",
                "QuadraticPIWarmStart",
                "PolicyIteration",
                "Bank",
            ],
        ),
        (
            {"warm_start": {"kind": "koopman"}, "policy_iterations": 0},
            ["InitialWeights", "KoopmanWarmStart", "Bank"],
        ),
        (
            {
                "warm_start": {"kind": "none"},
                "search": {"kind": "finite-difference", "iterations": 3},
                "sigma_min_source": "stack",
            },
            [
                "InitialWeights",
                "AdmissibleStart",
                "PolicyIteration",
                "PolicySearch",
                "Bank",
                "SigmaFromStack",
            ],
        ),
        ({"data": "online"}, ["InitialWeights"]),
    ],
)
def test_the_learner_table_gives_the_stages_in_order_of_work(
    learner: dict[str, Any], expected: list[str]
) -> None:
    sc = Scenario.model_validate(merged(BUILTIN["paper-tp2.2"].model_dump(), {"learner": learner}))
    assert _names(sc) == expected
    if "Bank" in expected:
        shared = _names(sc, shared_bank=True)
        assert shared == [("SharedBank" if n == "Bank" else n) for n in expected]


def test_a_policy_left_acting_online_is_named_by_its_stage() -> None:
    base = BUILTIN["paper-tp2.2"].model_dump()
    search = {"kind": "finite-difference", "iterations": 3}
    acting = {
        "learner.search.until (the searched policy acts online until then)": {"search": search},
        "learner.warm_start.policy_until (the Koopman feedback acts online until then)": {
            "warm_start": {"kind": "koopman"}
        },
    }
    for reason, learner in acting.items():
        sc = Scenario.model_validate(merged(base, {"learner": learner}))
        assert [s.online_policy() for s in stages.stages_for(sc) if s.online_policy()] == [reason]
    handed = {
        "search": {**search, "until": 0.0},
        "warm_start": {"kind": "koopman", "policy_until": 0.0},
    }
    sc = Scenario.model_validate(merged(base, {"learner": handed}))
    assert not [s for s in stages.stages_for(sc) if s.online_policy() is not None]


@dataclass(frozen=True)
class _Boom(stages.Stage):
    phase: ClassVar[str] = "the test stage"

    def run(self, ctx: stages.Context) -> stages.Context:
        raise RuntimeError("the plant broke")


@dataclass(frozen=True)
class _Spend(stages.Stage):
    phase: ClassVar[str] = "the spending stage"

    def run(self, ctx: stages.Context) -> stages.Context:
        return replace(ctx, data_time=ctx.data_time + 1.5)


def test_the_fold_names_the_phase_and_keeps_the_context_before_the_stage() -> None:
    sc = Scenario.model_validate(linear_scenario_dict())
    ctx = stages.start(sc, build_scenario(sc))
    with pytest.raises(stages.PipelineStopped) as info:
        stages.fold([stages.InitialWeights(), _Spend(), _Boom(), _Spend()], ctx)
    stop = info.value
    assert stop.phase == "the test stage"
    assert isinstance(stop.cause, RuntimeError)
    assert stop.context.data_time == 1.5  # the stages before it ran, the one after did not
    np.testing.assert_array_equal(np.asarray(stop.context.weights), ctx.built.weights)
    assert ctx.data_time == 0.0  # the context is frozen: the fold made new ones
