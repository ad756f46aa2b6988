"""The scenario schema: one pydantic model for every ``ptirl run`` input.

A scenario names the plant, the exogenous signals, the game, the design parameters (the
deadline and everything the gain formulas need), the critic basis, the learner (critic law
and data protocol), the initial state, horizon and step. Every field has a default, a unit
and a range in its description; ``examples/scenario.toml`` writes all of them out.
Unknown keys are rejected, so a typo never silently falls back to a default.

Built-in scenarios: :data:`BUILTIN` (``paper-tp2.2``, ``paper-tp10``).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ptirl.design import DesignParameters
from ptirl.design.parameters import allowed_range

PAPER_X0 = (1.470, -1.155, 0.420, -0.315)

#: Most samples ``simulation.horizon / simulation.dt`` a run may take (memory: each sample
#: stores the state, input, signals and weights).
MAX_STEPS = 10_000_000
#: Largest replay stack / data bank a scenario may ask for.
MAX_WINDOWS = 100_000
#: Largest running cost ``λ_max(Q_x)·r_Ω²`` over Ω: the replay stack squares integral
#: costs, so a cost far below sqrt(1.8e308) keeps them finite.
MAX_RUNNING_COST = 1e100

# strict: a TOML value of the wrong type (a string or a boolean for a number) is an error,
# not a silent conversion; integers are still accepted for floats.
_CFG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)
PosFloat = Annotated[float, Field(gt=0)]
Matrix = list[list[float]]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _spd_weight(value: Any, info: ValidationInfo) -> list[float] | Matrix:
    """A weight given as a diagonal (positive numbers) or a symmetric positive-definite matrix.

    The paper requires ``Qx, T, S`` (and ``R``) symmetric positive definite.
    """
    allowed = (
        "allowed: a list of positive numbers (the diagonal) or a square list of lists "
        "(a symmetric positive-definite matrix)"
    )
    if not isinstance(value, list) or not value:
        raise PydanticCustomError(
            "spd_type", "{msg}", {"msg": f"must be a non-empty list; {allowed}"}
        )
    if all(_is_number(v) for v in value):
        diag = [float(v) for v in value]
        bad = [v for v in diag if not (math.isfinite(v) and v > 0.0)]
        if bad:
            raise PydanticCustomError(
                "spd_diagonal",
                "{msg}",
                {"msg": f"diagonal entries {bad} are not finite and > 0; {allowed}"},
            )
        return diag
    rows = value
    if not all(isinstance(r, list) and all(_is_number(v) for v in r) for r in rows):
        raise PydanticCustomError(
            "spd_type", "{msg}", {"msg": f"mixes numbers and lists or holds non-numbers; {allowed}"}
        )
    n = len(rows)
    if any(len(r) != n for r in rows):
        shape = [len(r) for r in rows]
        raise PydanticCustomError(
            "spd_shape", "{msg}", {"msg": f"is not square (rows of lengths {shape}); {allowed}"}
        )
    m = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(m)):
        raise PydanticCustomError(
            "spd_finite", "{msg}", {"msg": f"has non-finite entries; {allowed}"}
        )
    scale = max(1.0, float(np.max(np.abs(m))))
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12 * scale):
        raise PydanticCustomError("spd_symmetric", "{msg}", {"msg": f"is not symmetric; {allowed}"})
    lam = float(np.linalg.eigvalsh(m).min())
    if not lam > 0.0:
        raise PydanticCustomError(
            "spd_definite",
            "{msg}",
            {"msg": f"is not positive definite (smallest eigenvalue {lam:.3g}); {allowed}"},
        )
    return [[float(v) for v in r] for r in rows]


#: ``Qx``, ``T``, ``S``: a diagonal or a symmetric positive-definite matrix (checked).
SPDWeight = Annotated[list[float] | Matrix, PlainValidator(_spd_weight)]


class PlantSpec(BaseModel):
    """The plant: a built-in model or a user class, and its constructor parameters."""

    model_config = _CFG
    model: str = Field(
        "manipulator",
        description='built-in "manipulator" | "linear" | "vamvoudakis-lewis" | "mujoco" (an MJCF '
        'model, pip install "ptirl[mujoco]"), or a user class as "package.module:ClassName"',
    )
    params: dict[str, Any] = Field(
        default_factory=dict,
        description="keyword arguments of the plant class (linear: A, B, E as nested lists; "
        "mujoco: file = the MJCF path, relative to the scenario file, unset: the shipped "
        'two-link arm; equilibrium = q_eq or keyframe = its name; disturbance = "actuators" | '
        '"joints"; integrator = "rk4" (ptirl\'s, on MuJoCo\'s rates) | "mujoco" (mj_step per '
        "sample, the signals held))",
    )


class SignalsSpec(BaseModel):
    """The exogenous signals a(t), d(t) and the bounds ā, d̄ the design assumes for them."""

    model_config = _CFG
    attack: str = Field(
        "paper", description='FDI attack a(t): "paper" | "zero" | "package.module:function"'
    )
    disturbance: str = Field(
        "paper", description='disturbance d(t): "paper" | "zero" | "package.module:function"'
    )
    attack_bound: Annotated[float, Field(ge=0)] | None = Field(
        None,
        description="ā: the bound sup ‖a(t)‖ the design assumes (Assumption "
        "ass:bounded_exogenous) [N·m], >= 0; unset: the paper attack's own bound (3.84 N·m) for "
        'attack = "paper", 0 for "zero", none (nothing checked) for a user\'s function. A run '
        "whose attack exceeds it proceeds, and summary.json flags the violated assumption",
    )
    disturbance_bound: Annotated[float, Field(ge=0)] | None = Field(
        None,
        description="d̄: the bound sup ‖d(t)‖ the design assumes [N·m], >= 0; unset: the paper "
        'disturbance\'s own bound (0.977 N·m) for disturbance = "paper", 0 for "zero", none '
        "(nothing checked) for a user's function",
    )


class GameSpec(BaseModel):
    """The constrained zero-sum game (paper §II-B). Vectors are diagonals."""

    model_config = _CFG
    Qx: SPDWeight = Field(
        [7.0, 6.0, 1.5, 1.2],
        description="state weight Q_x: n positive numbers (a diagonal) or an n×n symmetric "
        "positive-definite matrix, with λ_max(Q_x)·simulation.omega_radius² (the largest "
        "running cost xᵀQ_x x over Ω) at most 1e100, so that the squared integral costs of the "
        "replay stack stay finite in float64",
    )
    R: list[PosFloat] = Field(
        [0.06, 0.06], description="input weight R = diag(r) (eq:input_matrices): m numbers > 0"
    )
    T: SPDWeight = Field(
        [0.8, 0.8],
        description="attack weight T: m positive numbers (a diagonal) or an m×m symmetric "
        "positive-definite matrix",
    )
    S: SPDWeight = Field(
        [1.0, 1.0],
        description="disturbance weight S: s positive numbers (a diagonal) or an s×s symmetric "
        "positive-definite matrix. The paper writes S = I4 but the "
        "disturbance is a 2-vector torque through M⁻¹, so ptirl uses S = I2 (docs: open choices)",
    )
    gamma_a: PosFloat = Field(3.5, description="attack attenuation level γ_a > 0")
    gamma_d: PosFloat = Field(4.5, description="disturbance attenuation level γ_d > 0")
    u_bar: list[PosFloat] = Field([8.0, 8.0], description="actuator bounds ū_j > 0 [N·m]")
    lambda_x: Literal["design"] | Annotated[float, Field(ge=0)] = Field(
        "design", description='state-penalty gain λx: "design" (eq:lambda_x) or a number >= 0'
    )


class BasisSpec(BaseModel):
    """The critic basis φ(x): polynomial monomials or Gaussian RBFs (φ(0) = 0 either way)."""

    model_config = _CFG
    family: Literal["polynomial", "rbf"] = Field("polynomial", description="critic basis family")
    degrees: list[Annotated[int, Field(ge=1, le=12)]] = Field(
        [2],
        min_length=1,
        description="polynomial: total degrees of the monomials (e.g. [2, 4]), each in [1, 12]",
    )
    n_rbf: Annotated[int, Field(ge=1, le=10_000)] = Field(
        20, description="rbf: number of Gaussians L, in [1, 10000]"
    )
    radius: PosFloat = Field(2.0, description="rbf: centres uniform in the ball of this radius")
    width: PosFloat = Field(1.0, description="rbf: common width σ_j")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="rbf: seed of the centres")
    norm_powers: list[PosFloat] = Field(
        [],
        max_length=8,
        description="extra terms (‖x‖² + ε²)^{p/2} − ε^p, one per distinct p (e.g. [1.0, 1.5]), "
        "appended to the family's basis: the shapes V* has near 0 under λx κ1 ‖x‖ "
        "(PowerBasis with D = I); default none",
    )
    norm_eps: PosFloat = Field(0.03, description="smoothing ε of norm_powers [state units]")
    sliding_factors: list[PosFloat] = Field(
        [],
        max_length=8,
        description="extra cones √(s_i² + ε²) − ε of the sliding variables s_i = v_i + c q_i "
        "(state = (q, v), halves), c = factor · ln(R/r_x)/T_X with R = learner.bank.radius and "
        "T_X the deadline's state phase: a switching surface that reaches r_x from R within "
        "T_X; n/2 cones per factor (e.g. [1.0, 2.0]), distinct factors; ε = norm_eps; default "
        "none",
    )

    @field_validator("sliding_factors")
    @classmethod
    def _distinct_factors(cls, v: list[float]) -> list[float]:
        if len(set(v)) != len(v):
            raise ValueError(
                f"sliding_factors = {v}: the factors must differ (equal ones give "
                "equal basis functions)"
            )
        return v


class NoWarmStartSpec(BaseModel):
    """``kind = "none"``: the online run starts from ``learner.initial_weights`` as they are."""

    model_config = _CFG
    kind: Literal["none"] = Field("none", description="no warm start")
    radius: PosFloat = Field(
        1.0, description='the ball in which initial_weights = "damping" is fitted'
    )


class QuadraticPISpec(BaseModel):
    """``kind = "quadratic-pi"``: policy iteration from data on the game with λx = 0, whose
    value the quadratic basis represents; then the design's λx takes over."""

    model_config = _CFG
    kind: Literal["quadratic-pi"] = Field(
        "quadratic-pi", description="policy iteration with λx = 0 on data banks"
    )
    rounds: Annotated[int, Field(ge=1, le=100)] = Field(
        3, description="policy-iteration rounds, in [1, 100]"
    )
    radius: PosFloat = Field(
        1.0,
        description='bank initial states uniform in this ball (initial_weights = "damping" '
        "is fitted in it too)",
    )


