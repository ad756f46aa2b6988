"""The study's reports: ``report.md`` (:func:`report_markdown`: numbers, criteria and
verdicts) and :func:`write_reproduction` (figures, ``report.json``, ``report.md``,
``manifest.json``).

What the numbers mean, and why the claims that fail fail, is written in docs/results.md,
section "Reading the report: why the claims fail"; the report points there by name.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ptirl.studies.paper import diagnostics
from ptirl.studies.paper.claims import fmt
from ptirl.studies.paper.config import (
    BASELINE_DEADLINE,
    DEADLINES,
    FIXED_TIME_GAIN,
    FIXED_TIME_LAMBDA_X,
    GRADIENT_GAIN,
    METHODS,
    MULTI_IC_PROTOCOLS,
    PROTOCOLS,
)
from ptirl.studies.paper.figures import save_figures
from ptirl.studies.paper.records import Reproduction
from ptirl.studies.paper.reproduction import reproduction_inputs

if TYPE_CHECKING:
    from ptirl.results import ManifestStart

__all__ = ["WHY", "clean", "converged_text", "md_table", "report_markdown", "write_reproduction"]

#: Where the narrative of the report lives.
WHY = 'docs/results.md, section "Reading the report: why the claims fail"'


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table; ``True``/``False`` cells read **pass**/FAIL, ``None`` a dash."""

    def cell(v: Any) -> str:
        if isinstance(v, bool):
            return "**pass**" if v else "FAIL"
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def converged_text(row: Mapping[str, Any]) -> str:
    """The optimiser's verdict for the references table, in words."""
    if row["converged"]:
        return "yes"
    msg = str(row["message"]).strip().rstrip(":").strip()
    if msg.upper().startswith("ABNORMAL"):
        return "no (the line search found no decrease: at a minimum to rounding, or stuck)"
    return f"no ({msg.lower()})"


def _yes_no(v: bool | None) -> str:
    return "—" if v is None else ("yes" if v else "no")


# --------------------------------------------------------------------------- sections


def _header(repro: Reproduction, rep: Mapping[str, Any]) -> list[str]:
    head = repro.headline
    return [
        "# Reproduction of the paper's experiment (§VI)\n",
        f"Produced by `ptirl reproduce{' --quick' if repro.quick else ''}"
        f"{f' --seed {repro.seed}' if repro.seed else ''}"
        f"{' --variants' if repro.settings.get('variants_run') else ''}`; wall time "
        f"{rep.get('wall_time_s', repro.wall_time_s):.1f} s (runs "
        f"{repro.wall_time_s:.1f} s) with {repro.settings.get('jobs', 1)} worker "
        f"process(es); CPU time {repro.timings.get('cpu_total', float('nan')):.0f} s; load "
        f"average {repro.timings.get('load_average_start', float('nan')):.1f} at the start, "
        f"on {os.cpu_count()} CPUs."
        + (
            " **Quick mode: coarser settings (fewer bank windows and rounds, dt = 2 ms, 10 s, two "
            "initial states); the numbers are a smoke test, not the reproduction.**"
            if repro.quick
            else ""
        )
        + "\n",
        f"Headline protocol: **{head}** — {PROTOCOLS[head].description}. The other protocols "
        f"are reported below. Why this headline, and what the numbers mean: {WHY}.\n",
    ]


