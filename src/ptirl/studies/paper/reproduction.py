"""The reproduction: :func:`reproduce` schedules the tasks of :mod:`.tasks`, assembles what
they measured into a :class:`~ptirl.studies.paper.records.Reproduction` and scores the
claims; :func:`reproduction_inputs` gives the manifest's inputs."""

from __future__ import annotations

import math
import numbers
import os
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ptirl.compile_cache import compilation_cache
from ptirl.design import DesignResult
from ptirl.studies.paper.claims import design_entries, evaluate_claims
from ptirl.studies.paper.config import (
    BASELINE_DEADLINE,
    BASELINES,
    DEADLINE_TASK_GROUPS,
    DEADLINES,
    FIXED_TIME_GAIN,
    GRADIENT_GAIN,
    HEADLINE_PROTOCOL,
    IC_LEVELS,
    METHODS,
    MULTI_IC_PROTOCOLS,
    QUICK_IC_LEVELS,
    REFERENCES,
    REFERENCES_LONGEST_FIRST,
    SEPARATE_SOURCE,
    SEPARATE_VARIANTS,
    SETTLE_TOL,
    VARIANTS,
    Progress,
    baseline_scenario,
    protocol_order,
    scenario_for,
)
from ptirl.studies.paper.records import Reproduction, RunRecord
from ptirl.studies.paper.tasks import (
    baselines_task,
    deadline_task,
    default_jobs,
    max_abs_gap,
    merge_deadline_parts,
    reference_task,
    run_tasks,
    variant_row,
    variant_task,
    warm_start_task,
)

__all__ = ["check_seed", "reproduce", "reproduction_inputs"]

Task = tuple[Callable[..., Any], tuple[Any, ...]]


def check_seed(seed: Any) -> int:
    """``seed`` as an int, or ``ValueError`` unless it is an integer >= 0 (not a bool)."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed = {seed!r}: must be an integer >= 0")
    return int(seed)


def _deadline_slots(protocols: Sequence[str]) -> list[tuple[float, tuple[str, ...]]]:
    """``(deadline, protocols)`` of each deadline task: at T_p = 2.2 s the searches split from
    the policy-iteration protocols (:data:`DEADLINE_TASK_GROUPS`), so that two workers finish
    together; the other deadline runs all of them in one task."""
    return [
        (d, part)
        for d in DEADLINES
        for group in (DEADLINE_TASK_GROUPS if math.isclose(d, 2.2) else (protocols,))
        if (part := tuple(p for p in protocols if p in group))
    ]


def _later_tasks(
    warms: Sequence[Any],
    slots: Sequence[tuple[float, tuple[str, ...]]],
    *,
    protocols: Sequence[str],
    quick: bool,
    seed: int,
    variants: bool,
) -> list[Task]:
    """What starts from the warm starts, longest first: the baselines (one task), the
    deadlines' tasks, then :data:`REFERENCES_LONGEST_FIRST` (and the variants)."""
    warm = dict(zip(DEADLINES, warms, strict=True))
    later: list[Task] = [
        (baselines_task, (tuple(BASELINES), quick, seed, protocols, warm[BASELINE_DEADLINE])),
        *((deadline_task, (d, quick, seed, group, warm[d])) for d, group in slots),
        *((reference_task, (name, quick)) for name in REFERENCES_LONGEST_FIRST),
    ]
    if variants:
        later += [(variant_task, (name, quick, seed)) for name in VARIANTS]
    return later


def _records(
    per_deadline: Mapping[float, Mapping[str, Any]],
    baseline_results: Mapping[str, Mapping[str, Any]],
    protocols: Sequence[str],
) -> list[RunRecord]:
    """Every run, in table order: protocol, method, deadline, ‖x0‖."""
    order = {p: i for i, p in enumerate(protocols)}
    m_order = {m: i for i, m in enumerate(METHODS)}
    return sorted(
        [
            *(rec for d in DEADLINES for rec in per_deadline[d]["records"]),
            *(rec for b in BASELINES for rec in baseline_results[b]["records"]),
        ],
        key=lambda r: (order[r.protocol], m_order[r.method], r.row["deadline"], r.row["x0_norm"]),
    )