class KoopmanSpec(BaseModel):
    """``kind = "koopman"`` (App. B): EDMD predictor, lifted LQR and its certificate on the
    ball of ``radius``; the weights fit ψᵀPψ and the Koopman feedback acts until
    ``policy_until``."""

    model_config = _CFG
    kind: Literal["koopman"] = Field("koopman", description="App. B's Koopman warm start")
    radius: PosFloat = Field(
        1.0,
        description='the certificate\'s ball Ω (initial_weights = "damping" is fitted in it too)',
    )
    trajectories: Annotated[int, Field(ge=2, le=10000)] = Field(
        40, description="excitation trajectories measured, in [2, 10000]"
    )
    horizon: PosFloat = Field(1.0, description="length of each excitation trajectory [s]")
    policy_until: Annotated[float, Field(ge=0)] | None = Field(
        None,
        description="the warm-start feedback is applied while t < this [s]; default (unset): "
        "design.informativity_time",
    )
    proceed_without_certificate: bool = Field(
        False, description="run even if App. B's certificate does not hold (it is reported)"
    )


#: ``[learner.warm_start]``: the admissible start before learning, by ``kind``.
WarmStartSpec = Annotated[
    NoWarmStartSpec | QuadraticPISpec | KoopmanSpec, Field(discriminator="kind")
]