def _claims_section(repro: Reproduction) -> list[str]:
    head = repro.headline
    claims = repro.claims[head]
    n_pass = sum(c["pass"] for c in claims)
    out = [
        f"## Claims (SPEC §2), headline protocol `{head}`: {n_pass} of {len(claims)} pass\n",
        md_table(
            ["id", "claim and pass criterion", "paper", "measured", "result"],
            [(c["id"], c["claim"], c["paper"], c["measured"], c["pass"]) for c in claims],
        )
        + "\n",
    ]
    multi = ", ".join(f"`{p}`" for p in repro.protocols if p in MULTI_IC_PROTOCOLS)
    for protocol in repro.protocols:
        if protocol == head:
            continue
        other = repro.claims[protocol]
        out.append(
            f"### The same claims under `{protocol}` ({sum(c['pass'] for c in other)} of "
            f"{len(other)} pass"
            + (
                ""
                if protocol in MULTI_IC_PROTOCOLS
                else f"; claims 5 and 6 need the multi-IC runs, done under {multi} only"
            )
            + ")\n"
        )
        out.append(
            md_table(
                ["id", "measured", "result"], [(c["id"], c["measured"], c["pass"]) for c in other]
            )
            + "\n"
        )
    dn = repro.design_numbers
    out.append(f"## Design numbers ({sum(e['pass'] for e in dn)} of {len(dn)} match)\n")
    out.append(
        md_table(
            ["id", "quantity and criterion", "paper", "measured", "result"],
            [(e["id"], e["claim"], e["paper"], e["measured"], e["pass"]) for e in dn],
        )
        + "\n"
    )
    return out


def _protocols_table(repro: Reproduction) -> list[str]:
    rows = []
    for d in DEADLINES:
        for protocol in repro.protocols:
            for m in METHODS:
                rec = repro.record(protocol, m, d)
                if rec is None:
                    continue
                r = rec.row
                rows.append(
                    (
                        f"{d:g}",
                        protocol,
                        METHODS[m],
                        r["state_norm_at_deadline"],
                        r["entry_time"],
                        fmt(r["max_abs_u"], ".6g"),
                        r["weight_change"],
                        r["status"],
                    )
                )
    header = [
        "T_p [s]",
        "protocol",
        "method",
        "‖x(T_p)‖",
        "entry [s]",
        "max|u|",
        "weight change",
        "status",
    ]
    return [
        "## Protocols side by side (nominal x0)\n",
        "`weight change` is ‖W(end) − W(0)‖/‖W(0)‖ over the online run: how much the critic "
        "law moved the weights.\n",
        md_table(header, rows) + "\n",
    ]


def _certificate_lines(cert: Mapping[str, Any]) -> list[str]:
    out = []
    if "critic" in cert:
        c = cert["critic"]
        out.append(
            f"- Critic settling time (first t after which ‖W(t) − W(end)‖ ≤ "
            f"{cert['tolerance']:g}·‖W(end)‖): {fmt(c['settling_time'], '.4g')} s; "
            f"T_W = {c['T_W']:.4g} s, T_E + T_W = {c['T_E_plus_T_W']:.4g} s "
            f"({'within' if c['within_T_E_plus_T_W'] else '**not** within'} T_E + T_W)."
        )
    if "estimates" in cert:
        est = cert["estimates"]
        out.append(
            "- Residual constants estimated from the run (after T_E): "
            + ", ".join(f"{k} = {v:.3g}" for k, v in est.items())
            + "."
        )
        out.append(
            "  Estimates: "
            + "; ".join(f"{k}: {v}" for k, v in cert["estimate_notes"].items())
            + "."
        )
    if "certificate" in cert:
        cc = cert["certificate"]
        out.append(
            f"- Fed to `ptirl.design.certify`: V̄_c = {cc['Vbar_c']:.3g}, W̄_c = "
            f"{cc['Wbar_c']:.3g}, J̄ = {cc['Jbar']:.3g}, r_x = {cc['r_x']:.3g}, "
            f"r_W = {cc['r_W']:.3g}."
        )
        rx, rw = cert["r_x"], cert["r_W"]
        out.append(
            f"- State after T_p: max ‖x(t)‖ = {rx['measured']:.3g} vs certified r_x = "
            f"{rx['certified']:.3g} (‖x0‖ = {rx['x0_norm']:.3g}; the term "
            f"√(2 L_V̇ T / v) = {rx['floor_sqrt_2LT_over_v']:.3g} alone bounds r_x from "
            f"below): **{rx['verdict']}**."
        )
        out.append(
            f"- Weights after T_p: max ‖W(t) − W(end)‖ = {rw['measured']:.3g} (W̃ ≈ W(t) − "
            f"W(end)) vs certified r_W = {rw['certified']:.3g} (‖W(end)‖ = "
            f"{rw['W_end_norm']:.3g}): **{rw['verdict']}**."
        )
    if "note" in cert:
        out.append(f"- {cert['note']}")
    return out