def _variant_rows(
    per_deadline: Mapping[float, Mapping[str, Any]],
    records: Sequence[RunRecord],
    variant_results: Sequence[dict[str, Any]],
    protocols: Sequence[str],
    seed: int,
) -> list[dict[str, Any]]:
    """The variants table: the frozen-policy runs, each protocol's online run at T_p = 2.2 s,
    the ``--variants`` rows and (at seed 0) the rows measured separately."""
    rows = [row for d in DEADLINES for row in per_deadline[d]["frozen"]]
    for protocol in protocols:
        rec = next(
            (
                r
                for r in records
                if r.protocol == protocol
                and r.method == "pt-irl"
                and r.ic == "nominal"
                and math.isclose(r.row["deadline"], 2.2)
            ),
            None,
        )
        if rec is not None:
            head = " (headline)" if protocol == HEADLINE_PROTOCOL else ""
            rows.append(
                variant_row(
                    f"{protocol}: PT-IRL online{head}", rec.result.scenario, rec.result, "this run"
                )
            )
    rows += variant_results
    rows += [
        dict(v, source=SEPARATE_SOURCE, status="ok", reason=None)
        for v in (SEPARATE_VARIANTS if seed == 0 else ())  # they were measured at seed 0
    ]
    return rows


def _settings(
    per_deadline: Mapping[float, Mapping[str, Any]],
    baseline_results: Mapping[str, Mapping[str, Any]],
    *,
    protocols: Sequence[str],
    quick: bool,
    variants: bool,
    jobs: int,
    seed: int,
) -> dict[str, Any]:
    """``report.json``'s settings: what was run, and the warm-start checks of the baselines."""
    levels = QUICK_IC_LEVELS if quick else IC_LEVELS
    base = scenario_for(2.2, HEADLINE_PROTOCOL, quick=quick, seed=seed)
    # the baselines start from PT-IRL's warm start at BASELINE_DEADLINE: check it is the same
    pt_warm = per_deadline[BASELINE_DEADLINE]["warm_start"]
    warm_gap = {b: max_abs_gap(baseline_results[b]["warm_start"], pt_warm) for b in BASELINES}
    # ... and how far that is from PT-IRL's warm start at the other deadline (its fit law's
    # α_c differs, the fixed point does not): what "nothing in a baseline depends on T_p" costs
    first, last = (per_deadline[d]["warm_start"] for d in (DEADLINES[0], DEADLINES[-1]))
    return {
        "deadlines": list(DEADLINES),
        "ic_levels": list(levels),
        "multi_ic_protocols": [p for p in protocols if p in MULTI_IC_PROTOCOLS],
        "ic_rule": "nominal direction scaled to each level; the 1.94 level is the nominal x0 "
        f"itself (‖x0‖ = {np.linalg.norm(base.simulation.x0):.4f})",
        "fixed_time_gain": FIXED_TIME_GAIN,
        "gradient_gain": GRADIENT_GAIN,
        "baselines": {
            b: {
                "law": BASELINES[b]["learner"]["law"],
                "gain": BASELINES[b]["learner"]["gain"],
                "lambda_x": BASELINES[b]["game"]["lambda_x"],
                "scenario_deadline": BASELINE_DEADLINE,
                "warm_start_max_abs_difference_to_pt_irl": warm_gap[b],
                "by_protocol": baseline_results[b]["info"],
            }
            for b in BASELINES
        },
        "pt_irl_warm_start_max_abs_difference_between_deadlines": max_abs_gap(first, last),
        "settle_tolerance": SETTLE_TOL,
        "horizon": base.simulation.horizon,
        "dt": base.simulation.dt,
        "r_x": base.simulation.r_x,
        "u_bar": list(base.game.u_bar),
        "bank_windows": base.learner.bank.windows,
        "variants_run": variants,
        "jobs": jobs,
        "seed": seed,
    }