class NoSearchSpec(BaseModel):
    """``kind = "none"``: no policy search."""

    model_config = _CFG
    kind: Literal["none"] = Field("none", description="no policy search")


class FiniteDifferenceSpec(BaseModel):
    """``kind = "finite-difference"``: measured-cost policy search (ptirl.learner.search),
    L-BFGS-B on central differences of the closed-loop cost of controlled experiments, after
    the warm start and the policy-iteration rounds; the searched policy is then applied (see
    ``until``)."""

    model_config = _CFG
    kind: Literal["finite-difference"] = Field(
        "finite-difference", description="measured-cost search on central differences"
    )
    iterations: Annotated[int, Field(ge=1, le=1000)] = Field(
        description="L-BFGS-B iterations at most, in [1, 1000] (required)"
    )
    starts: Annotated[int, Field(ge=1, le=1000)] = Field(
        16,
        description="experiments per cost measurement, from initial states uniform in the "
        "ball of learner.bank.radius; in [1, 1000]",
    )
    horizon: PosFloat = Field(4.0, description="length of each experiment [s]")
    dt: PosFloat = Field(0.004, description="RK4 step of the experiments, input held per step [s]")
    step: PosFloat = Field(0.05, description="central-difference step [weight units]")
    deadline_weight: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        0.0,
        description="weight β of the measured deadline term β ∫_{T_p}^{H} log(1 + ‖x‖²/r_x²) "
        "dt added to each experiment's cost (T_p = design.deadline, r_x = simulation.r_x, "
        "H = horizon; empty when T_p >= H); 0 = the game's cost only (the paper's "
        "objective); finite, >= 0",
    )
    until: Annotated[float, Field(ge=0)] | None = Field(
        None,
        description="the searched policy acts while t < this [s] and the online critic learns "
        "alongside; then the critic's policy acts; default (unset): the whole run",
    )