def _certificates_section(repro: Reproduction) -> list[str]:
    out = ["## Certificates next to what happened (PT-IRL, nominal x0)\n"]
    for protocol in repro.protocols:
        for d, cert in sorted(repro.certificates.get(protocol, {}).items()):
            role = " (headline)" if protocol == repro.headline else ""
            out.append(f"### `{protocol}`{role}, T_p = {d:g} s\n")
            out += _certificate_lines(cert)
            out.append("")
    out.append(
        "A certificate is *vacuous* when its radius is at least the scale it should shrink (r_x ≥ "
        "‖x0‖, r_W ≥ ‖W(end)‖) and *violated* when the run leaves it.\n"
    )
    return out


def _run_table(repro: Reproduction) -> list[str]:
    header = [
        "protocol",
        "method",
        "T_p [s]",
        "IC",
        "‖x0‖",
        "‖x(T_p)‖",
        "entry [s]",
        "max|u|",
        "|u|<ū",
        "status",
    ]
    rows = [
        (
            r["protocol"],
            METHODS[r["method"]],
            f"{r['deadline']:g}",
            r["ic"],
            r["x0_norm"],
            r["state_norm_at_deadline"],
            r["entry_time"],
            fmt(r["max_abs_u"], ".6g"),
            "yes" if r["u_bound_respected"] else "NO",
            r["status"],
        )
        for r in repro.rows()
    ]
    return [
        "## Run table\n",
        f"Initial states: {repro.settings['ic_rule']}. The multi-IC runs are PT-IRL's (the "
        "paper's multi-IC test), under "
        + ", ".join(f"`{p}`" for p in repro.protocols if p in MULTI_IC_PROTOCOLS)
        + "; the baselines start from the nominal x0.\n",
        md_table(header, rows) + "\n",
    ]


def _variants_table(repro: Reproduction) -> list[str]:
    out = ["## Design variants tried (T_p = 2.2 s, PT-IRL, nominal x0)\n"]
    if not repro.settings.get("variants_run"):
        out.append(
            "Run `ptirl reproduce --variants` to run the full list; shown: the runs above.\n"
        )
    header = [
        "variant",
        "basis",
        "data",
        "PI rounds",
        "warm start",
        "probing",
        "‖x(2.2)‖",
        "entry [s]",
        "max|u|",
        "data time [s]",
        "status",
        "source",
    ]
    rows = [
        (
            v["name"],
            v["basis"],
            v["data"],
            v["pi_rounds"],
            v["warm_start"],
            v["probing"],
            v["state_norm_at_2.2"],
            v["entry_time"],
            fmt(v["max_abs_u"], ".6g"),
            fmt(v.get("data_collection_time"), ".4g"),
            v["status"] + (f" ({v['reason']})" if v.get("reason") else ""),
            v["source"],
        )
        for v in repro.variants
    ]
    out.append(md_table(header, rows) + "\n")
    return out


