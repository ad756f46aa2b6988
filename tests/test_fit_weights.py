"""``protocol.fit_weights``: the critic law run on a frozen stack to its fixed point."""

from __future__ import annotations

import numpy as np

from ptirl.experiments.protocol import FIT_MAX_STEPS, fit_weights
from ptirl.learner import FixedTimeCritic, GradientCritic, PredefinedTimeCritic, ReplayStack


def _stack(seed: int = 0, k: int = 40, n: int = 5) -> ReplayStack:
    rng = np.random.default_rng(seed)
    omega = rng.normal(size=(k, n)) / 3.0
    target = rng.normal(size=k)
    filled = np.ones(k, dtype=bool)
    filled[-3:] = False  # empty rows take no part
    omega[-3:] = 100.0
    return ReplayStack(omega=omega, target=target, filled=filled)


def test_the_gradient_law_converges_to_the_least_squares_weights() -> None:
    st = _stack()
    w, steps = fit_weights(GradientCritic(gain=1000.0), st, np.zeros(5), dt=1e-3)
    assert steps < FIT_MAX_STEPS
    m = np.asarray(st.filled)
    lstsq = np.linalg.lstsq(np.asarray(st.omega)[m], -np.asarray(st.target)[m], rcond=None)[0]
    np.testing.assert_allclose(np.asarray(w), lstsq, rtol=1e-7, atol=1e-9)


def test_the_fixed_point_does_not_depend_on_the_gain() -> None:
    # what lets a slow fit (small gain) and a fast one agree once both converge
    st = _stack(1)
    fits = [
        fit_weights(FixedTimeCritic(gain=g, gamma1=0.5, gamma2=2.0), st, np.zeros(5), dt=1e-3)
        for g in (300.0, 3000.0)
    ]
    assert all(steps < FIT_MAX_STEPS for _, steps in fits)
    np.testing.assert_allclose(np.asarray(fits[0][0]), np.asarray(fits[1][0]), atol=1e-6)
    # and it is a stationary point of the two-power loss: Σ ω_i (⌈e_i⌋^½ + ⌈e_i⌋²) = 0
    m = np.asarray(st.filled)
    e = np.asarray(st.omega)[m] @ np.asarray(fits[1][0]) + np.asarray(st.target)[m]
    grad = np.asarray(st.omega)[m].T @ (np.sign(e) * np.abs(e) ** 0.5 + np.sign(e) * e**2)
    assert np.max(np.abs(grad)) < 1e-6


def test_a_fit_stopped_by_the_step_limit_says_so() -> None:
    st = _stack(2)
    critic = PredefinedTimeCritic(gain=10.0, gamma1=0.5, gamma2=2.0)
    _, steps = fit_weights(critic, st, np.zeros(5), dt=1e-3, max_steps=3)
    assert steps == 3
    _, steps = fit_weights(critic, st, np.zeros(5), dt=1e-3)
    assert 3 < steps < FIT_MAX_STEPS
