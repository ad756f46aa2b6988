"""A Gymnasium environment of the paper's secure manipulator game (optional extra ``ptirl[gym]``).

The task of ``sec:simulation`` as a reinforcement-learning environment, so that a deep-RL
agent can be compared with ptirl's learner on the same plant, cost, attack and disturbance:

* **plant** -- :class:`ptirl.plants.TwoLinkManipulator`, integrated by classical RK4 with
  step ``dt`` (1 ms) while the action is held (zero-order hold): the loop of
  :func:`ptirl.simulate.closed_loop`, as ``ptirl run`` integrates it; the attack ``a(t)``
  and disturbance ``d(t)`` are evaluated at the RK4 stage times;
* **action** -- the applied torque ``u ∈ Box(−ū, ū)`` (N·m, float64); actions outside the box
  are clipped to it; a non-finite action raises ``ValueError``. Agents that want ``[−1, 1]``
  wrap the env in ``gymnasium.wrappers.RescaleAction``;
* **observation** -- the state ``x = (q1, q2, q̇1, q̇2)`` (float64) in ``Ω``, so the space is
  the box ``[−omega_radius, omega_radius]⁴`` around the ball;
* **exogenous signals** -- the paper's FDI attack :func:`ptirl.signals.PaperAttack` (matched,
  enters like ``u``) and torque disturbance :func:`ptirl.signals.PaperDisturbance`, unknown
  to the agent (neither is in the observation);
* **reward** -- minus the game's running cost ``eq:running_cost`` integrated over the step,
  ``r_k = −Σ_j ℓ(x_j, u_k, a(t_j), d(t_j)) dt`` (left Riemann sum over the ``substeps``
  RK4 steps), so that the return approximates ``−J`` of ``eq:performance``. ``ℓ`` uses the
  cost of :meth:`ptirl.game.Game.paper` with the ``λx`` the design layer computes from the
  deadline (``eq:lambda_x``); the control penalty ``U(u)`` (``eq:nonquadratic_cost``) is
  evaluated on ``u`` itself with :func:`ptirl.game.control_penalty`, which is finite on the
  closed box (``|u| = ū`` is a valid action; the pre-activation ``atanh(u/ū)`` is not);
* **episode end** -- *terminated* when an RK4 step would take the state out of the
  operating domain ``Ω = {‖x‖ ≤ omega_radius}`` or make it non-finite (checked at every
  RK4 step); that step is not applied, so the last observation and ``info["t"]`` are the
  last state in Ω and its time (the step's running cost is in the reward); *truncated* at
  the horizon (12 s);
* **info** -- the deadline metrics: ``t``, ``state_norm`` ``‖x‖``, ``deadline`` ``T_p``,
  ``r_x``, ``inside_r_x`` (``‖x‖ ≤ r_x``), ``entry_time`` (the time since which ``‖x‖ ≤ r_x``
  has held up to now, ``None`` while outside), ``state_norm_at_deadline`` (``None`` before
  ``T_p``), ``left_omega``, and the ``attack`` and ``disturbance`` at the start of the step.

Registration
------------
Importing this module registers the id :data:`ENV_ID` (``"ptirl/SecureManipulator-v0"``)
with Gymnasium. Either import it first, or let Gymnasium import it through the
``"module:id"`` form of the id::

    import gymnasium as gym
    env = gym.make("ptirl.gym_env:ptirl/SecureManipulator-v0", deadline=2.2)

>>> import gymnasium as gym
>>> import ptirl.gym_env
>>> env = gym.make(ptirl.gym_env.ENV_ID)
>>> obs, info = env.reset(seed=0)
>>> obs.tolist()  # the paper's nominal initial state
[1.47, -1.155, 0.42, -0.315]
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
>>> round(info["t"], 6), info["deadline"], terminated, truncated
(0.001, 2.2, False, False)

Install the extra with ``pip install "ptirl[gym]"`` (``gymnasium>=1.0``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "ptirl.gym_env needs Gymnasium: install the extra with pip install 'ptirl[gym]' "
        "(gymnasium>=1.0)"
    ) from exc

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int, check_positive
from ptirl.design import DesignParameters, design
from ptirl.game import Game, control_penalty, state_penalty
from ptirl.plants import TwoLinkManipulator
from ptirl.signals import PaperAttack, PaperDisturbance, Signal, ZeroSignal
from ptirl.simulate import Sample, closed_loop, held_input

__all__ = ["ENV_ID", "PAPER_X0", "SecureManipulatorEnv"]

#: The registered Gymnasium id.
ENV_ID = "ptirl/SecureManipulator-v0"

#: The paper's nominal initial state ``x(0) = (1.470, −1.155, 0.420, −0.315)`` (``sec:simulation``).
PAPER_X0 = (1.470, -1.155, 0.420, -0.315)


def _signal(name: str, value: str | Signal, paper: Callable[[], Signal], dim: int) -> Signal:
    if isinstance(value, Signal):
        if value.dim != dim:
            raise ValueError(f"{name} has dim = {value.dim}; the manipulator needs {dim}")
        return value
    if value == "paper":
        return paper()
    if value == "zero":
        return ZeroSignal(dim)
    raise ValueError(f"{name} = {value!r}; allowed: 'paper', 'zero' or a ptirl.signals.Signal")


def _make_step(
    plant: TwoLinkManipulator,
    game: Game,
    attack: Signal,
    disturbance: Signal,
    dt: float,
    substeps: int,
    omega_radius: float,
) -> Callable[..., Any]:
    """Compile ``step(x, u, n) -> (x_next, reward, left, taken, a, d)`` for action number ``n``.

    ``a``, ``d`` are the signals at the start of the step; ``taken`` counts the RK4 steps
    applied (``substeps`` unless one would have left Ω).
    """

    def cost(t: jax.Array, x: jax.Array, u: jax.Array) -> jax.Array:
        a, d = attack(t), disturbance(t)
        return (
            state_penalty(x, game)
            + control_penalty(u, game)
            - game.gamma_a**2 * a @ game.T @ a
            - game.gamma_d**2 * d @ game.S @ d
        )

    def leave_omega(m: Any, s: Sample) -> tuple[Any, jax.Array, Any, None]:
        """Reward of the RK4 step; a step out of Ω (or to a non-finite state) is not applied."""
        left, reward, taken = m
        active = ~left
        reward = reward - jnp.where(active, cost(s.t, s.x, s.u) * dt, 0.0)
        leaves = ~jnp.all(jnp.isfinite(s.x_next)) | (jnp.linalg.norm(s.x_next) > omega_radius)
        move = active & ~leaves
        x = jnp.where(move, s.x_next, s.x)
        taken = taken + move.astype(taken.dtype)
        return (left | leaves, reward, taken), x, s.state_next, None

    def step(x: jax.Array, u: jax.Array, n: jax.Array) -> Any:
        # each RK4 step is a sample of the loop (Ω is checked after every one)
        res = closed_loop(
            plant,
            held_input(u),
            x,
            dt=dt,
            n_samples=substeps,
            attack=attack,
            disturbance=disturbance,
            start=n * substeps,
            monitor=leave_omega,
            monitor0=(jnp.asarray(False), jnp.asarray(0.0), jnp.asarray(0)),
        )
        left, reward, taken = res.monitor
        t0 = n * substeps * dt
        return res.x, reward, left, taken, attack(t0), disturbance(t0)

    return jax.jit(step)


class SecureManipulatorEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """The two-link manipulator under the paper's FDI attack and disturbance (``sec:simulation``).

    See the module docstring for the action, observation, reward, episode end and info.

    Parameters
    ----------
    deadline : float
        ``T_p`` [s]; sets ``λx`` of the cost through the design layer (``eq:lambda_x``, with
        the paper's other design parameters) and the deadline metrics in ``info``.
    horizon : float
        Episode length [s] before truncation (the paper simulates 12 s).
    dt : float
        RK4 step [s] (1 ms, as in ptirl's simulator).
    substeps : int
        RK4 steps per action (the action is held over ``substeps · dt``); 1 gives ptirl's
        1 kHz sampling.
    r_x : float
        Terminal radius of the deadline metrics (the paper's 0.04).
    omega_radius : float
        Radius of the operating domain Ω; leaving it terminates the episode.
    x0 : sequence of float, optional
        Initial state; defaults to :data:`PAPER_X0`. ``reset(options={"x0": ...})`` overrides it
        for one episode.
    init_radius : float, optional
        If given, every reset draws ``x(0)`` uniformly from the ball of this radius with the
        environment's seeded generator instead of using ``x0``.
    attack, disturbance : {"paper", "zero"} or ptirl.signals.Signal
        The exogenous signals (2-vectors).
    plant : TwoLinkManipulator, optional
        The plant, e.g. with other inertia values; defaults to the paper's.
    render_mode : None
        No rendering is provided.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012  (Gymnasium's interface)

    def __init__(
        self,
        *,
        deadline: float = 2.2,
        horizon: float = 12.0,
        dt: float = 1e-3,
        substeps: int = 1,
        r_x: float = 0.04,
        omega_radius: float = 4.0,
        x0: Any = None,
        init_radius: float | None = None,
        attack: str | Signal = "paper",
        disturbance: str | Signal = "paper",
        plant: TwoLinkManipulator | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}; allowed: None (no rendering)")
        self.render_mode = render_mode
        self.plant = TwoLinkManipulator() if plant is None else plant
        self.design = design(DesignParameters(deadline=deadline))
        self.game = Game.paper(lambda_x=self.design.lambda_x)
        self.deadline = float(self.design.T_p)
        self.dt = check_positive("dt", dt)
        self.substeps = check_int("substeps", substeps, low=1)
        self.horizon = check_positive("horizon", horizon)
        self.r_x = check_positive("r_x", r_x)
        self.omega_radius = check_positive("omega_radius", omega_radius)
        self.init_radius = (
            None if init_radius is None else check_positive("init_radius", init_radius)
        )
        n, m = self.plant.n_state, self.plant.n_input
        self.x0 = self._initial_state(PAPER_X0 if x0 is None else x0)
        self.attack = _signal("attack", attack, PaperAttack, m)
        self.disturbance = _signal("disturbance", disturbance, PaperDisturbance, m)
        #: Number of actions per episode before truncation.
        self.max_actions = max(1, round(self.horizon / (self.dt * self.substeps)))
        self.u_bar = np.asarray(self.game.u_bar, dtype=np.float64)
        self.action_space = spaces.Box(low=-self.u_bar, high=self.u_bar, dtype=np.float64)
        # every observation lies in the ball Ω, hence in this box
        r = self.omega_radius
        self.observation_space = spaces.Box(low=-r, high=r, shape=(n,), dtype=np.float64)
        self._step = _make_step(
            self.plant,
            self.game,
            self.attack,
            self.disturbance,
            self.dt,
            self.substeps,
            self.omega_radius,
        )
        self._signals = jax.jit(lambda t: (self.attack(t), self.disturbance(t)))
        self._x = self.x0.copy()
        self._t = 0.0
        self._n = 0
        self._entry: float | None = None
        self._norm_at_deadline: float | None = None
        self._left = False

    def _initial_state(self, x0: Any) -> np.ndarray:
        x = np.array(x0, dtype=np.float64)
        if x.shape != (self.plant.n_state,) or not np.all(np.isfinite(x)):
            raise ValueError(f"x0 = {x0!r}; allowed: {self.plant.n_state} finite numbers")
        if np.linalg.norm(x) > self.omega_radius:
            raise ValueError(
                f"x0 = {x.tolist()} has ‖x0‖ = {np.linalg.norm(x):.4g} > omega_radius = "
                f"{self.omega_radius:g}; allowed: inside Ω"
            )
        return x

    def _info(self, a: Any, d: Any) -> dict[str, Any]:
        norm = float(np.linalg.norm(self._x))
        return {
            "t": self._t,
            "state_norm": norm,
            "deadline": self.deadline,
            "r_x": self.r_x,
            "inside_r_x": bool(norm <= self.r_x),
            "entry_time": self._entry,
            "state_norm_at_deadline": self._norm_at_deadline,
            "left_omega": self._left,
            "attack": np.array(a, dtype=np.float64),
            "disturbance": np.array(d, dtype=np.float64),
        }

    def _update_metrics(self) -> None:
        norm = float(np.linalg.norm(self._x))
        if norm <= self.r_x:
            if self._entry is None:
                self._entry = self._t
        else:
            self._entry = None
        # the first sample at or after T_p (half a step of slack against rounding of n·dt)
        if self._norm_at_deadline is None and self._t >= self.deadline - 0.5 * self.dt:
            self._norm_at_deadline = norm

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at ``x0`` (or ``options["x0"]``, or a draw in ``init_radius``).

        Returns
        -------
        observation : (4,) float64 array
        info : dict
            The deadline metrics at ``t = 0``.
        """
        super().reset(seed=seed)
        options = options or {}
        if "x0" in options:
            x = self._initial_state(options["x0"])
        elif self.init_radius is not None:
            n = self.plant.n_state
            z = self.np_random.standard_normal(n)
            z /= np.linalg.norm(z)
            x = z * self.init_radius * self.np_random.uniform() ** (1.0 / n)
        else:
            x = self.x0.copy()
        self._x = x
        self._t = 0.0
        self._n = 0
        self._left = False
        self._entry = 0.0 if np.linalg.norm(x) <= self.r_x else None
        self._norm_at_deadline = None
        return self._x.copy(), self._info(*self._signals(0.0))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the torque ``action`` for ``substeps · dt`` seconds.

        Returns
        -------
        observation : (4,) float64 array
        reward : float
            ``−∫ ℓ dt`` over the step (left Riemann sum at the RK4 grid).
        terminated : bool
            The next RK4 step would leave Ω (or give a non-finite state).
        truncated : bool
            The horizon was reached.
        info : dict
            The deadline metrics after the step, with the signals at its start.
        """
        if self._left:
            raise RuntimeError(
                "the episode has terminated (the next step would leave Ω); call reset()"
            )
        raw = np.asarray(action, dtype=np.float64).reshape(-1)
        if raw.shape != self.u_bar.shape:
            raise ValueError(f"action has shape {raw.shape}; expected {self.u_bar.shape}")
        if not np.all(np.isfinite(raw)):
            raise ValueError(f"action = {raw.tolist()}; allowed: finite torques (N·m)")
        u = np.clip(raw, -self.u_bar, self.u_bar)
        x, reward, left, taken, a, d = self._step(self._x, u, self._n)
        self._x = np.array(x, dtype=np.float64)
        self._t = (self._n * self.substeps + int(taken)) * self.dt
        self._n += 1
        self._left = bool(left)
        self._update_metrics()
        info = self._info(a, d)
        truncated = (not self._left) and self._n >= self.max_actions
        return self._x.copy(), float(reward), self._left, truncated, info

    def running_cost(self, x: Any, u: Any, t: float) -> float:
        """``ℓ(x, u, a(t), d(t))`` of ``eq:running_cost`` for one state and torque."""
        a, d = self.attack(t), self.disturbance(t)
        g = self.game
        return float(
            state_penalty(jnp.asarray(x, dtype=jnp.float64), g)
            + control_penalty(jnp.asarray(u, dtype=jnp.float64), g)
            - g.gamma_a**2 * a @ g.T @ a
            - g.gamma_d**2 * d @ g.S @ d
        )


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="ptirl.gym_env:SecureManipulatorEnv")
