"""Research (not shipped): the measured-cost policy search with the deadline in its objective.

Question: the game's cost prices the tail near the origin weakly (docs/results.md), so does a
search that also measures the deadline, ``‖x(t)‖ ≤ r_x`` for ``t ≥ T_p`` (``eq:pointwise_x``,
the property the design promises), meet claims 3 and 7? Each experiment of the search is
charged

    ``∫_0^H Q(x) + U(u) dt  +  β ∫_{T_p}^H max(0, ‖x‖/r_x − 1) dt``

(``--form sq`` squares the hinge; ``--form log`` charges ``β ∫_{T_p}^H log(1 + ‖x‖²/r_x²) dt``
instead, which weighs each start's relative miss rather than its absolute one: the form the
``deadline-search`` protocol of ``ptirl reproduce`` ships). Everything else is the shipped
``policy-search`` protocol (same starts in Ω, no attack, 4 s, 4 ms, L-BFGS-B on central
differences) and the claim's run is the report's (nominal x0, the paper's attack and
disturbance, online PT-IRL alongside). The penalty needs the measured state only, so the
learner's boundary holds: no f.

    python research/deadline_search.py --seeds 0,1,2,3,4 --beta 10 [--form hinge|sq|log]
        [--norms [--quad-warm]] [--method fixed-time-irl|adp-irl] [--with-attack] [--check]
        [--starts N] [--dt DT] [--restarts K] [--iterations N]

``--starts`` and ``--dt`` change the search's experiments per measurement and their step;
``--iterations`` caps the search (default: the protocol's 100; ``--starts 1 --iterations 1``
is the smoke test's size);
``--restarts`` restarts L-BFGS-B with a fresh memory after a failed line search.

``--with-attack`` is a diagnostic, not a learner: the search's experiments then run under
the paper's attack and disturbance, the very realisation of the claim's run.

Results of the session that wrote it: docs/results.md, "A deadline in the search's objective".
"""

