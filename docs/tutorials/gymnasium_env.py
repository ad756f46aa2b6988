"""A Gymnasium environment of the paper's task, for deep-RL agents.

``ptirl.gym_env`` registers ``ptirl/SecureManipulator-v0``: the two-link manipulator of §VI
under the paper's FDI attack and disturbance (neither is observed), integrated exactly as
ptirl's simulator does (RK4, 1 ms, zero-order hold). The action is the torque in
``Box(−8, 8)`` N·m, the observation the state, the reward minus the game's running cost
times the step (so the return approximates ``−J``), and ``info`` carries the deadline
metrics: ``state_norm``, ``deadline``, ``r_x``, ``inside_r_x``, ``entry_time``,
``state_norm_at_deadline``. An episode is truncated at 12 s and terminated when ``‖x‖``
leaves Ω (radius 4).

Install the extra with ``pip install "ptirl[gym]"``. This script checks the environment
with Gymnasium's own checker and runs three simple policies through it; an agent of
stable-baselines3 or any other library uses the same ``reset``/``step``. Wrap it in
``gymnasium.wrappers.RescaleAction(env, -1, 1)`` for agents that expect ``[−1, 1]``.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import scipy.linalg
from gymnasium.utils.env_checker import check_env

import ptirl.gym_env  # registers ptirl/SecureManipulator-v0
from ptirl import TwoLinkManipulator

env = gym.make(ptirl.gym_env.ENV_ID, deadline=2.2)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    check_env(env.unwrapped)
advice = [str(w.message).split("WARN: ")[-1].split(" (range")[0] for w in caught]
print("Gymnasium's env checker: passed; its advice:", "; ".join(advice) or "none")
print("action space:", env.action_space, " observation space: Box(4,) float64")

# A saturated LQR on the linearisation at the hanging-down equilibrium (uses the model: a
# reference, not a learner), the zero policy, and random torques.
A, B = TwoLinkManipulator().linearization()
P = scipy.linalg.solve_continuous_are(A, B, np.diag([7.0, 6.0, 1.5, 1.2]), 0.06 * np.eye(2))
K = np.linalg.solve(0.06 * np.eye(2), B.T @ P)
policies = {
    "zero torque": lambda x, rng: np.zeros(2),
    "random torque": lambda x, rng: rng.uniform(-8.0, 8.0, size=2),
    "saturated LQR": lambda x, rng: np.clip(-K @ x, -8.0, 8.0),
}

print(f"\n{'policy':<15} {'return':>9} {'steps':>6} {'end':<10} {'‖x(T_p)‖':>9} {'entry r_x':>9}")
for name, policy in policies.items():
    rng = np.random.default_rng(0)
    obs, info = env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs, rng))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    end = "left Ω" if terminated else "horizon"
    at_tp = info["state_norm_at_deadline"]
    at_tp_text = "—" if at_tp is None else f"{at_tp:.3g}"
    entry_text = "—" if info["entry_time"] is None else f"{info['entry_time']:.3g} s"
    print(f"{name:<15} {total:9.3g} {steps:6d} {end:<10} {at_tp_text:>9} {entry_text:>9}")
env.close()
