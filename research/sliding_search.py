"""Research (not shipped): the measured-cost policy search on a basis whose switching surface
comes from the deadline.

The ``policy-search`` protocol of ``ptirl reproduce`` is rerun with the critic basis swapped for
10 quadratic monomials + ‖x‖ + ‖x‖^1.5 (the references' richer basis) + cone terms of the
sliding variables ``s_i = v_i + c q_i``, ``√(s_i² + ε²) − ε`` (``PowerBasis`` with
``D_i = c_i c_iᵀ``). The slope is ``c = ln(R/r_x)/T_X``: the rate at which a state on the
surface shrinks from the bank radius R to r_x within the state phase T_X of the deadline
allocation. Everything else is the shipped protocol, and the baselines (``--method``) get the
same basis. ``--quad-warm`` fits the warm start on the quadratic monomials only; ``--factors``
adds surfaces at multiples of the slope; ``--mu`` < 1 uses a terminal surface instead;
``--adversary`` lets the saddle attacker and disturbance of the same weights act in the
search's experiments. Results of the session that wrote it: docs/results.md, "A switching
surface from the deadline in the basis".

    python research/sliding_search.py --seeds 0,1,2,3,4 [--method pt-irl|fixed-time-irl|adp-irl]
        [--quad-warm] [--slope C] [--factors 1 2] [--mu 0.75] [--powers 1.0] [--no-norms]
        [--adversary] [--starts 16] [--iterations N]

``--iterations`` caps the search (default: the protocol's 100); ``--starts 1 --iterations 1``
is the smoke test's size.
"""

import argparse
import contextlib
import dataclasses
import math
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.basis import Basis, ConcatBasis, PolynomialBasis, PowerBasis
from ptirl.experiments import build, protocol, runner, stages
from ptirl.experiments.scenario import Scenario
from ptirl.game import running_cost, saddle_policies
from ptirl.simulate import rk4_step
from ptirl.studies.paper.config import BASELINES, REFERENCE_NORMS, baseline_scenario, scenario_for


