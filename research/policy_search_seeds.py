"""Research (not shipped): how the measured-cost policy search's claim-3 number moves with the
seed of its experiments.

The protocol ``policy-search`` of ``ptirl reproduce`` runs at the scenario's seed 0. The seed
draws the warm start's banks, the search's 16 start states in Ω and the stack's bank, so it
changes the objective the search minimises. This script reruns the whole protocol (warm start,
search, stack, online PT-IRL at T_p = 2.2 s under the paper's attack) for several seeds, on
the quadratic basis or on quadratic + ‖x‖ + ‖x‖^1.5 (``--norms``). ``--method`` runs a
baseline of ``ptirl reproduce`` instead (its own law and cost,
``ptirl.studies.paper.config.BASELINES``), so that claim 7's ratio can be read per seed.

    python research/policy_search_seeds.py --seeds 0,1,2,3,4 [--norms] [--starts 16]
        [--method pt-irl|fixed-time-irl|adp-irl] [--iterations N]

``--iterations`` caps the search's L-BFGS-B iterations (default: the protocol's 100): with
``--starts 1 --iterations 1`` a seed runs in seconds, the smoke test's size.
"""

import argparse
import time

from ptirl.experiments import runner
from ptirl.experiments.scenario import Scenario
from ptirl.studies.paper.config import BASELINES, REFERENCE_NORMS, baseline_scenario, scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--norms", action="store_true", help="the references' richer basis")
    ap.add_argument("--starts", type=int, default=16, help="learner.search.starts")
    ap.add_argument("--method", default="pt-irl", choices=["pt-irl", *BASELINES])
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

    for seed in (int(s) for s in args.seeds.split(",")):
        if args.method == "pt-irl":
            data = scenario_for(2.2, "policy-search").model_dump()
        else:
            data = baseline_scenario(args.method, "policy-search").model_dump()
        if args.norms:
            data["basis"].update(REFERENCE_NORMS)
        data["learner"]["search"]["starts"] = args.starts
        if args.iterations is not None:
            data["learner"]["search"]["iterations"] = args.iterations
        data["seed"] = seed
        sc = Scenario.model_validate(data)
        t0 = time.perf_counter()
        try:
            res = runner.run_scenario(sc)
        except (runner.ScenarioError, runner.RunFailed) as exc:  # e.g. an uninformative stack
            print(f"seed {seed}: stopped before the run: {exc}", flush=True)
            continue
        m, ps = res.metrics, res.metrics["policy_search"]
        print(
            f"seed {seed}: ‖x(2.2)‖ = {m['state_norm_at_deadline']:.4f}, "
            f"entry {m['entry_time']} s, "
            f"max|u| = {m['max_abs_u']:.6f}; measured J {ps['start_cost']:.4g} -> {ps['cost']:.4g} "
            f"in {ps['iterations']} iterations; plant time {ps['plant_time_s'] / 3600:.3g} h; "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
