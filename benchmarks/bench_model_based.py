"""Benchmark: one evaluation (value and gradient) of the ``model-based`` protocol's objective,
``ptirl.experiments.model_based.deadline_objective``, on a drift model fitted to the
protocol's own first-round data, at the paper's sizes.

The scenario is the paper study's ``model-based`` protocol at ``--deadline`` (2.2 or 10;
``examples/model-based.toml`` at 2.2): the 16-function basis, RK4 at 4 ms on the model to
T_p + 2 s (1050 steps at 2.2 s, 3000 at 10 s), the mean over the training draws of the
game's cost and the deadline term. The protocol runs ``rounds × iterations`` (2 × 300) such
evaluations on the model, which is most of its wall time; ``protocol_estimate_s`` is that
product at the protocol's own number of draws and with its own gradient (reported when
``--starts`` includes that number; with the protocol's ``remat``, only when it comes first,
where the ``remat`` gradient is timed).
``--starts`` times it for several numbers of draws (64 is the protocol's): if the time grows
in proportion, the draws already fill the machine and batching more work per evaluation
would not be faster. The forward pass alone (the objective's value) and the gradient
with ``remat`` (the step recomputed in the backward pass instead of stored;
``[learner.search] remat``) are timed at the first size, the two gradients alternating
(``remat_speedup`` is the ratio of those medians). Medians of ``--repeat`` calls after the
first (compiling) one.

    python benchmarks/bench_model_based.py [--deadline 2.2] [--starts 64 256] [--repeat 3]
        [--tail 2.0] [--pin CPU] [--json FILE]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.basis import PolynomialBasis
from ptirl.experiments import build
from ptirl.experiments.model_based import (
    bounded_signals,
    deadline_objective,
    drift_model,
    excitation,
    training_draws,
)
from ptirl.experiments.references import lqr_weights
from ptirl.studies.paper import scenario_for

sys.path.insert(0, str(Path(__file__).parent))
from paper_controller import machine, median_seconds, parse_pinned, report_out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--deadline", type=float, default=2.2, choices=[2.2, 10.0])
    ap.add_argument("--starts", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--tail", type=float, default=None, help="T_p + tail ends the objective")
    ap.add_argument("--json", type=Path, default=None)
    args = parse_pinned(ap)

    sc = scenario_for(args.deadline, "model-based")
    built = build.build_scenario(sc)
    plant, basis, game, spec = built.plant, built.basis, built.game, sc.learner.search
    tail = spec.tail if args.tail is None else args.tail
    rng = np.random.default_rng(sc.seed)
    radius = sc.learner.bank.radius
    # the first round's data and fit, as the protocol has them (the plant is only run)
    data = excitation(plant, spec, radius, np.asarray(game.u_bar), rng)
    features = PolynomialBasis(plant.n_state, degrees=tuple(spec.model_degrees))
    _, model = drift_model(
        features, plant, [(data.X, data.U)], spec, model_radius=sc.simulation.omega_radius
    )
    attacks, disturbances, _ = bounded_signals(sc, plant.n_input, plant.n_disturbance)
    w = jnp.asarray(lqr_weights(model, basis, game))
    n_steps = round((args.deadline + tail) / spec.dt)

    def objective(starts: int, remat: bool = False):
        draws = training_draws(
            spec.model_copy(update={"starts": starts}),
            plant.n_state,
            radius,
            attacks,
            disturbances,
            np.random.default_rng(starts),
        )
        return deadline_objective(
            model,
            basis,
            game,
            *draws,
            horizon=n_steps * spec.dt,
            dt=spec.dt,
            deadline=args.deadline,
            r_x=sc.simulation.r_x,
            deadline_weight=spec.deadline_weight,
            remat=remat,
        )

    report: dict = {**machine(), "deadline": args.deadline, "steps": n_steps}
    report["basis_size"] = basis.size
    for i, starts in enumerate(args.starts):
        value_and_grad = objective(starts)
        t0 = time.perf_counter()
        value_and_grad(w)[1].block_until_ready()
        report[f"first_call_s_{starts}"] = time.perf_counter() - t0
        seconds = median_seconds(lambda f=value_and_grad: f(w)[1].block_until_ready(), args.repeat)
        report[f"value_and_grad_s_{starts}"] = seconds
        report[f"us_per_draw_step_{starts}"] = seconds / (starts * n_steps) * 1e6
        if i == 0:
            value = jax.jit(lambda v, f=value_and_grad: f(v)[0])  # the forward pass alone
            value(w).block_until_ready()
            report[f"value_only_s_{starts}"] = median_seconds(
                lambda f=value: f(w).block_until_ready(), args.repeat
            )
            remat = objective(starts, remat=True)  # the `remat` option, in the same run
            remat(w)[1].block_until_ready()
            pairs = []
            for _ in range(args.repeat):  # alternating, so that a change of load falls on both
                pairs.append(
                    [
                        median_seconds(lambda f=f: f(w)[1].block_until_ready(), 1)
                        for f in (value_and_grad, remat)
                    ]
                )
            plain_s = statistics.median(p[0] for p in pairs)
            remat_s = statistics.median(p[1] for p in pairs)
            report[f"value_and_grad_alternating_s_{starts}"] = plain_s
            report[f"value_and_grad_remat_s_{starts}"] = remat_s
            report["remat_speedup"] = plain_s / remat_s
        if starts == spec.starts:  # the protocol's own number of draws, with its gradient
            timed = report.get(f"value_and_grad_remat_s_{starts}") if spec.remat else seconds
            if timed is not None:
                report["protocol_estimate_s"] = spec.rounds * spec.iterations * timed
    first = args.starts[0]
    for starts in args.starts[1:]:
        report[f"time_ratio_{starts}_over_{first}"] = (
            report[f"value_and_grad_s_{starts}"] / report[f"value_and_grad_s_{first}"]
        )
    report_out(report, args.json)


if __name__ == "__main__":
    main()
