"""Measured plants (``ptirl.plants.host.MeasuredPlant``): the closed loop measures them one
sample at a time with the signals held, row by row or in batches, and they are checked like
any plant; with ``integrator = "mujoco"`` a MuJoCo model is one."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl import BUILTIN, prepare_scenario
from ptirl.experiments.scenario import updated
from ptirl.plants import TwoLinkManipulator, validate_plant
from ptirl.plants.host import MeasuredPlant
from ptirl.signals import FunctionSignal
from ptirl.simulate import closed_loop, policy_law, rk4_step

sys.path.insert(0, str(Path(__file__).parent.parent / "docs" / "tutorials"))
import outside_simulator as tutorial

DT = 0.01


class Integrator(MeasuredPlant):
    """ẋ = v + 2 d, one state, measured exactly (the inputs are held): x + dt (v + 2 d)."""

    n_state = n_input = n_disturbance = 1

    def __init__(self, offset: float = 0.0, g_shape: tuple[int, ...] = (1, 1)) -> None:
        self.offset, self.g_shape = offset, g_shape

    def measure(self, x: np.ndarray, v: np.ndarray, d: np.ndarray, dt: float) -> np.ndarray:
        return x + dt * (v + 2.0 * d) + self.offset

    def known_input_map(self, x: np.ndarray) -> np.ndarray:
        return np.ones(self.g_shape)

    def known_disturbance_map(self, x: np.ndarray) -> np.ndarray:
        return np.full((1, 1), 2.0)


def test_the_loop_measures_each_sample_with_the_signals_held() -> None:
    """x_{j+1} = x_j + dt (u_j + a(t_j) + 2 d(t_j)), u = −3x: computed again in NumPy."""
    attack = FunctionSignal(lambda t: jnp.sin(5.0 * t)[None], dim=1)
    disturbance = FunctionSignal(lambda t: jnp.cos(3.0 * t)[None], dim=1)
    res = closed_loop(
        Integrator(),
        policy_law(lambda x: -3.0 * x),
        jnp.array([0.8]),
        dt=DT,
        n_samples=50,
        substeps=4,  # left to the plant: no effect on a measured one
        attack=attack,
        disturbance=disturbance,
        record=lambda s: s.x_next,
    )
    x, want = 0.8, []
    for j in range(50):
        t = j * DT
        x = x + DT * (-3.0 * x + np.sin(5.0 * t) + 2.0 * np.cos(3.0 * t))
        want.append(x)
    np.testing.assert_allclose(np.asarray(res.records)[:, 0], want, rtol=0, atol=1e-14)


def test_a_batch_is_measured_row_by_row_or_at_once() -> None:
    rowwise = type("RowArm", (tutorial.OutsideArm,), {"batched": False})()
    batched = tutorial.OutsideArm()
    rng = np.random.default_rng(0)
    X, V = rng.uniform(-1, 1, (7, 4)), rng.normal(size=(7, 2))
    D = rng.normal(size=(7, 2))
    for plant in (rowwise, batched):
        got = jax.jit(jax.vmap(lambda x, v, d, p=plant: p.sample(x, v, d, DT)))(X, V, D)
        want = jax.vmap(lambda x, v, d: rk4_step(TwoLinkManipulator(), 0.0, x, v + d, DT))(X, V, D)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)
        g = jax.vmap(plant.input_map)(X)
        np.testing.assert_allclose(g, jax.vmap(TwoLinkManipulator().input_map)(X), atol=1e-14)


def test_bad_measured_plants_are_refused() -> None:
    validate_plant(Integrator())
    with pytest.raises(ValueError, match="origin must be an equilibrium"):
        validate_plant(Integrator(offset=1e-3))
    with pytest.raises(
        ValueError, match=r"known_input_map\(x\) returned shape \(2, 1\); expected \(1, 1\)"
    ):
        validate_plant(Integrator(g_shape=(2, 1)))
    with pytest.raises(NotImplementedError, match="no drift"):
        Integrator().drift(jnp.zeros(1))
    with pytest.raises(NotImplementedError, match="no drift"):
        Integrator().linearization()


@pytest.mark.slow
def test_a_user_plant_object_runs_the_protocol_of_the_scenario() -> None:
    """A small paper protocol measured on the tutorial's NumPy arm, row by row: the same
    initial weights and stack as on ptirl's own arm."""
    sc = updated(
        BUILTIN["paper-tp2.2"],
        {"design": {"stack_size": 40}, "learner": {"bank": {"windows": 80}}},
    )
    rowwise = type("RowArm", (tutorial.OutsideArm,), {"batched": False})()
    outside = prepare_scenario(sc, plant=rowwise)
    inside = prepare_scenario(sc)
    np.testing.assert_allclose(outside.weights, inside.weights, rtol=0, atol=1e-9)
    np.testing.assert_allclose(outside.stack.omega, inside.stack.omega, rtol=0, atol=1e-9)
    assert outside.plant is rowwise


BAD_CALLABLES = """
import numpy as np
from ptirl.plants.host import MeasuredPlant


class WrongMap(MeasuredPlant):
    n_state = n_input = n_disturbance = 2

    def measure(self, x, v, d, dt):
        return x + dt * v

    def known_input_map(self, x):
        return np.eye(3)

    def known_disturbance_map(self, x):
        return np.eye(2)


class Raises(WrongMap):
    def measure(self, x, v, d, dt):
        raise RuntimeError("simulator not connected")
"""


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("WrongMap", "WrongMap.known_input_map(x) returned shape (3, 3); expected (2, 2)"),
        ("Raises", "Raises.measure raised RuntimeError: simulator not connected"),
    ],
)
def test_bad_callables_are_refused_with_one_line_and_nothing_written(
    name: str,
    message: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from ptirl.cli import main

    (tmp_path / "bad_plants.py").write_text(BAD_CALLABLES, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[plant]\nmodel = "bad_plants:{name}"\n', encoding="utf-8")
    code = main(["run", str(scenario), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err
    assert len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


def test_a_plant_with_only_the_interface_runs_in_the_loop() -> None:
    """``load_plant`` accepts a class with the interface that does not subclass
    ControlAffinePlant: the loop must not need the base class's new attributes."""

    class Duck:
        n_state = n_input = n_disturbance = 1

        def drift(self, x: jax.Array) -> jax.Array:
            return -x

        def input_map(self, x: jax.Array) -> jax.Array:
            return jnp.ones((1, 1))

        def disturbance_map(self, x: jax.Array) -> jax.Array:
            return jnp.ones((1, 1))

    res = closed_loop(Duck(), policy_law(lambda x: 0.0 * x), jnp.array([1.0]), dt=DT, n_samples=3)
    h = DT  # ẋ = −x: one RK4 step multiplies by its degree-4 Taylor polynomial of e^{−h}
    np.testing.assert_allclose(res.x, [(1 - h + h**2 / 2 - h**3 / 6 + h**4 / 24) ** 3], rtol=1e-14)
