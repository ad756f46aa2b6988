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
from pathlib import Path
from typing import Annotated, Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ptirl.design import DesignParameters

PAPER_X0 = (1.470, -1.155, 0.420, -0.315)

_CFG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
PosFloat = Annotated[float, Field(gt=0)]
Matrix = list[list[float]]


class PlantSpec(BaseModel):
    model_config = _CFG
    model: str = Field(
        "manipulator",
        description='built-in "manipulator" | "linear" | "vamvoudakis-lewis", or a user class '
        'as "package.module:ClassName"',
    )
    params: dict[str, Any] = Field(
        default_factory=dict,
        description="keyword arguments of the plant class (linear: A, B, E as nested lists)",
    )


class SignalsSpec(BaseModel):
    model_config = _CFG
    attack: str = Field(
        "paper", description='FDI attack a(t): "paper" | "zero" | "package.module:function"'
    )
    disturbance: str = Field(
        "paper", description='disturbance d(t): "paper" | "zero" | "package.module:function"'
    )


class GameSpec(BaseModel):
    """The constrained zero-sum game (paper §II-B). Vectors are diagonals."""

    model_config = _CFG
    Qx: list[float] | Matrix = Field(
        [7.0, 6.0, 1.5, 1.2], description="state weight Q_x (diagonal or n×n SPD matrix)"
    )
    R: list[float] = Field(
        [0.06, 0.06], description="input weight R = diag(r) (eq:input_matrices), r > 0"
    )
    T: list[float] | Matrix = Field([0.8, 0.8], description="attack weight T (diagonal or m×m SPD)")
    S: list[float] | Matrix = Field(
        [1.0, 1.0],
        description="disturbance weight S (diagonal or s×s SPD). The paper writes S = I4 but the "
        "disturbance is a 2-vector torque through M⁻¹, so ptirl uses S = I2 (docs: open choices)",
    )
    gamma_a: PosFloat = Field(3.5, description="attack attenuation level γ_a > 0")
    gamma_d: PosFloat = Field(4.5, description="disturbance attenuation level γ_d > 0")
    u_bar: list[PosFloat] = Field([8.0, 8.0], description="actuator bounds ū_j > 0 [N·m]")
    lambda_x: Literal["design"] | Annotated[float, Field(ge=0)] = Field(
        "design", description='state-penalty gain λx: "design" (eq:lambda_x) or a number >= 0'
    )


class BasisSpec(BaseModel):
    model_config = _CFG
    family: Literal["polynomial", "rbf"] = Field("polynomial", description="critic basis family")
    degrees: list[Annotated[int, Field(ge=1)]] = Field(
        [2], description="polynomial: total degrees of the monomials (e.g. [2, 4])"
    )
    n_rbf: Annotated[int, Field(ge=1)] = Field(20, description="rbf: number of Gaussians L")
    radius: PosFloat = Field(2.0, description="rbf: centres uniform in the ball of this radius")
    width: PosFloat = Field(1.0, description="rbf: common width σ_j")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="rbf: seed of the centres")


class LearnerSpec(BaseModel):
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
        description='"bank": windows measured before online learning across Ω (App. B); '
        '"online": windows recorded along the run while t <= T_E',
    )
    bank_windows: Annotated[int, Field(ge=1)] = Field(600, description="bank: windows measured")
    bank_radius: PosFloat = Field(2.0, description="bank: initial states uniform in this ball")
    warm_start: Literal["none", "quadratic-pi"] = Field(
        "quadratic-pi",
        description='admissible start before learning: "none" (use initial_weights as they are) or '
        '"quadratic-pi" (policy iteration from data on the game with λx = 0, whose value the '
        "quadratic basis represents; then the design's λx takes over)",
    )
    warm_start_rounds: Annotated[int, Field(ge=1)] = Field(
        3, description="quadratic-pi: policy-iteration rounds"
    )
    warm_start_radius: PosFloat = Field(
        1.0, description="quadratic-pi: bank initial states uniform in this ball"
    )
    policy_iterations: Annotated[int, Field(ge=0)] = Field(
        3,
        description="offline rounds {bank under the current policy -> critic} with the design's "
        "λx, after the warm start and before the run",
    )
    probe_amplitude: Annotated[float, Field(ge=0)] = Field(
        0.5, description="probing amplitude on the policy pre-activation (dimensionless)"
    )
    off_policy: Literal["off", "input", "full"] = Field(
        "full", description="off-policy correction of the bank windows (see IRLController)"
    )
    recording: Literal["fill", "maximize"] = Field(
        "maximize", description="online recording policy (data = online)"
    )
    record_every: Annotated[int, Field(ge=1)] = Field(
        5, description="online: offer every n-th window"
    )
    online_term: bool = Field(True, description="include the current window in the critic loss")
    learn_from: Annotated[float, Field(ge=0)] = Field(0.0, description="critic start time [s]")
    initial_weights: Literal["zero"] | list[float] = Field(
        "zero", description='initial critic weights: "zero" or a list of N numbers'
    )


