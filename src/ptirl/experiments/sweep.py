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
    weights and inputs to 1e-7 (``tests/test_sweep.py``).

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

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import ptirl._jax  # noqa: F401  (float64)

# isort: split
import jax
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ptirl.design import DesignResult
from ptirl.experiments.batch import (
    ChunkTask,
    DaskExecutor,
    LocalExecutor,
    RunInputs,
    SignalParams,
    SimulatorConfig,
    certified_bound,
    pad_batch,
)
from ptirl.experiments.build import (
    build_plant,
)
from ptirl.experiments.scenario import Scenario
from ptirl.experiments.sweep_progress import NoProgress, ProgressMeter
from ptirl.experiments.sweep_protocol import (
    DataBank,
    data_protocol,
    frozen_policy,
    gains,
    protocol_scenario,
    sweep_problem,
)
from ptirl.experiments.sweep_sampling import (
    nominal_signal,
    resolve_family,
    sample_initial_states,
    sample_signal_params,
    signal_kind,
)
from ptirl.experiments.sweep_stats import metrics_table, summarize
from ptirl.signals import PaperAttack, PaperDisturbance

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
    "draw_runs",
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
#: The paper's Ω radius: the default radii are :data:`PAPER_RADII` scaled down by
#: ``simulation.omega_radius / PAPER_OMEGA_RADIUS`` when Ω is smaller than the paper's.
PAPER_OMEGA_RADIUS = 4.0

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
    sampling: Literal["shells", "balls", "box", "list"] = Field(
        "shells",
        description='"shells": uniform directions on spheres ‖x0‖ = r for each radius; '
        '"balls": uniform in the balls ‖x0‖ <= r for each radius; "box": uniform in '
        '[low, high] ∩ Ω; "list": the given points',
    )
    radii: list[PosFloat] = Field(
        list(PAPER_RADII),
        description="shells: radii (default: the paper's multi-IC levels, times "
        "simulation.omega_radius / 4 in a sweep whose Ω is smaller than the paper's)",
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

    @model_validator(mode="before")
    @classmethod
    def _radii_in_omega(cls, data: Any) -> Any:
        """Default shells inside the scenario's Ω: the paper's radii, times
        ``simulation.omega_radius / 4`` when Ω is smaller than the paper's (radius 4), so a
        sweep on the paper's Ω or a larger one is unchanged."""
        if not isinstance(data, dict):
            return data
        sc = data.get("scenario")
        init = data.get("initial_states", {})
        if not isinstance(sc, Scenario) or not isinstance(init, dict) or "radii" in init:
            return data
        scale = min(1.0, sc.simulation.omega_radius / PAPER_OMEGA_RADIUS)
        radii = list(PAPER_RADII) if scale == 1.0 else [r * scale for r in PAPER_RADII]
        return {**data, "initial_states": {**init, "radii": radii}}

    @model_validator(mode="after")
    def _consistent(self) -> SweepSpec:
        sc = self.scenario
        problem = sweep_problem(sc)
        if problem is not None:
            raise ValueError(problem)
        horizon = self.horizon_s
        omega = sc.simulation.omega_radius
        for key, radii in (
            ("initial_states.radii (--radii)", self.initial_states.radii),
            ("min_deadline.radii", self.min_deadline.radii if self.min_deadline else None),
        ):
            shells = self.initial_states.sampling in ("shells", "balls")
            if shells and radii and max(radii) > omega:
                raise ValueError(
                    f"{key} = {[float(r) for r in radii]} exceed Ω's radius simulation."
                    f"omega_radius = {omega:g}; allowed: radii in (0, {omega:g}]"
                )
        for t in self.deadline_list:
            if t > horizon + 1e-12:
                raise ValueError(
                    f"deadline {t:g} s (--deadlines) is beyond the horizon {horizon:g} s"
                )
            _check_deadline(sc, t)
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


def _check_deadline(sc: Scenario, deadline: float) -> None:
    """The scenario's design at ``deadline`` is feasible (before any data is collected)."""
    from pydantic import ValidationError

    from ptirl.design import DesignParameters
    from ptirl.design.parameters import format_validation_error
    from ptirl.experiments.build import design_for

    try:
        params = DesignParameters.model_validate({**sc.design.model_dump(), "deadline": deadline})
    except ValidationError as exc:
        raise ValueError(
            f"deadline {deadline:g} s (--deadlines): {format_validation_error(exc)}"
        ) from None
    try:
        design_for(params)
    except ValueError as exc:
        raise ValueError(f"deadline {deadline:g} s (--deadlines): {exc}") from None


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

    from ptirl.experiments.scenario import (
        BUILTIN,
        check_not_empty,
        format_validation_error,
        load_scenario,
        resolve_plant_file,
        validate_scenario,
    )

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
        check_not_empty(data, source)
        resolve_plant_file(data, Path(source).parent)
        scenario = validate_scenario(data, source=source)
    search = "min_deadline" in overrides or "min_deadline" in table
    md = {**table.get("min_deadline", {}), **overrides.pop("min_deadline", {})}
    init = overrides.pop("initial_states", None)
    merged = {**table, **{k: v for k, v in overrides.items() if v is not None}}
    if init:  # the flags' keys over the file's [sweep.initial_states] table, key by key
        merged["initial_states"] = {**table.get("initial_states", {}), **init}
    if search:
        merged["min_deadline"] = md
    try:
        return SweepSpec.model_validate({**merged, "scenario": scenario})
    except ValidationError as exc:
        raise ValueError(f"invalid sweep: {format_validation_error(exc)}") from None


# --------------------------------------------------------------------------- the sweep


def apply_method(sc: Scenario, method: MethodSpec, u_bar_scale: float = 1.0) -> Scenario:
    """The base scenario with the method's law, gain and ``λx`` and ``ū`` scaled.

    The probe (``learner.probe_amplitude``, input units) scales with ``ū``, so each ``ū`` of
    the search is excited with the same pre-activation probe (as before the probe was
    stated in input units)."""
    data = sc.model_dump()
    data["learner"]["law"] = method.law
    if method.gain is not None:
        data["learner"]["gain"] = method.gain
    if method.lambda_x is not None:
        data["game"]["lambda_x"] = method.lambda_x
    if u_bar_scale != 1.0:
        data["game"]["u_bar"] = [u_bar_scale * u for u in sc.game.u_bar]
        data["learner"]["probe_amplitude"] = u_bar_scale * sc.learner.probe_amplitude
    return Scenario.model_validate(data)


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
            "attack": signal_kind(spec.attack, sc.signals.attack),
            "disturbance": signal_kind(spec.disturbance, sc.signals.disturbance),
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

    def config_json(self, method: MethodSpec, scale: float, deadline: float) -> str:
        # ū, λx and the gain are traced inputs: one program serves every ū and deadline,
        # unless the basis itself depends on the deadline (sliding surfaces) and the
        # protocol is redone per deadline: then each deadline has its basis and program
        del scale
        sc = self.scenario(method, 1.0)
        if sc.basis.sliding_factors and self.spec.protocol == "per-deadline":
            sc = protocol_scenario(sc, deadline)
        cfg = SimulatorConfig(
            scenario=sc,
            n_steps=self.n_steps,
            norm_every=self.every,
            attack=self.kinds["attack"],
            disturbance=self.kinds["disturbance"],
            keep_trajectories=self.spec.keep_trajectories,
            frozen_policy=frozen_policy(sc),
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
                cfg = self.config_json(method, scale, deadline)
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
                    tasks.append(ChunkTask(cfg, pad_batch(inputs, batch), bank.inputs(), len(own)))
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


def draw_runs(spec: SweepSpec, n: int, radii: Sequence[float] | None, key: int) -> _Draws:
    """The ``n`` runs' initial states and attack and disturbance parameters of ``spec``.

    Initial states by ``spec.initial_states`` (on the shells ``radii`` when given), signals
    by ``spec.attack`` and ``spec.disturbance`` around the scenario's nominal ones; every
    draw from ``SeedSequence([spec.seed, key])`` (``key`` 0: the deadline grid, 1: the
    minimum-deadline search), so the same call gives the same runs.
    """
    sc = spec.scenario
    n_state = len(sc.simulation.x0)
    seeds = np.random.SeedSequence([spec.seed, key]).spawn(3)
    init = spec.initial_states
    if radii is not None:
        sampling = "balls" if init.sampling == "balls" else "shells"
        init = init.model_copy(update={"sampling": sampling, "radii": list(radii)})
    x0, radius = sample_initial_states(
        init, n, n_state, sc.simulation.omega_radius, np.random.default_rng(seeds[0])
    )
    plant = build_plant(sc)

    def family(f: SignalFamilySpec, signal: str) -> SignalFamilySpec:
        kind = signal_kind(f, signal)
        if kind == "params":
            return resolve_family(f, signal)
        return f.model_copy(update={"kind": "zero"})  # not used by the loop

    att = sample_signal_params(
        family(spec.attack, sc.signals.attack),
        nominal_signal(plant.n_input, PaperAttack),
        n,
        np.random.default_rng(seeds[1]),
    )
    dist = sample_signal_params(
        family(spec.disturbance, sc.signals.disturbance),
        nominal_signal(plant.n_disturbance, PaperDisturbance),
        n,
        np.random.default_rng(seeds[2]),
    )
    return _Draws(x0, radius, att, dist)


def run_sweep(
    spec: SweepSpec,
    *,
    progress: ProgressMeter | None = None,
    executor: Any = None,
) -> SweepResult:
    """Run the deadline grid (``spec.grid``) and the minimum-deadline search (if set).

    ``executor``: ``None`` (this process, chunk after chunk) or a :class:`DaskExecutor`.
    Ctrl-C returns what finished, with ``interrupted = True``. Raises ``ValueError``
    (:class:`ptirl.experiments.build.ScenarioError`) for a scenario that cannot run.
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
        draws = draw_runs(spec, spec.n_runs, None, 0)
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
    draws = draw_runs(spec, n_per * len(radii), radii, 1)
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
