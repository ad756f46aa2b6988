"""The MuJoCo plant (``plant.model = "mujoco"``): MuJoCo's dynamics against ptirl's closed-form
arm, ptirl's RK4 against MuJoCo's own integrator, bad models refused with one line, and the
paper's protocol on the shipped MJCF arm against the built-in arm."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.cli import main
from ptirl.experiments.scenario import BUILTIN, load_scenario, scenario_to_toml, updated
from ptirl.experiments.stages import warm_start_key
from ptirl.plants import MujocoPlant, TwoLinkManipulator, validate_plant
from ptirl.plants.mjcf import SHIPPED_ARM
from ptirl.simulate import rk4_step

mujoco = pytest.importorskip("mujoco")

EXAMPLE = Path(__file__).parent.parent / "examples" / "mujoco-arm.toml"

#: A one-dof slide joint: mass 2, spring 8 about springref 0.3, damping 0.5, one motor of gear 3.
SPRING = """<mujoco><option gravity="0 0 0"/>
<worldbody><body><joint name="x" type="slide" axis="1 0 0" stiffness="8" springref="0.3"
 damping="0.5"/><inertial pos="0 0 0" mass="2" diaginertia="1 1 1"/></body></worldbody>
<actuator><motor joint="x" gear="3"/></actuator>{extra}</mujoco>"""


def _file(tmp_path: Path, text: str, name: str = "m.xml") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.fixture(scope="module")
def arm() -> MujocoPlant:
    return MujocoPlant()


def test_the_shipped_arm_is_the_built_in_arm(arm: MujocoPlant) -> None:
    ref = TwoLinkManipulator()
    rng = np.random.default_rng(0)
    X = rng.uniform(-2.5, 2.5, (64, 4))
    U, A, D = (rng.normal(scale=3.0, size=(64, 2)) for _ in range(3))
    for name in ("drift", "input_map", "disturbance_map"):
        got = jax.jit(jax.vmap(getattr(arm, name)))(X)
        want = jax.vmap(getattr(ref, name))(X)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=name)
    got = jax.vmap(arm.dynamics)(X, U, A, D)
    np.testing.assert_allclose(got, jax.vmap(ref.dynamics)(X, U, A, D), rtol=0, atol=1e-12)
    A_mj, B_mj = arm.linearization()
    A_ref, B_ref = ref.linearization()
    np.testing.assert_allclose(A_mj, A_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(B_mj, B_ref, rtol=0, atol=1e-14)
    validate_plant(arm)
    assert (arm.n_state, arm.n_input, arm.n_disturbance) == (4, 2, 2)


def test_ptirls_rk4_on_mujocos_rates_is_mujocos_own_rk4(arm: MujocoPlant) -> None:
    """With the input held, a sample of ptirl's RK4 is a step of ``mj_step`` with MuJoCo's
    RK4 integrator (an independent integration of the same model)."""
    dt = 0.004
    model = mujoco.MjModel.from_xml_path(arm.path)
    model.opt.timestep = dt
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    x = jnp.array([0.9, -0.6, 0.4, 1.1])
    data.qpos[:], data.qvel[:] = x[:2], x[2:]
    step = jax.jit(lambda x, u: rk4_step(arm, 0.0, x, u, dt))
    for _ in range(200):
        u = rng.normal(scale=4.0, size=2)
        x = step(x, jnp.asarray(u))
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        np.testing.assert_allclose(x, np.concatenate([data.qpos, data.qvel]), atol=1e-11)


@pytest.mark.parametrize("dt", [0.001, 0.0025])
def test_the_mujoco_integrator_measures_each_sample_by_mj_step(arm: MujocoPlant, dt: float) -> None:
    """``integrator = "mujoco"``: one sample is ⌈dt / timestep⌉ RK4 steps of MuJoCo (the
    shipped model's integrator), the same as as many of ptirl's RK4 steps on MuJoCo's rates."""
    measured = MujocoPlant(integrator="mujoco")
    assert measured.sampled
    assert not arm.sampled
    validate_plant(measured)
    rng = np.random.default_rng(2)
    X, V, D = rng.uniform(-1, 1, (5, 4)), rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    got = jax.jit(jax.vmap(lambda x, v, d: measured.sample(x, v, d, dt)))(X, V, D)
    steps = round(dt / 0.001 + 0.49)

    def ptirl_rk4(x: jax.Array, v: jax.Array) -> jax.Array:
        for _ in range(steps):
            x = rk4_step(arm, 0.0, x, v, dt / steps)
        return x

    np.testing.assert_allclose(got, jax.vmap(ptirl_rk4)(X, V + D), rtol=0, atol=1e-12)


def test_a_diverged_sample_stays_non_finite(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """mj_step resets a state it finds non-finite or huge; the measured plant returns NaN
    instead, so that ptirl's checks see the divergence (and MuJoCo writes no log file)."""
    monkeypatch.chdir(tmp_path)
    measured = MujocoPlant(integrator="mujoco")
    zeros = np.zeros(2)
    for x, v in (([np.nan, 0, 0, 0], zeros), ([0, 0, 1e12, 0], zeros), ([0] * 4, [1e300, 0])):
        out = measured.host_sample(np.array(x, dtype=float), np.array(v), zeros, 0.001)
        assert np.all(np.isnan(out)), (x, v, out)
    ok = measured.host_sample(np.array([0.1, 0.2, 0.3, 0.4]), zeros, zeros, 0.001)
    assert np.all(np.isfinite(ok))
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_an_equilibrium_and_joint_disturbances(tmp_path: Path) -> None:
    """A mass-spring-damper on a slide joint with its rest position as ``q_eq``: f(0) = 0,
    A = [[0, 1], [−k/m, −c/m]], g = [0; gear/m], k = [0; 1/m] (``disturbance = "joints"``)."""
    path = _file(tmp_path, SPRING.format(extra=""))
    plant = MujocoPlant(file=path, equilibrium=(0.3,), disturbance="joints")
    validate_plant(plant)
    A, B = plant.linearization()
    np.testing.assert_allclose(A, [[0.0, 1.0], [-4.0, -0.25]], atol=1e-8)
    np.testing.assert_allclose(B, [[0.0], [1.5]], atol=1e-14)
    np.testing.assert_allclose(plant.disturbance_map(jnp.array([0.1, 0.2])), [[0.0], [0.5]])
    keyed = SPRING.format(extra='<keyframe><key name="rest" qpos="0.3"/></keyframe>')
    by_key = MujocoPlant(file=_file(tmp_path, keyed, "k.xml"), keyframe="rest")
    np.testing.assert_array_equal(by_key.q_eq, [0.3])
    with pytest.raises(ValueError, match=r"f\(0\) = 0"):
        validate_plant(MujocoPlant(file=path))  # qpos0 = 0 is not the spring's rest


BAD_MODELS = {
    "no actuators": (
        "<mujoco><worldbody><body><joint type='hinge'/>"
        "<geom size='0.1'/></body></worldbody></mujoco>",
        "has no actuators",
    ),
    "non-square": (
        "<mujoco><worldbody><body><joint name='a' type='hinge'/><geom size='0.1'/>"
        "<body><joint type='hinge'/><geom size='0.1'/></body></body></worldbody>"
        "<actuator><motor joint='a'/></actuator></mujoco>",
        "a square mapping",
    ),
    "ball joint": (
        "<mujoco><worldbody><body><joint name='a' type='ball'/><geom size='0.1'/>"
        "</body></worldbody><actuator><motor joint='a'/></actuator></mujoco>",
        "free or ball joints",
    ),
    "activation": (
        "<mujoco><worldbody><body><joint name='a' type='hinge'/><geom size='0.1'/>"
        "</body></worldbody><actuator><general joint='a' dyntype='filter' "
        "dynprm='0.1'/></actuator></mujoco>",
        "activation states",
    ),
    "not XML": ("<mujoco><worldbody>", "does not load"),
    "force limits": (
        "<mujoco><worldbody><body><joint name='a' type='hinge'/><geom size='0.1'/></body>"
        "</worldbody><actuator><motor joint='a' gear='3' forcerange='-1 1'/></actuator>"
        "</mujoco>",
        "limits actuator forces",
    ),
    "not an equilibrium": (SPRING.format(extra=""), "allowed: f(0) = 0"),
}


@pytest.mark.parametrize("case", sorted(BAD_MODELS))
def test_bad_models_are_refused_with_one_line_and_nothing_written(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, message = BAD_MODELS[case]
    _file(tmp_path, text, "bad.xml")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[plant]\nmodel = "mujoco"\nparams = {file = "bad.xml"}\n')
    out = tmp_path / "out"
    code = main(["run", str(scenario), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert message in err
    assert not out.exists()


def test_a_missing_file_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "s.toml"
    scenario.write_text('[plant]\nmodel = "mujoco"\nparams = {file = "nowhere.xml"}\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "nowhere.xml" in err
    assert "no such file" in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_relative_file_is_read_next_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / "models").mkdir()
    model = _file(tmp_path / "models", SPRING.format(extra=""), "spring.xml")
    scenario = tmp_path / "s.toml"
    scenario.write_text('[plant]\nmodel = "mujoco"\nparams = {file = "models/spring.xml"}\n')
    assert load_scenario(scenario).plant.params["file"] == str(Path(model).resolve())


def test_an_edited_model_is_a_new_warm_start_and_a_moved_one_is_not(tmp_path: Path) -> None:
    def key(path: str) -> str:
        params = {"file": path, "equilibrium": [0.3]}
        return warm_start_key(
            updated(BUILTIN["paper-tp2.2"], {"plant": {"model": "mujoco", "params": params}})
        )

    path = _file(tmp_path, SPRING.format(extra=""))
    before = key(path)
    assert key(_file(tmp_path, SPRING.format(extra=""), "moved.xml")) == before
    Path(path).write_text(SPRING.format(extra="").replace('mass="2"', 'mass="3"'))
    assert key(path) != before


def test_a_sweep_file_reads_its_model_next_to_it(tmp_path: Path) -> None:
    from ptirl import load_sweep

    _file(tmp_path, SPRING.format(extra=""), "spring.xml")
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        '[plant]\nmodel = "mujoco"\nparams = {file = "spring.xml"}\n[sweep]\nn_runs = 2\n'
    )
    scenario = load_sweep(str(sweep)).scenario
    assert scenario.plant.params["file"] == str((tmp_path / "spring.xml").resolve())


def test_the_model_based_search_is_refused_on_mujoco() -> None:
    from ptirl.experiments.build import ScenarioError, build_scenario
    from ptirl.studies.paper import scenario_for

    sc = updated(scenario_for(2.2, "model-based"), {"plant": {"model": "mujoco"}})
    with pytest.raises(ScenarioError, match=r"model-based.*finite-difference"):
        build_scenario(sc)


def test_the_example_is_the_paper_scenario_on_the_shipped_arm() -> None:
    sc = load_scenario(EXAMPLE)
    want = updated(
        BUILTIN["paper-tp2.2"],
        {"plant": {"model": "mujoco"}, "name": sc.name, "description": sc.description},
    )
    assert scenario_to_toml(want) in EXAMPLE.read_text(encoding="utf-8")
    assert SHIPPED_ARM in MujocoPlant().path


#: A small version of the paper's protocol (fewer and shorter experiments, a 3 s run), the
#: same on both plants.
SMALL = {
    "design": {"stack_size": 60},
    "learner": {"bank": {"windows": 120}, "policy_iterations": 2},
    "simulation": {"horizon": 3.0},
}


def _run(tmp_path: Path, name: str, model: str, **more: Any) -> tuple[dict, dict[str, np.ndarray]]:
    sc = updated(BUILTIN["paper-tp2.2"], {**SMALL, "name": name, "plant": {"model": model}, **more})
    path = tmp_path / f"{name}.toml"
    path.write_text(scenario_to_toml(sc), encoding="utf-8")
    out = tmp_path / name
    assert main(["run", str(path), "--out", str(out), "--no-figures", "--no-cache"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "trajectory.npz") as npz:
        return summary, {key: npz[key] for key in npz.files}


@pytest.mark.slow
def test_the_protocol_on_mujoco_learns_what_it_learns_on_the_built_in_arm(
    tmp_path: Path,
) -> None:
    """Every window (warm start, bank, stack) and the run on MuJoCo: the same weights and
    trajectory as on ptirl's closed-form arm, |u| < ū."""
    mj, mj_traj = _run(tmp_path, "mujoco", "mujoco")
    ref, ref_traj = _run(tmp_path, "builtin", "manipulator")
    assert mj["status"] == ref["status"] == "ok"
    for key in ("x", "u", "weights"):
        np.testing.assert_allclose(mj_traj[key], ref_traj[key], rtol=0, atol=1e-9, err_msg=key)
    assert np.max(np.abs(mj_traj["u"])) < 8.0
    for key in ("state_norm_at_deadline", "max_abs_u", "final_state_norm"):
        assert mj["metrics"][key] == pytest.approx(ref["metrics"][key], rel=1e-9, abs=1e-12)


@pytest.mark.slow
def test_the_protocol_measured_by_mj_step_learns_the_same(tmp_path: Path) -> None:
    """``integrator = "mujoco"`` against ptirl's RK4 on MuJoCo's rates, with no attack or
    disturbance (which the measured plant holds over each sample): the same run to 1e-9."""
    quiet = {"signals": {"attack": "zero", "disturbance": "zero"}}
    plant = {"model": "mujoco", "params": {"integrator": "mujoco"}}
    measured, m_traj = _run(tmp_path, "measured", "mujoco", **quiet, plant=plant)
    rates, r_traj = _run(tmp_path, "rates", "mujoco", **quiet)
    assert measured["status"] == rates["status"] == "ok"
    for key in ("x", "u", "weights"):
        np.testing.assert_allclose(m_traj[key], r_traj[key], rtol=0, atol=1e-9, err_msg=key)