class ModelBasedSpec(BaseModel):
    """``kind = "model-based"``: a drift model fitted from measured windows (integral form,
    known g), the critic's policy class optimised on it for the deadline over random starts,
    attacks and disturbances within their bounds, measured on the plant, for ``rounds``
    rounds (ptirl.experiments.model_based; beyond the paper). The found policy then acts
    (see ``until``) while the online critic learns alongside."""

    model_config = _CFG
    kind: Literal["model-based"] = Field(
        "model-based", description="model-based policy optimisation for the deadline"
    )
    rounds: Annotated[int, Field(ge=1, le=20)] = Field(
        2, description="fit → optimise → measure rounds, in [1, 20]"
    )
    iterations: Annotated[int, Field(ge=1, le=5000)] = Field(
        300, description="Adam iterations per round, in [1, 5000]"
    )
    step: PosFloat = Field(0.05, description="Adam's step [weight units]")
    starts: Annotated[int, Field(ge=1, le=4096)] = Field(
        64,
        description="training draws on the model: starts uniform in the ball of "
        "learner.bank.radius, each with a random attack and disturbance within the bounds of "
        "the scenario's signals; in [1, 4096]",
    )
    tail: PosFloat = Field(
        2.0,
        description="the objective runs to T_p + tail; the deadline term covers "
        "[T_p, T_p + tail] [s]",
    )
    deadline_weight: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        10.0,
        description="weight β of the deadline term β ∫_{T_p}^{T_p+tail} log(1 + ‖x‖²/r_x²) dt "
        "added to the game's cost ∫ Q + U; finite, >= 0",
    )
    dt: PosFloat = Field(
        0.004, description="RK4 step of the model and of the experiments, input held per step [s]"
    )
    model_degrees: list[Annotated[int, Field(ge=1, le=7)]] = Field(
        [1, 2, 3],
        min_length=1,
        description="total degrees of the polynomial features of the drift model f̂, each in [1, 7]",
    )
    ridge: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        1e-8, description="relative ridge of the model fit, >= 0"
    )
    excitation_trajectories: Annotated[int, Field(ge=1, le=1000)] = Field(
        16, description="open-loop multi-sine experiments of the first round, in [1, 1000]"
    )
    excitation_horizon: PosFloat = Field(2.0, description="length of each excitation [s]")
    excitation_amplitude: Annotated[float, Field(gt=0, lt=1)] = Field(
        0.6, description="excitation amplitude as a fraction of min ū, in (0, 1)"
    )
    excitation_band: list[PosFloat] = Field(
        [0.5, 15.0],
        min_length=2,
        max_length=2,
        description="excitation frequencies, log-uniform in [lo, hi] [rad/s]",
    )
    rollouts: Annotated[int, Field(ge=1, le=1000)] = Field(
        16,
        description="closed-loop experiments on the plant per round (no attack), of T_p + tail "
        "each: the measurement of the round's policy and the next round's data; in [1, 1000]",
    )
    until: Annotated[float, Field(ge=0)] | None = Field(
        None,
        description="the found policy acts while t < this [s] and the online critic learns "
        "alongside; then the critic's policy acts; default (unset): the whole run",
    )
    nominal_start: bool = Field(
        False,
        description="the first nominal_draws training draws start from simulation.x0 (the "
        "start the run will have) instead of a random state; their attacks, their "
        "disturbances and the other draws are unchanged",
    )
    nominal_draws: Annotated[int, Field(ge=1, le=4096)] = Field(
        1,
        description="with nominal_start: how many of the training draws start from "
        "simulation.x0, each with its own random attack and disturbance; in [1, starts]",
    )
    remat: bool = Field(
        False,
        description="recompute the model's RK4 steps in the gradient instead of storing them "
        "(jax.checkpoint): the same objective and, to rounding, the same gradient, faster; the "
        "default is off so that a scenario keeps its numbers, since Adam's result depends on "
        "the gradient's last digits (docs/results.md, 'The model-based search's gradient')",
    )

    @model_validator(mode="after")
    def _nominal_within_starts(self) -> ModelBasedSpec:
        if self.nominal_start and self.nominal_draws > self.starts:
            raise ValueError(
                f"nominal_draws = {self.nominal_draws} exceeds starts = {self.starts}: at most "
                "every training draw can start from simulation.x0"
            )
        return self


#: ``[learner.search]``: the policy search before the online run, by ``kind``.
SearchSpec = Annotated[
    NoSearchSpec | FiniteDifferenceSpec | ModelBasedSpec, Field(discriminator="kind")
]


class BankSpec(BaseModel):
    """``[learner.bank]``: the data banks measured before online learning across Ω (App. B)."""

    model_config = _CFG
    windows: Annotated[int, Field(ge=1, le=MAX_WINDOWS)] = Field(
        600, description="windows measured per bank, in [1, 100000] and >= design.stack_size"
    )
    radius: PosFloat = Field(2.0, description="initial states uniform in this ball")


#: The flat keys of the learner before its sub-tables: old key -> (sub-table, new key).
MOVED_LEARNER_KEYS: dict[str, tuple[str, str]] = {
    "bank_windows": ("bank", "windows"),
    "bank_radius": ("bank", "radius"),
    "warm_start_rounds": ("warm_start", "rounds"),
    "warm_start_radius": ("warm_start", "radius"),
    "koopman_trajectories": ("warm_start", "trajectories"),
    "koopman_horizon": ("warm_start", "horizon"),
    "koopman_policy_until": ("warm_start", "policy_until"),
    "proceed_without_certificate": ("warm_start", "proceed_without_certificate"),
    "policy_search_iterations": ("search", "iterations"),
    "policy_search_starts": ("search", "starts"),
    "policy_search_horizon": ("search", "horizon"),
    "policy_search_dt": ("search", "dt"),
    "policy_search_step": ("search", "step"),
    "policy_search_deadline_weight": ("search", "deadline_weight"),
    "policy_search_until": ("search", "until"),
}


