"""Offline design layer: from the deadline ``T_p`` to the gains, and the certificates.

NumPy/SciPy/pydantic only; no JAX, no plotting, no file IO except the TOML loader of
:mod:`ptirl.design.parameters`.

* :mod:`~ptirl.design.settling` -- Γ-normalised settling times (``eq:gamma_normalization``,
  ``eq:Gamma_time_bound``).
* :mod:`~ptirl.design.gains` -- deadline allocation, ``λx`` and the ``α_c`` bounds
  (``eq:deadline_allocation`` ... ``eq:alpha_closed``); :func:`design` chains them.
* :mod:`~ptirl.design.certificates` -- ``V̄_c``, ``W̄_c``, ``J̄``, ``r_x``, ``r_W``, ``c̄_b``.
* :mod:`~ptirl.design.inequalities` -- the signed power and the scalar lemmas.
* :mod:`~ptirl.design.parameters` -- validated inputs and their TOML loader.

NumPy and SciPy are imported when a name is first used (PEP 562), so that reading
:class:`~ptirl.design.parameters.DesignParameters` (as ``ptirl design --help`` does)
needs pydantic only.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ptirl.design.certificates import (
        Certificate,
        Delta_I,
        Delta_W,
        Delta_x,
        Jbar,
        ResidualConstants,
        Vbar_c,
        Wbar_c,
        cbar_b,
        certify,
        closed_loop_coefficients,
        epsilon_Hm,
        mismatch_coefficients,
        r_W,
        r_x,
        two_power_root,
    )
    from ptirl.design.gains import (
        C_mu_nu,
        DesignResult,
        Ibar_x,
        Lambda_X,
        alpha_closed,
        alpha_exact,
        alpha_practical,
        deadline_allocation,
        design,
        lambda_x,
        lambda_x_terms,
        replay_coefficients,
        rho_state_window,
        rho_state_window_terms,
        state_penalty_constants,
    )
    from ptirl.design.inequalities import (
        ReplayCoercivity,
        coercive_high_coefficient,
        coercive_low_coefficient,
        optimized_young_constant,
        perturbed_power_bound,
        power_sum_bounds,
        replay_coercivity_bounds,
        replay_sigma_min,
        signed_power,
    )
    from ptirl.design.parameters import (
        DesignParameters,
        allowed_range,
        format_validation_error,
        load_design_parameters,
    )
    from ptirl.design.settling import gamma_normalization, two_power_integral, two_power_time_bound

#: Public name -> the module that defines it, imported on first access (PEP 562).
_LAZY: dict[str, str] = {
    "Certificate": "ptirl.design.certificates",
    "Delta_I": "ptirl.design.certificates",
    "Delta_W": "ptirl.design.certificates",
    "Delta_x": "ptirl.design.certificates",
    "Jbar": "ptirl.design.certificates",
    "ResidualConstants": "ptirl.design.certificates",
    "Vbar_c": "ptirl.design.certificates",
    "Wbar_c": "ptirl.design.certificates",
    "cbar_b": "ptirl.design.certificates",
    "certify": "ptirl.design.certificates",
    "closed_loop_coefficients": "ptirl.design.certificates",
    "epsilon_Hm": "ptirl.design.certificates",
    "mismatch_coefficients": "ptirl.design.certificates",
    "r_W": "ptirl.design.certificates",
    "r_x": "ptirl.design.certificates",
    "two_power_root": "ptirl.design.certificates",
    "C_mu_nu": "ptirl.design.gains",
    "DesignResult": "ptirl.design.gains",
    "Ibar_x": "ptirl.design.gains",
    "Lambda_X": "ptirl.design.gains",
    "alpha_closed": "ptirl.design.gains",
    "alpha_exact": "ptirl.design.gains",
    "alpha_practical": "ptirl.design.gains",
    "deadline_allocation": "ptirl.design.gains",
    "design": "ptirl.design.gains",
    "lambda_x": "ptirl.design.gains",
    "lambda_x_terms": "ptirl.design.gains",
    "replay_coefficients": "ptirl.design.gains",
    "rho_state_window": "ptirl.design.gains",
    "rho_state_window_terms": "ptirl.design.gains",
    "state_penalty_constants": "ptirl.design.gains",
    "ReplayCoercivity": "ptirl.design.inequalities",
    "coercive_high_coefficient": "ptirl.design.inequalities",
    "coercive_low_coefficient": "ptirl.design.inequalities",
    "optimized_young_constant": "ptirl.design.inequalities",
    "perturbed_power_bound": "ptirl.design.inequalities",
    "power_sum_bounds": "ptirl.design.inequalities",
    "replay_coercivity_bounds": "ptirl.design.inequalities",
    "replay_sigma_min": "ptirl.design.inequalities",
    "signed_power": "ptirl.design.inequalities",
    "DesignParameters": "ptirl.design.parameters",
    "allowed_range": "ptirl.design.parameters",
    "format_validation_error": "ptirl.design.parameters",
    "load_design_parameters": "ptirl.design.parameters",
    "gamma_normalization": "ptirl.design.settling",
    "two_power_integral": "ptirl.design.settling",
    "two_power_time_bound": "ptirl.design.settling",
}

__all__ = [
    "C_mu_nu",
    "Certificate",
    "Delta_I",
    "Delta_W",
    "Delta_x",
    "DesignParameters",
    "DesignResult",
    "Ibar_x",
    "Jbar",
    "Lambda_X",
    "ReplayCoercivity",
    "ResidualConstants",
    "Vbar_c",
    "Wbar_c",
    "allowed_range",
    "alpha_closed",
    "alpha_exact",
    "alpha_practical",
    "cbar_b",
    "certify",
    "closed_loop_coefficients",
    "coercive_high_coefficient",
    "coercive_low_coefficient",
    "deadline_allocation",
    "design",
    "epsilon_Hm",
    "format_validation_error",
    "gamma_normalization",
    "lambda_x",
    "lambda_x_terms",
    "load_design_parameters",
    "mismatch_coefficients",
    "optimized_young_constant",
    "perturbed_power_bound",
    "power_sum_bounds",
    "r_W",
    "r_x",
    "replay_coefficients",
    "replay_coercivity_bounds",
    "replay_sigma_min",
    "rho_state_window",
    "rho_state_window_terms",
    "signed_power",
    "state_penalty_constants",
    "two_power_integral",
    "two_power_root",
    "two_power_time_bound",
]


def __getattr__(name: str) -> Any:
    """Import the module of a public name on first use and keep the value."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names, imported or not."""
    return sorted({*__all__, *(n for n in globals() if n.startswith("__"))})
