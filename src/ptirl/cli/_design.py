"""``ptirl design``: gains and certificates from the deadline (the design layer's table)."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ptirl.design import DesignParameters

if TYPE_CHECKING:
    from ptirl.design import DesignResult


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``ptirl design``: gains and bounds from the deadline (Section V of the paper)."""
    p = subparsers.add_parser(
        "design",
        help="compute the deadline allocation, lambda_x and the critic gain alpha_c",
        description="Offline predefined-time design: from the deadline T_p to T_W, T_X, "
        "lambda_x (eq:lambda_x) and alpha_c (eq:alpha_practical, eq:alpha_closed). "
        "Precedence: defaults < --config file < flags.",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="TOML file with the parameters at the top level or in a [design] table",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument(
        "--out",
        metavar="DIR",
        default=None,
        help="also write a results directory: design.json, design.txt and manifest.json "
        "(versions, the resolved parameters and their hash, SHA-256 of every file)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --out directory")
    group = p.add_argument_group("design parameters (defaults: the paper's Section VI)")
    for name, field in DesignParameters.model_fields.items():
        # Values stay strings here: the model parses and validates them, so every bad value
        # gets the same one-line message naming the parameter and its allowed range.
        group.add_argument(
            _flag(name),
            dest=name,
            default=None,
            metavar="INT" if field.annotation is int else "X",
            help=f"{field.description} [default: {field.default}]".replace("%", "%%"),
        )
    p.set_defaults(handler=_run_design)
    return p


def _run_design(args: argparse.Namespace) -> int:
    overrides = {
        name: getattr(args, name)
        for name in DesignParameters.model_fields
        if getattr(args, name) is not None
    }
    import numpy as np
    from pydantic import ValidationError

    from ptirl.design import design, format_validation_error, load_design_parameters
    from ptirl.results import ManifestStart, check_writable, write_json, write_results

    if args.out is not None:
        check_writable(Path(args.out), force=args.force)
    manifest = ManifestStart("design", {"design_parameters": None})
    try:
        params = load_design_parameters(args.config, **overrides)
    except ValidationError as exc:
        raise ValueError(format_validation_error(exc)) from None
    try:
        with np.errstate(over="raise", divide="raise", invalid="raise"), warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            result = design(params)
    except (ArithmeticError, RuntimeWarning) as exc:
        raise ValueError(
            f"the gain formulas are not finite for these parameters ({type(exc).__name__}: "
            f"{exc}); move them towards the paper's values"
        ) from None
    table = format_design_table(result)
    if args.out is not None:
        manifest = replace(manifest, inputs={"design_parameters": params.model_dump(mode="json")})

        def writer(tmp: Path) -> None:
            write_json(tmp / "design.json", result.to_dict())
            (tmp / "design.txt").write_text(table + "\n", encoding="utf-8")

        write_results(Path(args.out), force=args.force, writer=writer, manifest=manifest)
        print(f"[ptirl] design written to {args.out}", file=sys.stderr)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(table)
    return 0


def _g(x: float) -> str:
    return f"{x:.7g}"


_RHO_TERMS = {
    "derivative": "derivative term 2^(g1-1) L_Vdot^(-(1-g1)/2)",
    "energy": "energy term 4^(g1-1) T^(1-g1) Ibar_x^((g1-1)/2)",
}
_LAMBDA_TERMS = {
    "low": "low-power term Lambda_X/(c_x1 rho)",
    "high": "high-power term 2^(nu-1) Lambda_X/(c_x2 T^(1-nu))",
}
_ALPHA_TERMS = {
    "critic": "critic deadline, eq:alpha_practical",
    "closed_loop_low": "closed loop low power, eq:alpha_closed (1st)",
    "closed_loop_high": "closed loop high power, eq:alpha_closed (2nd)",
}


def format_design_table(r: DesignResult) -> str:
    """An aligned table of a :class:`~ptirl.design.DesignResult`: symbol, value, unit, source."""
    rows: list[tuple[str, str, str, str]] = [
        ("T_p", _g(r.T_p), "s", "deadline (input)"),
        ("T_E", _g(r.T_E), "s", "informativity time (input)"),
        ("T", _g(r.T), "s", "integral window (input)"),
        ("T_W", _g(r.T_W), "s", "critic horizon, eq:deadline_allocation"),
        ("T_X", _g(r.T_X), "s", "closed-loop horizon, eq:deadline_allocation"),
        ("mu", _g(r.mu), "-", "(gamma1+1)/2"),
        ("nu", _g(r.nu), "-", "(gamma2+1)/2"),
        ("C_mu_nu", _g(r.C_mu_nu), "-", "eq:C_mu_nu_closed_loop"),
        ("Lambda_X", _g(r.Lambda_X), "1/s", "eq:Lambda_X"),
        ("Ibar_x", _g(r.Ibar_x), "-", "eq:Ibar_x"),
        ("rho_gamma1_T", _g(r.rho_gamma1_T), "-", "eq:rho_state_window"),
        ("  binding", r.rho_binding, "", _RHO_TERMS[r.rho_binding]),
        ("c_x1", _g(r.c_x1), "-", "kappa1 c_bar^-gamma1, rem:cost_induced_fixed_time"),
        ("c_x2", _g(r.c_x2), "-", "kappa2 c_bar^-nu, rem:cost_induced_fixed_time"),
        ("lambda_x[low]", _g(r.lambda_x_bounds["low"]), "-", "eq:lambda_x, 1st term"),
        ("lambda_x[high]", _g(r.lambda_x_bounds["high"]), "-", "eq:lambda_x, 2nd term"),
        ("lambda_x", _g(r.lambda_x), "-", "eq:lambda_x (max)"),
        ("  binding", r.lambda_binding, "", _LAMBDA_TERMS[r.lambda_binding]),
        ("alpha_exact", _g(r.alpha_exact), "-", "eq:alpha_exact (zero-residual case)"),
        ("alpha[critic]", _g(r.alpha_bounds["critic"]), "-", "eq:alpha_practical"),
        (
            "alpha[closed_loop_low]",
            _g(r.alpha_bounds["closed_loop_low"]),
            "-",
            "eq:alpha_closed, 1st term",
        ),
        (
            "alpha[closed_loop_high]",
            _g(r.alpha_bounds["closed_loop_high"]),
            "-",
            "eq:alpha_closed, 2nd term",
        ),
        ("alpha_c", _g(r.alpha_c), "-", "max of the three bounds"),
        ("  binding", r.alpha_binding, "", _ALPHA_TERMS[r.alpha_binding]),
        ("C1", _g(r.C1), "1/s", "eq:C1_C2"),
        ("C2", _g(r.C2), "1/s", "eq:C1_C2"),
        ("critic time bound", _g(r.critic_time_bound), "s", "<= T_W, eq:Gamma_time_bound"),
        (
            "closed-loop time bound",
            _g(r.closed_loop_time_bound),
            "s",
            "<= T_X, eq:Gamma_time_bound",
        ),
        ("sigma_min", _g(r.sigma_min), "-", "replay stack (input)"),
        ("sigma_req", _g(r.sigma_req), "-", "informativity threshold, eq:richness"),
        ("informative", "yes" if r.informative else "NO", "", "sigma_min >= sigma_req"),
        ("k", str(r.k), "-", "replay-stack size"),
        ("N", str(r.N), "-", "basis size"),
    ]
    header = ("symbol", "value", "unit", "source")
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(3)]
    lines = [f"ptirl design: deadline T_p = {_g(r.T_p)} s", ""]
    for sym, val, unit, src in [header, *rows]:
        lines.append(f"{sym:<{widths[0]}}  {val:>{widths[1]}}  {unit:<{widths[2]}}  {src}".rstrip())
    return "\n".join(lines)
