"""The controller's input selection: learned policy, probing inside tanh, initial policy."""

from __future__ import annotations

import dataclasses

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl import BUILTIN
from ptirl.basis import PolynomialBasis
from ptirl.experiments.run import prepare_scenario
from ptirl.game import Game
from ptirl.learner import FixedTimeCritic, IRLController
from ptirl.learner.critic import CriticLaw
from ptirl.learner.prox import batched_prox_step
from ptirl.plants import TwoLinkManipulator
from ptirl.simulate import simulate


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


def _no_map(x: jnp.ndarray) -> jnp.ndarray:
    raise AssertionError("the controller called a map it was given as numbers")


@pytest.mark.slow
def test_maps_given_as_numbers_give_the_same_steps_and_the_maps_are_not_called() -> None:
    plant = TwoLinkManipulator()
    with_maps = _ctrl(off_policy="full", probe=lambda t: jnp.array([0.3, -0.2]), probe_until=1.0)
    numbers = dataclasses.replace(with_maps, input_map=_no_map, disturbance_map=_no_map)
    s1, s2 = with_maps.init(W, k=1), numbers.init(W, k=1)
    x = np.asarray(X)
    for i in range(8):  # past one window (5 samples), so the window terms use g and k too
        t = jnp.asarray(i * 1e-3)
        g = np.asarray(plant.input_map(jnp.asarray(x)))  # numbers, as a plant's model gives
        k = np.asarray(plant.disturbance_map(jnp.asarray(x)))
        s1, o1 = with_maps.step(s1, t, jnp.asarray(x))
        s2, o2 = numbers.step(s2, t, x, g=g, k=k)
        for a, b in zip(o1, o2, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        x = x + 1e-3 * np.array([x[2], x[3], -x[0], -x[1]])  # any measured path will do
    assert bool(o2.window_valid)


@pytest.mark.slow
def test_the_compiled_step_is_the_step_and_a_donated_state_is_consumed() -> None:
    ctrl = _ctrl(probe=lambda t: jnp.array([0.3, -0.2]), probe_until=1.0)
    state0 = ctrl.init(W, k=1)
    plain, donated = ctrl.compiled_step(), ctrl.compiled_step(donate=True)
    s_ref, s_jit, s_don = state0, state0, jax.tree.map(jnp.copy, state0)
    for i in range(7):
        t, x = jnp.asarray(i * 1e-3), X * (1.0 - 0.01 * i)
        s_ref, o_ref = ctrl.step(s_ref, t, x)
        s_jit, o_jit = plain(s_jit, t, np.asarray(x))
        before = s_don
        s_don, o_don = donated(s_don, t, np.asarray(x))
        for a, b, c in zip(o_ref, o_jit, o_don, strict=True):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-15)
            np.testing.assert_array_equal(np.asarray(c), np.asarray(b))
    # the plain step leaves its input state alone; the donated one consumed it
    assert float(state0.weights[0]) == float(W[0])
    assert before.weights.is_deleted()


def _flat_against_step(ctrl: IRLController, state, t0: int):
    """8 samples from sample ``t0`` by ``step`` and by ``flat_step`` (maps called, and as
    numbers): the same inputs; returns the plain steps' state, the flat one's, the flat step."""
    plant = TwoLinkManipulator()
    flat = ctrl.flat_step(state)
    z, z_maps = flat.z0, flat.z0
    for i in range(t0, t0 + 8):
        t, x = jnp.asarray(i * 1e-3), X * (1.0 - 0.01 * i)
        g = np.asarray(plant.input_map(x))
        k = np.asarray(plant.disturbance_map(x))
        state, out = ctrl.step(state, t, x)
        z, u = flat.step(z, t, np.asarray(x))
        z_maps, u_maps = flat.step(z_maps, t, np.asarray(x), g, k)
        np.testing.assert_allclose(np.asarray(u), np.asarray(out.u), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(np.asarray(u_maps), np.asarray(u), rtol=1e-12, atol=1e-15)
    back = flat.state(z)
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(state), strict=True):
        assert a.dtype == b.dtype
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-15)
    assert int(back.n_steps) == t0 + 8
    assert bool(out.window_valid)
    return state, back, flat


