"""The one closed loop of ptirl (``simulate.rk4_step``, ``simulate.closed_loop``) against
independent computations: SciPy's ``solve_ivp`` at tight tolerance and the exact sampled-data
solution of a linear plant."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax
import jax.numpy as jnp

from ptirl.plants import LinearPlant
from ptirl.simulate import (
    closed_loop,
    held_input,
    input_sequence,
    plant_rhs,
    policy_law,
    rk4_step,
)

A = np.array([[0.0, 1.0], [-4.0, -0.6]])
B = np.array([[0.0], [1.0]])
E = np.array([[0.3], [0.5]])
PLANT = LinearPlant(A=A, B=B, E=E)


def attack(t):
    return jnp.array([0.4 * jnp.sin(3.0 * t)])


def disturbance(t):
    return jnp.array([0.2 * jnp.cos(2.0 * t) + 0.1])


def _attack_np(t: float) -> np.ndarray:
    return np.array([0.4 * np.sin(3.0 * t)])


def _disturbance_np(t: float) -> np.ndarray:
    return np.array([0.2 * np.cos(2.0 * t) + 0.1])


X0 = np.array([0.7, -0.2])
N_SAMPLES, DT = 100, 0.02
U_SEQ = np.sin(0.37 * np.arange(N_SAMPLES))[:, None]  # held over each sample


def _solve_ivp_reference() -> np.ndarray:
    """The same held inputs and signals, interval by interval, by DOP853 at rtol 1e-13."""
    xs = [X0]
    x = X0
    for k in range(N_SAMPLES):
        u = U_SEQ[k]

        def f(t, z, u=u):
            return A @ z + B @ (u + _attack_np(t)) + E @ _disturbance_np(t)

        sol = scipy.integrate.solve_ivp(
            f, (k * DT, (k + 1) * DT), x, method="DOP853", rtol=1e-13, atol=1e-15
        )
        x = sol.y[:, -1]
        xs.append(x)
    return np.array(xs)


def _open_loop(substeps: int) -> np.ndarray:
    res = jax.jit(
        lambda x0, u: closed_loop(
            PLANT,
            input_sequence,
            x0,
            dt=DT,
            n_samples=N_SAMPLES,
            attack=attack,
            disturbance=disturbance,
            substeps=substeps,
            inputs=u,
            record=lambda s: s.x_next,
        )
    )(jnp.asarray(X0), jnp.asarray(U_SEQ))
    return np.concatenate([X0[None], np.asarray(res.records)])


def test_open_loop_matches_solve_ivp_at_fourth_order() -> None:
    """Held inputs, continuous signals at the stage times: RK4's global error, O(h⁴)."""
    ref = _solve_ivp_reference()
    errors = [np.max(np.abs(_open_loop(s) - ref)) for s in (1, 2, 4)]
    assert errors[0] < 1e-7, errors
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), (errors, orders)


def test_policy_loop_is_the_exact_sampled_data_loop_of_a_linear_plant() -> None:
    """u_k = −K x_k held over [t_k, t_k + dt): x_{k+1} = Φ x_k + Γ u_k with Φ = e^{A dt},
    Γ = ∫_0^dt e^{As} ds B (no signals), to RK4's error at 16 substeps (about 1e-12)."""
    K = np.array([[2.0, 0.8]])
    n, m = B.shape
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * DT)
    Phi, Gam = M[:n, :n], M[:n, n:]
    xs = [X0]
    for _ in range(N_SAMPLES):
        xs.append(Phi @ xs[-1] - Gam @ (K @ xs[-1]))
    exact = np.array(xs)
    K_j = jnp.asarray(K)
    res = closed_loop(
        PLANT,
        policy_law(lambda x: -K_j @ x),
        X0,
        dt=DT,
        n_samples=N_SAMPLES,
        substeps=16,
        record=lambda s: (s.x_next, s.u),
    )
    got = np.concatenate([X0[None], np.asarray(res.records[0])])
    np.testing.assert_allclose(got, exact, rtol=0, atol=5e-12)
    np.testing.assert_allclose(np.asarray(res.records[1]), -(exact[:-1] @ K.T), atol=5e-12)
    np.testing.assert_array_equal(np.asarray(res.x), got[-1])


