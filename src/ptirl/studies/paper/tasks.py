"""The study's tasks and the process pool that runs them.

Each deadline's warm start is computed first, one task per deadline (:func:`warm_start_task`).
Then the deadlines (:func:`deadline_task`; at T_p = 2.2 s two tasks, the policy-iteration
protocols and the searches), the baselines (:func:`baselines_task`, one task, from the
BASELINE_DEADLINE warm start), the references (:func:`reference_task`) and the variants
(:func:`variant_task`) are independent tasks, run in worker processes (:func:`run_tasks`) when
two CPUs are available.

Within one reproduction the compiled closed loops are reused through JAX's persistent
compilation cache (:func:`ptirl.compile_cache.compilation_cache`): the command's (the user's
cache directory), or a temporary one removed at the end. The 12 s loops of one deadline
differ only in their inputs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import numpy as np

from ptirl.design import DesignResult
from ptirl.experiments.references import (
    BestPolicy,
    OptimalInput,
    PolicyRun,
    best_policy_weights,
    evaluate_policy,
    optimal_input,
)
from ptirl.experiments.runner import (
    PreparedScenario,
    RunResult,
    WarmStart,
    at_deadline,
    build_basis,
    compute_warm_start,
    entry_time,
    prepare_scenario,
    run_key,
    run_prepared,
)
from ptirl.experiments.scenario import (
    FiniteDifferenceSpec,
    KoopmanSpec,
    ModelBasedSpec,
    NoWarmStartSpec,
    QuadraticPISpec,
    Scenario,
)
from ptirl.studies.paper.certificates import certificate_check
from ptirl.studies.paper.claims import (
    finite,
    fmt,
    run_row,
    settling_time,
    sigma_growth,
    weight_path_fraction,
)
from ptirl.studies.paper.config import (
    CERTIFIED_PROTOCOLS,
    DEADLINES,
    HEADLINE_PROTOCOL,
    IC_LEVELS,
    METHODS,
    MULTI_IC_PROTOCOLS,
    QUICK_IC_LEVELS,
    QUICK_POLICY_MAXITER,
    QUICK_REFERENCE_MAXITER,
    REFERENCE_NORMS,
    REFERENCES,
    VARIANTS,
    Progress,
    baseline_scenario,
    initial_states,
    protocol_order,
    scenario_for,
    variant_scenario,
)
from ptirl.studies.paper.records import RunRecord

__all__ = [
    "baselines_task",
    "deadline_task",
    "default_jobs",
    "max_abs_gap",
    "merge_deadline_parts",
    "reference_task",
    "run_tasks",
    "variant_row",
    "variant_task",
    "warm_start_task",
]


def _built(sc: Scenario) -> Any:
    """Every object of ``sc`` (plant, basis, design, game, signals), no data."""
    from ptirl.experiments.runner import build_scenario

    return build_scenario(sc)


def _frozen(prep: PreparedScenario) -> PreparedScenario:
    """The same preparation with the critic switched off (the policy stays at its start)."""
    return dataclasses.replace(prep, controller=dataclasses.replace(prep.controller, critic=None))


def _w0_text(initial_weights: Any) -> str:
    """``learner.initial_weights`` in a variant row: ``W0 = 0``, ``damping W0`` or a list."""
    if initial_weights == "zero":
        return "W0 = 0"
    if initial_weights == "damping":
        return "damping W0"
    return "W0 given"


def variant_row(
    name: str, sc: Scenario, result: RunResult | None, source: str, reason: str | None = None
) -> dict[str, Any]:
    """One row of the report's variants table: what the variant changes (basis, data, PI
    rounds, warm start, probing) and what its run measured."""
    lrn, b = sc.learner, sc.basis
    basis = f"polynomial degrees {b.degrees}" if b.family == "polynomial" else f"{b.n_rbf} RBFs"
    if b.norm_powers:
        basis += " + " + " + ".join(f"‖x‖^{p:g}" for p in b.norm_powers) + f" (ε = {b.norm_eps:g})"
    data = (
        f"bank: {lrn.bank.windows} windows in ‖x‖ ≤ {lrn.bank.radius:g}, off-policy "
        f"{lrn.off_policy}"
        if lrn.data == "bank"
        else f"online recording ({lrn.recording}) while t ≤ T_E"
    )
    m = result.metrics if result is not None else {}
    ws = lrn.warm_start
    return {
        "name": name,
        "basis": basis,
        "data": data,
        "pi_rounds": lrn.policy_iterations if lrn.data == "bank" else 0,
        "warm_start": (
            f"none ({_w0_text(lrn.initial_weights)})"
            if isinstance(ws, NoWarmStartSpec) or lrn.data != "bank"
            else f"koopman ({ws.trajectories} trajectories of {ws.horizon:g} s)"
            if isinstance(ws, KoopmanSpec)
            else f"{ws.kind} ({ws.rounds} rounds from {_w0_text(lrn.initial_weights)})"
        ),
        "probing": f"{lrn.probe_amplitude:g}",
        "status": "failed" if result is None else result.status,
        "reason": reason if result is None else result.reason,
        "state_norm_at_2.2": finite(m.get("state_norm_at_deadline")),
        "entry_time": finite(m.get("entry_time")),
        "max_abs_u": finite(m.get("max_abs_u")),
        "data_collection_time": finite(m.get("data_collection_time")),
        "source": source,
    }


# Progress of a worker process goes through this queue (set by :func:`_init_worker`).
_QUEUE: Any = None


def _init_worker(queue: Any, cache: str | None) -> None:
    global _QUEUE
    _QUEUE = queue
    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _prefixed(say: Progress, prefix: str) -> Progress:
    return lambda msg: say(prefix + msg)


def _emitter(progress: Progress | None) -> Progress:
    if _QUEUE is not None:
        return lambda msg: _QUEUE.put(msg)
    return progress or (lambda msg: None)


def _reusable(sc: Scenario, warm: WarmStart | None) -> WarmStart | None:
    """The shared warm start for a protocol that has one (``quadratic-pi``), else ``None``
    (the ``model-based`` protocol starts without)."""
    return warm if isinstance(sc.learner.warm_start, QuadraticPISpec) else None


def _applies_fixed_policy(sc: Scenario) -> bool:
    """True when a fixed policy acts for the whole run (the searched one), so the frozen-critic
    run would repeat the online run."""
    lrn = sc.learner
    return (
        isinstance(lrn.search, FiniteDifferenceSpec | ModelBasedSpec) and lrn.search.until is None
    )


def deadline_task(
    deadline: float,
    quick: bool,
    seed: int,
    protocols: Sequence[str] | None = None,
    warm: WarmStart | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """PT-IRL at one deadline for ``protocols`` (default all, headline first): all initial
    states, the stack and weight facts, the certificates and the frozen-policy runs. The
    protocols share one warm start (the same inputs give the same weights): ``warm`` (from
    :func:`warm_start_task`), else the first preparation's."""
    say = _emitter(progress)
    tag = f"T_p = {deadline:g}"
    levels = QUICK_IC_LEVELS if quick else IC_LEVELS
    if protocols is None:
        protocols = protocol_order()
    frozen_runs = math.isclose(deadline, 2.2) and not quick
    scenarios = {p: scenario_for(deadline, p, quick=quick, seed=seed) for p in protocols}
    n_runs = sum(
        (len(levels) if p in MULTI_IC_PROTOCOLS else 1)
        + (frozen_runs and not _applies_fixed_policy(sc))
        for p, sc in scenarios.items()
    )
    out = _empty_deadline_result()
    done = 0
    preps: dict[str, tuple[str, PreparedScenario]] = {}
    runs: dict[tuple[str, str], RunResult] = {}
    for protocol in protocols:
        sc = scenarios[protocol]
        t0 = time.perf_counter()
        key = run_key(sc)
        if key in preps:  # e.g. deadline-search at a deadline after the experiments end
            say(f"{tag}, {protocol}: the same scenario as {preps[key][0]}; its preparation")
            prep = preps[key][1]
        else:
            say(f"{tag}, {protocol}: data protocol")
            prep = prepare_scenario(
                sc,
                progress=_prefixed(say, f"{tag}, {protocol}:   "),
                warm_start=_reusable(sc, warm),
            )
            preps[key] = (protocol, prep)
        warm = warm or prep.reusable_warm_start
        out["timings"][f"prepare {protocol} {deadline:g}"] = time.perf_counter() - t0
        if out["design"] is None:
            out["design"] = prep.design
        if out["warm_start"] is None and warm is not None:
            out["warm_start"] = np.asarray(warm.weights).tolist()
        ics = initial_states(sc.simulation.x0, levels)
        if protocol not in MULTI_IC_PROTOCOLS:
            ics = [ic for ic in ics if ic[0] == "nominal"]
        nominal: RunRecord | None = None
        for label, x0 in ics:
            # a reused preparation gives the same run: reuse that too
            result = runs.get((key, label)) or run_prepared(prep, x0=x0)
            runs[(key, label)] = result
            row = run_row(
                result, protocol=protocol, method="pt-irl", ic=label, x0=x0, u_bar=sc.game.u_bar
            )
            rec = RunRecord(protocol, "pt-irl", label, x0, result, row)
            out["records"].append(rec)
            if label == "nominal":
                nominal = rec
            done += 1
            say(f"{tag}, run {done}/{n_runs}: {protocol}, PT-IRL, {label}: " + _row_line(row))
        smin, cond = prep.stack_sigma
        out["stacks"][protocol] = {
            "sigma_min": finite(smin),
            "cond": finite(cond),
            "informativity_time": 0.0 if finite(smin) else None,
            "data_time": float(prep.data_time),
            "windows": int(np.sum(np.asarray(prep.stack.filled))),
            "growth": sigma_growth(
                np.asarray(prep.stack.omega), np.asarray(prep.stack.filled)
            ).tolist(),
        }
        if nominal is not None and len(nominal.result.trajectory.t):
            tr = nominal.result.trajectory
            out["weights"][protocol] = {
                "path_fraction": weight_path_fraction(
                    tr.t, tr.weights, nominal.result.weights_initial, sc.design.window
                ),
                "settling_time": settling_time(tr.t, tr.weights),
                "w_initial": np.asarray(nominal.result.weights_initial).tolist(),
                "w_final": np.asarray(tr.weights[-1]).tolist(),
            }
        if protocol in CERTIFIED_PROTOCOLS and nominal is not None:
            out["certificates"][protocol] = certificate_check(prep, nominal.result)
        if math.isclose(deadline, 2.2) and nominal is not None and protocol in out["weights"]:
            say(f"{tag}, {protocol}: its learned policy on the references' closed-loop problem")
            out["learned_references"][protocol] = _learned_reference_row(
                protocol, prep, nominal.result.weights_initial
            )
        if frozen_runs and not _applies_fixed_policy(sc):
            # the policy at the start of the online run, frozen: what online learning adds
            frozen = run_prepared(_frozen(prep))
            done += 1
            out["frozen"].append(
                variant_row(
                    f"{protocol}: initial policy frozen (no online critic)",
                    prep.scenario,
                    frozen,
                    "this run",
                )
            )
            say(
                f"{tag}, run {done}/{n_runs}: {protocol}, frozen policy: ‖x(T_p)‖ = "
                f"{fmt(frozen.metrics.get('state_norm_at_deadline'))}"
            )
    return out