def _claims(
    records: Sequence[RunRecord],
    stacks: Mapping[str, Mapping[float, Any]],
    weights: Mapping[str, Mapping[float, Any]],
    *,
    protocols: Sequence[str],
    quick: bool,
    seed: int,
) -> dict[str, list[dict[str, Any]]]:
    """Claims 1–8 of each protocol, with the headline scenario's thresholds."""
    base = scenario_for(2.2, HEADLINE_PROTOCOL, quick=quick, seed=seed)
    p = base.design
    return {
        protocol: evaluate_claims(
            [r.row for r in records if r.protocol == protocol],
            stacks=stacks.get(protocol, {}),
            weights=weights.get(protocol, {}),
            T_E=p.informativity_time,
            sigma_req=p.sigma_req,
            window=p.window,
            r_x=base.simulation.r_x,
            u_bar=float(min(base.game.u_bar)),
            multi_ic=protocol in MULTI_IC_PROTOCOLS,
        )
        for protocol in protocols
    }


def _assemble(
    results: Sequence[Any],
    slots: Sequence[tuple[float, tuple[str, ...]]],
    *,
    protocols: Sequence[str],
    quick: bool,
    variants: bool,
    jobs: int,
    seed: int,
) -> dict[str, Any]:
    """The fields of a :class:`Reproduction` from the later tasks' results (in the order of
    :func:`_later_tasks`), timings and wall time aside."""
    n_deadline = 1 + len(slots)
    n_fixed = n_deadline + len(REFERENCES)
    baseline_results = results[0]
    per_deadline = {
        d: merge_deadline_parts(
            [r for (d2, _), r in zip(slots, results[1:n_deadline], strict=True) if d2 == d]
        )
        for d in DEADLINES
    }
    by_name = {r["row"]["name"]: r for r in results[n_deadline:n_fixed]}
    references = [by_name[name] for name in REFERENCES]
    records = _records(per_deadline, baseline_results, protocols)
    designs: dict[float, DesignResult] = {d: per_deadline[d]["design"] for d in DEADLINES}
    stacks = {p: {d: per_deadline[d]["stacks"][p] for d in DEADLINES} for p in protocols}
    weights = {
        p: {d: per_deadline[d]["weights"][p] for d in DEADLINES if p in per_deadline[d]["weights"]}
        for p in protocols
    }
    certificates = {
        p: {
            d: per_deadline[d]["certificates"][p]
            for d in DEADLINES
            if p in per_deadline[d]["certificates"]
        }
        for p in protocols
    }
    timings: dict[str, float] = {}
    for d in DEADLINES:
        timings.update(per_deadline[d]["timings"])
    for b in BASELINES:
        timings.update(baseline_results[b]["timings"])
    learned = per_deadline[2.2]["learned_references"]
    learned_refs = [learned[p] for p in protocols if p in learned]
    return {
        "designs": designs,
        "records": records,
        "stacks": stacks,
        "weights": weights,
        "claims": _claims(records, stacks, weights, protocols=protocols, quick=quick, seed=seed),
        "design_numbers": design_entries(designs),
        "certificates": {p: c for p, c in certificates.items() if c},
        "variants": _variant_rows(per_deadline, records, results[n_fixed:], protocols, seed),
        "settings": _settings(
            per_deadline,
            baseline_results,
            protocols=protocols,
            quick=quick,
            variants=variants,
            jobs=jobs,
            seed=seed,
        ),
        "timings": timings,
        "references": [r["row"] for r in references] + learned_refs,
        "reference_paths": {r["row"]["name"]: r["path"] for r in references},
    }