class LearnerSpec(BaseModel):
    """The critic law and the data protocol (data bank or online recording, warm start,
    policy iteration, policy search); ``ptirl.experiments.stages`` turns it into stages."""

    model_config = _CFG
    law: Literal["predefined_time", "fixed_time", "gradient"] = Field(
        "predefined_time",
        description="critic law: predefined-time (α_c from the design), fixed-time (two-power, "
        "fixed gain) or gradient (normalised gradient, conventional ADP-IRL)",
    )
    gain: PosFloat | None = Field(
        None, description="gain of the fixed_time / gradient laws (required for them)"
    )
    sigma_min_source: Literal["parameter", "stack"] = Field(
        "parameter",
        description='σ_min fed to the gain formulas: "parameter" (design.sigma_min, the paper\'s) '
        'or "stack" (measured on the recorded replay stack)',
    )
    data: Literal["bank", "online"] = Field(
        "bank",
        description='"bank": windows measured before online learning across Ω (App. B; '
        '[learner.bank]); "online": windows recorded along the run while t <= T_E (the warm '
        "start, policy iteration and search then do not run)",
    )
    policy_iterations: Annotated[int, Field(ge=0, le=100)] = Field(
        3,
        description="offline rounds {bank under the current policy -> critic} with the design's "
        "λx, after the warm start and before the run; in [0, 100]",
    )
    probe_amplitude: Annotated[float, Field(ge=0)] = Field(
        4.0,
        description="amplitude of the probing multi-sine in input units [N·m for the arm], "
        ">= 0 (0: no probe); it enters the policy pre-activation as probe_amplitude / "
        "max_j game.u_bar_j, so no channel is probed by more than this and the input stays "
        "within ±ū (the paper's 4 N·m at ū = 8 N·m is 0.5 on the pre-activation)",
    )
    off_policy: Literal["off", "input", "full"] = Field(
        "full", description="off-policy correction of the bank windows (see IRLController)"
    )
    recording: Literal["fill", "maximize"] = Field(
        "maximize", description="online recording policy (data = online)"
    )
    record_every: Annotated[int, Field(ge=1, le=MAX_STEPS)] = Field(
        5, description="online: offer every n-th window (integer >= 1)"
    )
    online_term: bool = Field(True, description="include the current window in the critic loss")
    learn_from: Annotated[float, Field(ge=0)] = Field(0.0, description="critic start time [s]")
    initial_weights: Literal["zero", "damping"] | list[float] = Field(
        "zero",
        description='initial critic weights: "zero", "damping" (the weights of ‖Πx‖², Π the '
        "projector onto the range of g(0), fitted in the ball of learner.warm_start.radius: "
        "on a mechanical plant, damping injection through the known input map, "
        "ptirl.learner.damping_weights; the paper scenarios' start) or a list of N numbers",
    )
    bank: BankSpec = Field(default_factory=BankSpec, description="the data banks (data = bank)")
    warm_start: WarmStartSpec = Field(
        default_factory=QuadraticPISpec,
        description='admissible start before learning: kind = "none" | "quadratic-pi" | "koopman"',
    )
    search: SearchSpec = Field(
        default_factory=NoSearchSpec,
        description='measured-cost policy search: kind = "none" | "finite-difference"',
    )

    @model_validator(mode="before")
    @classmethod
    def _moved_keys(cls, data: Any) -> Any:
        """An old flat key (``policy_search_iterations``) names its new place, in one line."""
        if not isinstance(data, Mapping):
            return data
        moved = []
        for key in data:
            if key in MOVED_LEARNER_KEYS:
                table, new = MOVED_LEARNER_KEYS[key]
                moved.append(f"learner.{key} moved to [learner.{table}] {new}")
        for key in ("warm_start", "search"):
            if isinstance(data.get(key), str):
                moved.append(
                    f"learner.{key} = {data[key]!r} moved to [learner.{key}] kind = {data[key]!r}"
                )
        if moved:
            raise PydanticCustomError("moved_key", "{msg}", {"msg": "; ".join(moved)})
        return data


class SimulationSpec(BaseModel):
    """Initial state, horizon, step, the operating domain Ω and the terminal radius r_x."""

    model_config = _CFG
    x0: list[float] = Field(
        list(PAPER_X0), min_length=1, description="initial state x(0): n_state numbers"
    )
    horizon: PosFloat = Field(
        12.0, description="simulated time [s], >= design.deadline, at most 1e7 steps of dt"
    )
    dt: Annotated[float, Field(ge=1e-6)] = Field(
        1e-3, description="plant and controller step [s], in [1e-6, 0.05]"
    )
    omega_radius: PosFloat = Field(
        4.0,
        description="operating domain Ω = {‖x‖ <= radius}; leaving it stops the run; x0 must "
        "lie in it",
    )
    r_x: PosFloat = Field(0.04, description="terminal radius r_x for entry_time [state units]")

    @field_validator("dt")
    @classmethod
    def _dt_small(cls, v: float) -> float:
        if v > 0.05:
            raise PydanticCustomError(
                "dt_coarse",
                "{msg}",
                {"msg": f"dt = {v:g} s is too coarse for the window and the RK4 step; use <= 0.05"},
            )
        return v