def _references_section(repro: Reproduction) -> list[str]:
    if not repro.references:
        return []
    minimises = {
        "terminal": "‖x(T_p)‖² over inputs",
        "cost": "∫ Q(x) + U(u) dt over inputs",
        "learned-policy-cost": "— (the same closed-loop cost, evaluated)",
    }
    header = [
        "reference",
        "minimises",
        "horizon [s]",
        "‖x(2.2)‖",
        "entry [s]",
        "max\\|u\\|",
        "objective",
        "iterations",
        "converged",
    ]
    rows = [
        (
            r["name"],
            minimises.get(
                r["objective"], f"∫ Q(x) + U(u) dt over the {r.get('basis_size')} weights"
            ),
            f"{r['horizon']:g}",
            fmt(r["state_norm_at_2.2"]),
            fmt(r["entry_time"], ".4g"),
            fmt(r["max_abs_u"], ".15g"),
            fmt(r["objective_value"], ".6g"),
            r["iterations"],
            converged_text(r),
        )
        for r in repro.references
    ]
    return [
        "## What the deadline allows (model-based references, not learners)\n",
        "Computed **with the drift f and the attack and disturbance known in advance** "
        "(`ptirl.experiments.references`): references, not learners. RK4, "
        "`jax.value_and_grad`, L-BFGS-B, each a local optimum. What each one is: "
        'docs/results.md, section "What the deadline allows".\n',
        md_table(header, rows) + "\n",
    ]


def _baselines_section(repro: Reproduction) -> list[str]:
    out = [
        "## Baselines\n",
        f"Fixed-time IRL: the two-power law with the gain {FIXED_TIME_GAIN:g} and the state "
        f"penalty λx = {FIXED_TIME_LAMBDA_X:g}. ADP-IRL: the normalised-gradient law with the "
        f"gain {GRADIENT_GAIN:g} and λx = 0. Each runs every data protocol from PT-IRL's warm "
        f"start with its own cost; one run under the T_p = {BASELINE_DEADLINE:g} s scenario "
        "gives its rows at both deadlines. See docs/baselines.md.\n",
    ]
    base_info = repro.settings.get("baselines", {})
    if not base_info:
        return out
    gaps = {
        METHODS[b]: v.get("warm_start_max_abs_difference_to_pt_irl") for b, v in base_info.items()
    }
    between = repro.settings.get("pt_irl_warm_start_max_abs_difference_between_deadlines")
    out.append(
        "Largest |ΔW| between a baseline's warm start and PT-IRL's at T_p = "
        f"{BASELINE_DEADLINE:g} s: "
        + ", ".join(f"{k} {fmt(v)}" for k, v in gaps.items())
        + f"; between PT-IRL's warm starts at the two deadlines: {fmt(between)}.\n"
    )
    out.append(
        md_table(
            ["method", "protocol", "law", "gain", "λx", "σ_min of stack", "plant time [s]"],
            [
                (
                    METHODS[b],
                    protocol,
                    info.get("law", "—"),
                    fmt(info.get("gain"), ".6g"),
                    fmt(info.get("lambda_x")),
                    info.get("sigma_min", info.get("stopped")),
                    fmt(info.get("data_time"), ".6g"),
                )
                for b, v in base_info.items()
                for protocol, info in v["by_protocol"].items()
            ],
        )
        + "\n"
    )
    return out


# --------------------------------------------------------------------------- failing claims


def _reached(rows: Sequence[Mapping[str, Any]]) -> str:
    return "; ".join(
        f"{r['name']}: ‖x(2.2)‖ = {fmt(r['state_norm_at_2.2'])}"
        + (f", entry {fmt(r['entry_time'], '.3g')} s" if r["entry_time"] is not None else "")
        for r in rows
    )


