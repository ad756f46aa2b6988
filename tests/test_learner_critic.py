"""The implicit critic step: optimality, stability at large gains, and the design deadline."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl.design import alpha_exact
from ptirl.learner import FixedTimeCritic, GradientCritic, PredefinedTimeCritic, prox_step


def _problem(seed: int, m: int = 40, n: int = 6):
    rng = np.random.default_rng(seed)
    omega = rng.normal(size=(m, n)) * 0.2
    w_star = rng.normal(size=n)
    target = -omega @ w_star
    return omega, target, w_star


def test_quadratic_prox_is_the_linear_solve() -> None:
    omega, target, _ = _problem(0)
    target = target + 0.01 * np.random.default_rng(9).normal(size=target.shape)
    w0 = np.ones(omega.shape[1])
    step = 3.7
    got = prox_step(
        jnp.asarray(w0),
        jnp.asarray(omega),
        jnp.asarray(target),
        jnp.ones(len(target), bool),
        step,
        (1.0,),
    )
    want = np.linalg.solve(omega.T @ omega + np.eye(len(w0)) / step, w0 / step - omega.T @ target)
    np.testing.assert_allclose(got, want, rtol=1e-10)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_two_power_prox_minimises_its_objective(seed: int) -> None:
    omega, target, _ = _problem(seed)
    target = target + 0.05 * np.random.default_rng(seed).normal(size=target.shape)
    mask = np.ones(len(target), bool)
    mask[::7] = False
    w0 = np.zeros(omega.shape[1])
    step, ex = 50.0, (0.5, 2.0)

    def f(w: np.ndarray) -> float:
        e = np.abs(omega @ w + target)[mask]
        return float(np.sum(e**1.5 / 1.5 + e**3 / 3) + np.sum((w - w0) ** 2) / (2 * step))

    got = np.asarray(
        prox_step(
            jnp.asarray(w0), jnp.asarray(omega), jnp.asarray(target), jnp.asarray(mask), step, ex
        )
    )
    ref = minimize(f, w0, method="BFGS", options={"gtol": 1e-12, "maxiter": 10000}).x
    assert f(got) <= f(ref) + 1e-10
    np.testing.assert_allclose(got, ref, atol=1e-4)


def _flow(critic, omega, target, w0, dt, n):
    mask = jnp.ones(len(target), bool)

    @jax.jit
    def run(w):
        def body(w, _):
            w = critic.step(w, jnp.asarray(omega), jnp.asarray(target), mask, dt)
            return w, w

        return jax.lax.scan(body, w, None, length=n)[1]

    return np.asarray(run(jnp.asarray(w0)))


def test_stiff_flow_is_monotone_and_chatter_free_at_1e5() -> None:
    omega, target, w_star = _problem(4, m=200, n=20)
    critic = FixedTimeCritic(gain=1e5)
    ws = _flow(critic, omega, target, np.zeros(20), 1e-3, 300)
    loss = [
        np.sum(np.abs(omega @ w + target) ** 1.5 / 1.5 + np.abs(omega @ w + target) ** 3 / 3)
        for w in ws
    ]
    assert np.all(np.diff(loss) <= 1e-12)  # implicit steps never increase the loss
    err = np.linalg.norm(ws - w_star, axis=1)
    assert err[-1] < 1e-9 * np.linalg.norm(w_star)
    assert np.all(np.diff(err) <= 1e-12)  # no overshoot / chatter around W*


def test_predefined_time_gain_meets_the_critic_deadline() -> None:
    """With exact data, α_c = eq:alpha_exact for T_W makes W̃ = 0 by T_W (Thm critic (i))."""
    omega, target, w_star = _problem(5, m=200, n=20)
    m = np.linalg.norm(omega, axis=1) ** 2 + 1  # scale rows like normalised regressors
    omega, target = omega / m[:, None], target / m
    sigma = np.linalg.svd(omega, compute_uv=False)[-1]
    t_w = 0.2
    gain = alpha_exact(t_w, sigma, 200, 0.5, 2.0)
    dt = 1e-3
    w0 = w_star + 50.0 * np.random.default_rng(0).normal(size=20)  # far away: the high power acts
    ws = _flow(PredefinedTimeCritic(gain=gain), omega, target, w0, dt, int(t_w / dt) + 1)
    assert np.linalg.norm(ws[-1] - w_star) < 1e-8 * np.linalg.norm(w0 - w_star)
    # ... and not trivially: with a gain 100x smaller it is still far at T_W.
    slow = _flow(PredefinedTimeCritic(gain=gain / 100), omega, target, w0, dt, int(t_w / dt) + 1)
    assert np.linalg.norm(slow[-1] - w_star) > 1e-3 * np.linalg.norm(w0 - w_star)


def test_law_validation() -> None:
    with pytest.raises(ValueError, match="gain"):
        GradientCritic(gain=0.0)
    with pytest.raises(ValueError, match="gamma1"):
        FixedTimeCritic(gain=1.0, gamma1=1.5)
    with pytest.raises(ValueError, match="gamma2"):
        PredefinedTimeCritic(gain=1.0, gamma2=0.9)
    assert GradientCritic(gain=1.0).exponents == (1.0,)