def reproduce(
    *,
    quick: bool = False,
    variants: bool = False,
    model_based: bool = False,
    jobs: int | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> Reproduction:
    """Run the paper's experiment and evaluate its claims (the package docstring).

    ``quick``: coarser settings for smoke tests (:data:`~.config.QUICK_LEARNER`,
    :data:`~.config.QUICK_SIMULATION`, two initial states). ``variants``: also run the design
    variants of :data:`~.config.VARIANTS` at ``T_p = 2.2`` (a few minutes more).
    ``model_based``: also run the ``model-based`` protocol (:data:`~.config.DEADLINE_PROTOCOL`,
    the one built to meet the deadline; minutes per deadline and baseline). ``jobs``:
    worker processes (default :func:`~.tasks.default_jobs`; 1 runs everything in this
    process); the deadlines are independent, so two workers halve the wall time on two free
    cores. ``seed``: the :attr:`Scenario.seed` of every run (data banks, probing, the
    searches' starts; the model-based references do not depend on it), an integer >= 0.
    ``progress`` receives one line per step.
    """
    import resource

    seed = check_seed(seed)

    def children_cpu() -> float:
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return float(ru.ru_utime + ru.ru_stime)

    t_start = time.perf_counter()
    cpu_start = time.process_time()
    children_start = children_cpu()
    load_start = os.getloadavg()[0]
    user = progress or (lambda msg: None)

    def say(msg: str) -> None:
        user(f"[{time.perf_counter() - t_start:6.1f} s] {msg}")

    jobs = default_jobs() if jobs is None else max(1, int(jobs))
    levels = QUICK_IC_LEVELS if quick else IC_LEVELS
    protocols = protocol_order(model_based=model_based)
    slots = _deadline_slots(protocols)
    say(
        f"{len(DEADLINES)} deadlines × {len(protocols)} protocols × {len(METHODS)} methods, "
        f"{len(levels)} initial states"
        + f", {len(REFERENCES)} model-based references"
        + (f", {len(VARIANTS)} variants" if variants else "")
        + f"; {jobs} worker process{'es' if jobs > 1 else ''}"
    )
    with compilation_cache() as cache:
        results = run_tasks(
            [(warm_start_task, (d, quick, seed)) for d in DEADLINES],
            jobs=jobs,
            cache=cache,
            say=say,
            then=lambda warms: _later_tasks(
                warms, slots, protocols=protocols, quick=quick, seed=seed, variants=variants
            ),
        )
    fields = _assemble(
        results[len(DEADLINES) :],
        slots,
        protocols=protocols,
        quick=quick,
        variants=variants,
        jobs=jobs,
        seed=seed,
    )
    timings = fields.pop("timings")
    timings["cpu_main_process"] = time.process_time() - cpu_start
    timings["cpu_workers"] = children_cpu() - children_start
    timings["cpu_total"] = timings["cpu_main_process"] + timings["cpu_workers"]
    timings["load_average_start"] = load_start
    timings["load_average_end"] = os.getloadavg()[0]
    return Reproduction(
        quick=quick,
        headline=HEADLINE_PROTOCOL,
        protocols=protocols,
        wall_time_s=time.perf_counter() - t_start,
        timings=timings,
        seed=seed,
        **fields,
    )


def reproduction_inputs(repro: Reproduction) -> dict[str, Any]:
    """The resolved inputs of a reproduction, for its ``manifest.json``: the options and
    every scenario it ran (one per deadline and protocol), as JSON."""
    return {
        "reproduce": {
            "quick": repro.quick,
            "seed": repro.seed,
            "variants": bool(repro.settings.get("variants_run")),
            "jobs": repro.settings.get("jobs"),
            "headline_protocol": repro.headline,
        },
        "scenarios": {
            f"{protocol}@{d:g}": scenario_for(
                d, protocol, quick=repro.quick, seed=repro.seed
            ).model_dump(mode="json")
            for protocol in repro.protocols
            for d in DEADLINES
        }
        | {
            f"{protocol}@{method}": baseline_scenario(
                method, protocol, quick=repro.quick, seed=repro.seed
            ).model_dump(mode="json")
            for protocol in repro.protocols
            for method in BASELINES
        },
    }
