"""The Gymnasium environment: Gymnasium's own checker, the same task as ptirl's simulator."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip(
    "gymnasium", reason="the Gymnasium environment needs the extra: pip install 'ptirl[gym]'"
)

import ptirl  # noqa: E402, F401  (float64 on import)

# isort: split
import jax.numpy as jnp  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

from ptirl.basis import PolynomialBasis  # noqa: E402
from ptirl.design import DesignParameters, design  # noqa: E402
from ptirl.game import Game, running_cost  # noqa: E402
from ptirl.gym_env import ENV_ID, PAPER_X0, SecureManipulatorEnv  # noqa: E402
from ptirl.learner import IRLController  # noqa: E402
from ptirl.plants import TwoLinkManipulator  # noqa: E402
from ptirl.signals import PaperAttack, PaperDisturbance  # noqa: E402
from ptirl.simulate import simulate  # noqa: E402

# The action space is the physical torque box [−ū, ū] = [−8, 8] N·m, as the issue asks; the
# checker recommends a normalised [−1, 1] box (a wrapper, gymnasium.wrappers.RescaleAction,
# gives that to agents that want it), and that recommendation is the one warning allowed.
ACTION_BOX_ADVICE = "ignore:.*For Box action spaces, we recommend:UserWarning"


@pytest.mark.filterwarnings(ACTION_BOX_ADVICE)
def test_gymnasium_env_checker_passes() -> None:
    env = gym.make(ENV_ID)
    check_env(env.unwrapped)
    env.close()


@pytest.mark.slow
@pytest.mark.filterwarnings(ACTION_BOX_ADVICE)
def test_checker_passes_with_random_initial_states_and_substeps() -> None:
    env = gym.make(ENV_ID, init_radius=1.0, substeps=10, deadline=10.0)
    check_env(env.unwrapped)
    a, _ = env.reset(seed=3)
    b, _ = env.reset(seed=3)
    c, _ = env.reset(seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.linalg.norm(a) <= 1.0


def test_make_through_module_path_and_spaces() -> None:
    env = gym.make("ptirl.gym_env:" + ENV_ID)
    assert env.action_space.dtype == np.float64
    assert env.observation_space.dtype == np.float64
    np.testing.assert_array_equal(env.action_space.high, [8.0, 8.0])
    np.testing.assert_array_equal(env.action_space.low, [-8.0, -8.0])
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(obs, PAPER_X0)
    assert obs.dtype == np.float64
    assert info["t"] == 0.0
    assert info["deadline"] == 2.2
    assert info["r_x"] == 0.04
    assert info["entry_time"] is None
    assert info["state_norm_at_deadline"] is None


@pytest.mark.slow
def test_reward_is_minus_running_cost_times_dt() -> None:
    """One RK4 step: r = −ℓ(x0, u, a(0), d(0)) dt, with ℓ of ptirl.game.running_cost at the
    pre-activation atanh(u/ū); at |u| = ū the penalty takes its finite limit."""
    env = SecureManipulatorEnv()
    game = Game.paper(lambda_x=design(DesignParameters(deadline=2.2)).lambda_x)
    x0 = np.asarray(PAPER_X0)
    a0, d0 = PaperAttack()(0.0), PaperDisturbance()(0.0)
    u = np.array([3.0, -7.5])
    env.reset()
    _, reward, *_ = env.step(u)
    s_u = -np.arctanh(u / 8.0)  # u = −ū tanh(s_u)
    expected = -float(running_cost(x0, s_u, a0, d0, game)) * 1e-3
    assert reward == pytest.approx(expected, rel=1e-12)
    assert env.running_cost(x0, u, 0.0) * -1e-3 == pytest.approx(reward, rel=1e-12)
    env.reset()
    _, r_edge, *_ = env.step(np.array([8.0, -8.0]))
    env.reset()
    near = 8.0 * np.tanh(18.0)  # the largest |u| a ptirl policy applies
    _, r_inside, *_ = env.step(np.array([near, -near]))
    assert np.isfinite(r_edge)
    assert r_edge == pytest.approx(r_inside, rel=1e-6)


@pytest.mark.slow
def test_the_env_is_the_simulators_task() -> None:
    """Driving the env with ptirl's controller (frozen weights) gives ptirl's trajectory:
    the same plant, signals, RK4 and zero-order hold, to rounding."""
    plant = TwoLinkManipulator()
    basis = PolynomialBasis(4, degrees=(2,))
    ctrl = IRLController(
        basis=basis,
        game=Game.paper(lambda_x=5.0),
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=None,
        dt=1e-3,
        window_steps=50,
    )
    w = jnp.asarray([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])
    n_steps = 200
    _, traj = simulate(
        plant,
        ctrl,
        np.asarray(PAPER_X0),
        ctrl.init(w, k=1),
        attack=PaperAttack(),
        disturbance=PaperDisturbance(),
        t_final=n_steps * 1e-3,
    )
    env = SecureManipulatorEnv(horizon=n_steps * 1e-3)
    obs, _ = env.reset()
    xs, us = [obs], []
    for _ in range(n_steps):
        u = np.asarray(ctrl.policy(w, jnp.asarray(obs))[0])
        obs, _, terminated, truncated, _ = env.step(u)
        xs.append(obs)
        us.append(u)
        assert not terminated
    assert truncated
    np.testing.assert_allclose(np.array(xs), traj.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(us), traj.u[:-1], rtol=0, atol=1e-12)


@pytest.mark.slow
def test_truncation_termination_and_deadline_metrics() -> None:
    env = SecureManipulatorEnv(horizon=0.005)
    env.reset()
    flags = [env.step(np.zeros(2))[3] for _ in range(5)]
    assert flags == [False, False, False, False, True]

    # Without torque the arm swings out of Ω (‖x‖ > 4) in about 0.69 s: terminated.
    env = SecureManipulatorEnv()
    env.reset()
    for _ in range(2000):
        obs, _, terminated, truncated, info = env.step(np.zeros(2))
        if terminated:
            break
    assert terminated
    assert not truncated
    assert info["left_omega"]
    # the step out of Ω is not applied: the last observation is the last state in Ω
    assert 3.95 < np.linalg.norm(obs) <= 4.0
    assert env.observation_space.contains(obs)
    assert info["state_norm"] == pytest.approx(np.linalg.norm(obs), rel=1e-15)
    assert 0.5 < info["t"] < 1.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))

    # A terminal radius that holds from the start: entry at t = 0; T_p passes at 5 steps.
    env = SecureManipulatorEnv(deadline=0.4, horizon=1.0, r_x=10.0, substeps=100)
    _, info = env.reset()
    assert info["entry_time"] == 0.0
    infos = [env.step(np.zeros(2))[4] for _ in range(5)]
    assert [i["state_norm_at_deadline"] is None for i in infos] == [True] * 3 + [False] * 2
    assert infos[3]["state_norm_at_deadline"] == pytest.approx(infos[3]["state_norm"])
    assert all(i["entry_time"] == 0.0 and i["inside_r_x"] for i in infos)


def test_bad_arguments_are_rejected() -> None:
    with pytest.raises(ValueError, match="omega_radius"):
        SecureManipulatorEnv(x0=[5.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="attack"):
        SecureManipulatorEnv(attack="loud")
    with pytest.raises(ValueError, match="render_mode"):
        SecureManipulatorEnv(render_mode="human")
    env = SecureManipulatorEnv()
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


@pytest.mark.slow
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_action_is_refused(bad: float) -> None:
    env = SecureManipulatorEnv()
    env.reset()
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, bad]))
    obs, reward, *_ = env.step(np.zeros(2))  # the refused action did not advance the env
    assert np.isfinite(reward)
    assert env.observation_space.contains(obs)


@pytest.mark.slow
@pytest.mark.parametrize("radius", [4.0, 2.5])
def test_observation_space_is_bounded_by_the_termination_radius(radius: float) -> None:
    """The box is [−r, r]ⁿ around Ω = {‖x‖ ≤ r}; every observation of an episode that ends
    by leaving Ω, at one and at several RK4 steps per action, lies in it."""
    for substeps in (1, 7):
        env = SecureManipulatorEnv(omega_radius=radius, substeps=substeps)
        np.testing.assert_array_equal(env.observation_space.high, np.full(4, radius))
        np.testing.assert_array_equal(env.observation_space.low, np.full(4, -radius))
        obs, _ = env.reset()
        norms = [np.linalg.norm(obs)]
        for _ in range(3000):
            obs, reward, terminated, truncated, info = env.step(np.array([8.0, -8.0]))
            assert env.observation_space.contains(obs)
            assert np.isfinite(reward)
            norms.append(np.linalg.norm(obs))
            if terminated or truncated:
                break
        assert terminated
        assert info["left_omega"]
        assert max(norms) <= radius
        assert info["t"] == pytest.approx(round(info["t"] / 1e-3) * 1e-3, abs=1e-12)