def test_rk4_step_is_the_classical_tableau() -> None:
    """One step written out from the right-hand side: the same numbers to rounding."""
    u = jnp.array([0.3])
    rhs = plant_rhs(PLANT, u, attack=attack, disturbance=disturbance)
    x, t, h = jnp.asarray(X0), 0.25, 0.05
    k1 = rhs(t, x)
    k2 = rhs(t + h / 2, x + h / 2 * k1)
    k3 = rhs(t + h / 2, x + h / 2 * k2)
    k4 = rhs(t + h, x + h * k3)
    expected = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    got = rk4_step(PLANT, t, x, u, h, attack=attack, disturbance=disturbance)
    np.testing.assert_allclose(np.asarray(got), np.asarray(expected), rtol=1e-15, atol=0)
    # the right-hand side is the plant's ẋ = f + g(u + a) + k d
    z = jnp.array([0.1, -0.4])
    np.testing.assert_allclose(
        np.asarray(rhs(0.7, z)),
        np.asarray(PLANT.dynamics(z, u, attack(0.7), disturbance(0.7))),
        rtol=1e-15,
    )
    # an absent signal is no term at all
    bare = plant_rhs(PLANT, u)
    np.testing.assert_array_equal(np.asarray(bare(0.0, z)), A @ np.asarray(z) + B @ np.asarray(u))


def test_clocks_index_and_sum() -> None:
    """ "index": t_j = (start + j) dt exactly; "sum": t_{j+1} = t_j + dt from t0. On a held
    input both integrate the same problem (to the rounding of the stage times)."""
    kw = {"dt": 1e-3, "n_samples": 700, "attack": attack, "disturbance": disturbance}
    u = jnp.array([0.5])
    idx = closed_loop(PLANT, held_input(u), X0, start=3, record=lambda s: (s.t, s.j), **kw)
    t_idx, j_idx = (np.asarray(a) for a in idx.records)
    np.testing.assert_array_equal(j_idx, 3 + np.arange(700))
    np.testing.assert_array_equal(t_idx, (3 + np.arange(700)) * 1e-3)
    summed = closed_loop(
        PLANT, held_input(u), X0, t0=jnp.asarray(3e-3), clock="sum", record=lambda s: s.t, **kw
    )
    t_sum = np.asarray(summed.records)
    assert t_sum[0] == 3e-3
    assert float(summed.t) == pytest.approx(703e-3, rel=1e-13)
    np.testing.assert_allclose(t_sum, t_idx, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(summed.x), np.asarray(idx.x), rtol=1e-12)


def test_a_monitor_carries_its_state_and_can_freeze_the_loop() -> None:
    """A monitor that stops the state at its first sample beyond a radius and counts the
    samples taken: the loop then holds that state to the end."""

    def freeze(m, s):
        stopped, taken = m
        stop = stopped | (jnp.linalg.norm(s.x_next) > 0.5)
        x = jnp.where(stop, s.x, s.x_next)
        return (stop, taken + (~stop).astype(taken.dtype)), x, s.state_next, x

    res = closed_loop(
        PLANT,
        held_input(jnp.array([3.0])),
        X0 * 0.1,
        dt=0.01,
        n_samples=400,
        monitor=freeze,
        monitor0=(jnp.asarray(False), jnp.asarray(0)),
    )
    xs = np.asarray(res.records)
    stopped, taken = (int(a) for a in res.monitor)
    assert stopped
    assert 0 < taken < 400
    assert np.all(np.linalg.norm(xs, axis=1) <= 0.5)
    np.testing.assert_array_equal(xs[taken:], np.repeat(xs[taken - 1 : taken], 400 - taken, 0))


@pytest.mark.slow
def test_closed_loop_is_differentiable_and_batchable() -> None:
    """grad through the loop equals a central difference; vmap over x0 equals single runs."""

    def cost(k, x0):
        res = closed_loop(
            PLANT,
            policy_law(lambda x: -k * x[:1]),
            x0,
            dt=0.01,
            n_samples=200,
            attack=attack,
            disturbance=disturbance,
            clock="sum",
            t0=jnp.zeros(()),
            record=lambda s: jnp.sum(s.x**2) + jnp.sum(s.u**2),
        )
        return jnp.sum(res.records) * 0.01

    g = float(jax.grad(cost)(1.5, jnp.asarray(X0)))
    eps = 1e-5
    fd = (float(cost(1.5 + eps, jnp.asarray(X0))) - float(cost(1.5 - eps, jnp.asarray(X0)))) / (
        2 * eps
    )
    assert g == pytest.approx(fd, rel=1e-7)
    x0s = jnp.asarray([X0, -X0, 0.5 * X0])
    batched = np.asarray(jax.vmap(lambda x0: cost(1.5, x0))(x0s))
    single = np.array([float(cost(1.5, x0)) for x0 in x0s])
    np.testing.assert_allclose(batched, single, rtol=1e-13)


def test_bad_options_are_refused() -> None:
    with pytest.raises(ValueError, match="record or monitor"):
        closed_loop(
            PLANT,
            held_input(jnp.zeros(1)),
            X0,
            dt=0.1,
            n_samples=2,
            record=lambda s: s.x,
            monitor=lambda m, s: (m, s.x_next, s.state_next, None),
        )
    with pytest.raises(ValueError, match="clock"):
        closed_loop(PLANT, held_input(jnp.zeros(1)), X0, dt=0.1, n_samples=2, clock="wall")
