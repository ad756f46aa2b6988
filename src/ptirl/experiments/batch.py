"""Batched closed-loop simulation: many runs in one compiled call.

:class:`BatchSimulator` is the loop of :func:`ptirl.simulate.make_simulator` (same plant
right-hand side, same RK4 step, same controller ``step``) under ``jax.vmap``. What differs
between runs is a traced input (:class:`RunInputs`): the initial state, the parameters of
the attack and the disturbance (:func:`multisine`: the operations of
:class:`ptirl.signals.DecayingMultiSine` with its amplitudes, frequencies, phases and decay as
arrays), ``λx``, the critic gain and ``ū``; so runs at different deadlines, whose gains
differ, share one compiled program. Each run keeps only what the statistics need.

The critic step of a batch is :func:`ptirl.learner.prox.batchable_prox_step`: the single
run's :func:`ptirl.learner.prox.prox_step`, with the batched Newton solver
:func:`ptirl.learner.prox.batched_prox_step` as its ``vmap`` rule (the replay stack of a
data-bank sweep enters it once, shared by every lane). Both run the same Newton code; they
differ by the rounding of the batched products, which a run carries along. Agreement with
``simulate`` checked by tests/test_sweep.py: the states to 1e-9 relative, the weights and
inputs to 1e-7.

The loop is :func:`ptirl.simulate.closed_loop` with a monitor that keeps the statistics and
freezes a run at its last good sample once it fails.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Annotated, Any, Literal, NamedTuple

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ptirl.experiments import build
from ptirl.experiments.scenario import Scenario
from ptirl.learner import ReplayStack
from ptirl.learner.critic import CriticLaw
from ptirl.learner.prox import batchable_prox_step, batched_prox_step
from ptirl.signals import DecayingMultiSine, PaperAttack, PaperDisturbance
from ptirl.simulate import Sample, closed_loop, controller_law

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
    "pad_batch",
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

    def step(
        self,
        weights: Any,
        omega: Any,
        target: Any,
        mask: Any,
        dt: float,
        *,
        stack: Any = None,
    ) -> Any:
        """One implicit step (``CriticLaw.step``), with the batched rule under ``vmap``."""
        if stack is None:
            stack, omega = omega[:-1], omega[-1]
        if self.stack is not None:
            stack = self.stack
        return batchable_prox_step(self.powers)(weights, stack, omega, target, mask, self.gain * dt)


class SimulatorConfig(BaseModel):
    """Everything that fixes one compiled batch program (JSON: sent to Dask workers)."""

    model_config = _CFG
    scenario: Scenario
    n_steps: Annotated[int, Field(ge=1)]
    norm_every: Annotated[int, Field(ge=1)] = 50
    attack: Literal["params", "zero", "static"] = "params"
    disturbance: Literal["params", "zero", "static"] = "params"
    keep_trajectories: bool = False
    frozen_policy: bool = Field(
        False,
        description="the critic policy of the data's initial weights acts for the whole run "
        "while the critic learns alongside (a searched policy: learner.search with until unset)",
    )


class BatchSimulator:
    """The closed loop of :func:`ptirl.simulate.make_simulator`, batched over runs.

    ``run(inputs, data)`` takes :class:`RunInputs` with a leading batch axis and one
    :class:`DataInputs`, and returns a dict of NumPy arrays per run (see :meth:`_one`).
    Compiled once per batch size; :attr:`n_traces` counts traces (tests check it stays 1).
    """

    def __init__(self, config: SimulatorConfig) -> None:
        self.config = config
        sc = config.scenario
        self.plant = build.build_plant(sc)
        self.basis = build.build_basis(sc, self.plant.n_state)
        # the scenario's law with gain 1: its exponents and name (the gain is a run input)
        self._law = build.critic_law(sc, 1.0)
        game = build.build_game(sc, self.plant, 0.0)  # λx and ū: run inputs
        self.template = build.build_controller(sc, self.plant, self.basis, game, self._law)
        self._static_signals: dict[str, Callable[[Any], Any]] = {}
        for what, dim, paper in (
            ("attack", self.plant.n_input, PaperAttack),
            ("disturbance", self.plant.n_disturbance, PaperDisturbance),
        ):
            if getattr(config, what) == "static":
                self._static_signals[what] = build.build_signal(
                    getattr(sc.signals, what), dim, paper, what
                )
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
        if cfg.frozen_policy:  # the searched weights act; the critic learns alongside
            learned, applied = ctrl.policy, data.weights0
            ctrl = replace(
                ctrl,
                initial_policy=lambda x: learned(applied, x)[0],
                initial_policy_until=math.inf,
            )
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

        def watch(m: Any, s: Sample) -> Any:
            """Statistics of the sample; a failed run repeats its latest good step."""
            hold, failed, st = m
            j, x, cs, u, out, x_next, cs_new = s.j, s.x, s.state, s.u, s.out, s.x_next, s.state_next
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
            return (hold, failed, st), nxt_x, nxt_cs, rec

        x0 = jnp.asarray(run.x0, dtype=jnp.float64)
        res = closed_loop(
            plant,
            controller_law(ctrl),
            x0,
            state0,
            dt=h,
            n_samples=n_steps + 1,
            attack=attack,
            disturbance=disturbance,
            monitor=watch,
            monitor0=((x0, state0), jnp.asarray(False), stats0),
        )
        cs_end, (_, _, st), recs = res.state, res.monitor, res.records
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


def pad_batch(tree: Any, size: int) -> Any:
    """Pad the leading axis of every array of ``tree`` to ``size`` by repeating its last row,
    so every chunk of a sweep has one compiled shape (the outputs past the real runs are
    dropped: :attr:`ChunkTask.n_valid`)."""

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
