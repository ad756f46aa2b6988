"""The learner cannot see the plant's drift f: by its imports and by its calls."""

from __future__ import annotations

import ast
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ptirl.learner
from ptirl.basis import PolynomialBasis
from ptirl.game import Game
from ptirl.learner import IRLController, PredefinedTimeCritic, ReplayStack
from ptirl.plants import TwoLinkManipulator
from ptirl.signals import PaperAttack, PaperDisturbance
from ptirl.simulate import simulate

FORBIDDEN = (
    "ptirl.plants",
    "ptirl.simulate",
    "ptirl.experiments",
    "ptirl.cli",
    "ptirl.plotting",
    "ptirl.results",
)


def _imports(path: Path) -> set[str]:
    mods: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module)
    return mods


def test_learner_modules_do_not_import_plants_or_simulator() -> None:
    root = Path(ptirl.learner.__file__).parent
    files = sorted(root.rglob("*.py"))
    assert files, "no learner sources found"
    for f in files:
        bad = {m for m in _imports(f) if m.startswith(FORBIDDEN)}
        assert not bad, f"{f.name} imports {bad}"


def test_numerical_layers_do_not_import_the_edge() -> None:
    src = Path(ptirl.learner.__file__).parent.parent
    for sub in ("design", "basis", "learner", "plants"):
        for f in (src / sub).rglob("*.py"):
            assert not {m for m in _imports(f) if m.startswith(FORBIDDEN[2:])}, f
    for name in ("game.py", "signals.py", "simulate.py"):
        assert not {m for m in _imports(src / name) if m.startswith(FORBIDDEN[2:])}, name


class RecordingManipulator(TwoLinkManipulator):
    """Counts every evaluation (trace) of the drift."""

    calls = 0

    def drift(self, x: jax.Array) -> jax.Array:
        type(self).calls += 1
        return super().drift(x)


@pytest.mark.slow
def test_controller_never_evaluates_the_drift_but_the_simulator_does() -> None:
    plant = RecordingManipulator()
    game = Game.paper(lambda_x=10.0)
    basis = PolynomialBasis(4, degrees=(2,))
    ctrl = IRLController(
        basis=basis,
        game=game,
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=PredefinedTimeCritic(gain=1e4),
        dt=1e-3,
        window_steps=5,
        recording="maximize",
        record_until=1.0,
    )
    state = ctrl.init(jnp.ones(basis.size), ReplayStack.empty(12, basis.size))
    RecordingManipulator.calls = 0
    x = jnp.array([0.5, -0.2, 0.1, 0.0])
    step = jax.jit(ctrl.step)
    for j in range(30):  # eager and compiled controller steps, outside any simulator
        state, out = (
            ctrl.step(state, jnp.asarray(j * 1e-3), x) if j < 3 else step(state, j * 1e-3, x)
        )
        x = x + 1e-3 * out.u.sum()
    assert RecordingManipulator.calls == 0
    simulate(
        plant,
        ctrl,
        np.array([0.5, -0.2, 0.1, 0.0]),
        ctrl.init(jnp.zeros(basis.size), k=12),
        attack=PaperAttack(),
        disturbance=PaperDisturbance(),
        t_final=0.01,
    )
    assert RecordingManipulator.calls > 0  # the counter works: the simulator does call f
