"""Layer 4: the fixed-step, float64, JAX-compiled closed loop.

The plant ``ẋ = f(x) + g(x)(u + a) + k(x)d`` is integrated with classical RK4 over each
sample interval while the controller's input is held (zero-order hold); the attack ``a(t)``
and disturbance ``d(t)`` are continuous signals evaluated at the RK4 stage times. Only this
module evaluates the drift ``f``.

* :func:`rk4_step` -- one RK4 step of the plant with a held input (:func:`plant_rhs`);
* :func:`closed_loop` -- the sampled loop as one ``lax.scan``: a control law (the learning
  controller :func:`controller_law`, a static policy :func:`policy_law`, an open-loop input
  :func:`held_input` or :func:`input_sequence`), the signals, and a recorder or a monitor.
  ``ptirl run`` (:func:`simulate`), the batched sweep, the protocol's experiments, the
  model-based references, the Koopman data and the Gymnasium env all run it;
* :func:`make_simulator` compiles the learning loop once for a given plant, controller,
  signals, step and horizon and returns a function of ``(x0, controller_state)`` that can be
  called again (or ``vmap``-ed over initial states) without recompiling.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import ptirl._jax  # noqa: F401  (float64)
from ptirl._checks import check_positive
from ptirl.learner.controller import ControllerState, IRLController
from ptirl.plants.base import ControlAffinePlant

Signal = Callable[[jnp.ndarray], jnp.ndarray]


class StepRecord(NamedTuple):
    """Per-sample outputs of the compiled loop."""

    x: jnp.ndarray
    u: jnp.ndarray
    u_learned: jnp.ndarray
    a: jnp.ndarray
    d: jnp.ndarray
    weights: jnp.ndarray
    residual: jnp.ndarray
    sigma_min: jnp.ndarray
    cond: jnp.ndarray
    cost_rate: jnp.ndarray
    omega: jnp.ndarray
    target: jnp.ndarray
    window_valid: jnp.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A simulated run: arrays over the sample times ``t`` (length ``n_steps + 1``).

    ``weights[j]`` are the critic weights *after* the update at ``t[j]``; ``u[j]`` is the
    input held over ``[t[j], t[j+1])``.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_learned: np.ndarray
    a: np.ndarray
    d: np.ndarray
    weights: np.ndarray
    residual: np.ndarray
    sigma_min: np.ndarray
    cond: np.ndarray
    cost_rate: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        """The fields as a name -> array dict (for ``np.savez``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def state_norm(self) -> np.ndarray:
        """``‖x(t_j)‖`` at every sample, shape ``(n_steps + 1,)``."""
        return np.linalg.norm(self.x, axis=1)


def plant_rhs(
    plant: ControlAffinePlant,
    u: jnp.ndarray,
    *,
    attack: Signal | None = None,
    disturbance: Signal | None = None,
) -> Callable[[Any, jnp.ndarray], jnp.ndarray]:
    """``(t, x) ↦ f(x) + g(x)(u + a(t)) + k(x) d(t)`` with the input ``u`` held.

    A signal given as ``None`` is absent: its term is left out (not added as zeros), so an
    input-only loop evaluates ``f(x) + g(x) u``; a plant with ``fused_dynamics`` is evaluated
    by one ``plant.dynamics(x, u + a(t), 0, d(t))`` call (zeros for absent signals).
    """

    if getattr(plant, "fused_dynamics", False):
        no_disturbance = jnp.zeros(plant.n_disturbance)

        def joint(tau: Any, z: jnp.ndarray) -> jnp.ndarray:
            v = u if attack is None else u + attack(tau)
            d = no_disturbance if disturbance is None else disturbance(tau)
            return plant.dynamics(z, v, jnp.zeros_like(v), d)

        return joint

    def rhs(tau: Any, z: jnp.ndarray) -> jnp.ndarray:
        v = u if attack is None else u + attack(tau)
        out = plant.drift(z) + plant.input_map(z) @ v
        if disturbance is not None:
            out = out + plant.disturbance_map(z) @ disturbance(tau)
        return out

    return rhs


def rk4_step(
    plant: ControlAffinePlant,
    t: jnp.ndarray | float,
    x: jnp.ndarray,
    u: jnp.ndarray,
    h: float | jnp.ndarray,
    *,
    attack: Signal | None = None,
    disturbance: Signal | None = None,
) -> jnp.ndarray:
    """One classical RK4 step of length ``h`` of ``ẋ = f(x) + g(x)(u + a) + k(x)d`` from ``x``
    at time ``t``, the input ``u`` held (zero-order hold), the signals evaluated at the stage
    times ``t``, ``t + h/2``, ``t + h`` (:func:`plant_rhs`; ``None``: no such signal).

    The one integration step of ptirl: the simulator, the batched sweep, the protocol's and
    the references' closed loops, the Koopman data and the Gymnasium env all take it.
    """
    rhs = plant_rhs(plant, u, attack=attack, disturbance=disturbance)
    k1 = rhs(t, x)
    k2 = rhs(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = rhs(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = rhs(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class Sample(NamedTuple):
    """One sample interval of :func:`closed_loop`, as a recorder sees it.

    ``j``: the sample index (counted from ``start``); ``t``: the time at its start; ``x`` and
    ``state``: the plant and controller states there; ``u``: the input held over the
    interval; ``out``: the control law's outputs at ``t`` (``None`` for a policy);
    ``x_next`` and ``state_next``: the plant state after the interval and the controller
    state after the law's update.
    """

    j: jnp.ndarray
    t: jnp.ndarray
    x: jnp.ndarray
    state: Any
    u: jnp.ndarray
    out: Any
    x_next: jnp.ndarray
    state_next: Any


#: ``law(state, t, x, inp) -> (state, u, out)``: a control law of :func:`closed_loop`.
#: ``inp`` is the sample's row of ``inputs`` (``None`` when there are none).
ControlLaw = Callable[[Any, jnp.ndarray, jnp.ndarray, Any], tuple[Any, jnp.ndarray, Any]]


def controller_law(controller: IRLController) -> ControlLaw:
    """The learning controller as a control law: ``controller.step`` at every sample; ``out``
    is its :class:`ptirl.learner.controller.ControllerOutput`."""

    def law(state: Any, t: jnp.ndarray, x: jnp.ndarray, inp: Any) -> tuple[Any, Any, Any]:
        del inp
        state, out = controller.step(state, t, x)
        return state, out.u, out

    return law


def policy_law(policy: Callable[[jnp.ndarray], jnp.ndarray]) -> ControlLaw:
    """A static state feedback ``u = policy(x)`` as a control law (no state, ``out = None``)."""

    def law(state: Any, t: jnp.ndarray, x: jnp.ndarray, inp: Any) -> tuple[Any, Any, Any]:
        del t, inp
        return state, policy(x), None

    return law


def held_input(u: jnp.ndarray) -> ControlLaw:
    """The constant input ``u`` at every sample (open loop)."""

    def law(state: Any, t: jnp.ndarray, x: jnp.ndarray, inp: Any) -> tuple[Any, Any, Any]:
        del t, x, inp
        return state, u, None

    return law


def input_sequence(state: Any, t: jnp.ndarray, x: jnp.ndarray, inp: Any) -> tuple[Any, Any, Any]:
    """Open loop: the input of a sample is its row of :func:`closed_loop`'s ``inputs``."""
    del t, x
    return state, inp, None


class LoopResult(NamedTuple):
    """What :func:`closed_loop` returns: the final plant state ``x``, clock ``t`` (the
    ``"sum"`` clock's value after the last sample; ``t0`` for the ``"index"`` clock),
    controller ``state``, ``monitor`` state, and the ``records`` stacked over the samples."""

    x: jnp.ndarray
    t: jnp.ndarray
    state: Any
    monitor: Any
    records: Any


#: ``monitor(m, sample) -> (m, x_next, state_next, record)``: a recorder with a state of its
#: own that may also replace the states carried to the next sample (e.g. freeze a failed run).
Monitor = Callable[[Any, Sample], tuple[Any, jnp.ndarray, Any, Any]]


def closed_loop(
    plant: ControlAffinePlant,
    law: ControlLaw,
    x0: Any,
    state0: Any = (),
    *,
    dt: float,
    n_samples: int,
    attack: Signal | None = None,
    disturbance: Signal | None = None,
    substeps: int = 1,
    inputs: Any = None,
    start: Any = 0,
    t0: Any = 0.0,
    clock: Literal["index", "sum"] = "index",
    record: Callable[[Sample], Any] | None = None,
    monitor: Monitor | None = None,
    monitor0: Any = (),
    remat: bool = False,
) -> LoopResult:
    """The sampled closed loop of ptirl, one ``lax.scan`` (traceable: jit, vmap, grad).

    At each of ``n_samples`` samples ``j`` with time ``t_j`` the control law gives the input
    ``u_j`` (``law(state, t_j, x_j, inputs[j])``), which is held over ``[t_j, t_j + dt)``
    while the plant takes ``substeps`` :func:`rk4_step` steps of ``dt / substeps`` (stage
    times ``t_j + i·dt/substeps + …``) under ``attack`` and ``disturbance``. A sampled plant
    (:attr:`ControlAffinePlant.sampled`, e.g. :class:`ptirl.plants.host.MeasuredPlant`) is
    measured instead: ``x_{j+1} = plant.sample(x_j, u_j + a(t_j), d(t_j), dt)``, the signals
    held over the sample and ``substeps`` left to the plant.

    Clocks (both named options, as each caller has always counted time):

    * ``"index"`` (default): ``t_j = (start + j)·dt``, exact at every sample;
    * ``"sum"``: ``t_0 = t0``, ``t_{j+1} = t_j + dt`` (the running sum the references' and
      the protocol's differentiable loops use).

    ``record(sample) -> rec`` stacks one record per sample; ``monitor`` (instead of
    ``record``) also carries a state from ``monitor0`` and chooses the states carried on.
    Without either, nothing is recorded (``records = None``).

    ``remat``: under reverse-mode differentiation, recompute each sample's forward pass
    instead of storing its intermediates (``jax.checkpoint`` of the scan body). The values
    are the same and the gradient agrees to rounding; on a gradient through a long loop it
    trades stored intermediates for recomputation (docs/results.md, "The model-based
    search's gradient"). No effect on programs that are not differentiated.
    """
    if record is not None and monitor is not None:
        raise ValueError("closed_loop takes record or monitor, not both")
    if clock not in ("index", "sum"):
        raise ValueError(f"clock = {clock!r}; allowed: 'index' or 'sum'")
    if monitor is None:

        def monitor(m: Any, s: Sample) -> tuple[Any, jnp.ndarray, Any, Any]:
            return m, s.x_next, s.state_next, None if record is None else record(s)

    h = dt if substeps == 1 else dt / substeps

    def advance(t: jnp.ndarray, x: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
        if getattr(
            plant, "sampled", False
        ):  # measured, not integrated: the signals held over the sample
            v = u if attack is None else u + attack(t)
            d = jnp.zeros(plant.n_disturbance) if disturbance is None else disturbance(t)
            return plant.sample(x, v, d, dt)
        if substeps == 1:
            return rk4_step(plant, t, x, u, h, attack=attack, disturbance=disturbance)

        def sub(i: jnp.ndarray, z: jnp.ndarray) -> jnp.ndarray:
            return rk4_step(plant, t + i * h, z, u, h, attack=attack, disturbance=disturbance)

        return jax.lax.fori_loop(0, substeps, sub, x)

    def body(carry: tuple[Any, Any, Any, Any], xs: tuple[Any, Any]) -> Any:
        x, t_sum, state, m = carry
        j, inp = xs
        t = t_sum if clock == "sum" else j * dt
        state_next, u, out = law(state, t, x, inp)
        x_next = advance(t, x, u)
        m, x_carry, state_carry, rec = monitor(
            m, Sample(j, t, x, state, u, out, x_next, state_next)
        )
        t_carry = t_sum + dt if clock == "sum" else t_sum
        return (x_carry, t_carry, state_carry, m), rec

    if remat:  # the scan already keeps its body's recomputation apart (JAX's advice)
        body = jax.checkpoint(body, prevent_cse=False)

    index = (
        jnp.arange(n_samples)
        if isinstance(start, int) and start == 0
        else start + jnp.arange(n_samples)
    )
    x_start = jnp.asarray(x0, dtype=jnp.float64)
    (x, t, state, m), recs = jax.lax.scan(body, (x_start, t0, state0, monitor0), (index, inputs))
    return LoopResult(x, t, state, m, recs)


def make_simulator(
    plant: ControlAffinePlant,
    controller: IRLController,
    *,
    attack: Signal,
    disturbance: Signal,
    n_steps: int,
) -> Callable[[jnp.ndarray, ControllerState], tuple[ControllerState, StepRecord]]:
    """Compile the closed loop for ``n_steps`` samples of length ``controller.dt``.

    Returns ``run(x0, state0) -> (final_state, records)`` where ``records`` has a leading
    axis of length ``n_steps + 1`` (the samples ``t_0 … t_n``).
    """
    h = check_positive("dt", controller.dt)
    record = _recorder(attack, disturbance)

    def loop(x0: jnp.ndarray, state0: ControllerState) -> tuple[ControllerState, StepRecord]:
        res = closed_loop(
            plant,
            controller_law(controller),
            x0,
            state0,
            dt=h,
            n_samples=n_steps + 1,
            attack=attack,
            disturbance=disturbance,
            record=record,
        )
        return res.state, res.records

    return jax.jit(loop)


def _recorder(attack: Signal, disturbance: Signal) -> Callable[[Sample], StepRecord]:
    def record(s: Sample) -> StepRecord:
        out = s.out
        return StepRecord(
            x=s.x,
            u=s.u,
            u_learned=out.u_learned,
            a=attack(s.t),
            d=disturbance(s.t),
            weights=s.state_next.weights,
            residual=out.residual,
            sigma_min=out.sigma_min,
            cond=out.cond,
            cost_rate=out.cost_rate,
            omega=out.omega,
            target=out.target,
            window_valid=out.window_valid,
        )

    return record


#: Samples per compiled call of :func:`simulate` (about): Ctrl-C and SIGTERM are seen
#: between calls, so this bounds how long a stop waits; each call adds one dispatch and one
#: copy to the host, far below a percent of a call's work (see :func:`chunk_length`).
CHUNK_SAMPLES = 1000


def chunk_length(n_samples: int, target: int = CHUNK_SAMPLES) -> int:
    """The samples per compiled call for ``n_samples`` in all: the fewest calls of at most
    about ``target`` samples, of equal length, so that the last call's padding is less than
    one sample per call (e.g. 12001 samples: 13 calls of 924, 11 padded)."""
    calls = max(1, -(-n_samples // target))
    return -(-n_samples // calls)


def make_chunk_simulator(
    plant: ControlAffinePlant,
    controller: IRLController,
    *,
    attack: Signal,
    disturbance: Signal,
    n_samples: int,
    chunk: int,
) -> Callable[[jnp.ndarray, ControllerState, jnp.ndarray], tuple[Any, Any, StepRecord]]:
    """The loop of :func:`make_simulator` compiled for ``chunk`` samples from a sample index
    ``start`` (traced: one compilation serves every chunk): ``run(x, state, start) -> (x,
    state, records)`` with the carry to hand to the next chunk. Samples at or past
    ``n_samples`` (the padding of the last chunk) leave the carry as it is; their records
    are to be dropped. Chained over ``start = 0, chunk, 2·chunk, …`` the records are the
    ones of :func:`make_simulator`, bit for bit (the same operations at every sample)."""
    h = check_positive("dt", controller.dt)
    record = _recorder(attack, disturbance)

    def monitor(m: Any, s: Sample) -> tuple[Any, jnp.ndarray, Any, Any]:
        active = s.j < n_samples
        x = jnp.where(active, s.x_next, s.x)
        state = jax.tree.map(lambda a, b: jnp.where(active, a, b), s.state_next, s.state)
        return m, x, state, record(s)

    def loop(
        x0: jnp.ndarray, state0: ControllerState, start: jnp.ndarray
    ) -> tuple[Any, Any, StepRecord]:
        res = closed_loop(
            plant,
            controller_law(controller),
            x0,
            state0,
            dt=h,
            n_samples=chunk,
            attack=attack,
            disturbance=disturbance,
            start=start,
            monitor=monitor,
        )
        return res.x, res.state, res.records

    return jax.jit(loop)


class SimulationInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM as :mod:`ptirl.cli` handles it) during :func:`simulate`:
    :attr:`trajectory` holds the samples of the chunks that finished (possibly none)."""

    def __init__(self, trajectory: Trajectory) -> None:
        super().__init__(f"interrupted at t = {trajectory.t[-1] if len(trajectory.t) else 0:g}")
        self.trajectory = trajectory


def simulate(
    plant: ControlAffinePlant,
    controller: IRLController,
    x0: Any,
    state0: ControllerState,
    *,
    attack: Signal,
    disturbance: Signal,
    t_final: float,
    chunk: int | None = None,
) -> tuple[ControllerState, Trajectory]:
    """Run the closed loop from ``x0`` over ``[0, t_final]`` (``t_final/dt`` samples).

    The loop runs in compiled calls of ``chunk`` samples (default :func:`chunk_length`),
    the carry handed on, so that Ctrl-C stops it between calls: then
    :class:`SimulationInterrupted` carries the trajectory until there. The result is the
    one of :func:`make_simulator`'s single scan, bit for bit.
    """
    check_positive("t_final", t_final)
    n_samples = round(t_final / controller.dt) + 1
    size = chunk_length(n_samples) if chunk is None else min(int(chunk), n_samples)
    if size < 1:
        raise ValueError(f"chunk = {chunk}: must be >= 1")
    run = make_chunk_simulator(
        plant,
        controller,
        attack=attack,
        disturbance=disturbance,
        n_samples=n_samples,
        chunk=size,
    )
    x = jnp.asarray(x0, dtype=jnp.float64)
    # The carry as the calls return it (no weakly typed leaves), so that the second call
    # finds the first one's compilation instead of compiling again.
    state: Any = jax.tree.map(lambda a: jnp.array(a, dtype=jnp.asarray(a).dtype), state0)
    parts: list[dict[str, np.ndarray]] = []
    try:
        with _deferred_signals() as deliver:
            for start in range(0, n_samples, size):
                x, state, recs = run(x, state, jnp.asarray(start, dtype=jnp.int64))
                keep = min(size, n_samples - start)
                parts.append({k: np.asarray(v)[:keep] for k, v in recs._asdict().items()})
                deliver()
    except KeyboardInterrupt:
        raise SimulationInterrupted(_joined(parts, controller.dt)) from None
    return state, _joined(parts, controller.dt)


@contextlib.contextmanager
def _deferred_signals() -> Iterator[Callable[[], None]]:
    """Hold SIGINT (and SIGTERM where Python handles it, as ``ptirl`` does) while a compiled
    call runs: a signal is handed to its handler at the next ``deliver()``, between calls,
    where a ``KeyboardInterrupt`` can stop the loop cleanly (raised inside JAX's compiler or
    runtime it can leave them in a bad state). Outside the main thread: no deferral."""
    pending: list[int] = []
    before: dict[int, Any] = {}

    def hold(signum: int, frame: Any) -> None:
        del frame
        pending.append(signum)

    def restore() -> None:
        for signum, handler in before.items():
            signal.signal(signum, handler)
        before.clear()

    def deliver() -> None:
        while pending:
            signum = pending.pop(0)
            handler = before.get(signum)
            if callable(handler):
                handler(signum, None)  # default_int_handler raises KeyboardInterrupt

    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(sig)
            if callable(handler):
                before[sig] = handler
                signal.signal(sig, hold)
    except ValueError:  # not the main thread
        restore()
    try:
        yield deliver
    finally:
        restore()
        deliver_after = list(pending)
        pending.clear()
        for signum in deliver_after:
            signal.raise_signal(signum)


def _joined(parts: list[dict[str, np.ndarray]], dt: float) -> Trajectory:
    if not parts:
        return Trajectory(**{f.name: np.empty((0,)) for f in fields(Trajectory)})
    joined: dict[str, Any] = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    recs = StepRecord(**joined)
    return to_trajectory(recs, dt)


def to_trajectory(recs: StepRecord, dt: float) -> Trajectory:
    """Convert the compiled loop's records to a NumPy :class:`Trajectory`."""
    n = recs.x.shape[0]
    return Trajectory(
        t=np.arange(n) * dt,
        x=np.asarray(recs.x),
        u=np.asarray(recs.u),
        u_learned=np.asarray(recs.u_learned),
        a=np.asarray(recs.a),
        d=np.asarray(recs.d),
        weights=np.asarray(recs.weights),
        residual=np.asarray(recs.residual),
        sigma_min=np.asarray(recs.sigma_min),
        cond=np.asarray(recs.cond),
        cost_rate=np.asarray(recs.cost_rate),
    )
