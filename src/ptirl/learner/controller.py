"""The finite-window integral RL controller: ``init(...) -> state``, ``step(state, t, x)``.

The controller is built only from what a real controller has: measured states, the known
input map ``g`` and disturbance map ``k`` (plain functions of ``x``), the game's cost, the
critic basis and a critic law. It never receives the plant or its drift ``f``: the integral
form of the HJI equation over a window (``eq:integral_HJI``) needs only measured states and
the learned running cost (``eq:ideal_learned_running_costs``). Because
``step`` is a pure function of ``(state, t, x)`` it can run inside ptirl's compiled
simulator, inside another integrator, or at a fixed sample rate against hardware.

One step at time ``t`` with measured state ``x``:

1. ``∇V̂ = ∇φ(x)ᵀW``; learned saddle policies ``û, â, d̂`` (``eq:u_hat``--``eq:d_hat``) and the
   learned running cost ``ℓ̂`` (``eq:running_cost``).
2. Applied input ``u = −Ū tanh(s_û + p(t))``: an optional probing signal ``p`` acts on the
   pre-activation, so ``|u_j| < ū_j`` holds for the applied input as well.
3. The window buffers give ``Δφ`` and ``ρ`` (``eq:Dphi``, ``eq:rho``); normalisation
   (``eq:online_normalization``); while ``t ≤ record_until`` the window is offered to the
   replay stack.
4. From ``t ≥ learn_from`` the critic law advances ``W`` by one implicit step over the
   online residual and the stack (``eq:critic_update``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

import ptirl._jax  # noqa: F401  (float64)
from ptirl._checks import check_int, check_positive, check_real
from ptirl.basis import Basis
from ptirl.game import PREACTIVATION_LIMIT, Game, running_cost, saddle_policies
from ptirl.learner.critic import CriticLaw
from ptirl.learner.replay import RECORDING_POLICIES, ReplayStack, informativity, normalize, record
from ptirl.learner.window import WindowState, window_init, window_push

ArrayFn = Callable[[jnp.ndarray], jnp.ndarray]
SignalFn = Callable[[jnp.ndarray], jnp.ndarray]
OFF_POLICY_MODES = ("off", "input", "full")


class ControllerState(NamedTuple):
    """Everything the controller remembers between samples."""

    weights: jnp.ndarray  # (N,) critic weights Ŵ
    window: WindowState
    stack: ReplayStack
    sigma_min: jnp.ndarray  # σ_min(Ω̄) of the stack (updated when it changes)
    cond: jnp.ndarray  # cond(Ω̄)
    n_steps: jnp.ndarray  # samples processed
    u_prev: jnp.ndarray  # (m,) input applied over the previous interval


class ControllerOutput(NamedTuple):
    """What one sample produces (all float64)."""

    u: jnp.ndarray  # (m,) applied input
    u_learned: jnp.ndarray  # (m,) learned policy û
    a_hat: jnp.ndarray  # (m,) learned worst-case attack â
    d_hat: jnp.ndarray  # (s,) learned worst-case disturbance d̂
    cost_rate: jnp.ndarray  # ℓ̂
    omega: jnp.ndarray  # (N,) normalised regressor of the current window
    target: jnp.ndarray  # ρ/m of the current window
    window_valid: jnp.ndarray  # a whole window has been seen
    residual: jnp.ndarray  # normalised online residual e (before the update)
    sigma_min: jnp.ndarray
    cond: jnp.ndarray


class FlatStep(NamedTuple):
    """:meth:`IRLController.flat_step`: the first flat state, the compiled step over it and
    the map from a flat state back to a :class:`ControllerState`."""

    z0: jnp.ndarray
    step: Callable[..., tuple[jnp.ndarray, jnp.ndarray]]
    state: Callable[[jnp.ndarray], ControllerState]


@dataclass(frozen=True, eq=False)
class IRLController:
    """Finite-window integral RL with replay (paper §III).

    Parameters
    ----------
    basis, game : the critic basis φ (``φ(0) = 0``) and the constrained game.
    input_map, disturbance_map : the known ``g(x)`` (n×m) and ``k(x)`` (n×s).
    critic : the critic law, or ``None`` to keep the weights frozen (policy evaluation only,
        e.g. to collect a data bank).
    dt : sample time [s]; ``window_steps · dt`` is the reinforcement window ``T``.
    recording : replay recording policy, one of ``"none" | "fill" | "maximize"``.
    record_until : windows are offered to the stack while ``t ≤ record_until`` [s].
    record_every : offer every ``record_every``-th window (neighbouring windows are nearly
        collinear).
    learn_from : the critic starts at this time [s].
    probe : optional probing signal ``p(t)`` (m,) added to the policy pre-activation while
        ``t < probe_until``.
    off_policy : off-policy correction of ``Δφ`` (``g`` and ``k`` are known):

        * ``"off"`` -- none (the paper's windows).
        * ``"input"`` -- subtract ``∫ ∇φ g (u − û)``, so windows recorded under probing
          evaluate the learned policy û.
        * ``"full"`` -- subtract ``∫ ∇φ [g (u − û − â) − k d̂]``: the windows evaluate the
          learned saddle triple ``(û, â, d̂)`` exactly. Valid only when the plant's actual
          attack and disturbance are zero during the window, i.e. a controlled
          data-collection experiment, never online under an unmeasured attack.
    online_term : include the current window's residual in the critic loss.
    initial_policy, initial_policy_until : optional admissible feedback ``x ↦ u`` (with
        ``|u| < ū``) applied instead of the learned one while ``t < initial_policy_until``.
    """

    basis: Basis
    game: Game
    input_map: ArrayFn
    disturbance_map: ArrayFn
    critic: CriticLaw | None
    dt: float
    window_steps: int
    recording: str = "none"
    record_until: float = 0.0
    record_every: int = 1
    learn_from: float = 0.0
    probe: SignalFn | None = None
    initial_policy: ArrayFn | None = None
    initial_policy_until: float = 0.0
    probe_until: float = 0.0
    off_policy: str = "off"
    online_term: bool = True

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        check_int("window_steps", self.window_steps, low=1)
        check_int("record_every", self.record_every, low=1)
        check_real("record_until", self.record_until, low=0.0, low_open=False)
        check_real("learn_from", self.learn_from, low=0.0, low_open=False)
        check_real("probe_until", self.probe_until, low=0.0, low_open=False, allow_inf=True)
        check_real(
            "initial_policy_until",
            self.initial_policy_until,
            low=0.0,
            low_open=False,
            allow_inf=True,
        )
        if self.off_policy not in OFF_POLICY_MODES:
            raise ValueError(
                f"off_policy = {self.off_policy!r}; allowed: {', '.join(OFF_POLICY_MODES)}"
            )
        if self.recording not in RECORDING_POLICIES:
            raise ValueError(
                f"recording = {self.recording!r}; allowed: {', '.join(RECORDING_POLICIES)}"
            )

    @property
    def window(self) -> float:
        """The reinforcement window ``T`` [s]."""
        return self.window_steps * self.dt

    def init(
        self, weights: jnp.ndarray, stack: ReplayStack | None = None, k: int = 0
    ) -> ControllerState:
        """Initial state from initial weights and an (optionally pre-filled) replay stack."""
        w0 = jnp.asarray(weights, dtype=jnp.float64)
        n_basis = self.basis.size
        if w0.shape != (n_basis,):
            raise ValueError(f"initial weights have shape {w0.shape}; the basis needs ({n_basis},)")
        if stack is None:
            stack = ReplayStack.empty(max(int(k), 1), n_basis)
        if stack.omega.shape[1] != n_basis:
            raise ValueError(
                f"replay stack has {stack.omega.shape[1]} columns; "
                f"the basis has {n_basis} functions"
            )
        smin, cond = informativity(stack)
        return ControllerState(
            weights=w0,
            window=window_init(n_basis, self.window_steps),
            stack=stack,
            sigma_min=smin,
            cond=cond,
            n_steps=jnp.asarray(0),
            u_prev=jnp.zeros(self.game.u_bar.shape),
        )

    def policy(
        self,
        weights: jnp.ndarray,
        x: jnp.ndarray,
        g: jnp.ndarray | None = None,
        k: jnp.ndarray | None = None,
    ) -> tuple[jnp.ndarray, ...]:
        """Learned saddle policies and cost at ``x``: ``(û, â, d̂, s_û, ℓ̂, ∇φ, g, k)``.

        ``g``, ``k``: the input and disturbance maps at ``x`` as numbers (n×m, n×s), e.g. from
        a plant's own model or sensors; when given, :attr:`input_map` / :attr:`disturbance_map`
        are not called.
        """
        jac = self.basis.jacobian(x)  # (N, n)
        g = self.input_map(x) if g is None else jnp.asarray(g, dtype=jnp.float64)
        k = self.disturbance_map(x) if k is None else jnp.asarray(k, dtype=jnp.float64)
        sad = saddle_policies(jac.T @ weights, g, k, self.game)
        cost = running_cost(x, sad.s_u, sad.a, sad.d, self.game)
        return sad.u, sad.a, sad.d, sad.s_u, cost, jac, g, k

    def compiled_step(
        self, *, donate: bool = False
    ) -> Callable[..., tuple[ControllerState, ControllerOutput]]:
        """:meth:`step` compiled once, for a loop that drives the controller sample by sample
        from Python (an outside simulator, a hardware loop): ``step(state, t, x, g=None,
        k=None) -> (state, output)``, with NumPy or JAX arguments.

        ``donate``: hand the state's buffers to the step, so that the new state reuses them
        instead of copying the replay stack each sample. The state passed in is then deleted:
        never pass one whose arrays are shared with anything still in use (a stack built
        once and reused), copy it first (``jax.tree.map(jnp.copy, state)``).
        ``benchmarks/bench_external_step.py`` times both against the compiled scan.
        """
        return jax.jit(self.step, donate_argnums=(0,) if donate else ())

    def flat_step(self, state: ControllerState) -> FlatStep:
        """:meth:`step` compiled over the state as one flat float64 vector, for a loop that
        drives the controller from Python: ``z, u = flat.step(z, t, x[, g, k])`` with
        ``z = flat.z0`` first; ``flat.state(z)`` gives the :class:`ControllerState` back.

        A compiled call's cost from Python grows with the number of arrays passed in and
        out: the state is 14 arrays, and their handling alone cost more than the step's own
        compute (``benchmarks/bench_external_step.py``, docs/results.md); one vector in, one
        vector and the applied input out, remove that part. The integer and boolean parts
        of the state (sample counters and, for a recording controller, the stack's filled
        flags) travel as exact float64 values. A controller that records nothing
        (``recording = "none"``) never changes its replay stack and the stack's σ_min and
        cond: they are compiled into the step as constants (copies of ``state``'s) and left
        out of ``z`` (at the paper's sizes 1,096 numbers instead of 3,498), as a compiled
        loop keeps them out of its iterations. A ``z`` therefore belongs to the
        :class:`FlatStep` that made it: one from another state's ``flat_step`` would run
        with this one's stack. ``flat.state(z)`` returns fresh arrays (donating them
        elsewhere is safe). ``g``, ``k``: the maps at ``x`` as numbers, or both left out
        (:meth:`step`).

        JAX's CPU runtime hands every call to a worker thread by default and wakes the
        caller when it is done. A loop can have calls run in its own thread instead,
        ``jax.config.update("jax_cpu_enable_async_dispatch", False)`` before JAX's first
        computation (the setting is read once, when the CPU client is made). Which is
        faster depends on the loop: ``benchmarks/bench_external_step.py --dispatch``, and
        docs/results.md, "The step from a Python loop".
        """
        fixed = (
            jax.tree.map(
                jnp.copy,
                {"stack": state.stack, "sigma_min": state.sigma_min, "cond": state.cond},
            )
            if self.recording == "none"
            else {}
        )
        gaps: dict[str, Any] = dict.fromkeys(fixed)  # the fixed fields, left out of z
        z0, unravel = ravel_pytree(state._replace(**gaps))

        def whole(z: jnp.ndarray) -> ControllerState:
            return unravel(z)._replace(**fixed)

        def flat(z: jnp.ndarray, t: jnp.ndarray, x: jnp.ndarray, *maps: jnp.ndarray) -> Any:
            new, out = self.step(whole(z), t, x, *maps)
            return ravel_pytree(new._replace(**gaps))[0], out.u

        def state_of(z: jnp.ndarray) -> ControllerState:
            return jax.tree.map(jnp.copy, whole(jnp.asarray(z, dtype=jnp.float64)))

        return FlatStep(z0=z0, step=jax.jit(flat), state=state_of)

    def step(
        self,
        state: ControllerState,
        t: jnp.ndarray,
        x: jnp.ndarray,
        g: jnp.ndarray | None = None,
        k: jnp.ndarray | None = None,
    ) -> tuple[ControllerState, ControllerOutput]:
        """Process the sample ``x`` measured at time ``t``; return the input to apply.

        The online residual is ``e = ωᵀŴ + c = δ/m`` of the current window
        (``eq:online_delta``, ``eq:normalized_errors``).

        ``g``, ``k`` (optional): the known input map ``g(x)`` (n×m) and disturbance map
        ``k(x)`` (n×s) at this sample as numbers, for a plant whose maps come from its own
        model or sensors (a MuJoCo mass matrix, a hardware driver): the controller then does
        not call :attr:`input_map` / :attr:`disturbance_map`, which are evaluated only at
        ``x`` in a step. Left out, the maps are called as before. Either way the controller
        receives no drift.
        """
        x = jnp.asarray(x, dtype=jnp.float64)
        w = state.weights
        u_hat, a_hat, d_hat, s_u, cost, jac, g, k = self.policy(w, x, g, k)
        u_bar = self.game.u_bar
        if self.probe is not None:
            p = jnp.where(t < self.probe_until, self.probe(t), 0.0)
            u = -u_bar * jnp.tanh(jnp.clip(s_u + p, -PREACTIVATION_LIMIT, PREACTIVATION_LIMIT))
        else:
            u = u_hat
        if self.initial_policy is not None:
            # An admissible policy (e.g. the Koopman warm start of App. B) acts until the
            # critic takes over; the windows then evaluate the learned policy off-policy.
            u = jnp.where(t < self.initial_policy_until, self.initial_policy(x), u)
        if self.off_policy == "off":
            corr_left = corr_right = jnp.zeros(self.basis.size)
        else:
            # the deviation of the held input from what the evaluated policy would apply
            ref = u_hat + a_hat if self.off_policy == "full" else u_hat
            extra = -(k @ d_hat) if self.off_policy == "full" else 0.0
            corr_left = jac @ (g @ (u - ref) + extra)
            corr_right = jac @ (g @ (state.u_prev - ref) + extra)
        window, dphi, rho, valid = window_push(
            state.window, self.basis(x), cost, corr_left, corr_right, self.dt
        )
        omega, target = normalize(dphi, rho)
        residual = jnp.where(valid, jnp.dot(omega, w) + target, 0.0)

        stack, smin, cond = state.stack, state.sigma_min, state.cond
        if self.recording != "none":
            offer = valid & (t <= self.record_until) & (state.n_steps % self.record_every == 0)

            def do_record(
                args: tuple[ReplayStack, jnp.ndarray, jnp.ndarray],
            ) -> tuple[ReplayStack, jnp.ndarray, jnp.ndarray]:
                new = record(args[0], omega, target, jnp.asarray(True), self.recording)
                return (new, *informativity(new))

            stack, smin, cond = jax.lax.cond(offer, do_record, lambda a: a, (stack, smin, cond))

        if self.critic is not None:
            critic = self.critic
            target_all = jnp.concatenate([stack.target, target[None]])
            mask = jnp.concatenate([stack.filled, (valid & self.online_term)[None]])
            w = jax.lax.cond(
                t >= self.learn_from,
                lambda w_: critic.step(w_, omega, target_all, mask, self.dt, stack=stack.omega),
                lambda w_: w_,
                w,
            )
        new_state = ControllerState(w, window, stack, smin, cond, state.n_steps + 1, u)
        out = ControllerOutput(
            u=u,
            u_learned=u_hat,
            a_hat=a_hat,
            d_hat=d_hat,
            cost_rate=cost,
            omega=omega,
            target=target,
            window_valid=valid,
            residual=residual,
            sigma_min=smin,
            cond=cond,
        )
        return new_state, out
