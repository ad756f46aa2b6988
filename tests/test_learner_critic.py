"""The implicit critic step: optimality, stability at large gains, and the design deadline."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax
import jax.numpy as jnp

from ptirl.design import alpha_exact
from ptirl.learner import FixedTimeCritic, GradientCritic, PredefinedTimeCritic, prox_step
from ptirl.learner.prox import batchable_prox_step, batched_prox_step, loss_terms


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
    # one Newton iteration is exact, the second sees a step below the tolerance and stops,
    # whatever the sign of the rounding of the slope at the Newton step (twelve problems)
    noise = np.random.default_rng(10).normal(size=(12, len(target)))
    counts = jax.vmap(
        lambda c: prox_step(
            jnp.asarray(w0),
            jnp.asarray(omega),
            c,
            jnp.ones(len(target), bool),
            step,
            (1.0,),
            iterations=True,
        )[1]
    )(jnp.asarray(target + 0.01 * noise))
    assert np.all(np.asarray(counts) == 2), counts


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


def _known_prox_problem(
    seed: int, k: int = 200, n: int = 10, step: float = 10.6, rows_seed: int | None = None
):
    """A prox problem whose minimiser ``W*`` is known: the residuals at ``W*`` are chosen
    (three of them exactly 0, where ``|e|^{1.5}`` has infinite curvature) and ``W⁻`` is set
    by the optimality condition ``Σ mask ω g(e*) + (W* − W⁻)/step = 0``. The paper's sizes
    and stiffness (``α_c h ≈ 10.6``). ``rows_seed``: draw the rows from another seed (lanes
    that share a stack)."""
    exponents = (0.5, 2.0)
    rows = np.random.default_rng(seed if rows_seed is None else rows_seed)
    omega = 0.1 * rows.normal(size=(k + 1, n))
    rng = np.random.default_rng([seed, 1])
    w_star = rng.normal(size=n)
    e_star = 0.05 * rng.normal(size=k + 1)
    e_star[rng.choice(k + 1, 3, replace=False)] = 0.0
    mask = np.ones(k + 1, bool)
    mask[rng.choice(k + 1, 10, replace=False)] = False
    target = e_star - omega @ w_star
    g = sum(np.sign(e_star) * np.abs(e_star) ** q for q in exponents)
    w_minus = w_star + step * omega.T @ (mask * g)
    return w_minus, omega, target, mask, step, exponents, w_star


@pytest.mark.parametrize("seed", range(4))
def test_prox_step_finds_a_known_minimiser_where_residuals_vanish(seed: int) -> None:
    """To 1e-10 (1 + ‖W*‖∞) (the Armijo line search of the solver before 2026-12-24
    stopped 5e-7 to 3e-6 away on problems like these)."""
    *args, step, exponents, w_star = _known_prox_problem(seed)
    got = np.asarray(jax.jit(lambda *a: prox_step(*a, step, exponents))(*args))
    assert np.max(np.abs(got - w_star)) <= 1e-10 * (1.0 + np.max(np.abs(w_star)))


@pytest.mark.slow
def test_batched_prox_step_finds_each_lanes_known_minimiser() -> None:
    """Twelve lanes, different minimisers: with the rows per lane, and with a stack shared by
    the lanes (more than ``GROUP_DIVISOR`` lanes, so the gathered line searches run)."""
    problems = [_known_prox_problem(s) for s in range(12)]
    shared = [_known_prox_problem(s, rows_seed=99) for s in range(12)]
    for batch, stack in ((problems, None), (shared, jnp.asarray(shared[0][1][:-1]))):
        w_minus, omega, target, mask, step, exponents, w_star = (
            np.stack(a) if i != 5 else a[0] for i, a in enumerate(zip(*batch, strict=True))
        )
        rows = omega if stack is None else omega[:, -1]
        got = jax.jit(lambda *a, s=stack, e=exponents: batched_prox_step(*a, e, stack=s))(
            *(jnp.asarray(a) for a in (w_minus, rows, target, mask, step))
        )
        err = np.max(np.abs(np.asarray(got) - w_star), axis=1)
        assert np.all(err <= 1e-10 * (1.0 + np.max(np.abs(w_star), axis=1))), err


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


@pytest.mark.parametrize("exponents", [(0.5, 2.0), (1.0,), (0.75, 3.0), (1.5, 2.5)])
def test_fast_loss_terms_agree_with_pow_to_a_few_ulp(exponents) -> None:
    """The batched step's sqrt-and-products powers against ``pow`` (same formula otherwise)."""
    e = jnp.asarray(np.concatenate([np.geomspace(1e-14, 1e3, 60), -np.geomspace(1e-9, 10, 20)]))
    for fast, slow in zip(
        loss_terms(e, exponents, fast=True), loss_terms(e, exponents), strict=True
    ):
        np.testing.assert_allclose(np.asarray(fast), np.asarray(slow), rtol=8e-16, atol=0)


@pytest.mark.slow
def test_batchable_prox_step_is_prox_step_alone_and_the_batched_step_under_vmap() -> None:
    """One lane: exactly ``prox_step``; under ``vmap``: exactly ``batched_prox_step``, with the
    stack shared (unbatched) or per lane."""
    exponents = (0.5, 2.0)
    rng = np.random.default_rng(4)
    b, k, n = 9, 12, 5
    stack = jnp.asarray(0.3 * rng.normal(size=(k, n)))
    online = jnp.asarray(0.3 * rng.normal(size=(b, n)))
    w = jnp.asarray(rng.normal(size=(b, n)))
    target = jnp.asarray(rng.normal(size=(b, k + 1)))
    mask = jnp.ones((b, k + 1), bool)
    step = jnp.full(b, 0.8)
    fn = batchable_prox_step(exponents)
    omega0 = jnp.concatenate([stack, online[0][None]])
    np.testing.assert_array_equal(
        np.asarray(jax.jit(fn)(w[0], stack, online[0], target[0], mask[0], step[0])),
        np.asarray(
            jax.jit(prox_step, static_argnums=5)(w[0], omega0, target[0], mask[0], 0.8, exponents)
        ),
    )
    shared = jax.jit(jax.vmap(fn, in_axes=(0, None, 0, 0, 0, 0)))(
        w, stack, online, target, mask, step
    )
    want = jax.jit(
        lambda *a: batched_prox_step(a[0], a[2], a[3], a[4], a[5], exponents, stack=a[1])
    )(w, stack, online, target, mask, step)
    np.testing.assert_array_equal(np.asarray(shared), np.asarray(want))
    stacks = jnp.broadcast_to(stack, (b, k, n))
    per_lane = jax.jit(jax.vmap(fn))(w, stacks, online, target, mask, step)
    omega = jnp.concatenate([stacks, online[:, None]], axis=1)
    want = jax.jit(lambda *a: batched_prox_step(*a, exponents))(w, omega, target, mask, step)
    np.testing.assert_array_equal(np.asarray(per_lane), np.asarray(want))
