"""Validated inputs of the offline design and their TOML loader.

:class:`DesignParameters` holds every number the deadline design of Section V needs, with
the paper's §VI values as defaults (``sec:simulation``). It is a frozen pydantic model: an
out-of-range, non-finite or unknown entry raises :class:`pydantic.ValidationError` (a
:class:`ValueError`); :func:`format_validation_error` turns one into a single readable line.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

__all__ = [
    "DesignParameters",
    "allowed_range",
    "format_validation_error",
    "load_design_parameters",
]


class DesignParameters(BaseModel):
    """Inputs of the deadline-to-gain design (Section V, paper values of §VI as defaults).

    The deadline is split by ``eq:deadline_allocation``; the remaining fields enter
    ``eq:Lambda_X``, ``eq:Ibar_x``, ``eq:rho_state_window``, ``eq:lambda_x``,
    ``eq:alpha_practical`` and ``eq:alpha_closed``. ``v_bar`` serves both as ``c̄`` of
    Remark ``rem:cost_induced_fixed_time`` and as ``v̄`` of ``eq:Ibar_x`` (the paper's
    ``V̄ = 1``). ``sigma_min`` defaults to 0.066317, the replay-stack value that reproduces
    both α_c values the paper reports (its text quotes ≈ 0.124).

    Raises
    ------
    pydantic.ValidationError
        A :class:`ValueError`; for a value outside its range, a non-finite number, a boolean
        given as a number, an unknown name, ``deadline <= informativity_time + window`` or
        ``stack_size < n_basis``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    deadline: float = Field(
        default=2.2,
        gt=0.0,
        description="T_p, s: assigned convergence deadline; (0, inf) and > informativity_time "
        "+ window (eq:deadline_allocation)",
    )
    informativity_time: float = Field(
        default=0.30,
        ge=0.0,
        description="T_E, s: data-informativity time at which the replay stack is rich; "
        "[0, inf) (eq:data_informativity_time)",
    )
    window: float = Field(
        default=0.05,
        gt=0.0,
        description="T, s: integral-reinforcement window; (0, inf) (eq:Dphi)",
    )
    chi: float = Field(
        default=0.30,
        gt=0.0,
        lt=1.0,
        description="chi, 1: share of T_p - T_E - T given to the critic horizon T_W; (0, 1) "
        "(eq:deadline_allocation)",
    )
    gamma1: float = Field(
        default=0.5,
        gt=0.0,
        lt=1.0,
        description="gamma1, 1: low critic exponent, mu = (gamma1+1)/2; (0, 1) (eq:critic_update)",
    )
    gamma2: float = Field(
        default=2.0,
        gt=1.0,
        description="gamma2, 1: high critic exponent, nu = (gamma2+1)/2; (1, inf) "
        "(eq:critic_update)",
    )
    kappa1: float = Field(
        default=0.60,
        gt=0.0,
        description="kappa1, 1: weight of lambda_x ||x||^(2 gamma1) in Q(x); (0, inf) "
        "(rem:cost_induced_fixed_time)",
    )
    kappa2: float = Field(
        default=0.04,
        gt=0.0,
        description="kappa2, 1: weight of lambda_x ||x||^(2 nu) in Q(x); (0, inf) "
        "(rem:cost_induced_fixed_time)",
    )
    theta_w: float = Field(
        default=0.10,
        gt=0.0,
        lt=1.0,
        description="theta_W, 1: critic dissipation share reserved for the residual; (0, 1) "
        "(eq:alpha_practical)",
    )
    theta_j: float = Field(
        default=0.10,
        gt=0.0,
        lt=1.0,
        description="theta_J, 1: closed-loop dissipation share reserved for the residual; "
        "(0, 1) (eq:Lambda_X)",
    )
    v_bar: float = Field(
        default=1.0,
        gt=0.0,
        description="v_bar = c_bar: quadratic upper bound V*(x) <= v_bar ||x||^2 on the "
        "operating set; (0, inf) (eq:Ibar_x, rem:cost_induced_fixed_time)",
    )
    l_vdot: float = Field(
        default=10.0,
        gt=0.0,
        description="L_Vdot, 1/s (value units): uniform bound of |dV*/dt| on the operating "
        "set; (0, inf) (eq:Vdot_uniform_bound)",
    )
    r_omega: float = Field(
        default=2.0,
        gt=0.0,
        description="r_omega, state units: max ||xi|| over the operating set; (0, inf) (eq:Ibar_x)",
    )
    sigma_min: float = Field(
        default=0.066317,
        gt=0.0,
        description="sigma_min, 1: smallest singular value of the replay matrix; (0, inf) "
        "(eq:richness)",
    )
    sigma_req: float = Field(
        default=3e-2,
        gt=0.0,
        description="sigma_req, 1: informativity threshold on sigma_min; (0, inf) (eq:richness)",
    )
    stack_size: int = Field(
        default=200,
        ge=1,
        description="k: replay-stack size; integer >= n_basis (def:rich)",
    )
    n_basis: int = Field(
        default=20,
        ge=1,
        description="N = L: number of critic basis functions; integer >= 1 (eq:value_approx); "
        "in a scenario, derived from [basis] (a value given must equal it)",
    )

    @field_validator("*", mode="before")
    @classmethod
    def _reject_bool(cls, value: Any) -> Any:
        # pydantic's lax mode would read true as 1; a switch given for a number is a mistake.
        if isinstance(value, bool):
            raise PydanticCustomError("bool_not_number", "a boolean is not a number")
        return value

    @model_validator(mode="after")
    def _cross_field(self) -> DesignParameters:
        problems = []
        bound = self.informativity_time + self.window
        if not self.deadline > bound:
            problems.append(
                f"deadline = {self.deadline:g}: must exceed informativity_time + window = "
                f"{bound:g}; allowed range ({bound:g}, inf)"
            )
        if self.stack_size < self.n_basis:
            problems.append(
                f"stack_size = {self.stack_size}: must be >= n_basis = {self.n_basis}; "
                f"allowed range [{self.n_basis}, inf)"
            )
        if problems:
            raise PydanticCustomError(
                "design_constraint", "{message}", {"message": "; ".join(problems)}
            )
        return self