@dataclasses.dataclass(frozen=True, eq=False)
class TerminalSliding(Basis):
    """``√(s_i² + ε²) − ε`` with ``s_i = v_i + c q_i (q_i² + ε²)^((μ−1)/2)``, i = 1, 2."""

    c: float
    mu: float
    eps: float
    labels: tuple = ("ts1", "ts2")
    n_state: int = 4

    def _evaluate(self, x):
        q, v = x[:2], x[2:]
        s = v + self.c * q * (q * q + self.eps**2) ** (0.5 * (self.mu - 1.0))
        return jnp.sqrt(s * s + self.eps**2) - self.eps


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--method", default="pt-irl", choices=["pt-irl", *BASELINES])
    ap.add_argument("--slope", type=float, default=None, help="default: ln(R/r_x)/T_X at 2.2 s")
    ap.add_argument("--powers", type=float, nargs="+", default=[1.0])
    ap.add_argument("--eps", type=float, default=REFERENCE_NORMS["norm_eps"])
    ap.add_argument("--no-norms", action="store_true", help="drop ‖x‖ and ‖x‖^1.5")
    ap.add_argument("--starts", type=int, default=16, help="learner.search.starts")
    ap.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="learner.search.iterations (default: the protocol's 100; fewer for a quick try)",
    )
    ap.add_argument(
        "--quad-warm",
        action="store_true",
        help="warm start on the quadratic monomials only (the other weights start at 0)",
    )
    ap.add_argument(
        "--mu",
        type=float,
        default=1.0,
        help="surface exponent: s_i = v_i + c sig(q_i)^mu; mu < 1 is a terminal sliding surface "
        "with c = R^(1-mu)/((1-mu) T_X) (q reaches 0 from R within T_X on it)",
    )
    ap.add_argument(
        "--factors",
        type=float,
        nargs="+",
        default=[1.0],
        help="linear surfaces (mu = 1) at these multiples of the slope, two terms each",
    )
    ap.add_argument(
        "--adversary",
        action="store_true",
        help="the search's experiments run under the saddle attack â and disturbance d̂ of the "
        "same weights (g and k are known), and measure the game's ℓ = Q + U − γa²âᵀTâ − γd²d̂ᵀSd̂",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    with contextlib.ExitStack() as patches:  # what the study replaces, restored on return
        return study(args, patches)


def study(args: argparse.Namespace, patches: contextlib.ExitStack) -> int:
    """The study; its replacements of pipeline functions are entered into ``patches``."""

    base = scenario_for(2.2, "policy-search")
    T_X = runner.design_for(base.design).T_X
    R, r_x = base.learner.bank.radius, base.simulation.r_x
    if args.slope is not None:
        slope = args.slope
    elif args.mu == 1.0:
        slope = math.log(R / r_x) / T_X
    else:
        slope = R ** (1.0 - args.mu) / ((1.0 - args.mu) * T_X)
    n = 4

    parts = [PolynomialBasis(n, degrees=(2,))]
    if not args.no_norms:
        parts.append(
            PowerBasis(
                (np.eye(n),),
                powers=tuple(REFERENCE_NORMS["norm_powers"]),
                eps=args.eps,
                prefix="norm",
            )
        )
    if args.mu == 1.0:
        mats = []
        for factor in args.factors:
            for i in range(2):
                c = np.zeros(n)
                c[i], c[2 + i] = factor * slope, 1.0
                mats.append(np.outer(c, c))
        parts.append(PowerBasis(tuple(mats), powers=tuple(args.powers), eps=args.eps, prefix="s"))
    else:
        parts.append(TerminalSliding(slope, args.mu, args.eps))
    basis = ConcatBasis(*parts)
    # the factory's build_scenario calls build.build_basis
    patches.enter_context(mock.patch.object(build, "build_basis", return_value=basis))

    if args.quad_warm:
        # λx = 0's value is what the quadratic monomials represent; the full-basis warm start's
        # policies cost 4e5–3e6 on the search's starts (its cone weights are poorly determined).
        _pi_warm_start = stages.pi_warm_start
        n_quad = parts[0].size

        def quad_warm_start(sc, plant, bank_ctrl, res, w, bank, *, spec=None):
            ctrl = dataclasses.replace(bank_ctrl, basis=parts[0])
            wq, time_s = _pi_warm_start(
                sc, plant, ctrl, res, np.asarray(w)[:n_quad], bank, spec=spec
            )
            return np.concatenate([np.asarray(wq), np.zeros(basis.size - n_quad)]), time_s

        # the quadratic-pi stage calls stages.pi_warm_start
        patches.enter_context(mock.patch.object(stages, "pi_warm_start", quad_warm_start))
    print(
        f"T_X = {T_X:.4g} s, slope c = {slope:.4g} 1/s, N = {basis.size}: {basis.labels}",
        flush=True,
    )

    def game_costs(plant, basis_, game, x0s, *, horizon, dt, **deadline):
        """``protocol.closed_loop_costs`` with the saddle adversary playing in each experiment."""
        n_steps = round(horizon / dt)
        X0 = protocol.start_states(x0s, plant.n_state)

        def closed_loop(w, x0):
            def step(x, _):
                sad = saddle_policies(
                    basis_.jacobian(x).T @ w, plant.input_map(x), plant.disturbance_map(x), game
                )
                rate = running_cost(x, sad.s_u, sad.a, sad.d, game)
                x_new = rk4_step(
                    plant, 0.0, x, sad.u, dt, attack=lambda t: sad.a, disturbance=lambda t: sad.d
                )
                return x_new, rate

            _, rates = jax.lax.scan(step, x0, None, length=n_steps)
            return jnp.sum(rates) * dt

        batch = jax.jit(jax.vmap(lambda w: jnp.mean(jax.vmap(lambda x0: closed_loop(w, x0))(X0))))
        return lambda W: np.asarray(batch(jnp.asarray(np.atleast_2d(W))), dtype=np.float64)

    if args.adversary:
        # the policy-search stage calls stages.closed_loop_costs
        patches.enter_context(mock.patch.object(stages, "closed_loop_costs", game_costs))

    for seed in (int(s) for s in args.seeds.split(",")):
        if args.method == "pt-irl":
            data = scenario_for(2.2, "policy-search").model_dump()
        else:
            data = baseline_scenario(args.method, "policy-search").model_dump()
        data["learner"]["search"]["starts"] = args.starts
        if args.iterations is not None:
            data["learner"]["search"]["iterations"] = args.iterations
        data["seed"] = seed
        sc = Scenario.model_validate(data)
        t0 = time.perf_counter()
        try:
            res = runner.run_scenario(sc)
        except (runner.ScenarioError, runner.RunFailed) as exc:
            print(f"seed {seed}: stopped before the run: {exc}", flush=True)
            continue
        if not res.complete:
            print(f"seed {seed}: {res.status}: {res.reason}", flush=True)
            continue
        m, ps = res.metrics, res.metrics["policy_search"]
        print(
            f"seed {seed}: ‖x(2.2)‖ = {m['state_norm_at_deadline']:.4f}, "
            f"entry {m['entry_time']} s, max|u| = {m['max_abs_u']:.6f}, status {res.status}; "
            f"measured J {ps['start_cost']:.4g} -> {ps['cost']:.4g} in {ps['iterations']} "
            f"iterations; {time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
