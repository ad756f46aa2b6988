"""The controller's input selection: learned policy, probing inside tanh, initial policy."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.basis import PolynomialBasis
from ptirl.game import Game
from ptirl.learner import IRLController
from ptirl.plants import TwoLinkManipulator


def _ctrl(**kw) -> IRLController:
    plant = TwoLinkManipulator()
    return IRLController(
        basis=PolynomialBasis(4, degrees=(2,)),
        game=Game.paper(lambda_x=1.0),
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=None,
        dt=1e-3,
        window_steps=5,
        **kw,
    )


W = jnp.asarray(np.linspace(0.5, 3.0, 10))
X = jnp.array([0.4, -0.3, 0.2, 0.1])


@pytest.mark.slow
def test_initial_policy_acts_until_its_time_then_the_learned_one() -> None:
    fixed = jnp.array([1.25, -2.5])
    ctrl = _ctrl(initial_policy=lambda x: fixed, initial_policy_until=0.01)
    state = ctrl.init(W, k=1)
    _, early = ctrl.step(state, jnp.asarray(0.005), X)
    _, late = ctrl.step(state, jnp.asarray(0.02), X)
    np.testing.assert_array_equal(early.u, fixed)
    np.testing.assert_allclose(late.u, late.u_learned)
    assert not np.allclose(late.u, fixed)


def test_probing_keeps_the_applied_input_inside_the_bound() -> None:
    ctrl = _ctrl(probe=lambda t: jnp.array([50.0, -50.0]), probe_until=1.0)
    state = ctrl.init(W * 100, k=1)
    _, out = ctrl.step(state, jnp.asarray(0.0), X)
    assert np.all(np.abs(np.asarray(out.u)) < 8.0)
    assert not np.allclose(out.u, out.u_learned)
    _, after = ctrl.step(state, jnp.asarray(2.0), X)
    np.testing.assert_allclose(after.u, after.u_learned)
