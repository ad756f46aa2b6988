"""The scenario schema: defaults written out, built-ins, and bad input rejected before work."""

from __future__ import annotations

from pathlib import Path

import pytest

from ptirl.experiments.scenario import BUILTIN, Scenario, load_scenario, scenario_to_toml

EXAMPLE = Path(__file__).parent.parent / "examples" / "scenario.toml"


def test_example_file_is_the_builtin_written_out() -> None:
    text = EXAMPLE.read_text(encoding="utf-8")
    assert load_scenario(EXAMPLE) == BUILTIN["paper-tp2.2"]
    assert scenario_to_toml(BUILTIN["paper-tp2.2"]) in text, "regenerate examples/scenario.toml"


@pytest.mark.parametrize("method", ["adp-irl", "fixed-time-irl"])
def test_baseline_example_files_are_the_baseline_scenarios(method: str) -> None:
    from ptirl.studies.paper import baseline_scenario

    path = EXAMPLE.parent / f"{method}.toml"
    scenario = baseline_scenario(method, "offline-pi")
    assert load_scenario(path) == scenario
    assert scenario_to_toml(scenario) in path.read_text(encoding="utf-8"), f"regenerate {path}"


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_builtins_round_trip_through_toml(name: str, tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(scenario_to_toml(BUILTIN[name]), encoding="utf-8")
    assert load_scenario(path) == BUILTIN[name]


def test_builtin_deadlines() -> None:
    assert BUILTIN["paper-tp2.2"].design.deadline == 2.2
    assert BUILTIN["paper-tp10"].design.deadline == 10.0


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[learner]\nlaw = 'fixed_time'\n", "learner.gain is required"),
        ("[game]\nu_bar = [8.0, -1.0]\n", "game.u_bar.1"),
        ("[design]\ndeadline = 0.2\n", "deadline"),
        ("[design]\ngamma1 = 1.5\n", "design.gamma1"),
        ("[simulation]\ndt = 0.003\n", "whole number"),
        ("[simulation]\nhorizon = 1.0\n", "shorter than the deadline"),
        ("[basis]\nfamily = 'fourier'\n", "basis.family"),
        ("[learner.bank]\nwindows = 10\n", "learner.bank.windows"),
        ("[learner.warm_start]\nkind = 'koopman'\nrounds = 2\n", "learner.warm_start.rounds"),
        ("[learner.search]\nkind = 'finite-difference'\n", "learner.search.iterations"),
        ("[learner.search]\nkind = 'grid'\n", "learner.search"),
        ("[plant]\nmodle = 'x'\n", "plant.modle"),
        ("nonsense = 1\n", "nonsense"),
        ("[game]\ngamma_a = nan\n", "game.gamma_a"),
        ("[game\n", "cannot read scenario file"),
    ],
)
def test_bad_scenarios_are_rejected_with_the_key_path(
    text: str, fragment: str, tmp_path: Path
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match="scenario") as info:
        load_scenario(path)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_all_problems_in_one_message(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[design]\ngamma1 = 2.0\nchi = 1.5\n[game]\ngamma_d = -1\n", encoding="utf-8")
    with pytest.raises(ValueError, match="scenario") as info:
        load_scenario(path)
    msg = str(info.value)
    for key in ("design.gamma1", "design.chi", "game.gamma_d"):
        assert key in msg


def test_unknown_name_lists_the_builtins() -> None:
    with pytest.raises(ValueError, match=r"paper-tp2\.2"):
        load_scenario("no-such-scenario")
    assert isinstance(Scenario(), Scenario)


def test_norm_powers_append_smoothed_norms_to_the_basis() -> None:
    import numpy as np

    from ptirl.experiments.runner import ScenarioError, build_basis

    data = BUILTIN["paper-tp2.2"].model_dump()
    data["basis"].update(norm_powers=[1.0, 1.5], norm_eps=0.03)
    basis = build_basis(Scenario.model_validate(data), 4)
    assert basis.size == 12
    assert basis.labels[-2:] == ("norm1^1", "norm1^1.5")
    x = np.array([0.3, -0.2, 0.1, 0.4])
    r2 = float(x @ x)
    want = [(r2 + 0.03**2) ** (p / 2) - 0.03**p for p in (1.0, 1.5)]
    np.testing.assert_allclose(np.asarray(basis(x))[-2:], want, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(basis(np.zeros(4))), 0.0, atol=0)
    data["basis"]["norm_powers"] = [1.5, 1.5]
    with pytest.raises(ScenarioError, match=r"basis.norm_powers = \[1.5, 1.5\]"):
        build_basis(Scenario.model_validate(data), 4)


def test_updated_merges_sections_and_replaces_top_level_fields() -> None:
    from pydantic import ValidationError

    from ptirl.experiments.scenario import updated

    base = BUILTIN["paper-tp2.2"]
    sc = updated(base, {"learner": {"initial_weights": "zero"}, "name": "other", "seed": 3})
    assert sc.learner.initial_weights == "zero"
    assert (sc.name, sc.seed) == ("other", 3)
    # the rest of the section, and the original, are untouched
    assert sc.learner.bank == base.learner.bank
    assert base.learner.initial_weights == "damping"
    with pytest.raises(ValidationError):
        updated(base, {"learner": {"initial_weights": "dampin"}})


def test_updated_merges_sub_tables_and_a_new_kind_starts_from_its_defaults() -> None:
    from ptirl.experiments.scenario import KoopmanSpec, QuadraticPISpec, updated

    base = updated(BUILTIN["paper-tp2.2"], {"learner": {"warm_start": {"rounds": 1}}})
    sc = updated(base, {"learner": {"bank": {"radius": 1.0}}})
    assert (sc.learner.bank.windows, sc.learner.bank.radius) == (600, 1.0)
    assert sc.learner.warm_start == QuadraticPISpec(rounds=1)
    koop = updated(base, {"learner": {"warm_start": {"kind": "koopman", "horizon": 2.0}}})
    assert koop.learner.warm_start == KoopmanSpec(horizon=2.0)


@pytest.mark.parametrize(
    ("text", "line"),
    [
        (
            "[learner]\npolicy_search_iterations = 5\n",
            "learner.policy_search_iterations moved to [learner.search] iterations",
        ),
        ("[learner]\nbank_windows = 300\n", "learner.bank_windows moved to [learner.bank] windows"),
        (
            "[learner]\nkoopman_horizon = 2.0\n",
            "learner.koopman_horizon moved to [learner.warm_start] horizon",
        ),
        (
            "[learner]\nwarm_start = 'koopman'\n",
            "learner.warm_start = 'koopman' moved to [learner.warm_start] kind = 'koopman'",
        ),
    ],
)
def test_an_old_flat_learner_key_names_its_new_place(text: str, line: str, tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match="moved to") as info:
        load_scenario(path)
    assert str(info.value) == f"invalid scenario {path}: {line}"


def test_every_flat_key_of_the_old_schema_is_mapped_to_a_field() -> None:
    from ptirl.experiments.scenario import (
        MOVED_LEARNER_KEYS,
        BankSpec,
        FiniteDifferenceSpec,
        KoopmanSpec,
        QuadraticPISpec,
    )

    tables = {
        "bank": (BankSpec,),
        "warm_start": (QuadraticPISpec, KoopmanSpec),
        "search": (FiniteDifferenceSpec,),
    }
    for old, (table, new) in MOVED_LEARNER_KEYS.items():
        assert any(new in model.model_fields for model in tables[table]), old
