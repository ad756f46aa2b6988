"""Studies at scale: batched Monte-Carlo runs, deadline compliance and the minimum deadline.

One :class:`SweepSpec` names a base :class:`~ptirl.experiments.scenario.Scenario`, the
methods (critic laws), the deadlines, how initial states and exogenous signals are sampled,
and optionally a search for the minimum feasible deadline. :func:`run_sweep` runs it.

Batched simulation (:mod:`ptirl.experiments.batch`)
    One compiled program for a batch of runs (``jax.vmap``): the initial state, the attack
    and disturbance parameters (amplitudes, frequencies, phases and decay of a decaying
    multi-sine, as traced inputs), ``λx``, the critic gain and ``ū`` are per-run inputs, so
    runs at different deadlines (whose gains differ) and different ``ū`` share one compiled
    call. Runs are chunked to bound memory and each run keeps only what the statistics need
    (``‖x‖`` on a coarse grid and at ``T_p``, entry time, peak ``|u|``, residuals, status);
    full trajectories are optional for small sweeps. A run that leaves Ω or turns
    non-finite is frozen at its last good sample, and its metrics are those of the trajectory
    cut there, as in ``ptirl run``. The runs agree with the same runs done one by one
    through :func:`ptirl.simulate.simulate`: the states to 1e-9 relative, the critic
    weights and inputs to 1e-7 (the critic solve's tolerance; ``tests/test_sweep.py``).

Sampling (reproducible from ``seed``; the same draws are reused at every deadline, method
and bisection step: common random numbers, so differences come from the gains)
    Initial states on spheres ``‖x0‖ = r`` (``"shells"``), uniform in a box ∩ Ω (``"box"``)
    or a user list. Attacks and disturbances (``"random"``) are decaying multi-sines with the
    nominal signal's frequencies, uniform random phases, random amplitudes scaled so that
    the certified bound ``‖(Σ_k|A_1k|, …)‖₂`` is a random fraction of ``ā`` (``d̄``), and random
    decay rates; ``e^{−decay·t} ≤ 1`` then gives ``‖a(t)‖ ≤ ā`` for all ``t ≥ 0``
    (Assumption ``ass:bounded_exogenous``). ``ā``, ``d̄`` default to the bounds of the paper's
    signals.

Data protocol across deadlines (``protocol``)
    What depends on ``T_p``: the gains ``λx`` (``eq:lambda_x``) and ``α_c``
    (``eq:alpha_practical``, ``eq:alpha_closed``); through ``λx`` the cost ``ℓ̂``, hence the
    window targets ``ρ`` of the data bank and the weights the offline policy-iteration rounds
    converge to. What does not: the bank windows' trajectories and regressors ``ω`` (they
    are recorded under a frozen policy with no attack, and ``λx`` enters neither the policy
    nor the off-policy correction), the ``σ_min``-maximising selection (it looks at ``ω``
    only), and the warm start (policy iteration with ``λx = 0``; its critic gain only changes
    the stopping point of a converged fit). ``ρ`` is linear in ``λx``:
    ``ρ = ρ₀ + λx ∫(κ1‖x‖^{2γ1} + κ2‖x‖^{2ν})``.

    * ``"shared"`` (default): the protocol of ``ptirl run`` is done once per method and ``ū``
      at the scenario's own deadline; the bank is measured with ``λx = 0`` and ``λx = 1`` on
      the same windows, and at every ``T_p`` the stack targets are ``c₀ + λx(T_p)(c₁ − c₀)``
      (exact, not an approximation) while ``α_c`` and ``λx`` come from the design formulas
      at ``T_p``. The initial weights are those of the reference protocol. This is what a
      practitioner with one data set and a new deadline would do, and it makes a bisection
      step cost one batch of simulations and nothing else.
    * ``"per-deadline"``: the whole protocol of ``ptirl run`` (warm start, policy iteration,
      bank) is redone at every deadline, seeded as ``ptirl run`` seeds it: each run then equals
      ``ptirl run`` of the scenario at that deadline. About 25 s per deadline for the paper.

Minimum feasible deadline
    For each initial-state radius, the smallest ``T_p`` in ``[low, high]`` for which at least
    ``fraction`` of the runs *meet the deadline*: status ok and ``entry_time ≤ T_p``
    (``‖x(t)‖ ≤ r_x`` from some ``t ≤ T_p`` to the end of the horizon). Bisection on a
    geometric midpoint, all radii in one batch per step, for each ``ū`` in ``u_bar_scales``
    (a fresh protocol per ``ū``: the warm start and the bank depend on ``ū``). It assumes
    compliance is monotone in ``T_p``; the evaluated points are reported so that this can be
    checked.

Nothing here prints or writes files: progress goes to a :class:`ProgressMeter`
(:class:`NoProgress` by default) and the CLI writes the tables and figures.
"""

from __future__ import annotations

import abc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Annotated, Any, Literal

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import jax.numpy as jnp
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ptirl.design import DesignResult
from ptirl.experiments import runner as R
from ptirl.experiments.batch import (
    FAIL_KINDS,
    FAIL_LEFT_OMEGA,
    FAIL_NONE,
    FAIL_NONFINITE,
    FAIL_UNINFORMATIVE,
    ChunkTask,
    DaskExecutor,
    DataInputs,
    LocalExecutor,
    RunInputs,
    SignalParams,
    SimulatorConfig,
    _controller,
    _pad,
    certified_bound,
    params_of,
)
from ptirl.experiments.protocol import build_stack, collect_bank, policy_iteration, sample_ball
from ptirl.experiments.scenario import Scenario
from ptirl.learner import ReplayStack, informativity, select_informative
from ptirl.signals import DecayingMultiSine, PaperAttack, PaperDisturbance

__all__ = [
    "DaskExecutor",
    "DataBank",
    "InitialStateSpec",
    "LocalExecutor",
    "MethodSpec",
    "MinDeadlineSpec",
    "NoProgress",
    "ProgressMeter",
    "SignalFamilySpec",
    "SweepResult",
    "SweepSpec",
    "data_protocol",
    "load_sweep",
    "run_sweep",
    "sample_initial_states",
    "sample_signal_params",
    "summarize",
]

_CFG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
PosFloat = Annotated[float, Field(gt=0)]
Unit = Annotated[float, Field(gt=0, le=1)]

#: Full trajectories are kept only for sweeps this small (about 1 MB per 12 s run).
MAX_TRAJECTORY_RUNS = 64

#: The paper's multi-IC levels ``‖x0‖`` (``sec:simulation``).
PAPER_RADII = (0.55, 1.02, 1.48, 1.94, 2.40)

# --------------------------------------------------------------------------- schema