def _claim_3_6_lines(repro: Reproduction) -> list[str]:
    out = []
    attack = diagnostics.attack_facts(repro)
    if attack is not None:
        lo, hi = attack["late_window"]
        out.append(
            f"  - attack along the headline run: max ‖a(t)‖ = {attack['max_norm']:.3g} N·m"
            + (
                f", max over [{lo:g}, {hi:g}] s = {attack['late_max_norm']:.3g} N·m"
                if attack["late_max_norm"] is not None
                else ""
            )
        )
    frozen = diagnostics.frozen_facts(repro)
    if frozen["frozen"]:
        out.append(
            "  - starting policy frozen (no online critic): "
            + ", ".join(f"{k}: ‖x(2.2)‖ = {fmt(v)}" for k, v in frozen["frozen"].items())
            + f"; headline online run: {fmt(frozen['online'])} (larger than frozen: "
            f"{_yes_no(frozen['online_worse_than_frozen'])})"
        )
    refs = diagnostics.reference_facts(repro)
    if refs["open_loop"]:
        out.append(
            f"  - open-loop input below r_x = {refs['r_x']:g} at 2.2 s: "
            f"{_yes_no(refs['feasible'])} ({_reached(refs['open_loop'])})"
        )
    if refs["policies"]:
        out.append(f"  - best weights of a basis (model-based): {_reached(refs['policies'])}")
    if refs["policies"] and refs["learned"]:
        out.append(
            "  - cost J on the references' problem: "
            + "; ".join(
                f"{r['name']}: {fmt(r['objective_value'], '.5g')}"
                for r in refs["learned"] + refs["policies"]
            )
        )
        if refs["learned_excess"]:
            out.append(
                "  - learned J over the best J of the same basis: "
                + ", ".join(f"{100.0 * v:+.2g} %" for v in refs["learned_excess"].values())
            )
    return out


def _search_lines(repro: Reproduction) -> list[str]:
    out = []
    s = diagnostics.search_facts(repro)
    if s is not None:
        out.append(
            "- Claim 3 under `policy-search`: ‖x(2.2)‖ = "
            f"{fmt(s['state_norm_at_2.2'])}"
            + (f", entry {fmt(s['entry_time'], '.3g')} s" if s["entry_time"] is not None else "")
            + f"; below r_x: {_yes_no(s['below_r_x'])}; plant time of its experiments before "
            f"t = 0: {fmt(s['plant_time_h'])} h"
            + (
                "; its variants: "
                + "; ".join(f"{v['name']}: {fmt(v['state_norm_at_2.2'])}" for v in s["variants"])
                if s["variants"]
                else ""
            )
        )
    d = diagnostics.deadline_search_facts(repro)
    if d is not None:
        entry = d["entry_time"]
        out.append(
            f"- Claim 3 under `deadline-search` (deadline weight β = {d['deadline_weight']:g}): "
            f"‖x(2.2)‖ = {fmt(d['state_norm_at_2.2'])}; claim 3 there: "
            + ("—" if d["claim_3_pass"] is None else ("pass" if d["claim_3_pass"] else "FAIL"))
            + f"; max ‖x(t)‖ for t ≥ T_p = {fmt(d['max_state_norm_after_T_p'])} against r_x = "
            f"{d['r_x']:g} (‖x(t)‖ ≤ r_x after T_p, eq:pointwise_x: "
            + ("holds" if d["stays_inside"] else "violated")
            + "); inside r_x for good from "
            + (f"{fmt(entry, '.3g')} s" if entry is not None else "— (not by the end of the run)")
        )
    return out


def _baseline_lines(repro: Reproduction) -> list[str]:
    b = diagnostics.baseline_facts(repro)
    out = [
        f"- Claims 7 and 8: λx of PT-IRL {b['lambda_x_pt_irl']:.4g}, "
        + ", ".join(f"{METHODS[m]} {v:g}" for m, v in b["lambda_x"].items())
        + "; ‖x(2.2)‖ at T_p = 2.2 s (peak |u|):"
    ]
    for protocol, per in b["by_protocol"].items():
        out.append(
            f"  - {protocol}: "
            + ", ".join(
                f"{METHODS[m]} {fmt(v['state_norm_at_2.2'])} "
                f"(peak |u| {fmt(v['max_abs_u'], '.6g')})"
                for m, v in per.items()
            )
        )
    out.append(
        "  - PT-IRL ahead of both baselines (their ‖x(2.2)‖ over PT-IRL's): "
        + (
            ", ".join(
                f"{p} (" + ", ".join(f"{r:.2g}×" for r in rs) + ")" for p, rs in b["ahead"].items()
            )
            or "under no protocol"
        )
        + f"; 5× or more: {_yes_no(b['fivefold'])}"
    )
    behind = b["behind_policy_iteration"] + b["behind_searched"]
    out.append("  - PT-IRL behind both: " + (", ".join(behind) or "under no protocol"))
    if b["baseline_peaks"] is not None:
        lo, hi = b["baseline_peaks"]
        out.append(f"  - the baselines' peaks |u|: {lo:.3g}–{hi:.3g} (the paper: 6–6.5)")
    return out