def _fmt_bound(x: float) -> str:
    return f"{x:g}"


def allowed_range(name: str) -> str:
    """The allowed range of a :class:`DesignParameters` field, e.g. ``"(0, 1)"``.

    Parameters
    ----------
    name : str
        A field name.

    Returns
    -------
    str
        Interval notation; integers are prefixed with ``"integer in "``.
    """
    try:
        field = DesignParameters.model_fields[name]
    except KeyError:
        raise ValueError(
            f"name = {name!r}: unknown parameter; allowed names are "
            + ", ".join(DesignParameters.model_fields)
        ) from None
    low, high, low_open, high_open = "-inf", "inf", True, True
    for m in field.metadata:
        # annotated_types.Gt/Ge/Lt/Le, as pydantic stores the Field(gt=...) constraints.
        if getattr(m, "gt", None) is not None:
            low, low_open = _fmt_bound(float(m.gt)), True
        if getattr(m, "ge", None) is not None:
            low, low_open = _fmt_bound(float(m.ge)), False
        if getattr(m, "lt", None) is not None:
            high, high_open = _fmt_bound(float(m.lt)), True
        if getattr(m, "le", None) is not None:
            high, high_open = _fmt_bound(float(m.le)), False
    text = f"{'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if name == "stack_size":
        text += " and >= n_basis"
    if name == "deadline":
        text += " and > informativity_time + window"
    return f"integer in {text}" if field.annotation is int else text


def _fmt_value(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return repr(value)


_NUMBER_ERRORS = {"float_type", "float_parsing", "bool_not_number"}
_INT_ERRORS = {"int_type", "int_parsing", "int_from_float", "int_parsing_size"}


def format_validation_error(exc: ValidationError) -> str:
    """One line listing every problem as ``name = value: what is allowed``.

    Parameters
    ----------
    exc : pydantic.ValidationError
        Raised while building :class:`DesignParameters`.

    Returns
    -------
    str
        Problems separated by ``"; "``, without a newline.
    """
    parts = []
    for err in exc.errors():
        loc = err.get("loc", ())
        kind = err.get("type", "")
        if not loc:
            parts.append(str(err.get("msg", "")))
            continue
        name = ".".join(str(x) for x in loc)
        value = _fmt_value(err.get("input"))
        if kind == "extra_forbidden":
            parts.append(
                f"{name} = {value}: unknown parameter; allowed names are "
                + ", ".join(DesignParameters.model_fields)
            )
            continue
        top = str(loc[0])
        rng = allowed_range(top) if top in DesignParameters.model_fields else "?"
        if kind in _NUMBER_ERRORS:
            what = f"must be a number in {rng}"
        elif kind in _INT_ERRORS:
            what = (
                f"must be an {rng}" if rng.startswith("integer") else f"must be an integer in {rng}"
            )
        elif kind == "finite_number":
            what = f"must be a finite number in {rng}"
        elif kind in {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}:
            what = f"allowed range {rng}"
        else:
            what = f"{err.get('msg', 'invalid')}; allowed range {rng}"
        parts.append(f"{name} = {value}: {what}")
    return "; ".join(parts).replace("\n", " ")


def _read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ValueError(
            f"config = {str(p)!r}: file not found; give an existing TOML file"
        ) from None
    except OSError as exc:
        raise ValueError(
            f"config = {str(p)!r}: cannot be read ({exc.strerror}); give a readable TOML file"
        ) from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(
            f"config = {str(p)!r}: malformed TOML ({exc}); give a valid TOML file"
        ) from None


def _design_section(doc: dict[str, Any], source: str) -> dict[str, Any]:
    if "design" not in doc:
        return dict(doc)
    section = doc["design"]
    if not isinstance(section, dict):
        raise ValueError(f"design = {section!r} in {source}: must be a TOML table [design]")
    clash = sorted(k for k in doc if k != "design" and k in DesignParameters.model_fields)
    if clash:
        raise ValueError(
            f"{clash[0]} = {doc[clash[0]]!r} in {source}: given at the top level next to a "
            "[design] table; put every design parameter inside [design]"
        )
    return dict(section)


def load_design_parameters(
    path: str | os.PathLike[str] | None = None, /, **overrides: Any
) -> DesignParameters:
    """Read design parameters from a TOML file, then apply keyword overrides.

    The keys may sit at the top level of the file or in a ``[design]`` table; when a
    ``[design]`` table exists, the rest of the file (e.g. a scenario's other tables) is
    ignored. Precedence: defaults < file < overrides. Unknown keys are rejected.

    Parameters
    ----------
    path : str or os.PathLike, optional
        The TOML file; ``None`` uses only defaults and overrides.
    **overrides
        Field values that win over the file.

    Returns
    -------
    DesignParameters

    Raises
    ------
    ValueError
        For a missing, unreadable or malformed file, a top-level key that duplicates a
        ``[design]`` entry, and (as :class:`pydantic.ValidationError`) any invalid value.
    """
    data: dict[str, Any] = {}
    if path is not None:
        data = _design_section(_read_toml(path), repr(str(path)))
    data.update(overrides)
    return DesignParameters.model_validate(data)
