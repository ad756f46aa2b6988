"""Research (not shipped): is policy iteration near the best weights for *its own* setting?

The report's policy references are tuned to the nominal x0 and the attack that acts. The
learner instead fits over Ω with no attack in the bank (and a worst-case attacker in its game).
This script finds the best weights of a basis for the mean cost ∫ Q + U over starts spread in
Ω with no attack and no disturbance (`best_policy_weights`, model-based), and compares:

* the learned weights and the best weights, on that Ω problem (J);
* both, on the claim's run: nominal x0 under the paper's attack (‖x(2.2)‖, J).

    python research/omega_best.py --protocol warm-start --starts 16 --dt 0.004

``--search`` adds the model-free measured-cost policy search (``ptirl.learner.search``) from
the learned weights on the same Ω problem: the learner's way to the best weights, without f.
"""

import argparse
import time

import numpy as np

from ptirl.experiments import runner
from ptirl.experiments.protocol import closed_loop_costs, sample_ball
from ptirl.experiments.references import best_policy_weights, evaluate_policy
from ptirl.learner.search import measured_cost_search
from ptirl.signals import ZeroSignal
from ptirl.studies.paper.config import REFERENCE_NORMS, scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--protocol", default="warm-start")
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--radius", type=float, default=2.0)
    ap.add_argument("--dt", type=float, default=4e-3)
    ap.add_argument("--horizon", type=float, default=4.0)
    ap.add_argument("--maxiter", type=int, default=100)
    ap.add_argument("--norms", action="store_true", help="the references' richer basis")
    ap.add_argument(
        "--no-adversary",
        action="store_true",
        help="γa = γd = 1e6 in the learner's game (diagnostic)",
    )
    ap.add_argument("--search", action="store_true", help="also the measured-cost policy search")
    ap.add_argument("--step", type=float, default=0.05, help="its central-difference step")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)

    sc = scenario_for(2.2, args.protocol)
    data = sc.model_dump()
    if args.norms:
        data["basis"].update(REFERENCE_NORMS)
    if args.no_adversary:
        data["game"].update(gamma_a=1e6, gamma_d=1e6)
    sc = type(sc).model_validate(data)
    prep = runner.prepare_scenario(sc)
    plant, basis, game = prep.plant, prep.basis, prep.controller.game
    x0s = sample_ball(args.starts, plant.n_state, args.radius, np.random.default_rng(7))
    zero_a, zero_d = ZeroSignal(plant.n_input), ZeroSignal(plant.n_disturbance)
    common = {"horizon": args.horizon, "dt": args.dt}

    t0 = time.perf_counter()
    best = best_policy_weights(
        plant, basis, game, x0s, attack=zero_a, disturbance=zero_d, maxiter=args.maxiter, **common
    )
    print(
        f"best over Ω: {best.iterations} iterations, {best.message}, "
        f"{time.perf_counter() - t0:.0f} s"
    )
    candidates = [("learned", prep.weights), ("best over Ω", best.weights)]
    if args.search:
        measure = closed_loop_costs(plant, basis, game, x0s, **common)
        t0 = time.perf_counter()
        found = measured_cost_search(measure, prep.weights, step=args.step, maxiter=args.maxiter)
        print(
            f"search: {found.iterations} iterations, {found.evaluations} measured closed loops, "
            f"{found.message}, {time.perf_counter() - t0:.0f} s"
        )
        candidates.append(("searched", found.weights))
    for tag, w in candidates:
        omega = evaluate_policy(
            plant, basis, game, x0s, w, attack=zero_a, disturbance=zero_d, **common
        )
        claim = evaluate_policy(
            plant,
            basis,
            game,
            [sc.simulation.x0],
            w,
            attack=prep.attack,
            disturbance=prep.disturbance,
            **common,
        )
        print(
            f"{tag:12s}: J over Ω = {omega.objective_value:.4g}; nominal x0 under attack: "
            f"‖x(2.2)‖ = {claim.state_norm_at(2.2):.4g}, J = {claim.objective_value:.4g}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
