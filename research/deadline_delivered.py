"""Research: does the model-based protocol deliver the deadline? Robust compliance in
``ptirl sweep`` at several T_p, next to the true-model ceiling of the same policy class.

For each deadline T_p the scenario ``examples/model-based.toml`` is moved to that deadline
(``design.deadline``; the sliding slope and the objective follow it) and swept: 256 held-out
draws (starts uniform in ‖x0‖ ≤ 1.94, random attacks and disturbances within the paper's
bounds, the sweep's own generator), horizon T_p + 2, so a run *meets* T_p when ‖x(t)‖ ≤ r_x
on [T_p, T_p + 2]. The ceiling is the same objective optimised with the true drift (a
reference, as in ``ptirl.experiments.references``: it uses f) from the LQR weights of the true
model, on as many training draws, all random (none from the run's start; their own
generator), evaluated on the
same held-out draws by direct rollouts, with the learned weights evaluated the same way beside
it (a check against the sweep's number).

    python research/deadline_delivered.py [--deadlines 2.2 2.5 3 5 10] [--n-runs 256]
        [--seed 0] [--ceiling-deadlines 2.2 2.5 3] [--json out.json]
        [--scenario examples/model-based.toml] [--set iterations=5 ...]

Results of the session that wrote it: docs/results.md, "The deadline delivered".
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

import ptirl
from ptirl.experiments import build
from ptirl.experiments.model_based import (
    bounded_signals,
    deadline_runs,
    optimise_policy,
    training_draws,
)
from ptirl.experiments.protocol import deadline_sample
from ptirl.experiments.references import lqr_weights
from ptirl.experiments.scenario import updated
from ptirl.experiments.sweep import draw_runs
from ptirl.experiments.sweep_protocol import data_protocol

ROOT = Path(__file__).resolve().parent.parent


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "examples" / "model-based.toml"))
    ap.add_argument("--deadlines", type=float, nargs="+", default=[2.2, 2.5, 3.0, 5.0, 10.0])
    ap.add_argument("--n-runs", type=int, default=256)
    ap.add_argument("--radius", type=float, default=1.94, help="held-out starts ‖x0‖ <= this")
    ap.add_argument("--seed", type=int, default=0, help="the scenario's seed (its protocol)")
    ap.add_argument("--sweep-seed", type=int, default=12345, help="seed of the held-out draws")
    ap.add_argument(
        "--ceiling-deadlines",
        type=float,
        nargs="*",
        default=None,
        help="the deadlines with a true-model ceiling (default: all; none: no ceiling)",
    )
    ap.add_argument("--json", default=None, help="write the rows here")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="learner.search fields, e.g. --set iterations=5 (JSON values)",
    )
    return ap


def _ceiling(sc, n_runs_draws, horizon, dt):
    """The same objective optimised on the true plant (uses f), its held-out ‖x(t)‖."""
    built = build.build_scenario(sc)
    plant, basis, game, spec = built.plant, built.basis, built.game, sc.learner.search
    *signals, _ = bounded_signals(sc, plant.n_input, plant.n_disturbance)
    rng = np.random.default_rng(sc.seed + 1)
    draws = training_draws(spec, plant.n_state, sc.learner.bank.radius, *signals, rng)
    w0 = lqr_weights(plant, basis, game)
    best = optimise_policy(
        plant, basis, game, draws, w0, spec, deadline=sc.design.deadline, r_x=sc.simulation.r_x
    )
    norms = deadline_runs(plant, basis, game, best.x, n_runs_draws, horizon=horizon, dt=dt)
    return best, norms


def _share(norms, dt, deadline, r_x):
    """Share of runs with ‖x(t)‖ <= r_x at every sample from T_p on (the sweep's "meets")."""
    k0 = deadline_sample(deadline, dt)
    inside = np.all(norms[:, k0:] <= r_x, axis=1) & np.all(np.isfinite(norms), axis=1)
    return float(np.mean(inside))


def _seconds(t):
    return "— (most runs never enter r_x)" if t is None else f"{t:.3g} s"


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    base = ptirl.load_scenario(args.scenario)
    extra = {k: json.loads(v) for k, v in (s.split("=", 1) for s in args.set)}
    rows = []
    for T_p in args.deadlines:
        horizon = T_p + float(extra.get("tail", base.learner.search.tail))
        sc = updated(
            base,
            {
                "seed": args.seed,
                "design": {"deadline": T_p},
                "simulation": {"horizon": horizon},
                "learner": {"search": extra} if extra else {},
            },
        )
        spec = ptirl.SweepSpec(
            scenario=sc,
            n_runs=args.n_runs,
            horizon=horizon,
            seed=args.sweep_seed,
            initial_states={"sampling": "balls", "radii": [args.radius]},
        )
        t0 = time.perf_counter()
        res = ptirl.run_sweep(spec)
        stats = res.statistics[0]
        runs = res.runs
        entry = np.asarray(runs["entry_time"], dtype=float)
        row = {
            "T_p": T_p,
            "compliance": stats["fraction_meets_deadline"],
            "median_entry_time": float(np.median(entry))
            if np.all(np.isfinite(entry))
            else (
                float(np.nanmedian(entry)) if 2 * np.sum(np.isfinite(entry)) > len(entry) else None
            ),
            "never_entered": int(np.sum(~np.isfinite(entry))),
            "sweep_wall_s": time.perf_counter() - t0,
        }
        print(
            f"T_p = {T_p:g} s: compliance {row['compliance']:.1%} of {args.n_runs}, median "
            f"entry {_seconds(row['median_entry_time'])}",
            flush=True,
        )
        # the protocol the sweep ran (kept for the process: reused, not redone)
        bank = data_protocol(sc, T_p, shared=True, note=lambda _: None)
        row["plant_time_s"] = bank.data_time
        print(f"  plant time of the protocol {bank.data_time:.4g} s", flush=True)
        if args.ceiling_deadlines is None or T_p in args.ceiling_deadlines:
            draws = draw_runs(spec, args.n_runs, None, 0)
            held = (draws.x0, draws.attack, draws.disturbance)
            dt = sc.simulation.dt
            best, norms = _ceiling(sc, held, horizon, dt)
            row["ceiling_compliance"] = _share(norms, dt, T_p, sc.simulation.r_x)
            row["ceiling_objective"] = best.fun
            built = build.build_scenario(sc)
            learned = deadline_runs(
                built.plant, built.basis, built.game, bank.weights0, held, horizon=horizon, dt=dt
            )
            row["learned_compliance_direct"] = _share(learned, dt, T_p, sc.simulation.r_x)
            print(
                f"  ceiling (true f) {row['ceiling_compliance']:.1%}; the learned weights by "
                f"direct rollouts {row['learned_compliance_direct']:.1%}",
                flush=True,
            )
        rows.append(row)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