class Scenario(BaseModel):
    """A complete experiment: ``ptirl run`` input."""

    model_config = _CFG
    name: str = Field("custom", description="scenario name")
    description: str = Field("", description="free text")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of the data bank sampling")
    plant: PlantSpec = Field(default_factory=PlantSpec)
    signals: SignalsSpec = Field(default_factory=SignalsSpec)
    game: GameSpec = Field(default_factory=GameSpec)
    design: DesignParameters = Field(default_factory=DesignParameters)
    basis: BasisSpec = Field(default_factory=BasisSpec)
    learner: LearnerSpec = Field(default_factory=LearnerSpec)
    simulation: SimulationSpec = Field(default_factory=SimulationSpec)

    @model_validator(mode="before")
    @classmethod
    def _derive_n_basis(cls, data: Any) -> Any:
        """``design.n_basis`` is the size of the critic basis of ``[basis]`` on
        ``len(simulation.x0)`` states, so the design and ``stack_size >= N`` see the real N."""
        if not isinstance(data, Mapping):
            return data
        n = basis_size_of(data.get("basis"), _get(data.get("simulation"), "x0"))
        if n is None:
            return data
        design = data.get("design", {})
        if isinstance(design, BaseModel):
            design = design.model_dump()
        if not isinstance(design, Mapping):
            return data
        return {**data, "design": {**design, "n_basis": n}}

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        problems = []
        lrn, sim, p = self.learner, self.simulation, self.design
        if lrn.law != "predefined_time" and lrn.gain is None:
            problems.append(f"learner.gain is required for law = {lrn.law!r} (a number > 0)")
        size = math.hypot(*sim.x0)  # no overflow for entries near 1.8e308
        if not size <= sim.omega_radius:
            problems.append(
                f"simulation.x0 has ‖x0‖ = {size:.4g}, outside Ω: allowed ‖x0‖ <= "
                f"simulation.omega_radius = {sim.omega_radius:g}"
            )
        cost = _largest_eigenvalue(self.game.Qx) * sim.omega_radius**2
        if not cost <= MAX_RUNNING_COST:
            problems.append(
                f"game.Qx: the running cost over Ω reaches λ_max(Qx)·omega_radius² = {cost:.3g}; "
                f"allowed: at most {MAX_RUNNING_COST:.0e} (its square must stay finite in float64)"
            )
        steps = sim.horizon / sim.dt
        if steps > MAX_STEPS:
            problems.append(
                f"simulation.horizon / simulation.dt = {sim.horizon:g} / {sim.dt:g} = {steps:.3g} "
                f"steps; allowed: at most {MAX_STEPS:.0e}"
            )
        problems += _whole_steps("design.window", p.window, "simulation.dt", sim.dt)
        if sim.horizon < p.deadline and not math.isclose(sim.horizon, p.deadline):
            problems.append(
                f"simulation.horizon = {sim.horizon:g} s is shorter than the deadline "
                f"design.deadline = {p.deadline:g} s"
            )
        if p.stack_size > MAX_WINDOWS:
            problems.append(
                f"design.stack_size = {p.stack_size}; allowed: at most {MAX_WINDOWS} in a scenario"
            )
        if lrn.data == "bank" and lrn.bank.windows < p.stack_size:
            problems.append(
                f"learner.bank.windows = {lrn.bank.windows} is below design.stack_size = "
                f"{p.stack_size}"
            )
        if isinstance(lrn.search, FiniteDifferenceSpec | ModelBasedSpec) and lrn.data != "bank":
            problems.append(
                f"learner.search.kind = {lrn.search.kind!r} needs learner.data = 'bank' "
                "(the search's experiments run before the online run, like the bank)"
            )
        if isinstance(lrn.search, ModelBasedSpec):
            ms = lrn.search
            lo, hi = ms.excitation_band
            if lo > hi:
                problems.append(f"learner.search.excitation_band = ({lo:g}, {hi:g}): need lo <= hi")
            if len(set(ms.model_degrees)) != len(ms.model_degrees):
                problems.append(
                    f"learner.search.model_degrees = {ms.model_degrees}: the degrees must differ"
                )
            for key in ("tail", "excitation_horizon"):
                problems += _whole_steps(
                    f"learner.search.{key}", getattr(ms, key), "learner.search.dt", ms.dt
                )
        if isinstance(lrn.search, FiniteDifferenceSpec):
            problems += _whole_steps(
                "learner.search.horizon",
                lrn.search.horizon,
                "learner.search.dt",
                lrn.search.dt,
            )
        if problems:
            raise PydanticCustomError(
                "scenario_constraint", "{message}", {"message": "; ".join(problems)}
            )
        return self


def _get(table: Any, key: str) -> Any:
    if isinstance(table, BaseModel):
        return getattr(table, key, None)
    return table.get(key) if isinstance(table, Mapping) else None