class SignalFamilySpec(BaseModel):
    """How the attack (or the disturbance) of each run is drawn."""

    model_config = _CFG
    kind: Literal["auto", "random", "nominal", "zero"] = Field(
        "auto",
        description='"random": decaying multi-sines within the bound; "nominal": the '
        'scenario\'s signal for every run; "zero": none; "auto": random where the scenario has '
        "the paper's signal, nominal otherwise",
    )
    bound: PosFloat | None = Field(
        None,
        description="ā (or d̄) of Assumption bounded_exogenous: sup_t ‖s(t)‖ <= bound; default "
        "the bound of the paper's signal",
    )
    amplitude_range: tuple[Unit, Unit] = Field(
        (0.25, 1.0), description="certified bound of each draw, as a fraction of bound (lo, hi)"
    )
    decay_range: tuple[PosFloat, PosFloat] = Field(
        (0.1, 0.5), description="decay rate [1/s] drawn uniformly in (lo, hi); > 0 (L2 signal)"
    )

    @model_validator(mode="after")
    def _ordered(self) -> SignalFamilySpec:
        for name in ("amplitude_range", "decay_range"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name} = ({lo:g}, {hi:g}): need lo <= hi")
        return self


class InitialStateSpec(BaseModel):
    """How the initial states are drawn."""

    model_config = _CFG
    sampling: Literal["shells", "box", "list"] = Field(
        "shells",
        description='"shells": uniform directions on spheres ‖x0‖ = r for each radius; "box": '
        'uniform in [low, high] ∩ Ω; "list": the given points',
    )
    radii: list[PosFloat] = Field(
        list(PAPER_RADII), description="shells: radii (the paper's multi-IC levels by default)"
    )
    low: list[float] | None = Field(None, description="box: lower corner")
    high: list[float] | None = Field(None, description="box: upper corner")
    points: list[list[float]] | None = Field(None, description="list: initial states")

    @model_validator(mode="after")
    def _complete(self) -> InitialStateSpec:
        if self.sampling == "box" and (self.low is None or self.high is None):
            raise ValueError("sampling = 'box' needs low and high")
        if self.sampling == "list" and not self.points:
            raise ValueError("sampling = 'list' needs points")
        return self


class MethodSpec(BaseModel):
    """One method: a critic law with its gain and its ``λx``."""

    model_config = _CFG
    name: str | None = Field(None, description="label in the tables (default: the law)")
    law: Literal["predefined_time", "fixed_time", "gradient"] = Field(
        "predefined_time", description="critic law (learner.law)"
    )
    gain: PosFloat | None = Field(None, description="fixed_time / gradient gain (learner.gain)")
    lambda_x: Literal["design"] | Annotated[float, Field(ge=0)] | None = Field(
        None, description="game.lambda_x for this method; None keeps the scenario's"
    )

    @property
    def label(self) -> str:
        """The name in the tables: ``name``, or the law."""
        return self.name or self.law


class MinDeadlineSpec(BaseModel):
    """The search for the minimum feasible deadline.

    A run meets ``T_p`` when ``‖x(t)‖ ≤ r_x`` from some ``t ≤ T_p`` to the end of the
    horizon, so the check that the state *stays* inside is only as long as
    ``horizon − T_p``: keep ``high`` well below the horizon (with ``high`` equal to it,
    "meets" reduces to "inside at the last sample"). Each row's ``verdict`` is
    ``"bracketed"`` (``deadline_min`` is the top of the final bracket; when that is ``high``,
    only ``high`` was met), ``"met at low"`` or ``"infeasible up to high"``; its
    ``evaluations`` list every ``T_p`` tried with the share that met it.
    """

    model_config = _CFG
    fraction: Unit = Field(0.95, description="share of runs that must meet the deadline")
    radii: list[PosFloat] | None = Field(None, description="default: initial_states.radii")
    runs_per_radius: Annotated[int, Field(ge=1)] = Field(40, description="runs per radius")
    u_bar_scales: list[PosFloat] = Field(
        [1.0, 0.75, 1.5], description="ū as multiples of the scenario's (1 = the paper's 8)"
    )
    low: PosFloat | None = Field(None, description="smallest T_p [s]; default T_E + T + 0.05")
    high: PosFloat | None = Field(
        None,
        description="largest T_p [s]; default min(10, horizon); keep it well below the "
        "horizon, which ends the check that runs stay inside r_x",
    )
    relative_tolerance: PosFloat = Field(0.02, description="stop when high/low <= 1 + this")
    max_steps: Annotated[int, Field(ge=1)] = Field(10, description="bisection steps at most")


class SweepSpec(BaseModel):
    """A sweep: a base scenario and what to vary."""

    model_config = _CFG
    scenario: Scenario = Field(default_factory=Scenario)
    methods: list[MethodSpec] = Field(
        default_factory=list, description="methods; empty: the scenario's learner.law"
    )
    deadlines: list[PosFloat] = Field(
        default_factory=list, description="T_p values [s]; empty: the scenario's deadline"
    )
    n_runs: Annotated[int, Field(ge=1)] = Field(
        256, description="runs per method and deadline (split evenly over the radii)"
    )
    initial_states: InitialStateSpec = Field(default_factory=InitialStateSpec)
    attack: SignalFamilySpec = Field(default_factory=SignalFamilySpec)
    disturbance: SignalFamilySpec = Field(default_factory=SignalFamilySpec)
    horizon: PosFloat | None = Field(None, description="simulated time [s]; default scenario's")
    protocol: Literal["shared", "per-deadline"] = Field(
        "shared", description="data protocol across deadlines (module docstring)"
    )
    chunk_size: Annotated[int, Field(ge=1)] = Field(
        64,
        description="runs per compiled call (64 was the fastest per run on a 2-core machine; "
        "larger batches compile longer and use the cache worse)",
    )
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of all draws")
    norm_every: PosFloat = Field(0.05, description="‖x‖ kept every this many seconds")
    keep_trajectories: bool = Field(False, description="keep full trajectories (small sweeps)")
    min_deadline: MinDeadlineSpec | None = Field(None, description="minimum-deadline search")
    grid: bool = Field(True, description="run the deadline grid (false: only the search)")

    @model_validator(mode="after")
    def _consistent(self) -> SweepSpec:
        sc = self.scenario
        horizon = self.horizon_s
        for t in self.deadline_list:
            if t > horizon + 1e-12:
                raise ValueError(f"deadline {t:g} s is beyond the horizon {horizon:g} s")
        for m in self.method_list:
            if m.law != "predefined_time" and m.gain is None and sc.learner.gain is None:
                raise ValueError(f"method {m.label!r}: law {m.law!r} needs a gain")
        labels = [m.label for m in self.method_list]
        if len(set(labels)) != len(labels):
            raise ValueError(f"method labels must differ; got {labels}")
        if self.initial_states.sampling == "list":
            n = len(sc.simulation.x0)
            bad = [p for p in self.initial_states.points or [] if len(p) != n]
            if bad:
                raise ValueError(f"initial_states.points need {n} entries each; got {bad[0]}")
        total = self.n_runs * len(self.deadline_list) * len(self.method_list)
        if self.keep_trajectories and total > MAX_TRAJECTORY_RUNS:
            raise ValueError(
                f"keep_trajectories with {total} runs: full trajectories are kept for at most "
                f"{MAX_TRAJECTORY_RUNS} runs (the statistics never need them)"
            )
        steps = self.norm_every / sc.simulation.dt
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise ValueError(
                f"norm_every = {self.norm_every:g} s must be a whole number of "
                f"dt = {sc.simulation.dt:g} s steps"
            )
        return self

    @property
    def horizon_s(self) -> float:
        """The simulated time of every run [s]."""
        return float(self.horizon or self.scenario.simulation.horizon)

    @property
    def deadline_list(self) -> list[float]:
        """The deadlines of the grid (the scenario's when none are given)."""
        return [float(t) for t in self.deadlines] or [float(self.scenario.design.deadline)]

    @property
    def method_list(self) -> list[MethodSpec]:
        """The methods (the scenario's law and gain when none are given)."""
        lrn = self.scenario.learner
        return list(self.methods) or [MethodSpec(law=lrn.law, gain=lrn.gain)]