@pytest.mark.slow
def test_the_flat_step_is_the_step_and_its_state_comes_back() -> None:
    """Over more than a window (5 samples) with probing, the off-policy correction, a
    recording stack and a learning critic: the same inputs as ``step``, the same state back
    from ``flat.state``, maps as numbers too. Then the same controller recording nothing
    from there: its stack is compiled in and left out of the flat state, and still the
    same inputs and state."""
    ctrl = dataclasses.replace(
        _ctrl(off_policy="full", probe=lambda t: jnp.array([0.3, -0.2]), probe_until=1.0),
        critic=FixedTimeCritic(gain=100.0),
        recording="fill",
        record_until=1.0,
    )
    state, back, flat = _flat_against_step(ctrl, ctrl.init(W, k=3), 0)
    assert int(np.sum(np.asarray(back.stack.filled))) == 3  # windows were recorded
    assert not np.allclose(np.asarray(back.weights), np.asarray(W))  # and learned from
    whole = jax.flatten_util.ravel_pytree(state)[0].size
    assert flat.z0.size == whole

    frozen = dataclasses.replace(ctrl, recording="none")
    later, back, flat = _flat_against_step(frozen, state, 8)
    stack_numbers = sum(np.size(a) for a in jax.tree.leaves(state.stack)) + 2  # σ_min, cond
    assert flat.z0.size == whole - stack_numbers
    for a, b in zip(jax.tree.leaves(back.stack), jax.tree.leaves(state.stack), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # the stack, unchanged
    assert not np.allclose(np.asarray(later.weights), np.asarray(state.weights))  # learning

    # the compiled-in stack is the flat step's own: donating the state it came from, or the
    # state flat.state gave back, before the step first runs leaves the step working
    t, x = jnp.asarray(0.02), np.asarray(X)
    want = np.asarray(frozen.step(state, t, x)[1].u)
    fresh = frozen.flat_step(state)
    donated = frozen.compiled_step(donate=True)
    donated(fresh.state(fresh.z0), t, x)
    donated(state, t, x)
    z, u = fresh.step(fresh.z0, t, x)
    assert np.all(np.isfinite(np.asarray(z)))
    np.testing.assert_allclose(np.asarray(u), want, rtol=1e-12)


@dataclasses.dataclass(frozen=True)
class _PackedHessians(CriticLaw):
    """``inner``'s law, each step solved as lane 0 of a batch of two copies: the batched
    solver's Hessians from the stack's packed outer products, where one problem forms
    ``Ωᵀ diag(c) Ω`` directly."""

    inner: CriticLaw
    name: str = "packed"

    @property
    def gain(self) -> float:  # type: ignore[override]
        return self.inner.gain

    @property
    def exponents(self) -> tuple[float, ...]:
        return self.inner.exponents

    def step(self, weights, omega, target, mask, dt, *, stack=None):
        two = [jnp.stack([a, a]) for a in (weights, omega, target, mask)]
        step = jnp.full(2, self.gain * dt)
        return batched_prox_step(*two, step, self.exponents, stack=stack)[0]


@pytest.mark.slow
def test_the_paper_run_is_the_same_with_either_form_of_the_critic_hessian() -> None:
    """The paper's closed loop (T_p = 2.2 s, N = 10, k = 200, its attack, 12,001 samples,
    recording into the stack): the critic's step with its Hessians formed directly (one
    problem, as the controller solves it) and from packed outer products (the batched
    solver): states, inputs and weights the same to 1e-9 (issue 24: the implicit step
    stays as accurate as it was)."""
    sc = BUILTIN["paper-tp2.2"]
    prep = prepare_scenario(sc)
    runs = []
    for ctrl in (
        prep.controller,
        dataclasses.replace(prep.controller, critic=_PackedHessians(prep.controller.critic)),
    ):
        _, traj = simulate(
            prep.plant,
            ctrl,
            sc.simulation.x0,
            ctrl.init(jnp.asarray(prep.weights), prep.stack),
            attack=prep.attack,
            disturbance=prep.disturbance,
            t_final=sc.simulation.horizon,
        )
        runs.append(traj)
    direct, packed = runs
    assert len(direct.t) == 12_001
    assert not np.array_equal(direct.weights, packed.weights)  # two computations, not one
    for name in ("x", "u", "weights"):
        a, b = getattr(direct, name), getattr(packed, name)
        assert np.max(np.abs(a - b)) <= 1e-9 * (1.0 + np.max(np.abs(b))), name