import argparse
import contextlib
import dataclasses
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.experiments import protocol, runner, stages
from ptirl.experiments.scenario import Scenario, updated
from ptirl.signals import PaperAttack, PaperDisturbance, ZeroSignal
from ptirl.studies.paper.config import BASELINES, REFERENCE_NORMS, baseline_scenario, scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--norms", action="store_true", help="the references' richer basis")
    ap.add_argument("--beta", type=float, default=10.0, help="weight of the deadline term")
    ap.add_argument("--form", default="hinge", choices=["hinge", "sq", "log"])
    ap.add_argument("--method", default="pt-irl", choices=["pt-irl", *BASELINES])
    ap.add_argument(
        "--with-attack",
        action="store_true",
        help="diagnostic, not a learner: run the search's experiments under the paper's attack "
        "and disturbance (the test's own realisation), to see whether training without them is "
        "what makes the searched tails unreliable",
    )
    ap.add_argument(
        "--quad-warm",
        action="store_true",
        help="with --norms: fit the warm start on the quadratic monomials only (the norms' weights "
        "start at 0), as research/sliding_search.py --quad-warm",
    )
    ap.add_argument(
        "--starts",
        type=int,
        default=None,
        help="experiments per cost measurement (learner.search.starts; default: the protocol's 16)",
    )
    ap.add_argument(
        "--dt",
        type=float,
        default=None,
        help="RK4 step of the search's experiments (learner.search.dt; default: the "
        "protocol's 4 ms)",
    )
    ap.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="L-BFGS-B iterations at most (learner.search.iterations; default: the protocol's "
        "100; fewer for a quick try)",
    )
    ap.add_argument(
        "--restarts",
        type=int,
        default=0,
        help="restart L-BFGS-B with a fresh memory from where it stopped, up to this many times, "
        "while it stops on a failed line search (ABNORMAL) after lowering the measured cost",
    )
    ap.add_argument(
        "--check",
        action="store_true",
        help="compare the objective with protocol.closed_loop_costs on one central-difference "
        "batch at the warm start (equal bit for bit when --beta 0, and for --form log with the "
        "shipped deadline term of the same weight), then stop",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    with contextlib.ExitStack() as patches:  # what the study replaces, restored on return
        return study(args, patches)


def study(args: argparse.Namespace, patches: contextlib.ExitStack) -> int:
    """The study; its replacements of pipeline functions are entered into ``patches``."""
    DEADLINE = 2.2
    SHARE: dict = {}

    def costs_with_deadline(plant, basis, game, x0s, *, horizon, dt, r_x, **shipped):
        """``protocol.closed_loop_costs`` plus the measured deadline term (the shipped term's
        keywords, ``shipped``, are ignored: ``--beta`` and ``--form`` set this one)."""
        if args.with_attack:
            attack, disturbance = PaperAttack(), PaperDisturbance()
        else:
            attack, disturbance = ZeroSignal(plant.n_input), ZeroSignal(plant.n_disturbance)
        _, closed_loop = protocol.closed_loop_program(
            plant, basis, game, attack, disturbance, horizon, dt
        )
        X0 = protocol.start_states(x0s, plant.n_state)
        k0 = round(DEADLINE / dt)

        def inside(w):  # share of the search's starts with ‖x(T_p)‖ <= r_x
            return jnp.mean(
                jax.vmap(lambda x0: jnp.linalg.norm(closed_loop(w, x0)[0][k0]))(X0) <= r_x
            )

        SHARE["fn"] = jax.jit(inside)

        def one(w, x0):
            xs, _, J = closed_loop(w, x0)
            z = jnp.linalg.norm(xs[k0:], axis=1) / r_x
            if args.form == "log":
                return J + args.beta * jnp.sum(jnp.log1p(z * z)) * dt
            excess = jnp.maximum(z - 1.0, 0.0)
            return J + args.beta * jnp.sum(excess if args.form == "hinge" else excess**2) * dt

        batch = jax.jit(jax.vmap(lambda w: jnp.mean(jax.vmap(lambda x0: one(w, x0))(X0))))
        return lambda W: np.asarray(batch(jnp.asarray(np.atleast_2d(W))), dtype=np.float64)

    def scenario(seed, **search):
        """The ``policy-search`` scenario of ``--method`` (and ``--norms``) at ``seed``."""
        if args.method == "pt-irl":
            data = scenario_for(DEADLINE, "policy-search").model_dump()
        else:
            data = baseline_scenario(args.method, "policy-search").model_dump()
        if args.norms:
            data["basis"].update(REFERENCE_NORMS)
        if args.starts is not None:
            data["learner"]["search"]["starts"] = args.starts
        if args.dt is not None:
            data["learner"]["search"]["dt"] = args.dt
        if args.iterations is not None:
            data["learner"]["search"]["iterations"] = args.iterations
        data["learner"]["search"].update(search)
        data["seed"] = seed
        return Scenario.model_validate(data)

    if args.quad_warm:
        if not args.norms:
            raise SystemExit("--quad-warm needs --norms")
        # the full richer-basis warm start is a poor policy (its objective starts at 839 and
        # 1.2e6 at seeds 0 and 1); fit the λx = 0 value on the quadratic part, norms at 0
        _pi_warm_start = stages.pi_warm_start

        def quad_warm_start(sc, plant, bank_ctrl, res, w, bank, *, spec=None):
            data = sc.model_dump()
            data["basis"].update(norm_powers=[])
            quad = runner.build_basis(Scenario.model_validate(data), plant.n_state)
            ctrl = dataclasses.replace(bank_ctrl, basis=quad)
            wq, time_s = _pi_warm_start(
                sc, plant, ctrl, res, np.asarray(w)[: quad.size], bank, spec=spec
            )
            return np.concatenate(
                [np.asarray(wq), np.zeros(np.asarray(w).size - quad.size)]
            ), time_s

        # the quadratic-pi stage calls stages.pi_warm_start
        patches.enter_context(mock.patch.object(stages, "pi_warm_start", quad_warm_start))

    if args.restarts:
        _search = stages.measured_cost_search

        def restarting_search(measure, w0, *, maxiter, **kw):
            found = _search(measure, w0, maxiter=maxiter, **kw)
            its, evals, start = found.iterations, found.evaluations, found.start_cost
            for _ in range(args.restarts):
                stuck = found.cost >= found.start_cost  # this leg made no progress
                if stuck or not found.message.startswith("ABNORMAL") or its >= maxiter:
                    break
                before = found.cost
                found = _search(measure, found.weights, maxiter=maxiter - its, **kw)
                its, evals = its + found.iterations, evals + found.evaluations
                print(
                    f"  restart: J {before:.5g} -> {found.cost:.5g} ({found.message})", flush=True
                )
            return dataclasses.replace(
                found,
                start_weights=np.asarray(w0),
                start_cost=start,
                iterations=its,
                evaluations=evals,
            )

        patches.enter_context(mock.patch.object(stages, "measured_cost_search", restarting_search))

    if args.check:
        # the warm start's weights, unsearched (iterations = 0 before the nested schema)
        sc = scenario(0)
        prep = runner.prepare_scenario(updated(sc, {"learner": {"search": {"kind": "none"}}}))
        plant, basis, game = prep.plant, prep.basis, prep.controller.game
        x0s = protocol.sample_ball(
            16, plant.n_state, sc.learner.bank.radius, np.random.default_rng(0)
        )
        common = {"horizon": sc.learner.search.horizon, "dt": sc.learner.search.dt}
        w = np.asarray(prep.weights)
        E = sc.learner.search.step * np.eye(w.size)
        W = np.vstack([w, w + E, w - E])
        shipped = {"deadline": DEADLINE, "r_x": sc.simulation.r_x}
        if args.form == "log":  # the shipped term (protocol deadline-search)
            shipped["deadline_weight"] = args.beta
        a = protocol.closed_loop_costs(plant, basis, game, x0s, **common, **shipped)(W)
        b = costs_with_deadline(plant, basis, game, x0s, **common, r_x=sc.simulation.r_x)(W)
        print(
            f"{len(W)} weight vectors: max |difference| = {np.max(np.abs(a - b)):.3g} "
            f"(beta {args.beta:g})"
        )
        return 0

    # the policy-search stage calls stages.closed_loop_costs (and passes r_x)
    patches.enter_context(mock.patch.object(stages, "closed_loop_costs", costs_with_deadline))
    for seed in (int(s) for s in args.seeds.split(",")):
        sc = scenario(seed)
        t0 = time.perf_counter()
        try:
            res = runner.run_scenario(sc)
        except (runner.ScenarioError, runner.RunFailed) as exc:
            print(f"seed {seed}: stopped before the run: {exc}", flush=True)
            continue
        m, ps = res.metrics, res.metrics["policy_search"]
        norm = m["state_norm_at_deadline"]
        print(
            f"seed {seed} ({args.method}, beta {args.beta:g}, {args.form}, "
            f"{'norms' if args.norms else 'quad'}{', quad-warm' if args.quad_warm else ''}"
            f"{', with attack' if args.with_attack else ''}"
            f"{f', {args.starts} starts' if args.starts is not None else ''}"
            f"{f', dt {args.dt:g}' if args.dt is not None else ''}): "
            + (f"‖x(2.2)‖ = {norm:.4f}" if norm is not None else f"{res.status}: {res.reason}")
            + f", entry {m['entry_time']} s, max|u| = {m['max_abs_u']:.6f}; search objective "
            f"{ps['start_cost']:.4g} -> {ps['cost']:.4g} in {ps['iterations']} iterations "
            f"({ps['message']}); "
            f"{time.perf_counter() - t0:.0f} s; starts inside r_x at T_p: "
            f"{float(SHARE['fn'](jnp.asarray(ps['weights']))):.0%}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