def _empty_deadline_result() -> dict[str, Any]:
    """What :func:`deadline_task` returns, before it has run anything."""
    return {
        "records": [],
        "stacks": {},
        "weights": {},
        "certificates": {},
        "frozen": [],
        "timings": {},
        "design": None,
        "warm_start": None,
        "learned_references": {},
    }


def warm_start_task(
    deadline: float, quick: bool, seed: int, progress: Progress | None = None
) -> WarmStart:
    """The warm start of PT-IRL's headline scenario at ``deadline``, computed once (without
    the data bank a preparation would collect after it) and handed to every task that starts
    from it (the baselines share the one at :data:`BASELINE_DEADLINE`); reusing it gives the
    same weights as computing it again."""
    say = _emitter(progress)
    return compute_warm_start(
        scenario_for(deadline, HEADLINE_PROTOCOL, quick=quick, seed=seed),
        progress=_prefixed(say, f"T_p = {deadline:g}, warm start:   "),
    )


def merge_deadline_parts(parts: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One deadline's result from its tasks' (:func:`deadline_task` on disjoint protocols)."""
    out = _empty_deadline_result()
    for part in parts:
        out["records"] += part["records"]
        out["frozen"] += part["frozen"]
        for key in ("stacks", "weights", "certificates", "timings", "learned_references"):
            out[key].update(part[key])
        for key in ("design", "warm_start"):
            if out[key] is None:
                out[key] = part[key]
    return out


def max_abs_gap(a: Sequence[float] | None, b: Sequence[float] | None) -> float | None:
    """``max |a − b|`` of two weight vectors, ``None`` when either is missing."""
    if a is None or b is None:
        return None
    return float(np.max(np.abs(np.subtract(a, b))))


def _row_line(row: Mapping[str, Any]) -> str:
    """A run's progress line: its deadline numbers."""
    return (
        f"‖x(T_p)‖ = {fmt(row['state_norm_at_deadline'])}, entry {fmt(row['entry_time'])} s, "
        f"max|u| {fmt(row['max_abs_u'], '.6g')}"
        + ("" if row["status"] == "ok" else f" ({row['status']})")
    )


def baselines_task(
    methods: Sequence[str],
    quick: bool,
    seed: int,
    protocols: Sequence[str] | None = None,
    warm: WarmStart | None = None,
    progress: Progress | None = None,
) -> dict[str, dict[str, Any]]:
    """The baselines ``methods`` (of :data:`BASELINES`) under each of ``protocols`` (default
    all): each one's own data protocol from one shared warm start (``warm``, PT-IRL's at
    :data:`BASELINE_DEADLINE`, else the first preparation's), one run from the nominal x0,
    and its rows at every deadline of :data:`DEADLINES` from that run."""
    say = _emitter(progress)
    if protocols is None:
        protocols = protocol_order()
    designs = {
        d: _built(scenario_for(d, HEADLINE_PROTOCOL, quick=quick, seed=seed)).design
        for d in DEADLINES
    }
    results = {}
    for method in methods:
        results[method], warm = _baseline(method, quick, seed, protocols, designs, warm, say)
    return results


def _baseline(
    method: str,
    quick: bool,
    seed: int,
    protocols: Sequence[str],
    designs: Mapping[float, DesignResult],
    warm: WarmStart | None,
    say: Progress,
) -> tuple[dict[str, Any], WarmStart | None]:
    """One baseline of :func:`baselines_task`; returns its results and the warm start."""
    label = METHODS[method]
    out: dict[str, Any] = {"records": [], "info": {}, "timings": {}, "warm_start": None}
    preps: dict[str, tuple[str, PreparedScenario | str]] = {}
    runs: dict[str, RunResult] = {}
    for protocol in protocols:
        sc = baseline_scenario(method, protocol, quick=quick, seed=seed)
        t0 = time.perf_counter()
        key = run_key(sc)
        if key in preps:  # e.g. deadline-search: the baselines have no deadline term
            say(f"{label}, {protocol}: the same scenario as {preps[key][0]}; its preparation")
            known = preps[key][1]
            if isinstance(known, str):
                out["info"][protocol] = {"stopped": known}
                continue
            prep = known
        else:
            say(f"{label}, {protocol}: its own data protocol (λx = {sc.game.lambda_x:g})")
            try:
                prep = prepare_scenario(
                    sc,
                    progress=_prefixed(say, f"{label}, {protocol}:   "),
                    warm_start=_reusable(sc, warm),
                )
            except (ValueError, RuntimeError) as exc:  # e.g. an uninformative stack
                reason = " ".join(str(exc).split())
                say(f"{label}, {protocol}: stopped before the run: {reason}")
                out["info"][protocol] = {"stopped": reason}
                preps[key] = (protocol, reason)
                continue
            preps[key] = (protocol, prep)
        warm = warm or prep.reusable_warm_start
        if out["warm_start"] is None and warm is not None:
            out["warm_start"] = np.asarray(warm.weights).tolist()
        out["timings"][f"prepare {protocol} {method}"] = time.perf_counter() - t0
        x0 = np.asarray(sc.simulation.x0, dtype=float)
        result = runs.get(key) or run_prepared(prep, x0=x0)  # a reused preparation: its run
        runs[key] = result
        smin, cond = prep.stack_sigma
        out["info"][protocol] = {
            "law": sc.learner.law,
            "gain": sc.learner.gain,
            "lambda_x": float(sc.game.lambda_x),
            "sigma_min": finite(smin),
            "cond": finite(cond),
            "data_time": float(prep.data_time),
            "w_initial": np.asarray(prep.weights).tolist(),
            "policy_search": prep.policy_search,
        }
        for d in DEADLINES:
            res_d = at_deadline(result, designs[d])
            row = run_row(
                res_d, protocol=protocol, method=method, ic="nominal", x0=x0, u_bar=sc.game.u_bar
            )
            out["records"].append(RunRecord(protocol, method, "nominal", x0, res_d, row))
            say(f"{label}, {protocol}, T_p = {d:g}: " + _row_line(row))
    return out, warm


def variant_task(
    name: str, quick: bool, seed: int, progress: Progress | None = None
) -> dict[str, Any]:
    """One design variant of :data:`VARIANTS` at T_p = 2.2 (PT-IRL, nominal x0)."""
    say = _emitter(progress)
    sc = variant_scenario(VARIANTS[name], quick=quick, seed=seed)
    say(f"variant: {name}")
    try:
        result = run_prepared(prepare_scenario(sc, progress=_prefixed(say, f"variant {name}:   ")))
    except (ValueError, RuntimeError) as exc:
        say(f"variant {name}: failed: {exc}")
        return variant_row(name, sc, None, "this run (--variants)", " ".join(str(exc).split()))
    row = variant_row(name, sc, result, "this run (--variants)")
    say(
        f"variant {name}: ‖x(2.2)‖ = {fmt(row['state_norm_at_2.2'])}, entry "
        f"{fmt(row['entry_time'])} s, max|u| {fmt(row['max_abs_u'], '.6g')}"
        + ("" if row["status"] == "ok" else f" ({row['status']}: {row['reason']})")
    )
    return row


def _reference_row(
    name: str,
    objective: str,
    ref: OptimalInput | PolicyRun,
    *,
    hold: float,
    basis_size: int | None,
    r_x: float | None,
    iterations: int,
    converged: bool,
    message: str,
    wall_time_s: float,
) -> dict[str, Any]:
    """One row of the references table; ``r_x = None``: no entry time (terminal objective)."""
    return {
        "name": name,
        "objective": objective,
        "horizon": ref.horizon,
        "hold": hold,
        "basis_size": basis_size,
        "state_norm_at_2.2": ref.state_norm_at(2.2),
        "entry_time": None if r_x is None else entry_time(ref.t, ref.state_norm, r_x),
        "max_abs_u": ref.max_abs_u,
        "objective_value": ref.objective_value,
        "iterations": iterations,
        "converged": converged,
        "message": message,
        "wall_time_s": wall_time_s,
    }


def reference_task(name: str, quick: bool, progress: Progress | None = None) -> dict[str, Any]:
    """One model-based reference of :data:`REFERENCES` (it uses f: not a learner)."""
    say = _emitter(progress)
    sc = scenario_for(2.2, HEADLINE_PROTOCOL, quick=quick)
    built = _built(sc)
    r_x = sc.simulation.r_x
    spec = dict(REFERENCES[name])
    kind = spec.pop("kind")
    if quick:
        spec["maxiter"] = QUICK_REFERENCE_MAXITER if kind == "open-loop" else QUICK_POLICY_MAXITER
    say(f"reference: {name} (model-based, L-BFGS-B, at most {spec['maxiter']} iterations)")
    ref: OptimalInput | BestPolicy
    if kind == "open-loop":
        ref = optimal_input(
            built.plant,
            sc.simulation.x0,
            u_bar=np.asarray(sc.game.u_bar, dtype=float),
            attack=built.attack,
            disturbance=built.disturbance,
            game=built.game,
            **spec,
        )
        objective, step = spec["objective"], spec["hold"]
        basis_size = None
    else:
        basis = built.basis
        if spec.pop("extra"):
            data = sc.model_dump()
            data["basis"].update(REFERENCE_NORMS)
            basis = build_basis(Scenario.model_validate(data), built.plant.n_state)
        ref = best_policy_weights(
            built.plant,
            basis,
            built.game,
            [sc.simulation.x0],
            attack=built.attack,
            disturbance=built.disturbance,
            **spec,
        )
        objective, step, basis_size = "policy-cost", spec["dt"], basis.size
    row = _reference_row(
        name,
        objective,
        ref,
        hold=step,
        basis_size=basis_size,
        r_x=r_x if objective != "terminal" else None,
        iterations=ref.iterations,
        converged=ref.converged,
        message=ref.message,
        wall_time_s=ref.wall_time_s,
    )
    say(
        f"reference: {name}: ‖x(2.2)‖ = {fmt(row['state_norm_at_2.2'])}, max|u| "
        f"{fmt(row['max_abs_u'], '.15g')}, {ref.iterations} iterations, "
        f"{ref.wall_time_s:.1f} s"
    )
    return {"row": row, "path": ref}


def _learned_reference_row(protocol: str, prep: PreparedScenario, weights: Any) -> dict[str, Any]:
    """A learned policy (``weights``: those at the start of ``protocol``'s online run,
    T_p = 2.2, prepared as ``prep``) on the closed-loop problem of the policy references: its
    cost on the same footing. Computed in the deadline's task, next to the run it comes from."""
    spec = REFERENCES["best policy of the critic's basis for the game's cost"]
    sim = prep.scenario.simulation
    run = evaluate_policy(
        prep.plant,
        prep.basis,  # the protocol's own basis
        prep.controller.game,
        [sim.x0],
        weights,
        attack=prep.attack,
        disturbance=prep.disturbance,
        horizon=spec["horizon"],
        dt=spec["dt"],
    )
    return _reference_row(
        f"learned policy of `{protocol}` (its weights at t = 0, frozen)",
        "learned-policy-cost",
        run,
        hold=spec["dt"],
        basis_size=prep.basis.size,
        r_x=sim.r_x,
        iterations=0,
        converged=True,
        message="evaluated, not optimised",
        wall_time_s=0.0,
    )


def run_tasks(
    tasks: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]],
    *,
    jobs: int,
    cache: str | None,
    say: Progress,
    then: Callable[[list[Any]], Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]] | None = None,
) -> list[Any]:
    """Run ``fn(*args)`` for each task, in ``jobs`` worker processes (spawned) or inline.

    ``then(results)``: more tasks, built from the first tasks' results and run by the same
    workers once those are done; their results follow the first ones'.
    """
    if jobs <= 1:
        results = [fn(*args, say) for fn, args in tasks]
        if then is not None:
            results += [fn(*args, say) for fn, args in then(results)]
        return results
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    q = ctx.Queue()

    def drain(futures: list[Any]) -> list[Any]:
        while not all(f.done() for f in futures):
            with contextlib.suppress(queue_mod.Empty):
                say(q.get(timeout=0.2))
        while True:
            try:
                say(q.get_nowait())
            except queue_mod.Empty:
                break
        return [f.result() for f in futures]

    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(q, cache)
    ) as pool:
        results = drain([pool.submit(fn, *args) for fn, args in tasks])
        if then is not None:
            results += drain([pool.submit(fn, *args) for fn, args in then(results)])
        return results


def default_jobs() -> int:
    """Worker processes of a reproduction: one per deadline, at most the CPU count."""
    return max(1, min(len(DEADLINES), os.cpu_count() or 1))
