"""Research (not shipped): can a model-free selection step make the richer basis's claim-3
passes robust?

The measured-cost search on quadratic + ‖x‖ + ‖x‖^1.5 meets claim 3 at three seeds of five,
and what it finds depends on the seed's 16 starts (docs/results.md). This script runs the
search of the ``policy-search`` protocol for several seeds, then measures every searched
policy on a fresh validation set of experiments in Ω (``--validation`` starts, no attack,
the search's horizon and step): the share that is inside r_x at T_p, and the mean cost.
Selecting the policy with the largest share is a measurement of the deadline property
(``eq:pointwise_x``) on held-out experiments: no f. Each policy's claim-run number
(nominal x0 under the paper's attack, 1 ms steps, policy frozen, which is what acts in the
protocol's run) is printed next to it, and is computed with f, for the reader only.

    python research/search_selection.py --seeds 0,1,2,3,4,5,6,7,8,9 [--quadratic]
        [--validation 64] [--groups 5] [--starts N] [--iterations N]

``--starts`` and ``--iterations`` shrink the search (default: the protocol's 16 starts and
100 iterations); ``--starts 1 --iterations 1 --validation 2`` is the smoke test's size.
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.experiments import protocol, runner
from ptirl.experiments.references import evaluate_policy
from ptirl.experiments.scenario import Scenario
from ptirl.signals import ZeroSignal
from ptirl.studies.paper.config import REFERENCE_NORMS, scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--quadratic", action="store_true", help="the shipped basis instead")
    ap.add_argument("--validation", type=int, default=64, help="validation experiments")
    ap.add_argument("--validation-seed", type=int, default=10_000)
    ap.add_argument("--groups", type=int, default=5, help="candidates per selection")
    ap.add_argument(
        "--starts",
        type=int,
        default=None,
        help="learner.search.starts (default: the protocol's 16; fewer for a quick try)",
    )
    ap.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="learner.search.iterations (default: the protocol's 100; fewer for a quick try)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    DEADLINE = 2.2

    rows = []
    for seed in (int(s) for s in args.seeds.split(",")):
        data = scenario_for(DEADLINE, "policy-search").model_dump()
        if not args.quadratic:
            data["basis"].update(REFERENCE_NORMS)
        data["seed"] = seed
        for key in ("starts", "iterations"):
            if getattr(args, key) is not None:
                data["learner"]["search"][key] = getattr(args, key)
        sc = Scenario.model_validate(data)
        t0 = time.perf_counter()
        try:
            prep = runner.prepare_scenario(sc)
        except (runner.ScenarioError, runner.RunFailed) as exc:
            print(f"seed {seed}: stopped: {exc}", flush=True)
            continue
        plant, basis, game = prep.plant, prep.basis, prep.controller.game
        w = np.asarray(prep.weights)
        lrn = sc.learner
        starts = protocol.sample_ball(
            args.validation,
            plant.n_state,
            lrn.bank.radius,
            np.random.default_rng(args.validation_seed),
        )
        _, closed_loop = protocol.closed_loop_program(
            plant,
            basis,
            game,
            ZeroSignal(plant.n_input),
            ZeroSignal(plant.n_disturbance),
            lrn.search.horizon,
            lrn.search.dt,
        )
        k0 = round(DEADLINE / lrn.search.dt)
        paths = jax.jit(jax.vmap(closed_loop, in_axes=(None, 0)))(
            jnp.asarray(w), jnp.asarray(starts)
        )
        at_deadline = np.linalg.norm(np.asarray(paths[0])[:, k0], axis=1)
        share = float(np.mean(at_deadline <= sc.simulation.r_x))
        cost = float(np.mean(np.asarray(paths[2])))
        claim = evaluate_policy(
            plant,
            basis,
            game,
            [sc.simulation.x0],
            w,
            attack=prep.attack,
            disturbance=prep.disturbance,
            horizon=4.0,
            dt=sc.simulation.dt,
        ).state_norm_at(DEADLINE)
        rows.append((seed, share, cost, claim))
        print(
            f"seed {seed}: validation share inside r_x at T_p {share:.1%}, mean J {cost:.4g}; "
            f"claim's run ‖x(2.2)‖ = {claim:.4f}; {time.perf_counter() - t0:.0f} s",
            flush=True,
        )

    for i in range(0, len(rows), args.groups):
        group = rows[i : i + args.groups]
        best = max(group, key=lambda r: (r[1], -r[2]))
        cheapest = min(group, key=lambda r: r[2])
        print(
            f"seeds {[r[0] for r in group]}: largest share -> seed {best[0]} "
            f"(‖x(2.2)‖ = {best[3]:.4f}); lowest validation J -> seed {cheapest[0]} "
            f"(‖x(2.2)‖ = {cheapest[3]:.4f})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