def _failures_section(repro: Reproduction) -> list[str]:
    failing = diagnostics.failing_claims(repro)
    lines: list[str] = []
    if 2 in failing:
        lines.append(
            "- Claim 2: λx = "
            + ", ".join(
                f"{v:.4g} at T_p = {d:g} s" for d, v in diagnostics.lambda_facts(repro).items()
            )
        )
    if failing & {3, 6}:
        lines.append("- Claims 3 and 6, the headline run at T_p = 2.2 s:")
        lines += _claim_3_6_lines(repro)
    if 3 in failing:
        lines += _search_lines(repro)
    if failing & {7, 8}:
        lines += _baseline_lines(repro)
    if not lines:
        return []
    return [
        "## The failing claims in numbers\n",
        f"Measured next to the failing headline claims ({', '.join(map(str, sorted(failing)))}); "
        f"what they show: {WHY}.\n",
        "\n".join(lines) + "\n",
    ]


def report_markdown(repro: Reproduction, report: Mapping[str, Any] | None = None) -> str:
    """``report.md``: the claims, design numbers, runs, certificates and variants."""
    rep = report if report is not None else repro.to_json()
    out = [
        *_header(repro, rep),
        *_claims_section(repro),
        *_protocols_table(repro),
        *_certificates_section(repro),
        *_run_table(repro),
        *_variants_table(repro),
        *_references_section(repro),
        *_failures_section(repro),
        *_baselines_section(repro),
    ]
    if rep.get("figures"):
        out += ["## Figures\n", ", ".join(f"`{f}`" for f in rep["figures"]) + "\n"]
    return "\n".join(out)


# --------------------------------------------------------------------------- writing


def write_reproduction(
    repro: Reproduction,
    out: Path,
    *,
    force: bool = False,
    started: ManifestStart | None = None,
    jobs: int = 1,
) -> dict[str, Any]:
    """Write the figures (PNG and PDF), ``report.json``, ``report.md`` and ``manifest.json``
    into ``out``.

    ``started``: the :class:`ptirl.results.ManifestStart` taken when the reproduction began
    (its inputs are replaced by :func:`~.reproduction.reproduction_inputs`); by default the
    manifest's start is the start of writing. ``ptirl show DIR`` verifies the directory
    against it. ``jobs``: processes that draw the figures (at most 2; a second one is
    spawned, so a script that passes ``jobs > 1`` needs ``if __name__ == "__main__":``, as
    for :func:`~.reproduction.reproduce`). Returns the report (``report.json``'s content).
    Raises ``ValueError`` if ``out`` exists and ``force`` is false.
    """
    from ptirl.results import ManifestStart, write_json, write_results

    start = started if started is not None else ManifestStart("reproduce", {})
    manifest = dataclasses.replace(start, command="reproduce", inputs=reproduction_inputs(repro))
    t0 = time.perf_counter()
    report = repro.to_json()

    def writer(tmp: Path) -> None:
        report["figures"] = save_figures(repro, tmp, jobs)
        report["timings_s"]["write"] = time.perf_counter() - t0
        report["wall_time_s"] = repro.wall_time_s + report["timings_s"]["write"]
        write_json(tmp / "report.json", clean(report))
        (tmp / "report.md").write_text(report_markdown(repro, report), encoding="utf-8")

    write_results(Path(out), force=force, writer=writer, manifest=manifest)
    return report


def clean(value: Any) -> Any:
    """JSON-ready: NaN and ±inf become ``None``; NumPy scalars and arrays become Python."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean(value.tolist())
    if isinstance(value, np.generic):
        return clean(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
