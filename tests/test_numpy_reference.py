"""ptirl's compiled loop against an independent plain-NumPy implementation of the paper.

``benchmarks/numpy_reference.py`` writes the manipulator, the signals, the game and the
learner again from the paper's equations, importing nothing of ptirl's numerics. The
replay stack (input data) is shared. Both must agree to rounding.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax.numpy as jnp

from ptirl.basis import PolynomialBasis
from ptirl.design import DesignParameters, design
from ptirl.experiments.protocol import build_stack
from ptirl.game import Game
from ptirl.learner import IRLController, PredefinedTimeCritic
from ptirl.plants import TwoLinkManipulator
from ptirl.signals import PaperAttack, PaperDisturbance
from ptirl.simulate import simulate

sys.path.insert(0, str(Path(__file__).parent.parent / "benchmarks"))
import numpy_reference


@pytest.mark.slow
def test_compiled_loop_matches_independent_numpy_loop() -> None:
    res = design(DesignParameters(deadline=2.2))
    plant = TwoLinkManipulator()
    basis = PolynomialBasis(4, degrees=(2,))
    ctrl = IRLController(
        basis=basis,
        game=Game.paper(lambda_x=res.lambda_x),
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=PredefinedTimeCritic.from_design(res),
        dt=1e-3,
        window_steps=50,
    )
    w0 = np.array([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])
    stack = build_stack(
        plant, ctrl, jnp.asarray(w0), k=60, n_windows=150, radius=1.0, rng=np.random.default_rng(0)
    )
    x0 = np.array([1.470, -1.155, 0.420, -0.315])
    n_steps = 300
    traj = simulate(
        plant,
        ctrl,
        x0,
        ctrl.init(jnp.asarray(w0), stack),
        attack=PaperAttack(),
        disturbance=PaperDisturbance(),
        t_final=n_steps * 1e-3,
    )[1]
    xs, us, ws = numpy_reference.run(
        x0,
        w0,
        np.asarray(stack.omega),
        np.asarray(stack.target),
        lambda_x=res.lambda_x,
        alpha=res.alpha_c,
        n_steps=n_steps,
    )
    assert np.max(np.abs(traj.weights[-1] - w0)) > 0.1  # the critic did move
    # Agreement is limited by the critic solver's stopping rule (steps below 1e-12 relative;
    # near e_i = 0 the |e|^{1/2} term makes Newton converge only linearly), measured at
    # about 1e-10 relative in W, 1e-10 in x, and up to ~3e-7 in u where tanh is steep.
    np.testing.assert_allclose(traj.weights, ws, rtol=0, atol=1e-8 * np.max(np.abs(ws)))
    np.testing.assert_allclose(traj.x, xs, rtol=0, atol=1e-8)
    np.testing.assert_allclose(traj.u, us, rtol=0, atol=1e-5)