class SimulationSpec(BaseModel):
    model_config = _CFG
    x0: list[float] = Field(list(PAPER_X0), description="initial state x(0)")
    horizon: PosFloat = Field(12.0, description="simulated time [s]")
    dt: PosFloat = Field(1e-3, description="plant and controller step [s]")
    omega_radius: PosFloat = Field(
        4.0, description="operating domain Ω = {‖x‖ <= radius}; leaving it stops the run"
    )
    r_x: PosFloat = Field(0.04, description="terminal radius r_x for entry_time [state units]")

    @field_validator("dt")
    @classmethod
    def _dt_small(cls, v: float) -> float:
        if v > 0.05:
            raise ValueError(
                f"dt = {v:g} s is too coarse for the window and the RK4 step; use <= 0.05"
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

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        lrn = self.learner
        if lrn.law != "predefined_time" and lrn.gain is None:
            raise ValueError(f"learner.gain is required for law = {lrn.law!r} (a number > 0)")
        window_steps = self.design.window / self.simulation.dt
        if abs(window_steps - round(window_steps)) > 1e-9 * window_steps:
            raise ValueError(
                f"design.window = {self.design.window:g} s must be a whole number of "
                f"simulation.dt = {self.simulation.dt:g} s steps"
            )
        if self.simulation.horizon < self.design.deadline and not math.isclose(
            self.simulation.horizon, self.design.deadline
        ):
            raise ValueError(
                f"simulation.horizon = {self.simulation.horizon:g} s is shorter than the deadline "
                f"design.deadline = {self.design.deadline:g} s"
            )
        if lrn.data == "bank" and lrn.bank_windows < self.design.stack_size:
            raise ValueError(
                f"learner.bank_windows = {lrn.bank_windows} is below design.stack_size = "
                f"{self.design.stack_size}"
            )
        return self


def _paper(deadline: float) -> Scenario:
    return Scenario(
        name=f"paper-tp{deadline:g}",
        description=f"The paper's two-link manipulator under FDI attack and disturbance (§VI), "
        f"T_p = {deadline:g} s",
        design=DesignParameters(deadline=deadline),
    )


BUILTIN: dict[str, Scenario] = {s.name: s for s in (_paper(2.2), _paper(10.0))}


def format_validation_error(exc: ValidationError) -> str:
    """All problems of a scenario in one line: ``key.path = value: what is allowed; …``."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "scenario"
        value = err.get("input")
        shown = "" if isinstance(value, dict) else f" = {value!r}"
        parts.append(f"{loc}{shown}: {err['msg']}")
    return "; ".join(parts)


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
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"invalid scenario {name}: {format_validation_error(exc)}") from None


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

    def emit(model: BaseModel) -> None:
        for name, info in type(model).model_fields.items():
            value = getattr(model, name)
            if isinstance(value, BaseModel):
                continue
            if comments and info.description:
                lines.append(f"# {info.description}")
            if value is None:
                lines.append(f"# {name} is unset")
                continue
            lines.append(f"{name} = {_toml_value(value)}")

    emit(scenario)
    for name in type(scenario).model_fields:
        sub = getattr(scenario, name)
        if isinstance(sub, BaseModel):
            lines.append("")
            lines.append(f"[{name}]")
            emit(sub)
    return "\n".join(lines) + "\n"
