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
"""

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
