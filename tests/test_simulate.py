"""The simulator: RK4 order, step refinement of a learning run, determinism, float64, no retrace."""

from __future__ import annotations

import numpy as np
import pytest

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax.numpy as jnp

from ptirl.basis import PolynomialBasis
from ptirl.game import Game
from ptirl.learner import IRLController, PredefinedTimeCritic
from ptirl.plants import TwoLinkManipulator
from ptirl.signals import PaperAttack, PaperDisturbance, ZeroSignal
from ptirl.simulate import make_simulator, simulate

X0 = np.array([0.8, -0.5, 0.2, -0.1])


def _controller(dt: float, *, critic=None, window: float = 0.05) -> IRLController:
    plant = TwoLinkManipulator()
    basis = PolynomialBasis(4, degrees=(2,))
    return IRLController(
        basis=basis,
        game=Game.paper(lambda_x=5.0),
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=critic,
        dt=dt,
        window_steps=round(window / dt),
    )


W_FIXED = np.array([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])


def _run(dt: float, *, critic=None, t_final: float = 1.0, w0=W_FIXED):
    ctrl = _controller(dt, critic=critic)
    plant = TwoLinkManipulator()
    return simulate(
        plant,
        ctrl,
        X0,
        ctrl.init(jnp.asarray(w0), k=10),
        attack=PaperAttack(),
        disturbance=PaperDisturbance(),
        t_final=t_final,
    )[1]


def _observed_orders(runs: list[np.ndarray], strides: list[int]) -> np.ndarray:
    """Orders from successive differences of runs with halved steps (Richardson)."""
    n = len(runs[0])
    sub = [r[::s][:n] for r, s in zip(runs, strides, strict=True)]
    diffs = [np.max(np.abs(sub[i] - sub[i + 1])) for i in range(len(runs) - 1)]
    return np.log2(np.array(diffs[:-1]) / np.array(diffs[1:]))


DTS = [1e-3, 5e-4, 2.5e-4, 1.25e-4]
STRIDES = [1, 2, 4, 8]


@pytest.mark.slow
def test_rk4_is_fourth_order_with_open_loop_input() -> None:
    """W = 0 gives û = 0: only the continuous attack and disturbance drive the plant, so
    the step is plain RK4 and its observed order must be 4."""
    runs = [_run(dt, w0=np.zeros(10), t_final=0.5).x for dt in DTS[:3]]
    order = _observed_orders(runs, STRIDES[:3])
    assert np.all(order > 3.7), order
    assert np.all(order < 4.3), order


@pytest.mark.slow
def test_sampled_feedback_converges_at_first_order() -> None:
    """With the learned feedback held over each sample (zero-order hold) the sampled-data
    loop approaches the continuous one at first order in dt."""
    runs = [_run(dt).x for dt in DTS]
    order = _observed_orders(runs, STRIDES)
    assert np.all(order > 0.8), order
    assert np.all(order < 1.3), order


@pytest.mark.slow
def test_learning_run_step_refinement() -> None:
    """The learning loop with a replay stack (the shipped protocol): halving the step
    changes the state at 1 s and the learned weights by less than 1 %, and the changes
    shrink as the step is refined.

    The stack is collected once (at the finest step) and shared: the greedy σ_min
    selection of windows is discontinuous in its inputs, so re-collecting it at each step
    can swap near-equal windows, which is a property of the data protocol and not of the
    integrator (measured: 20 % change of ‖x(1 s)‖ with re-collected stacks, 1e-4 with a
    shared one)."""
    from ptirl.experiments.protocol import build_stack

    plant = TwoLinkManipulator()
    stack = build_stack(
        plant,
        _controller(2.5e-4),
        jnp.asarray(W_FIXED),
        k=40,
        n_windows=120,
        radius=1.0,
        rng=np.random.default_rng(0),
    )
    results = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        ctrl = _controller(dt, critic=PredefinedTimeCritic(gain=1e4))
        traj = simulate(
            plant,
            ctrl,
            X0,
            ctrl.init(jnp.asarray(W_FIXED), stack),
            attack=PaperAttack(),
            disturbance=PaperDisturbance(),
            t_final=1.0,
        )[1]
        assert np.all(np.abs(traj.u) < 8.0)
        results.append((np.linalg.norm(traj.x[-1]), traj.weights[-1]))
    (n1, w1), (n2, w2), (n3, w3) = results
    dn12, dn23 = abs(n1 - n2), abs(n2 - n3)
    dw12 = np.linalg.norm(w1 - w2) / np.linalg.norm(w2)
    dw23 = np.linalg.norm(w2 - w3) / np.linalg.norm(w3)
    assert dn12 <= 0.01 * n2, dn12
    assert dw12 < 0.01, dw12
    assert dn23 < dn12, (dn12, dn23)
    assert dw23 < dw12, (dw12, dw23)


@pytest.mark.slow
def test_same_inputs_same_numbers_and_float64() -> None:
    critic = PredefinedTimeCritic(gain=1e4)
    a = _run(1e-3, critic=critic, t_final=0.3)
    b = _run(1e-3, critic=critic, t_final=0.3)
    for name, arr in a.arrays().items():
        np.testing.assert_array_equal(arr, getattr(b, name), err_msg=name)
        if arr.dtype.kind == "f":
            assert arr.dtype == np.float64, name


@pytest.mark.slow
def test_compiled_loop_does_not_retrace() -> None:
    traces = []
    ctrl = _controller(1e-3)
    plant = TwoLinkManipulator()

    def attack(t: jnp.ndarray) -> jnp.ndarray:
        traces.append(1)  # runs only while JAX traces the loop
        return jnp.zeros(2)

    run = make_simulator(plant, ctrl, attack=attack, disturbance=ZeroSignal(2), n_steps=50)
    s0 = ctrl.init(jnp.asarray(W_FIXED), k=10)
    run(jnp.asarray(X0), s0)
    n_first = len(traces)
    for scale in (0.5, 0.25, 0.1):
        run(jnp.asarray(X0 * scale), s0)
    assert n_first > 0
    assert len(traces) == n_first