def basis_size_of(basis: Any, x0: Any = None) -> int | None:
    """N, the number of functions of the critic basis ``basis`` (a ``[basis]`` table or a
    :class:`BasisSpec`; default: the default basis) on ``len(x0)`` states (default: the
    paper's 4); ``None`` when the table is not valid (its own errors are reported)."""
    try:
        spec = basis if isinstance(basis, BasisSpec) else BasisSpec.model_validate(basis or {})
    except ValidationError:
        return None
    n_state = len(PAPER_X0) if x0 is None else len(x0) if isinstance(x0, list | tuple) else None
    if not n_state:
        return None
    if spec.family == "polynomial":
        size = sum(math.comb(n_state + d - 1, d) for d in set(spec.degrees))
    else:
        size = spec.n_rbf
    # the sliding cones: n/2 per factor (an odd n is refused when the basis is built)
    return size + len(spec.norm_powers) + len(spec.sliding_factors) * (n_state // 2)


def _largest_eigenvalue(weight: list[float] | Matrix) -> float:
    """``λ_max`` of a diagonal (a list of numbers) or a symmetric matrix (inf if it overflows)."""
    with np.errstate(over="ignore", invalid="ignore"):
        m = np.asarray(weight, dtype=np.float64)
        lam = float(np.max(m)) if m.ndim == 1 else float(np.linalg.eigvalsh(m).max())
    return lam if math.isfinite(lam) else math.inf


def _whole_steps(span_key: str, span: float, step_key: str, step: float) -> list[str]:
    """The problems of a time span that must be a whole number (at most MAX_STEPS) of steps."""
    steps = span / step
    if steps > MAX_STEPS:
        return [f"{span_key} / {step_key} = {steps:.3g} steps; allowed: at most {MAX_STEPS:.0e}"]
    if abs(steps - round(steps)) > 1e-9 * steps:
        return [f"{span_key} = {span:g} s must be a whole number of {step_key} = {step:g} s steps"]
    return []


def _paper(deadline: float) -> Scenario:
    return Scenario(
        name=f"paper-tp{deadline:g}",
        description=f"The paper's two-link manipulator under FDI attack and disturbance (§VI), "
        f"T_p = {deadline:g} s",
        design=DesignParameters(deadline=deadline),
        # an admissible first policy whose value the first policy-iteration round can
        # measure (W = 0 leaves the lightly damped arm ringing; docs/results.md)
        learner=LearnerSpec(initial_weights="damping"),
    )


BUILTIN: dict[str, Scenario] = {s.name: s for s in (_paper(2.2), _paper(10.0))}


def _members(ann: Any) -> dict[str, type[BaseModel]]:
    """The members of a discriminated union of models, by their ``kind`` tag (else empty)."""
    out = {}
    for arg in get_args(ann):
        if isinstance(arg, type) and issubclass(arg, BaseModel) and "kind" in arg.model_fields:
            out[str(arg.model_fields["kind"].default)] = arg
    return out


def _walk(raw: tuple[Any, ...]) -> tuple[tuple[Any, ...], type[BaseModel] | None]:
    """The user's key path of a pydantic error location (union tags such as
    ``'koopman'`` or ``'list[float]'`` dropped) and the schema model it ends in, if any."""
    model: type[BaseModel] | None = Scenario
    loc: list[Any] = []
    parts = list(raw)
    while parts:
        part = parts.pop(0)
        info = model.model_fields.get(str(part)) if model is not None else None
        if info is None:
            if isinstance(part, int) or str(part).isidentifier():
                loc.append(part)
            model = None
            continue
        loc.append(part)
        ann = info.annotation
        members = _members(ann)
        if members:
            model = members.get(str(parts.pop(0))) if parts and str(parts[0]) in members else None
        elif isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            model = None
    return tuple(loc), model


def _shown(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(exc: ValidationError) -> str:
    """All problems of a scenario in one line: ``key.path = value: what is allowed; …``.

    Union alternatives of one key are merged (``must be 'zero' or a list``); an unknown key
    lists the allowed keys of its table; long values are shortened.
    """
    merged: dict[tuple[Any, ...], list[str]] = {}
    values: dict[tuple[Any, ...], Any] = {}
    for err in exc.errors():
        raw = tuple(err["loc"])
        kind = err["type"]
        loc: tuple[Any, ...]
        if kind == "moved_key":  # the message names the old and the new key itself
            loc = ()
            msg = str(err["msg"])
        elif kind == "extra_forbidden":
            # The last part is the user's key: keep it whatever it looks like.
            parent, model = _walk(raw[:-1])
            loc = (*parent, raw[-1])
            allowed = ", ".join(model.model_fields) if model is not None else "none"
            msg = f"unknown key; allowed keys here: {allowed}"
        else:
            # Union members appear as extra loc parts such as 'list[float]': drop them.
            loc, _ = _walk(raw)
            msg = str(err["msg"]).removeprefix("Value error, ")
            if len(loc) == 2 and loc[0] == "design" and loc[1] in DesignParameters.model_fields:
                msg += f"; allowed range {allowed_range(str(loc[1]))}"
        merged.setdefault(loc, [])
        if msg not in merged[loc]:
            merged[loc].append(msg)
        values.setdefault(loc, err.get("input"))
    parts = []
    for loc, msgs in merged.items():
        text = msgs[0] + "".join(" or " + m.removeprefix("Input should be ") for m in msgs[1:])
        if not loc:
            parts.append(text)
            continue
        value = values[loc]
        shown = "" if isinstance(value, dict) else f" = {_shown(value)}"
        parts.append(f"{'.'.join(str(p) for p in loc)}{shown}: {text}")
    return "; ".join(parts)


def merged(data: dict[str, Any], updates: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` with ``updates`` merged in, table by table. A table whose ``kind`` changes
    starts from the update alone (the new kind's defaults), not from the old kind's keys."""
    out = dict(data)
    for key, value in updates.items():
        old = out.get(key)
        if isinstance(value, Mapping) and isinstance(old, dict):
            restart = "kind" in value and value["kind"] != old.get("kind")
            out[key] = dict(value) if restart else merged(old, value)
        else:
            out[key] = value
    return out


def updated(scenario: Scenario, updates: Mapping[str, Any]) -> Scenario:
    """A validated copy of ``scenario`` with ``updates``: a mapping value updates that
    table's fields, recursively (``{"learner": {"bank": {"windows": 300}}}``); a table
    given a new ``kind`` starts from that kind's defaults (``{"learner": {"warm_start":
    {"kind": "koopman"}}}``); any other value replaces the field (``{"name": ...}``). Bad
    values raise ``ValidationError``."""
    return Scenario.model_validate(merged(scenario.model_dump(), updates))


def load_scenario(source: str | Path) -> Scenario:
    """A built-in scenario name or a TOML file path -> validated :class:`Scenario`.

    Raises ``ValueError`` with every problem in one message.
    """
    name = str(source)
    if name in BUILTIN:
        return BUILTIN[name]
    path = Path(name)
    if not path.exists():
        raise ValueError(
            f"scenario {name!r} is neither a built-in ({', '.join(BUILTIN)}) nor an existing file"
        )
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"cannot read scenario file {name}: {exc}") from None
    check_not_empty(data, name)
    resolve_plant_file(data, path.parent)
    return validate_scenario(data, source=name)


def resolve_plant_file(data: dict[str, Any], base: Path) -> None:
    """A MuJoCo plant's relative ``file`` is read from the scenario file's directory."""
    plant = data.get("plant")
    if not isinstance(plant, dict) or plant.get("model") != "mujoco":
        return
    params = plant.get("params")
    if not isinstance(params, dict):
        return
    file = params.get("file")
    if isinstance(file, str) and not Path(file).expanduser().is_absolute():
        params["file"] = str((base / file).resolve())


def check_not_empty(data: Mapping[str, Any], source: str) -> None:
    """Refuse a scenario file that sets nothing (empty, or only comments): it would run the
    whole default scenario without the user having asked for any of it."""
    if not data:
        raise ValueError(
            f"scenario file {source} sets no scenario key or table; write the tables to change, "
            f"e.g. start from 'ptirl scenario show paper-tp2.2'"
        )


def validate_scenario(data: Any, *, source: str = "scenario") -> Scenario:
    """A dict (e.g. a parsed TOML document) -> :class:`Scenario`, checked against the schema.

    Raises ``ValueError`` naming ``source`` with every problem in one line.
    """
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"invalid scenario {source}: {format_validation_error(exc)}") from None
    given = _get(data.get("design") if isinstance(data, Mapping) else None, "n_basis")
    if given is not None and given != sc.design.n_basis:
        raise ValueError(
            f"invalid scenario {source}: design.n_basis = {_shown(given)}: the basis of [basis] "
            f"has N = {sc.design.n_basis} functions; omit design.n_basis (a scenario derives "
            f"it from [basis]) or give {sc.design.n_basis}"
        )
    return sc


def _toml_value(value: Any) -> str:
    """One TOML value on one line (inline arrays and tables keep the file readable)."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return tomli_w.dumps({"v": value}).removeprefix("v = ").rstrip("\n")


def scenario_to_toml(scenario: Scenario, *, comments: bool = True) -> str:
    """The complete scenario as TOML, every field written out, each preceded by its
    description (units, ranges) as a comment when ``comments`` is true.

    ``load_scenario`` of the output gives back an equal scenario.
    """
    lines: list[str] = []

    def emit(model: BaseModel, table: str) -> None:
        subs = []
        for name, info in type(model).model_fields.items():
            value = getattr(model, name)
            if isinstance(value, BaseModel):
                subs.append((name, info, value))
                continue
            if comments and info.description:
                lines.append(f"# {info.description}")
            if value is None:
                lines.append(f"# {name} is unset")
                continue
            lines.append(f"{name} = {_toml_value(value)}")
        for name, info, sub in subs:
            path = f"{table}.{name}" if table else name
            lines.append("")
            if comments and table and info.description:
                lines.append(f"# {info.description}")
            lines.append(f"[{path}]")
            emit(sub, path)

    emit(scenario, "")
    return "\n".join(lines) + "\n"