# --------------------------------------------------------------------------- progress


class ProgressMeter(abc.ABC):
    """Progress of a sweep, injected like diffrax's progress meters.

    ``start`` is called once per phase with the number of runs it will simulate,
    ``advance`` after every chunk with the runs finished in it, ``note`` with a line of
    text about slow non-simulation work (data protocols), ``close`` at the end of the phase.
    """

    @abc.abstractmethod
    def start(self, total: int, label: str) -> None:
        """A phase of ``total`` runs named ``label`` begins."""

    @abc.abstractmethod
    def advance(self, n: int) -> None:
        """``n`` more runs of the phase finished."""

    @abc.abstractmethod
    def note(self, text: str) -> None:
        """A line about work that is not simulation (data protocols)."""

    @abc.abstractmethod
    def close(self) -> None:
        """The phase ended (also after Ctrl-C)."""


class NoProgress(ProgressMeter):
    """Reports nothing (the default)."""

    def start(self, total: int, label: str) -> None:
        """Nothing."""

    def advance(self, n: int) -> None:
        """Nothing."""

    def note(self, text: str) -> None:
        """Nothing."""

    def close(self) -> None:
        """Nothing."""


# --------------------------------------------------------------------------- signals


def load_sweep(source: str, overrides: dict[str, Any] | None = None) -> SweepSpec:
    """A built-in name or a TOML file (with an optional ``[sweep]`` table) → ``SweepSpec``,
    exactly as ``ptirl sweep SOURCE`` reads it.

    ``overrides``: sweep fields from the command line (``None`` values are ignored; the
    ``min_deadline`` entry is merged into the file's).
    """
    import tomllib
    from pathlib import Path

    from pydantic import ValidationError

    from ptirl.experiments.scenario import BUILTIN, format_validation_error, load_scenario

    overrides = dict(overrides or {})
    table: dict[str, Any] = {}
    if source in BUILTIN or not Path(source).is_file():
        scenario = load_scenario(source)
    else:
        try:
            data = tomllib.loads(Path(source).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise ValueError(f"cannot read scenario file {source}: {exc}") from None
        table = data.pop("sweep", {})
        if not table:
            scenario = load_scenario(source)
        else:
            try:
                scenario = Scenario.model_validate(data)
            except ValidationError as exc:
                raise ValueError(
                    f"invalid scenario {source}: {format_validation_error(exc)}"
                ) from None
    search = "min_deadline" in overrides or "min_deadline" in table
    md = {**table.get("min_deadline", {}), **overrides.pop("min_deadline", {})}
    merged = {**table, **{k: v for k, v in overrides.items() if v is not None}}
    if search:
        merged["min_deadline"] = md
    try:
        return SweepSpec.model_validate({**merged, "scenario": scenario})
    except ValidationError as exc:
        raise ValueError(f"invalid sweep: {format_validation_error(exc)}") from None


def sample_signal_params(
    family: SignalFamilySpec, nominal: DecayingMultiSine, n: int, rng: np.random.Generator
) -> SignalParams:
    """``n`` draws of a signal family as stacked :class:`SignalParams` (leading axis n).

    ``"random"``: the nominal signal's frequencies, uniform phases in ``[0, 2π)``,
    amplitudes uniform in ``[−1, 1]`` rescaled so the certified bound is
    ``bound · U(amplitude_range)``, decay uniform in ``decay_range``. ``"nominal"``: the
    nominal signal repeated. ``"zero"``: zero amplitudes.
    """
    base = params_of(nominal)
    shape = base.amplitudes.shape
    if family.kind == "auto":
        raise ValueError("resolve kind = 'auto' against the scenario first (resolve_family)")
    if family.kind == "nominal":
        amp, ph, dec = (
            np.broadcast_to(base.amplitudes, (n, *shape)).copy(),
            np.broadcast_to(base.phases, (n, *shape)).copy(),
            np.full(n, base.decay),
        )
    elif family.kind == "zero":
        amp, ph, dec = np.zeros((n, *shape)), np.zeros((n, *shape)), np.zeros(n)
    else:
        bound = family.bound if family.bound is not None else nominal.bound
        raw = rng.uniform(-1.0, 1.0, size=(n, *shape))
        frac = rng.uniform(*family.amplitude_range, size=n)
        amp = raw * (bound * frac / certified_bound(raw))[:, None, None]
        ph = rng.uniform(0.0, 2.0 * math.pi, size=(n, *shape))
        dec = rng.uniform(*family.decay_range, size=n)
    freqs = np.broadcast_to(base.freqs, (n, *shape)).copy()
    return SignalParams(amp, freqs, ph, dec)


def sample_initial_states(
    spec: InitialStateSpec,
    n_runs: int,
    n_state: int,
    omega_radius: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Initial states and their group radius: ``(x0s (R, n), radius (R,))``.

    ``"shells"``: ``n_runs`` split as evenly as possible over the radii (the first radii get
    the remainder), directions uniform on the sphere. ``"box"``: rejection sampling of the
    box inside Ω; the group radius is ``‖x0‖``. ``"list"``: the points, cycled to ``n_runs``.
    """
    if spec.sampling == "shells":
        radii = np.asarray(spec.radii, dtype=float)
        if np.any(radii > omega_radius):
            raise ValueError(f"radii {radii.tolist()} exceed Ω's radius {omega_radius:g}")
        counts = np.full(len(radii), n_runs // len(radii))
        counts[: n_runs % len(radii)] += 1
        labels = np.repeat(radii, counts)
        z = rng.standard_normal((n_runs, n_state))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        return z * labels[:, None], labels
    if spec.sampling == "box":
        lo = np.asarray(spec.low, dtype=float)
        hi = np.asarray(spec.high, dtype=float)
        if lo.shape != (n_state,) or hi.shape != (n_state,) or np.any(lo > hi):
            raise ValueError(f"box low {lo.tolist()} / high {hi.tolist()}: need {n_state} values")
        out: list[np.ndarray] = []
        for _ in range(1000):
            cand = rng.uniform(lo, hi, size=(max(n_runs, 16), n_state))
            out.extend(cand[np.linalg.norm(cand, axis=1) <= omega_radius])
            if len(out) >= n_runs:
                x0s = np.asarray(out[:n_runs])
                return x0s, np.linalg.norm(x0s, axis=1)
        raise ValueError(f"the box [{lo.tolist()}, {hi.tolist()}] barely meets Ω")
    pts = np.asarray(spec.points, dtype=float)
    x0s = pts[np.arange(n_runs) % len(pts)]
    return x0s, np.linalg.norm(x0s, axis=1)


# --------------------------------------------------------------------------- data protocol


@dataclass(frozen=True)
class DataBank:
    """The outcome of the data protocol for one method and ``ū`` (and deadline)."""

    weights0: np.ndarray
    omega: np.ndarray
    target0: np.ndarray
    target1: np.ndarray
    filled: np.ndarray
    sigma_min: float
    cond: float
    deadline: float  # the T_p at which the protocol was run
    data_time: float

    def inputs(self) -> DataInputs:
        """The bank as the batch program's shared inputs."""
        return DataInputs(self.weights0, self.omega, self.target0, self.target1, self.filled)


#: Data banks already measured in this process, by (scenario, deadline, shared): the
#: protocol is deterministic, so a second sweep of the same scenario reuses them.
_BANKS: dict[tuple[str, float, bool], DataBank] = {}


def data_protocol(
    sc: Scenario, deadline: float, *, shared: bool, note: Callable[[str], None]
) -> DataBank:
    """The data protocol of ``ptirl run`` (``runner.run_scenario``) at ``deadline``.

    Same seed, same order of draws, same controllers, so the bank equals the one ``ptirl
    run`` builds for the scenario at that deadline. ``shared``: the final bank is measured
    with ``λx = 0`` and ``λx = 1`` on the same windows (``target1 = c₁ − c₀``), so that it
    serves every deadline. Results are kept for the process (:data:`_BANKS`).
    """
    key = (sc.model_dump_json(), float(deadline), bool(shared))
    if key not in _BANKS:
        if len(_BANKS) >= 32:
            _BANKS.pop(next(iter(_BANKS)))
        _BANKS[key] = _measure_bank(sc, deadline, shared=shared, note=note)
    else:
        note("data bank measured before in this process: reused")
    return _BANKS[key]


def _measure_bank(
    sc: Scenario, deadline: float, *, shared: bool, note: Callable[[str], None]
) -> DataBank:
    plant = R.build_plant(sc)
    basis = R.build_basis(sc, plant.n_state)
    params, lrn = sc.design, sc.learner
    res = R._design(params, deadline=deadline, n_basis=basis.size)
    lam = res.lambda_x if sc.game.lambda_x == "design" else float(sc.game.lambda_x)
    critic = R.build_critic(sc, res)
    controller = _controller(sc, plant, basis, lam, critic)
    w0 = R.initial_weights(sc, plant, basis)
    k = params.stack_size
    if lrn.data != "bank":
        empty = ReplayStack.empty(k, basis.size)
        return DataBank(
            w0,
            np.asarray(empty.omega),
            np.asarray(empty.target),
            np.zeros(k),
            np.asarray(empty.filled),
            math.nan,
            math.nan,
            deadline,
            0.0,
        )
    if lrn.warm_start not in ("none", "quadratic-pi"):
        raise R.ScenarioError(
            f"ptirl sweep supports learner.warm_start = 'none' or 'quadratic-pi'; "
            f"got {lrn.warm_start!r}"
        )
    if lrn.policy_search_iterations > 0:
        raise R.ScenarioError(
            "ptirl sweep does not run the measured-cost policy search (the searched policy "
            "acts as an override that the batched loop does not carry); set "
            "learner.policy_search_iterations = 0, or use ptirl run"
        )
    rng = np.random.default_rng(sc.seed)
    bank_ctrl = replace(controller, off_policy=lrn.off_policy)
    bank: dict[str, Any] = {"k": k, "n_windows": lrn.bank_windows, "rng": rng}
    w = jnp.asarray(w0)
    data_time = 0.0
    if lrn.warm_start == "quadratic-pi":
        note(f"warm start: {lrn.warm_start_rounds} policy-iteration rounds with λx = 0")
        w, warm_time = R.pi_warm_start(sc, plant, bank_ctrl, res, w, bank)
        data_time += warm_time
    if lrn.policy_iterations > 0:
        note(f"{lrn.policy_iterations} policy-iteration rounds with λx = {lam:.4g}")
        w, _, _ = policy_iteration(
            plant, bank_ctrl, w, rounds=lrn.policy_iterations, radius=lrn.bank_radius, **bank
        )
        data_time += lrn.policy_iterations * lrn.bank_windows * params.window
    note(f"data bank of {lrn.bank_windows} windows in ‖x‖ <= {lrn.bank_radius:g}")
    if shared:
        x0s = sample_ball(lrn.bank_windows, plant.n_state, lrn.bank_radius, rng)
        targets = []
        omega0 = None
        for lam_probe in (0.0, 1.0):
            ctrl = replace(bank_ctrl, game=R.build_game(sc, plant, lam_probe))
            om, tg = collect_bank(plant, ctrl, w, x0s)
            finite = np.all(np.isfinite(np.asarray(om)), axis=1) & np.isfinite(np.asarray(tg))
            if not np.all(finite):
                raise R.ScenarioError(
                    f"the plant returned non-finite values in {int(np.sum(~finite))} of "
                    f"{lrn.bank_windows} data-bank windows; check the plant model on the ball "
                    f"of radius {lrn.bank_radius:g}"
                )
            omega0 = om if omega0 is None else omega0
            # the selection looks at ω only, so both calls keep the same windows
            targets.append(select_informative(omega0, tg, k))
        stack = targets[0]
        target1 = np.asarray(targets[1].target) - np.asarray(stack.target)
    else:
        try:
            stack = build_stack(plant, bank_ctrl, w, radius=lrn.bank_radius, **bank)
        except ValueError as exc:
            raise R.ScenarioError(str(exc)) from None
        target1 = np.zeros(k)
    data_time += lrn.bank_windows * params.window
    smin, cond = (float(v) for v in informativity(stack))
    if smin < params.sigma_req:
        raise R.ScenarioError(
            f"uninformative replay stack: σ_min = {smin:.3g} < σ_req = {params.sigma_req:g} "
            f"after the data bank (cond = {cond:.3g})"
        )
    return DataBank(
        np.asarray(w),
        np.asarray(stack.omega),
        np.asarray(stack.target),
        target1,
        np.asarray(stack.filled),
        smin,
        cond,
        deadline,
        data_time,
    )


def gains(sc: Scenario, deadline: float, bank: DataBank) -> tuple[float, float, DesignResult]:
    """``(λx, critic gain, design)`` at ``deadline`` for the scenario's method."""
    n_basis = bank.weights0.shape[0]
    res = R._design(sc.design, deadline=deadline, n_basis=n_basis)
    if sc.learner.sigma_min_source == "stack" and sc.learner.data == "bank":
        res = R._design(sc.design, deadline=deadline, n_basis=n_basis, sigma_min=bank.sigma_min)
    lam = res.lambda_x if sc.game.lambda_x == "design" else float(sc.game.lambda_x)
    if sc.learner.law == "predefined_time":
        gain = float(res.alpha_c)
    elif sc.learner.gain is not None:
        gain = float(sc.learner.gain)
    else:  # the schema rejects this already
        raise R.ScenarioError(f"learner.gain is required for law = {sc.learner.law!r}")
    return float(lam), gain, res


# --------------------------------------------------------------------------- the sweep


def apply_method(sc: Scenario, method: MethodSpec, u_bar_scale: float = 1.0) -> Scenario:
    """The base scenario with the method's law, gain and ``λx`` and ``ū`` scaled."""
    data = sc.model_dump()
    data["learner"]["law"] = method.law
    if method.gain is not None:
        data["learner"]["gain"] = method.gain
    if method.lambda_x is not None:
        data["game"]["lambda_x"] = method.lambda_x
    data["game"]["u_bar"] = [u_bar_scale * u for u in sc.game.u_bar]
    return Scenario.model_validate(data)


def resolve_family(family: SignalFamilySpec, scenario_signal: str) -> SignalFamilySpec:
    """``kind = "auto"``: ``"random"`` if the scenario has the paper's signal, else nominal."""
    if family.kind != "auto":
        return family
    kind = "random" if scenario_signal == "paper" else "nominal"
    return family.model_copy(update={"kind": kind})


def _signal_kind(family: SignalFamilySpec, scenario_signal: str) -> str:
    """How the compiled loop gets the signal: traced parameters, zero, or the scenario's own
    (a user function, the same for every run)."""
    family = resolve_family(family, scenario_signal)
    if family.kind == "zero" or (family.kind == "nominal" and scenario_signal == "zero"):
        return "zero"
    if family.kind == "nominal" and scenario_signal != "paper":
        return "static"
    return "params"


@dataclass
class _Draws:
    """The sampled per-run quantities (common to every method, deadline and step)."""

    x0: np.ndarray
    radius: np.ndarray
    attack: SignalParams
    disturbance: SignalParams


@dataclass
class SweepResult:
    """Per-run table, statistics per group and the minimum-deadline search.

    ``runs``: columns of equal length (NumPy arrays); ``norm_grid`` ``(R, G)`` with
    ``norm_times`` ``(G,)``; ``statistics``: one dict per (method, ū scale, deadline,
    radius) and per (method, ū scale, deadline) over all radii (``radius = None``);
    ``min_deadline``: one dict per (method, ū scale, radius). ``interrupted``: Ctrl-C
    stopped the sweep; everything here is what had finished.
    """

    spec: SweepSpec
    runs: dict[str, np.ndarray]
    norm_grid: np.ndarray
    norm_times: np.ndarray
    statistics: list[dict[str, Any]]
    min_deadline: list[dict[str, Any]]
    search_runs: dict[str, np.ndarray]
    designs: list[dict[str, Any]]
    interrupted: bool = False
    n_planned: int = 0
    n_done: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    trajectories: dict[str, np.ndarray] = field(default_factory=dict)

    def run_rows(self, which: str = "grid") -> list[dict[str, Any]]:
        """The per-run table as rows (``which``: ``"grid"`` or ``"search"``)."""
        cols = self.runs if which == "grid" else self.search_runs
        if not cols:
            return []
        n = len(next(iter(cols.values())))
        return [{k: _plain(v[i]) for k, v in cols.items()} for i in range(n)]

    def summary(self) -> dict[str, Any]:
        """JSON-ready: spec, designs, statistics, minimum deadlines, completion."""
        return {
            "interrupted": self.interrupted,
            "runs_planned": self.n_planned,
            "runs_done": self.n_done,
            "spec": self.spec.model_dump(mode="json"),
            "designs": self.designs,
            "statistics": self.statistics,
            "min_deadline": self.min_deadline,
            "timings_s": self.timings,
        }


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


class _Interrupted(Exception):
    pass


class _Engine:
    """Caches data protocols and runs batches of jobs through an executor."""

    def __init__(self, spec: SweepSpec, progress: ProgressMeter, executor: Any) -> None:
        self.spec = spec
        self.progress = progress
        self.executor = executor
        self.banks: dict[tuple[str, float, float], DataBank] = {}
        self.designs: list[dict[str, Any]] = []
        sc = spec.scenario
        self.dt = sc.simulation.dt
        self.n_steps = round(spec.horizon_s / self.dt)
        self.every = round(spec.norm_every / self.dt)
        self.kinds = {
            "attack": _signal_kind(spec.attack, sc.signals.attack),
            "disturbance": _signal_kind(spec.disturbance, sc.signals.disturbance),
        }
        self.interrupted = False

    def scenario(self, method: MethodSpec, scale: float) -> Scenario:
        return apply_method(self.spec.scenario, method, scale)

    def bank(
        self, method: MethodSpec, scale: float, deadline: float
    ) -> tuple[tuple[str, float, float], DataBank]:
        sc = self.scenario(method, scale)
        shared = self.spec.protocol == "shared"
        ref = float(sc.design.deadline) if shared else deadline
        key = (method.label, scale, ref)
        if key not in self.banks:
            self.progress.note(
                f"data protocol: method {method.label}, ū × {scale:g}, at T_p = {ref:g} s"
            )
            t0 = time.perf_counter()
            self.banks[key] = data_protocol(sc, ref, shared=shared, note=self.progress.note)
            self.progress.note(f"  done in {time.perf_counter() - t0:.1f} s")
        return key, self.banks[key]

    def config_json(self, method: MethodSpec, scale: float) -> str:
        # ū, λx and the gain are traced inputs: one program serves every ū and deadline
        del scale
        cfg = SimulatorConfig(
            scenario=self.scenario(method, 1.0),
            n_steps=self.n_steps,
            norm_every=self.every,
            attack=self.kinds["attack"],
            disturbance=self.kinds["disturbance"],
            keep_trajectories=self.spec.keep_trajectories,
        )
        return cfg.model_dump_json()

    def evaluate(
        self,
        jobs: list[tuple[MethodSpec, float, float, np.ndarray]],
        draws: _Draws,
        label: str,
        batch: int,
    ) -> list[dict[str, np.ndarray]]:
        """Simulate ``jobs`` = (method, ū scale, T_p, run indices into ``draws``).

        Runs of jobs that share a compiled program and a data bank (in the shared protocol:
        every deadline of a method) go into the same chunks, each run with its own gains;
        every chunk is padded to ``batch`` runs so the phase compiles once. Returns per job
        the per-run outputs of the finished chunks, sorted by run index (``"run"``). Raises
        :class:`_Interrupted` (carrying what finished) on Ctrl-C.
        """
        tasks: list[ChunkTask] = []
        owners: list[np.ndarray] = []  # per task: (n_valid, 2) rows of (job, run)
        try:
            groups: dict[tuple[str, tuple[str, float, float]], list[Any]] = {}
            for j, (method, scale, deadline, idx) in enumerate(jobs):
                sc = self.scenario(method, scale)
                key, bank = self.bank(method, scale, deadline)
                lam, gain, res = gains(sc, deadline, bank)
                self._record_design(method, scale, deadline, lam, gain, res, bank)
                u_bar = np.asarray(sc.game.u_bar, dtype=float)
                n = len(idx)
                per_run = {
                    "lambda_x": np.full(n, lam),
                    "gain": np.full(n, gain),
                    "u_bar": np.broadcast_to(u_bar, (n, u_bar.size)).copy(),
                    "deadline_index": np.full(n, round(res.T_p / self.dt)),
                    "owner": np.stack([np.full(n, j), np.asarray(idx)], axis=1),
                }
                cfg = self.config_json(method, scale)
                groups.setdefault((cfg, key), [bank]).append(per_run)
            for (cfg, _), (bank, *parts) in groups.items():
                cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
                for s in range(0, len(cat["owner"]), batch):
                    sl = slice(s, s + batch)
                    own = cat["owner"][sl]
                    runs = own[:, 1]
                    inputs = RunInputs(
                        x0=draws.x0[runs],
                        attack=jax.tree.map(lambda a, r=runs: np.asarray(a)[r], draws.attack),
                        disturbance=jax.tree.map(
                            lambda a, r=runs: np.asarray(a)[r], draws.disturbance
                        ),
                        lambda_x=cat["lambda_x"][sl],
                        gain=cat["gain"][sl],
                        u_bar=cat["u_bar"][sl],
                        deadline_index=cat["deadline_index"][sl],
                    )
                    tasks.append(ChunkTask(cfg, _pad(inputs, batch), bank.inputs(), len(own)))
                    owners.append(own)
        except KeyboardInterrupt:
            self.interrupted = True
            raise _Interrupted() from None
        results: dict[int, dict[str, np.ndarray]] = {}
        self.progress.start(sum(len(j[3]) for j in jobs), label)
        try:
            for i, out in self.executor.map(tasks):
                results[i] = out
                self.progress.advance(tasks[i].n_valid)
        except KeyboardInterrupt:
            self.interrupted = True
        finally:
            self.progress.close()
        per_job: list[dict[str, np.ndarray]] = []
        done = sorted(results)
        for j in range(len(jobs)):
            pieces = [(owners[i][:, 0] == j, i) for i in done]
            pieces = [(m, i) for m, i in pieces if m.any()]
            if not pieces:
                per_job.append({})
                continue
            out = {
                k: np.concatenate([results[i][k][m] for m, i in pieces]) for k in results[done[0]]
            }
            out["run"] = np.concatenate([owners[i][m, 1] for m, i in pieces])
            order = np.argsort(out["run"], kind="stable")
            per_job.append({k: v[order] for k, v in out.items()})
        if self.interrupted:
            raise _Interrupted(per_job)
        return per_job

    def _record_design(
        self,
        method: MethodSpec,
        scale: float,
        deadline: float,
        lam: float,
        gain: float,
        res: DesignResult,
        bank: DataBank,
    ) -> None:
        row = {
            "method": method.label,
            "u_bar_scale": scale,
            "deadline": deadline,
            "lambda_x": lam,
            "gain": gain,
            "T_W": res.T_W,
            "T_X": res.T_X,
            "alpha_binding": res.alpha_binding,
            "protocol_deadline": bank.deadline,
            "stack_sigma_min": bank.sigma_min,
            "stack_cond": bank.cond,
        }
        if row not in self.designs:
            self.designs.append(row)


def metrics_table(
    out: dict[str, np.ndarray], *, dt: float, deadline: float, sc: Scenario, n_steps: int
) -> dict[str, np.ndarray]:
    """Per-run metrics from the batch outputs, as ``compute_metrics`` of ``ptirl run``
    computes them on the trajectory cut at the first bad sample."""
    n = len(out["n_good"])
    if n == 0:
        return {}
    fail = out["fail_index"]
    failed = fail >= 0
    length = np.where(failed, np.maximum(fail, 1), n_steps + 1)
    last = out["last_outside"]
    entry = np.where(last < 0, 0.0, (last + 1) * dt)
    entry = np.where(last == length - 1, np.nan, entry)
    kind = out["fail_kind"].copy()
    u_bar = np.asarray(sc.game.u_bar, dtype=float)
    sreq = sc.design.sigma_req
    if sc.learner.data == "online":
        uninformative = ~failed & ~(out["sigma_min_te"] >= sreq)
        kind = np.where(uninformative, FAIL_UNINFORMATIVE, kind)
    radius = sc.simulation.omega_radius
    reasons = []
    for i in range(n):
        if kind[i] == FAIL_NONFINITE:
            reasons.append(f"non-finite state or weights at t = {fail[i] * dt:.4g} s")
        elif kind[i] == FAIL_LEFT_OMEGA:
            reasons.append(
                f"state left Ω (‖x‖ = {out['fail_norm'][i]:.3g} > {radius:g}) at t = "
                f"{fail[i] * dt:.4g} s"
            )
        elif kind[i] == FAIL_UNINFORMATIVE:
            reasons.append(
                f"uninformative replay stack: σ_min = {out['sigma_min_te'][i]:.3g} < σ_req = "
                f"{sreq:g} at T_E = {sc.design.informativity_time:g} s"
            )
        else:
            reasons.append("")
    ok = kind == FAIL_NONE
    r_x = sc.simulation.r_x
    max_u = out["max_abs_u"]
    return {
        "status": np.where(ok, "ok", "failed"),
        "failure": np.array([FAIL_KINDS[int(k)] for k in kind]),
        "reason": np.array(reasons),
        "state_norm_at_deadline": out["norm_at_deadline"],
        "inside_at_deadline": ok & (out["norm_at_deadline"] <= r_x),
        "entry_time": entry,
        "entry_over_deadline": entry / deadline,
        "meets_deadline": ok & (entry <= deadline),
        "max_abs_u": np.max(max_u, axis=1),
        "peak_u_over_bound": np.max(max_u / u_bar[None, :], axis=1),
        "u_bound_respected": np.all(max_u < u_bar[None, :], axis=1),
        "final_state_norm": out["final_norm"],
        "residual_at_deadline": out["residual_at_deadline"],
        "residual_final": out["residual_final"],
        "stack_residual": out["stack_residual"],
        "simulated_until": (length - 1) * dt,
    }


def _assemble(
    engine: _Engine,
    jobs: list[tuple[MethodSpec, float, float, np.ndarray]],
    per_job: list[dict[str, np.ndarray]],
    draws: _Draws,
) -> tuple[dict[str, np.ndarray], np.ndarray, dict[str, np.ndarray]]:
    """The per-run table (one row per finished run, jobs in order), ‖x‖ grid, trajectories."""
    cols: dict[str, list[np.ndarray]] = {}
    grids: list[np.ndarray] = []
    trajs: dict[str, list[np.ndarray]] = {}
    for (method, scale, deadline, _), out in zip(jobs, per_job, strict=True):
        if not out:
            continue
        sc = engine.scenario(method, scale)
        m = metrics_table(out, dt=engine.dt, deadline=deadline, sc=sc, n_steps=engine.n_steps)
        idx = out["run"]
        n = len(idx)
        att, dist = draws.attack, draws.disturbance
        base = {
            "method": np.full(n, method.label),
            "u_bar_scale": np.full(n, scale),
            "deadline": np.full(n, deadline),
            "run": idx,
            "radius": draws.radius[idx],
            "x0_norm": np.linalg.norm(draws.x0[idx], axis=1),
            **{f"x0_{i + 1}": draws.x0[idx, i] for i in range(draws.x0.shape[1])},
            "attack_bound": _bound_column(engine.kinds["attack"], att, idx),
            "attack_decay": np.asarray(att.decay)[idx],
            "disturbance_bound": _bound_column(engine.kinds["disturbance"], dist, idx),
            "disturbance_decay": np.asarray(dist.decay)[idx],
        }
        for k, v in {**base, **m}.items():
            cols.setdefault(k, []).append(np.asarray(v))
        grids.append(out["norm_grid"])
        for k, v in out.items():
            if k.startswith("traj_"):
                trajs.setdefault(k[5:], []).append(v)
    if not cols:
        return {}, np.zeros((0, engine.n_steps // engine.every + 1)), {}
    table = {k: np.concatenate(v) for k, v in cols.items()}
    return table, np.concatenate(grids), {k: np.concatenate(v) for k, v in trajs.items()}


def _bound_column(kind: str, params: SignalParams, idx: np.ndarray) -> np.ndarray:
    """The certified sup-norm bound of each run's signal (NaN: a user signal)."""
    if kind == "static":
        return np.full(len(idx), np.nan)
    return certified_bound(np.asarray(params.amplitudes)[idx])


def _quantiles(v: np.ndarray) -> dict[str, float | None]:
    v = v[np.isfinite(v)]
    qs = {"min": 0.0, "p05": 5.0, "p25": 25.0, "median": 50.0, "p75": 75.0, "p95": 95.0}
    out: dict[str, float | None] = {
        k: (float(np.percentile(v, q)) if v.size else None) for k, q in qs.items()
    }
    out["max"] = float(np.max(v)) if v.size else None
    return out


def summarize(runs: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Statistics per (method, ū scale, deadline, radius), then over all radii.

    Per group: counts (ok / failed, by failure kind), the fraction inside ``r_x`` at ``T_p``,
    the fraction that meets the deadline, quantiles of ``entry_time / T_p`` (runs that never
    enter are counted apart), of peak ``|u|`` (and the fraction above 0.99 ū), of the
    residuals.
    """
    if not runs:
        return []
    keys = list(zip(runs["method"], runs["u_bar_scale"], runs["deadline"], strict=True))
    groups: dict[tuple[Any, ...], np.ndarray] = {}
    for key in dict.fromkeys(keys):
        sel = np.array([k == key for k in keys])
        for r in np.unique(runs["radius"][sel]) if _few(runs["radius"][sel]) else []:
            groups[(*key, float(r))] = sel & (runs["radius"] == r)
        groups[(*key, None)] = sel
    rows = []
    for (method, scale, deadline, radius), sel in groups.items():
        n = int(sel.sum())
        fail = runs["failure"][sel]
        entry = runs["entry_over_deadline"][sel]
        rows.append(
            {
                "method": str(method),
                "u_bar_scale": float(scale),
                "deadline": float(deadline),
                "radius": radius,
                "n_runs": n,
                "n_ok": int(np.sum(fail == "ok")),
                "n_failed": int(np.sum(fail != "ok")),
                "failures": {str(k): int(np.sum(fail == k)) for k in np.unique(fail) if k != "ok"},
                "fraction_inside_at_deadline": float(np.mean(runs["inside_at_deadline"][sel])),
                "fraction_meets_deadline": float(np.mean(runs["meets_deadline"][sel])),
                "fraction_never_entered": float(
                    np.mean(~np.isfinite(runs["entry_time"][sel]) & (fail == "ok"))
                ),
                "entry_over_deadline": _quantiles(entry),
                "state_norm_at_deadline": _quantiles(runs["state_norm_at_deadline"][sel]),
                "max_abs_u": _quantiles(runs["max_abs_u"][sel]),
                "fraction_u_above_99pct": float(np.mean(runs["peak_u_over_bound"][sel] >= 0.99)),
                "u_bound_always_respected": bool(np.all(runs["u_bound_respected"][sel])),
                "residual_final_abs": _quantiles(np.abs(runs["residual_final"][sel])),
                "stack_residual": _quantiles(runs["stack_residual"][sel]),
            }
        )
    return rows


def _few(v: np.ndarray) -> bool:
    """Group by radius only for shells (a handful of distinct radii)."""
    return 0 < len(np.unique(v)) <= 32


def _draw(spec: SweepSpec, n: int, radii: Sequence[float] | None, key: int) -> _Draws:
    sc = spec.scenario
    n_state = len(sc.simulation.x0)
    seeds = np.random.SeedSequence([spec.seed, key]).spawn(3)
    init = spec.initial_states
    if radii is not None:
        init = init.model_copy(update={"sampling": "shells", "radii": list(radii)})
    x0, radius = sample_initial_states(
        init, n, n_state, sc.simulation.omega_radius, np.random.default_rng(seeds[0])
    )
    plant = R.build_plant(sc)

    def family(f: SignalFamilySpec, signal: str) -> SignalFamilySpec:
        kind = _signal_kind(f, signal)
        if kind == "params":
            return resolve_family(f, signal)
        return f.model_copy(update={"kind": "zero"})  # not used by the loop

    att = sample_signal_params(
        family(spec.attack, sc.signals.attack),
        _nominal(plant.n_input, PaperAttack),
        n,
        np.random.default_rng(seeds[1]),
    )
    dist = sample_signal_params(
        family(spec.disturbance, sc.signals.disturbance),
        _nominal(plant.n_disturbance, PaperDisturbance),
        n,
        np.random.default_rng(seeds[2]),
    )
    return _Draws(x0, radius, att, dist)


def _nominal(dim: int, paper: Callable[[], DecayingMultiSine]) -> DecayingMultiSine:
    """The multi-sine whose frequencies (and, for ``"nominal"``, everything) the draws use:
    the paper's signal, its rows cycled for a plant with another number of channels."""
    sig = paper()
    if sig.dim == dim:
        return sig
    rows = np.arange(dim) % sig.dim
    return DecayingMultiSine(sig.amplitudes[rows], sig.freqs[rows], sig.phases[rows], sig.decay)


def run_sweep(
    spec: SweepSpec,
    *,
    progress: ProgressMeter | None = None,
    executor: Any = None,
) -> SweepResult:
    """Run the deadline grid (``spec.grid``) and the minimum-deadline search (if set).

    ``executor``: ``None`` (this process, chunk after chunk) or a :class:`DaskExecutor`.
    Ctrl-C returns what finished, with ``interrupted = True``. Raises ``ValueError``
    (:class:`ptirl.experiments.runner.ScenarioError`) for a scenario that cannot run.
    """
    progress = progress or NoProgress()
    engine = _Engine(spec, progress, executor or LocalExecutor())
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    runs: dict[str, np.ndarray] = {}
    grid = np.zeros((0, engine.n_steps // engine.every + 1))
    trajs: dict[str, np.ndarray] = {}
    planned = done = 0
    if spec.grid:
        draws = _draw(spec, spec.n_runs, None, 0)
        idx = np.arange(spec.n_runs)
        jobs = [(m, 1.0, t, idx) for m in spec.method_list for t in spec.deadline_list]
        planned += len(jobs) * spec.n_runs
        per_group = spec.n_runs * (len(spec.deadline_list) if spec.protocol == "shared" else 1)
        try:
            per_job = engine.evaluate(jobs, draws, "deadline grid", min(spec.chunk_size, per_group))
        except _Interrupted as exc:
            per_job = exc.args[0] if exc.args else []
        if per_job:
            runs, grid, trajs = _assemble(engine, jobs, per_job, draws)
        done += len(runs.get("run", ()))
        timings["grid"] = time.perf_counter() - t0
    search: list[dict[str, Any]] = []
    search_runs: dict[str, np.ndarray] = {}
    if spec.min_deadline is not None and not engine.interrupted:
        t1 = time.perf_counter()
        search, search_runs, n_search = _min_deadline(engine, spec, spec.min_deadline)
        planned += n_search
        done += len(search_runs.get("run", ()))
        timings["min_deadline"] = time.perf_counter() - t1
    return SweepResult(
        spec=spec,
        runs=runs,
        norm_grid=grid,
        norm_times=np.arange(grid.shape[1]) * engine.every * engine.dt,
        statistics=summarize(runs),
        min_deadline=search,
        search_runs=search_runs,
        designs=engine.designs,
        interrupted=engine.interrupted,
        n_planned=planned,
        n_done=done,
        timings=timings,
        trajectories=trajs,
    )


def _min_deadline(
    engine: _Engine, spec: SweepSpec, md: MinDeadlineSpec
) -> tuple[list[dict[str, Any]], dict[str, np.ndarray], int]:
    """Bisection per radius (module docstring); all radii of a step in one batch."""
    sc = spec.scenario
    radii = [float(r) for r in (md.radii or spec.initial_states.radii)]
    n_per = md.runs_per_radius
    draws = _draw(spec, n_per * len(radii), radii, 1)
    groups = [np.nonzero(draws.radius == r)[0] for r in radii]
    low = md.low or (sc.design.informativity_time + sc.design.window + 0.05)
    high = md.high or min(10.0, spec.horizon_s)
    if not low < high <= spec.horizon_s + 1e-12:
        raise ValueError(
            f"min_deadline: need low < high <= horizon; got low = {low:g}, high = {high:g}, "
            f"horizon = {spec.horizon_s:g}"
        )
    batch = min(spec.chunk_size, n_per * len(radii))
    rows: list[dict[str, Any]] = []
    tables: list[dict[str, np.ndarray]] = []
    n_planned = 0

    def evaluate(method: MethodSpec, scale: float, points: dict[int, float]) -> dict[int, float]:
        nonlocal n_planned
        order = sorted(points)
        jobs = [(method, scale, points[i], groups[i]) for i in order]
        n_planned += sum(len(groups[i]) for i in order)
        try:
            per_job = engine.evaluate(
                jobs, draws, f"min deadline ({method.label}, ū × {scale:g})", batch
            )
        except _Interrupted as exc:
            per_job = exc.args[0] if exc.args else []
        if per_job:
            tables.append(_assemble(engine, jobs, per_job, draws)[0])
        if engine.interrupted:
            return {}
        fractions = {}
        for i, out in zip(order, per_job, strict=True):
            m = metrics_table(
                out,
                dt=engine.dt,
                deadline=points[i],
                sc=engine.scenario(method, scale),
                n_steps=engine.n_steps,
            )
            fractions[i] = float(np.mean(m["meets_deadline"]))
        return fractions

    for method in spec.method_list:
        for scale in md.u_bar_scales:
            lo = dict.fromkeys(range(len(radii)), low)
            hi = dict.fromkeys(range(len(radii)), high)
            history: dict[int, list[tuple[float, float]]] = {i: [] for i in range(len(radii))}
            verdict: dict[int, str] = {}
            # the bracket: the top must meet the fraction, the bottom must not
            for end in ("high", "low"):
                todo = {i: (high if end == "high" else low) for i in hi if i not in verdict}
                frac = evaluate(method, scale, todo) if todo else {}
                for i, f in frac.items():
                    history[i].append((todo[i], f))
                    if end == "high" and f < md.fraction:
                        verdict[i] = "infeasible up to high"
                    if end == "low" and f >= md.fraction:
                        verdict[i] = "met at low"
            for _ in range(md.max_steps):
                if engine.interrupted:
                    break
                todo = {
                    i: math.sqrt(lo[i] * hi[i])
                    for i in hi
                    if i not in verdict and hi[i] / lo[i] > 1.0 + md.relative_tolerance
                }
                if not todo:
                    break
                for i, f in evaluate(method, scale, todo).items():
                    history[i].append((todo[i], f))
                    if f >= md.fraction:
                        hi[i] = todo[i]
                    else:
                        lo[i] = todo[i]
            for i, r in enumerate(radii):
                v = "interrupted" if engine.interrupted else verdict.get(i, "bracketed")
                t_min = {"infeasible up to high": None, "met at low": low, "interrupted": None}
                rows.append(
                    {
                        "method": method.label,
                        "u_bar_scale": scale,
                        "u_bar": [scale * u for u in sc.game.u_bar],
                        "radius": r,
                        "fraction": md.fraction,
                        "runs": len(groups[i]),
                        "deadline_min": t_min.get(v, hi[i]),
                        "bracket": [lo[i], hi[i]],
                        "verdict": v,
                        "evaluations": [
                            {"deadline": t, "fraction_meets": f} for t, f in history[i]
                        ],
                    }
                )
            if engine.interrupted:
                return rows, _concat(tables), n_planned
    return rows, _concat(tables), n_planned


def _concat(tables: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    tables = [t for t in tables if t]
    if not tables:
        return {}
    return {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}
