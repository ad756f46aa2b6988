"""Research (not shipped): the warm start's policy-iteration rounds, round by round, per seed.

``ptirl reproduce --seed 1`` found every run of the paper's protocols (`warm-start`,
`offline-pi`) leaving Ω within 0.3 s, for PT-IRL and both baselines alike, while seeds 0 and
2-4 stay inside. All of them start from the ``"quadratic-pi"`` warm start (3 rounds of
policy iteration with λx = 0 on banks of 600 windows in ‖x‖ ≤ 1, fitted by the
predefined-time law). This script runs ``--rounds`` rounds at each seed, with the same
controller, banks and fit as ``runner.pi_warm_start`` (the first 3 rounds are the shipped
warm start's, bit for bit), and prints the weights after each round and the frozen policy's
closed loop without attack from the multi-IC starts (12 s horizon cut to 4 s, 1 ms steps;
model-based evaluation, for the reader).

    python research/warm_start_rounds.py --seeds 0,1,2 [--rounds 6] [--radius R] [--w0 zero]
        [--damping-scale C]

``--radius`` changes the ball the banks start in (``learner.warm_start.radius``, 1 shipped).
``--w0 zero`` starts the rounds from W = 0, the start of the results above; the default is
the scenario's damping start (``learner.initial_weights = "damping"``), with which the
rounds settle at seeds 0, 1 and 8 alike (docs/results.md, "The warm start's first policy").
"""

import argparse
import dataclasses

import jax.numpy as jnp
import numpy as np

from ptirl.experiments import protocol, runner
from ptirl.experiments.references import evaluate_policy
from ptirl.experiments.scenario import updated
from ptirl.signals import ZeroSignal
from ptirl.studies.paper.config import initial_states, scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--rounds", type=int, default=6, help="policy-iteration rounds (shipped: 3)")
    ap.add_argument("--radius", type=float, default=None, help="learner.warm_start.radius")
    ap.add_argument(
        "--w0",
        choices=["zero", "damping"],
        default=None,
        help='learner.initial_weights (default: the scenario\'s, "damping"; "zero" is W = 0, '
        "the paper scenarios' start before the damping start, with which docs/results.md "
        "measured this script's first results)",
    )
    ap.add_argument(
        "--damping-scale",
        type=float,
        default=1.0,
        help="multiply the damping start by this (the scenario's is 1; --w0 zero ignores it)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    W0 = {} if args.w0 is None else {"learner": {"initial_weights": args.w0}}

    for seed in (int(s) for s in args.seeds.split(",")):
        sc = updated(scenario_for(2.2, "warm-start", seed=seed), W0)
        built = runner.build_scenario(sc)
        plant, lrn = built.plant, sc.learner
        bank_ctrl = dataclasses.replace(
            runner.scenario_controller(sc, built), off_policy=lrn.off_policy
        )
        warm_ctrl = runner.warm_start_controller(sc, plant, bank_ctrl, built.design)
        _, _, history = protocol.policy_iteration(
            plant,
            warm_ctrl,
            jnp.asarray(built.weights)
            * (args.damping_scale if lrn.initial_weights == "damping" else 1.0),
            rounds=args.rounds,
            k=sc.design.stack_size,
            n_windows=lrn.bank.windows,
            radius=lrn.warm_start.radius if args.radius is None else args.radius,
            rng=np.random.default_rng(sc.seed),
        )
        print(f"seed {seed}", flush=True)
        for i, w in enumerate(history, start=1):
            norms = []
            for _, x0 in initial_states(sc.simulation.x0):
                run = evaluate_policy(
                    plant,
                    built.basis,
                    built.game,
                    x0[None],
                    np.asarray(w),
                    attack=ZeroSignal(plant.n_input),
                    disturbance=ZeroSignal(plant.n_disturbance),
                    horizon=4.0,
                    dt=1e-3,
                )
                n = np.linalg.norm(run.x, axis=1)
                norms.append(f"{np.max(n):.2f}/{n[round(2.2 / 1e-3)]:.3f}")
            print(
                f"  round {i}: W = "
                f"{np.array2string(np.asarray(w), precision=2, max_line_width=200)}"
                f"; max‖x‖/‖x(2.2)‖ from ‖x0‖ = 0.55 … 2.40 without attack: {', '.join(norms)}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
