"""Batched closed-loop simulation: many runs in one compiled call.

:class:`BatchSimulator` is the loop of :func:`ptirl.simulate.make_simulator` (same plant
right-hand side, same RK4 step, same controller ``step``) under ``jax.vmap``. What differs
between runs is a traced input (:class:`RunInputs`): the initial state, the parameters of
the attack and the disturbance (:func:`multisine`: the operations of
:class:`ptirl.signals.DecayingMultiSine` with its amplitudes, frequencies, phases and decay as
arrays), ``λx``, the critic gain and ``ū``; so runs at different deadlines, whose gains
differ, share one compiled program. Each run keeps only what the statistics need.

Batched critic step. Under a plain ``vmap`` the critic's damped-Newton ``while_loop`` runs
every lane until the slowest lane of the batch is done, and a lane in its last iteration can
halve its line-search step up to the cap of 50 (its Armijo test fails by rounding). One step
of the paper's critic takes 3.5 Newton iterations on average but up to 40, so a plain
``vmap`` over 64 runs was slower per run than 64 single runs. :func:`batched_prox_step` is
the ``vmap`` rule of the critic step (``jax.custom_batching.custom_vmap``). Lane by lane it
does what :func:`ptirl.learner.critic.prox_step` does (same Newton direction, same Armijo
halving, same stopping test), but

* the batch iterates while more than half of its lanes are running; the rest are gathered
  into a batch of half the size, recursively; line searches are finished the same way;
* the replay stack, the same in every lane of a data-bank sweep, enters as one matrix, so
  residuals, gradients and (packed, symmetric) Hessians are matrix products over the batch;
* half-integer powers of the loss use ``sqrt`` (a float64 ``pow`` is a scalar library call).

A single (unbatched) run calls ``prox_step`` itself. Agreement with ``simulate``: the states
to about 1e-9 relative; the weights and inputs to about 1e-7 (the Newton solve stops at a
1e-12 step tolerance and its Armijo accept/reject decisions are discontinuous in rounding,
so two float implementations stop at slightly different iterates; tests/test_sweep.py).
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal, NamedTuple

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_batching import custom_vmap
from pydantic import BaseModel, ConfigDict, Field

from ptirl.experiments import runner as R
from ptirl.experiments.scenario import Scenario
from ptirl.learner import IRLController, ReplayStack
from ptirl.learner.critic import (
    _E_FLOOR,
    CriticLaw,
    FixedTimeCritic,
    GradientCritic,
    PredefinedTimeCritic,
    prox_step,
)
from ptirl.plants.base import ControlAffinePlant
from ptirl.signals import DecayingMultiSine, MultiSineProbe, PaperAttack, PaperDisturbance
from ptirl.simulate import _rk4

__all__ = [
    "FAIL_KINDS",
    "FAIL_LEFT_OMEGA",
    "FAIL_NONE",
    "FAIL_NONFINITE",
    "FAIL_UNINFORMATIVE",
    "BatchSimulator",
    "ChunkTask",
    "DaskExecutor",
    "DataInputs",
    "LocalExecutor",
    "RunInputs",
    "SignalParams",
    "SimulatorConfig",
    "batched_prox_step",
    "certified_bound",
    "multisine",
    "params_of",
    "run_chunk",
]

_CFG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

FAIL_NONE, FAIL_LEFT_OMEGA, FAIL_NONFINITE, FAIL_UNINFORMATIVE = 0, 1, 2, 3
FAIL_KINDS = {
    FAIL_NONE: "ok",
    FAIL_LEFT_OMEGA: "left Ω",
    FAIL_NONFINITE: "non-finite",
    FAIL_UNINFORMATIVE: "uninformative stack",
}


class SignalParams(NamedTuple):
    """Parameters of ``s_i(t) = e^{−decay·t} Σ_k A_ik sin(ω_ik t + φ_ik)`` (traceable)."""

    amplitudes: Any  # (..., dim, K)
    freqs: Any
    phases: Any
    decay: Any  # (...)


def multisine(p: SignalParams, t: Any) -> jax.Array:
    """:class:`ptirl.signals.DecayingMultiSine` with its parameters as (traced) inputs.

    The same operations in the same order, so a run gives the same numbers as with the
    corresponding ``DecayingMultiSine``.
    """
    t = jnp.asarray(t, dtype=jnp.float64)
    terms = jnp.asarray(p.amplitudes) * jnp.sin(jnp.asarray(p.freqs) * t + jnp.asarray(p.phases))
    return jnp.exp(-p.decay * t) * jnp.sum(terms, axis=1)


def params_of(sig: DecayingMultiSine) -> SignalParams:
    """The parameters of a :class:`ptirl.signals.DecayingMultiSine` as :class:`SignalParams`."""
    return SignalParams(
        np.array(sig.amplitudes), np.array(sig.freqs), np.array(sig.phases), float(sig.decay)
    )


def certified_bound(amplitudes: np.ndarray) -> np.ndarray:
    """``‖(Σ_k |A_1k|, …, Σ_k |A_dim,k|)‖₂`` over the last two axes (DecayingMultiSine.bound)."""
    return np.linalg.norm(np.abs(amplitudes).sum(axis=-1), axis=-1)


class RunInputs(NamedTuple):
    """Per-run inputs of the compiled batch (leading axis: the run)."""

    x0: Any  # (n,)
    attack: SignalParams
    disturbance: SignalParams
    lambda_x: Any  # ()
    gain: Any  # () critic gain (α_c for the predefined-time law)
    u_bar: Any  # (m,)
    deadline_index: Any  # () int: the sample of T_p


class DataInputs(NamedTuple):
    """Inputs shared by a chunk: initial weights and the replay stack.

    The targets of the stack are ``target0 + λx · target1`` (``target1 = 0`` unless the bank
    is shared across deadlines, see the module docstring).
    """

    weights0: Any  # (N,)
    omega: Any  # (k, N)
    target0: Any  # (k,)
    target1: Any  # (k,)
    filled: Any  # (k,)


# --------------------------------------------------------------------------- batched critic


#: Lanes still searching (Armijo) are gathered once at most ``B // GROUP_DIVISOR`` are.
GROUP_DIVISOR = 8
#: The Newton iterations stop halving the batch below this size (each level is code to
#: compile; a handful of lanes costs little more than one).
_SMALLEST_GROUP = 4


def _power(x: Any, p: float) -> Any:
    """``x**p`` for ``x ≥ 0``; half-integer ``p`` through ``sqrt`` and products.

    XLA evaluates a float64 ``pow`` with a scalar library call, which is most of the cost of
    a critic step; ``sqrt`` and products vectorise. The value differs from ``pow`` by a few
    ulp at most.
    """
    twice = 2.0 * p
    if twice != round(twice) or abs(p) > 8:
        return x**p
    n = round(twice)
    whole, half = divmod(abs(n), 2)
    out = jax.lax.integer_pow(x, whole) if whole else None
    if half:
        root = jnp.sqrt(x)
        out = root if out is None else out * root
    if out is None:
        return jnp.ones_like(x)
    return 1.0 / out if n < 0 else out


def _loss_terms_fast(e: Any, exponents: tuple[float, ...]) -> tuple[Any, Any, Any]:
    """``ptirl.learner.critic._loss_terms`` with :func:`_power` for the powers."""
    abs_e = jnp.abs(e)
    val = sum(_power(abs_e, q + 1.0) / (q + 1.0) for q in exponents)
    grad = sum(jnp.sign(e) * _power(abs_e, q) for q in exponents)
    safe = jnp.maximum(abs_e, _E_FLOOR)
    curv = sum(q * _power(safe, q - 1.0) for q in exponents)
    return val, grad, curv


class _Lanes(NamedTuple):
    """Per-lane constants of one prox problem (leading lane axis)."""

    weights: Any  # (B, N) W⁻
    omega: Any  # (B, M, N) all rows, or (B, N): the online row only (shared stack)
    target: Any  # (B, M)
    w_mask: Any  # (B, M)
    inv_step: Any  # (B,)


def _lane_algebra(
    lanes: _Lanes, shared: tuple[Any, Any] | None
) -> tuple[Callable[[Any], Any], Callable[[Any], Any], Callable[[Any], Any]]:
    """``e(w)``, ``Ωᵀv`` and ``Ωᵀ diag(c) Ω`` for every lane.

    ``shared = (Ω_s, P)``: the first ``k`` rows (the replay stack, the same in every lane)
    and the upper triangles of their outer products ``P_i = ω_i ω_iᵀ``, ``(k, N(N+1)/2)``;
    the lanes then differ only by the online row, and the three operations are matrix
    products over the whole batch (``(B, k) @ (k, N(N+1)/2)`` for the Hessians) instead
    of B small products.
    """
    if shared is None:
        om = lanes.omega
        return (
            lambda w: jnp.einsum("bmn,bn->bm", om, w),
            lambda v: jnp.einsum("bmn,bm->bn", om, v),
            lambda c: jnp.einsum("bmn,bmk->bnk", om * c[..., None], om),
        )
    stack, outer = shared
    row = lanes.omega
    n = row.shape[-1]
    upper = np.triu_indices(n)
    # entry (a, b) of a symmetric n×n matrix in the packed upper triangle
    packed = np.zeros((n, n), dtype=int)
    packed[upper] = np.arange(len(upper[0]))
    packed = np.maximum(packed, packed.T)

    def resid(w: Any) -> Any:
        return jnp.concatenate([w @ stack.T, jnp.sum(row * w, axis=-1, keepdims=True)], axis=-1)

    def transpose(v: Any) -> Any:
        return v[:, :-1] @ stack + v[:, -1:] * row

    def gram(c: Any) -> Any:
        head = (c[:, :-1] @ outer)[:, packed]  # the Gram matrix is symmetric: half the work
        return head + c[:, -1, None, None] * row[:, :, None] * row[:, None, :]

    return resid, transpose, gram


def _newton_lanes(
    state: tuple[Any, Any, Any],
    lanes: _Lanes,
    shared: tuple[Any, Any] | None,
    exponents: tuple[float, ...],
    *,
    max_iter: int,
    xtol: float,
    keep_above: int = 0,
) -> tuple[Any, Any, Any]:
    """Damped-Newton iterations of ``prox_step`` on a batch of lanes, each lane exactly as
    ``prox_step`` iterates it. Stops when at most ``keep_above`` lanes are still running.
    ``state = (w, it, done)`` with a leading lane axis."""
    weights = lanes.weights
    eye = jnp.eye(weights.shape[-1], dtype=weights.dtype)
    size = weights.shape[0]
    ls_group = max(1, size // GROUP_DIVISOR)

    def objective_of(ln: _Lanes, w: Any, val: Any) -> Any:
        return jnp.sum(ln.w_mask * val, axis=-1) + 0.5 * ln.inv_step * jnp.sum(
            (w - ln.weights) ** 2, axis=-1
        )

    def objective(ln: _Lanes, w: Any) -> Any:
        prod = _lane_algebra(ln, shared)[0]
        val, _, _ = _loss_terms_fast(prod(w) + ln.target, exponents)
        return objective_of(ln, w, val)

    def running(s: tuple[Any, Any, Any]) -> Any:
        _, it, done = s
        return (~done) & (it < max_iter)

    def too_long(ln: _Lanes, w: Any, d: Any, f0: Any, slope: Any, t: Any, n: Any) -> Any:
        """The Armijo test of ``prox_step`` fails (and fewer than 50 halvings so far)."""
        return (objective(ln, w - t[:, None] * d) > f0 - 1e-4 * t * slope) & (n < 50)

    def line_search(ln: _Lanes, args: tuple[Any, ...], ls: Any, above: int) -> Any:
        """Halve ``t`` of the lanes still searching until at most ``above`` of them are."""

        def ls_body(c: tuple[Any, Any, Any]) -> tuple[Any, Any, Any]:
            t, n, act = c
            t = jnp.where(act, 0.5 * t, t)
            n = jnp.where(act, n + 1, n)
            w, d, f0, slope = args
            return t, n, act & too_long(ln, w, d, f0, slope, t, n)

        return jax.lax.while_loop(lambda c: jnp.sum(c[2]) > above, ls_body, ls)

    def body(s: tuple[Any, Any, Any]) -> tuple[Any, Any, Any]:
        w, it, done = s
        active = running(s)
        prod, transpose, gram = _lane_algebra(lanes, shared)
        val, g_e, c_e = _loss_terms_fast(prod(w) + lanes.target, exponents)
        grad = transpose(lanes.w_mask * g_e) + lanes.inv_step[:, None] * (w - weights)
        hess = gram(lanes.w_mask * c_e) + lanes.inv_step[:, None, None] * eye
        d = jax.vmap(lambda a, b: jax.scipy.linalg.solve(a, b, assume_a="pos"))(hess, grad)
        f0 = objective_of(lanes, w, val)
        slope = jnp.sum(grad * d, axis=-1)
        t0 = jnp.ones_like(f0)
        n0 = jnp.zeros(f0.shape, dtype=it.dtype)
        # the whole batch while many lanes search; the last few (a converged lane can halve
        # 50 times: its Armijo test fails by rounding) finish gathered
        args = (w, d, f0, slope)
        act0 = active & too_long(lanes, w, d, f0, slope, t0, n0)
        gather = ls_group < size
        t, n, act = line_search(lanes, args, (t0, n0, act0), ls_group if gather else 0)
        if gather:
            (sel,) = jnp.nonzero(act, size=ls_group, fill_value=size)
            valid = sel < size
            take = jnp.minimum(sel, size - 1)
            pick = functools.partial(jax.tree.map, lambda a: a[take])
            t_s, _, _ = line_search(
                pick(lanes), pick(args), (t[take], n[take], act[take] & valid), 0
            )
            t = t.at[jnp.where(valid, sel, size)].set(t_s, mode="drop")
        step = t[:, None] * d
        w_new = w - step
        done_new = jnp.max(jnp.abs(step), axis=-1) <= xtol * (
            1.0 + jnp.max(jnp.abs(w_new), axis=-1)
        )
        return (
            jnp.where(active[:, None], w_new, w),
            jnp.where(active, it + 1, it),
            jnp.where(active, done_new, done),
        )

    return jax.lax.while_loop(lambda s: jnp.sum(running(s)) > keep_above, body, state)


def batched_prox_step(
    weights: Any,
    omega: Any,
    target: Any,
    mask: Any,
    step: Any,
    exponents: tuple[float, ...],
    *,
    stack: Any = None,
    max_iter: int = 40,
    xtol: float = 1e-12,
) -> Any:
    """:func:`ptirl.learner.critic.prox_step` for a batch (leading axis of every argument).

    Lane ``b`` goes through the iterates ``prox_step`` computes for it (up to the rounding
    of the batched products and of :func:`_power`). The whole batch iterates while more
    than half of the lanes are running; those left are gathered into a batch of half the
    size, and so on (:func:`_halving`).

    ``stack``: the ``(k, N)`` rows shared by every lane; then ``omega`` is ``(B, N)``, the
    online row of each lane (the problem's rows are ``stack`` followed by it).
    """
    shared = None
    if stack is not None:
        upper = np.triu_indices(stack.shape[1])
        shared = (stack, stack[:, upper[0]] * stack[:, upper[1]])
    lanes = _Lanes(weights, omega, target, mask.astype(weights.dtype), 1.0 / step)
    size = weights.shape[0]
    state = (weights, jnp.zeros(size, dtype=jnp.int32), jnp.zeros(size, dtype=bool))
    return _halving(state, lanes, shared, exponents, max_iter=max_iter, xtol=xtol)[0]


def _halving(
    state: tuple[Any, Any, Any],
    lanes: _Lanes,
    shared: tuple[Any, Any] | None,
    exponents: tuple[float, ...],
    **kw: Any,
) -> tuple[Any, Any, Any]:
    """Iterate all lanes while more than half run, then finish the rest (at most half)
    gathered into a batch of half the size, recursively: every iteration keeps at least
    half of its lanes busy."""
    size = state[0].shape[0]
    half = size // 2
    if half < _SMALLEST_GROUP:
        return _newton_lanes(state, lanes, shared, exponents, **kw)
    state = _newton_lanes(state, lanes, shared, exponents, keep_above=half, **kw)
    _, it, done = state
    (sel,) = jnp.nonzero((~done) & (it < kw["max_iter"]), size=half, fill_value=size)
    valid = sel < size
    take = jnp.minimum(sel, size - 1)
    w_s, it_s, done_s = (a[take] for a in state)
    # padding lanes count as done, so they neither iterate nor hold the loops
    sub = _halving(
        (w_s, it_s, done_s | ~valid),
        jax.tree.map(lambda a: a[take], lanes),
        shared,
        exponents,
        **kw,
    )
    idx = jnp.where(valid, sel, size)  # out of range: dropped
    w_n, it_n, done_n = (a.at[idx].set(b, mode="drop") for a, b in zip(state, sub, strict=True))
    return w_n, it_n, done_n


@functools.cache
def _prox_with_batching(exponents: tuple[float, ...]) -> Callable[..., Any]:
    """``prox_step`` for one lane, :func:`batched_prox_step` as its ``vmap`` rule.

    Arguments ``(weights, stack, online, target, mask, step)``: the rows of the problem
    are ``stack`` (k, N) followed by ``online`` (N,).
    """

    @custom_vmap
    def prox(weights: Any, stack: Any, online: Any, target: Any, mask: Any, step: Any) -> Any:
        omega = jnp.concatenate([stack, online[None]])
        return prox_step(weights, omega, target, mask, step, exponents)

    @prox.def_vmap
    def _rule(axis_size: int, in_batched: Sequence[Any], *args: Any) -> tuple[Any, bool]:
        def full(a: Any, batched: Any) -> Any:
            return a if batched else jnp.broadcast_to(a, (axis_size, *jnp.shape(a)))

        weights, stack, online, target, mask, step = (
            full(a, b) for a, b in zip(args, in_batched, strict=True)
        )
        if not in_batched[1]:
            shared_stack = args[1]
            out = batched_prox_step(
                weights, online, target, mask, step, exponents, stack=shared_stack
            )
        else:
            omega = jnp.concatenate([stack, online[:, None]], axis=1)
            out = batched_prox_step(weights, omega, target, mask, step, exponents)
        return out, True

    return prox


@dataclass(frozen=True)
class _BatchCritic(CriticLaw):
    """A critic law with a traced gain whose step batches well (see the module docstring).

    ``stack``: the replay stack's rows when they never change during the run (data bank):
    every lane shares them, and the batched step exploits it.
    """

    gain: Any
    powers: tuple[float, ...]
    name: str
    stack: Any = None

    @property
    def exponents(self) -> tuple[float, ...]:
        """The powers of the loss (those of the law it stands for)."""
        return self.powers

    def step(self, weights: Any, omega: Any, target: Any, mask: Any, dt: float) -> Any:
        """One implicit step (``CriticLaw.step``), with the batched rule under ``vmap``."""
        k = omega.shape[0] - 1
        stack = omega[:k] if self.stack is None else self.stack
        return _prox_with_batching(self.powers)(
            weights, stack, omega[k], target, mask, self.gain * dt
        )


def _template_critic(sc: Scenario) -> CriticLaw:
    p = sc.design
    if sc.learner.law == "predefined_time":
        return PredefinedTimeCritic(gain=1.0, gamma1=p.gamma1, gamma2=p.gamma2)
    if sc.learner.law == "fixed_time":
        return FixedTimeCritic(gain=1.0, gamma1=p.gamma1, gamma2=p.gamma2)
    return GradientCritic(gain=1.0)


def _probe(sc: Scenario, n_input: int) -> MultiSineProbe | None:
    lrn = sc.learner
    if lrn.probe_amplitude <= 0:
        return None
    return MultiSineProbe(
        amplitude=lrn.probe_amplitude, freqs=R.PROBE_FREQUENCIES, dim=n_input, seed=sc.seed
    )


def _controller(
    sc: Scenario, plant: ControlAffinePlant, basis: Any, lambda_x: float, critic: CriticLaw | None
) -> IRLController:
    """The controller ``ptirl run`` simulates (``runner.run_scenario``), for a given critic."""
    lrn, params, dt = sc.learner, sc.design, sc.simulation.dt
    return IRLController(
        basis=basis,
        game=R.build_game(sc, plant, lambda_x),
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=critic,
        dt=dt,
        window_steps=round(params.window / dt),
        recording="none" if lrn.data == "bank" else lrn.recording,
        record_until=params.informativity_time,
        record_every=lrn.record_every,
        learn_from=lrn.learn_from,
        probe=_probe(sc, plant.n_input),
        probe_until=params.informativity_time,
        off_policy="off",
        online_term=lrn.online_term,
    )


class SimulatorConfig(BaseModel):
    """Everything that fixes one compiled batch program (JSON: sent to Dask workers)."""

    model_config = _CFG
    scenario: Scenario
    n_steps: Annotated[int, Field(ge=1)]
    norm_every: Annotated[int, Field(ge=1)] = 50
    attack: Literal["params", "zero", "static"] = "params"
    disturbance: Literal["params", "zero", "static"] = "params"
    keep_trajectories: bool = False


class BatchSimulator:
    """The closed loop of :func:`ptirl.simulate.make_simulator`, batched over runs.

    ``run(inputs, data)`` takes :class:`RunInputs` with a leading batch axis and one
    :class:`DataInputs`, and returns a dict of NumPy arrays per run (see :meth:`_one`).
    Compiled once per batch size; :attr:`n_traces` counts traces (tests check it stays 1).
    """

    def __init__(self, config: SimulatorConfig) -> None:
        self.config = config
        sc = config.scenario
        self.plant = R.build_plant(sc)
        self.basis = R.build_basis(sc, self.plant.n_state)
        self._law = _template_critic(sc)
        self.template = _controller(sc, self.plant, self.basis, 0.0, self._law)
        self._static_signals: dict[str, Callable[[Any], Any]] = {}
        for what, dim, paper in (
            ("attack", self.plant.n_input, PaperAttack),
            ("disturbance", self.plant.n_disturbance, PaperDisturbance),
        ):
            if getattr(config, what) == "static":
                self._static_signals[what] = R._signal(getattr(sc.signals, what), dim, paper, what)
        self.n_traces = 0
        self._run = jax.jit(jax.vmap(self._one, in_axes=(0, None)))

    def _signal(self, what: str, params: SignalParams, dim: int) -> Callable[[Any], Any]:
        kind = getattr(self.config, what)
        if kind == "params":
            return lambda t: multisine(params, t)
        if kind == "zero":
            return lambda t: jnp.zeros(dim, dtype=jnp.float64)
        return self._static_signals[what]

    def _one(self, run: RunInputs, data: DataInputs) -> dict[str, Any]:
        self.n_traces += 1
        cfg, sc, plant = self.config, self.config.scenario, self.plant
        tmpl = self.template
        game = replace(tmpl.game, lambda_x=run.lambda_x, u_bar=run.u_bar)
        law = self._law
        keep_stack = tmpl.recording == "none"  # the stack never changes: keep it unbatched
        critic = _BatchCritic(
            gain=run.gain,
            powers=law.exponents,
            name=law.name,
            stack=data.omega if keep_stack else None,
        )
        ctrl = replace(tmpl, game=game, critic=critic)
        attack = self._signal("attack", run.attack, plant.n_input)
        disturbance = self._signal("disturbance", run.disturbance, plant.n_disturbance)
        stack = ReplayStack(data.omega, data.target0 + run.lambda_x * data.target1, data.filled)
        state0 = ctrl.init(data.weights0, stack)
        h = ctrl.dt
        n_steps, every = cfg.n_steps, cfg.norm_every
        r_x, radius = sc.simulation.r_x, sc.simulation.omega_radius
        j_te = round(sc.design.informativity_time / h)
        n_grid = n_steps // every + 1
        nan = jnp.asarray(jnp.nan)
        m = plant.n_input

        stats0 = {
            "n_good": jnp.asarray(0),
            "last_outside": jnp.asarray(-1),
            "max_abs_u": jnp.zeros(m),
            "norm_at_deadline": nan,
            "residual_at_deadline": nan,
            "final_norm": nan,
            "residual_final": nan,
            "weights_final": data.weights0 * 1.0,
            "sigma_min_te": nan,
            "sigma_min_final": nan,
            "cond_final": nan,
            "fail_index": jnp.asarray(-1),
            "fail_kind": jnp.asarray(FAIL_NONE),
            "fail_norm": nan,
            "norm_grid": jnp.full(n_grid, jnp.nan),
        }

        def select(c: Any, a: Any, b: Any) -> Any:
            return jax.tree.map(lambda u, v: jnp.where(c, u, v), a, b)

        def body(carry: Any, j: Any) -> Any:
            x, cs, hold, failed, st = carry
            t = j * h
            cs_new, out = ctrl.step(cs, t, x)
            u = out.u

            def rhs(tau: Any, z: Any) -> Any:
                return (
                    plant.drift(z)
                    + plant.input_map(z) @ (u + attack(tau))
                    + plant.disturbance_map(z) @ disturbance(tau)
                )

            x_next = _rk4(rhs, t, x, h)
            norm = jnp.linalg.norm(x)
            finite = jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(cs_new.weights))
            bad = ~finite | (norm > radius)
            good = ~failed & ~bad
            newly = ~failed & bad
            at_dead = good & (j == run.deadline_index)
            g = j // every
            st = {
                "n_good": st["n_good"] + good,
                "last_outside": jnp.where(good & (norm > r_x), j, st["last_outside"]),
                "max_abs_u": jnp.where(
                    good, jnp.maximum(st["max_abs_u"], jnp.abs(u)), st["max_abs_u"]
                ),
                "norm_at_deadline": jnp.where(at_dead, norm, st["norm_at_deadline"]),
                "residual_at_deadline": jnp.where(
                    at_dead, out.residual, st["residual_at_deadline"]
                ),
                "final_norm": jnp.where(good, norm, st["final_norm"]),
                "residual_final": jnp.where(good, out.residual, st["residual_final"]),
                "weights_final": jnp.where(good, cs_new.weights, st["weights_final"]),
                "sigma_min_te": jnp.where(good & (j == j_te), out.sigma_min, st["sigma_min_te"]),
                "sigma_min_final": jnp.where(good, out.sigma_min, st["sigma_min_final"]),
                "cond_final": jnp.where(good, out.cond, st["cond_final"]),
                "fail_index": jnp.where(newly, j, st["fail_index"]),
                "fail_kind": jnp.where(
                    newly, jnp.where(finite, FAIL_LEFT_OMEGA, FAIL_NONFINITE), st["fail_kind"]
                ),
                "fail_norm": jnp.where(newly, norm, st["fail_norm"]),
                "norm_grid": st["norm_grid"]
                .at[g]
                .set(jnp.where((j % every == 0) & good, norm, st["norm_grid"][g])),
            }
            failed = failed | bad
            # the inputs of the latest good sample: a failed run repeats that (finite) step
            hold = select(good, (x, cs), hold)
            nxt_x, nxt_cs = select(failed, hold, (x_next, cs_new))
            if keep_stack:
                nxt_cs = nxt_cs._replace(stack=cs_new.stack)
                hold = (hold[0], hold[1]._replace(stack=cs_new.stack))
            rec = (
                {"x": x, "u": u, "weights": cs_new.weights, "residual": out.residual}
                if cfg.keep_trajectories
                else None
            )
            return (nxt_x, nxt_cs, hold, failed, st), rec

        x0 = jnp.asarray(run.x0, dtype=jnp.float64)
        carry0 = (x0, state0, (x0, state0), jnp.asarray(False), stats0)
        (_, cs_end, _, _, st), recs = jax.lax.scan(body, carry0, jnp.arange(n_steps + 1))
        e = cs_end.stack.omega @ st["weights_final"] + cs_end.stack.target
        filled = cs_end.stack.filled
        count = jnp.maximum(jnp.sum(filled), 1)
        st["stack_residual"] = jnp.sqrt(jnp.sum(jnp.where(filled, e * e, 0.0)) / count)
        if cfg.keep_trajectories:
            st.update({f"traj_{k}": v for k, v in recs.items()})
        return st

    def run(self, inputs: RunInputs, data: DataInputs) -> dict[str, np.ndarray]:
        """Simulate a batch; returns NumPy arrays with the batch on the first axis."""
        out = self._run(jax.tree.map(jnp.asarray, inputs), jax.tree.map(jnp.asarray, data))
        return {k: np.asarray(v) for k, v in out.items()}


_SIMULATORS: dict[str, BatchSimulator] = {}
_SIMULATORS_LOCK = threading.Lock()


def _simulator(config_json: str) -> BatchSimulator:
    """The batch simulator of a configuration, built once per process (and per thread pool:
    the lock keeps two threads from building it twice)."""
    with _SIMULATORS_LOCK:
        if config_json not in _SIMULATORS:
            if len(_SIMULATORS) >= 16:
                _SIMULATORS.pop(next(iter(_SIMULATORS)))
            _SIMULATORS[config_json] = BatchSimulator(
                SimulatorConfig.model_validate_json(config_json)
            )
        return _SIMULATORS[config_json]


def _pad(tree: Any, size: int) -> Any:
    """Pad the leading axis to ``size`` by repeating the last row (one compiled shape)."""

    def pad(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a)
        if a.shape[0] == size:
            return a
        return np.concatenate([a, np.repeat(a[-1:], size - a.shape[0], axis=0)])

    return jax.tree.map(pad, tree)


@dataclass(frozen=True)
class ChunkTask:
    """One compiled call: self-contained (plain data), so it can run on a Dask worker."""

    config_json: str
    inputs: RunInputs
    data: DataInputs
    n_valid: int


def run_chunk(task: ChunkTask) -> dict[str, np.ndarray]:
    """Run one chunk (locally or on a worker, where the simulator is built and cached)."""
    out = _simulator(task.config_json).run(task.inputs, task.data)
    return {k: v[: task.n_valid] for k, v in out.items()}


class LocalExecutor:
    """Runs chunks in this process: one after the other, or ``workers`` at a time in threads
    (XLA releases the GIL while a compiled call runs, so threads use several cores)."""

    def __init__(self, workers: int = 1) -> None:
        if int(workers) < 1:
            raise ValueError(f"workers = {workers}; allowed: an integer >= 1")
        self.workers = int(workers)

    def map(self, tasks: Sequence[ChunkTask]) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """Yield ``(index, outputs)`` for every task, as they finish."""
        if self.workers == 1:
            for i, task in enumerate(tasks):
                yield i, run_chunk(task)
            return
        from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

        pool = ThreadPoolExecutor(self.workers)
        try:
            todo = {pool.submit(run_chunk, t): i for i, t in enumerate(tasks)}
            while todo:
                done, _ = wait(todo, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield todo.pop(fut), fut.result()
        finally:
            for fut in todo:
                fut.cancel()
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        """Nothing to release."""


class DaskExecutor:
    """Sends chunks to a Dask distributed cluster (``pip install 'ptirl[distributed]'``).

    ``address``: a scheduler address (``tcp://host:8786``) or an existing
    ``distributed.Client``. Each worker builds and compiles the batch program once.
    """

    def __init__(self, address: Any) -> None:
        try:
            import distributed
        except ImportError:
            raise ValueError(
                "a Dask scheduler needs the optional extra: pip install 'ptirl[distributed]'"
            ) from None
        self._own = not isinstance(address, distributed.Client)
        try:
            self.client = distributed.Client(address) if self._own else address
        except (OSError, TimeoutError) as exc:
            raise ValueError(f"cannot connect to the Dask scheduler {address!r}: {exc}") from None
        self._distributed = distributed

    def map(self, tasks: Sequence[ChunkTask]) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
        """Submit every task; yield ``(index, outputs)`` as they finish."""
        futures = [self.client.submit(run_chunk, t, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in self._distributed.as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        """Close the client if this executor opened it."""
        if self._own:
            self.client.close()
