"""Research (not shipped): the warm start's policy-iteration rounds behind an admissibility guard.

At seeds 1 and 8 the ``"quadratic-pi"`` warm start is not an admissible policy
(``research/warm_start_rounds.py``), and every run of the paper's protocols leaves Ω. This
script tries the guard that docs/results.md proposes: after each round, its policy runs
``--starts`` controlled experiments from the banks' ball (no attack, ``--horizon`` s, 4 ms
RK4 steps, starts from a generator of their own so the banks draw what they draw in the
shipped warm start). The round is accepted when every experiment stays inside the ball of
``--excursion`` × the banks' radius and ends within ``--shrink`` × its start's norm.
Otherwise the rounds stop and the last accepted weights (the scenario's W0 if none) are
the warm start. The experiments use the plant as a black box, like the policy search's: the
learner sees their states, never f. Then the protocol's claim run (nominal x0, T_p = 2.2 s,
the paper's attack and disturbance) runs as in ``ptirl reproduce``.

    python research/warm_start_guard.py --seeds 0,1,8 [--protocol warm-start|offline-pi]
        [--starts 16] [--horizon 4] [--excursion 2] [--shrink 0.5] [--w0 zero]

The results in docs/results.md were measured from W = 0 (``--w0 zero``), the paper
scenarios' start before the damping start.
"""

import argparse
import time
from unittest import mock

import jax
import jax.numpy as jnp
import numpy as np

from ptirl.experiments import protocol, runner, stages
from ptirl.experiments.scenario import updated
from ptirl.signals import ZeroSignal
from ptirl.studies.paper.config import scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="0,1,8")
    ap.add_argument("--protocol", default="warm-start", choices=["warm-start", "offline-pi"])
    ap.add_argument("--starts", type=int, default=16, help="experiments per check")
    ap.add_argument("--horizon", type=float, default=4.0, help="length of each experiment [s]")
    ap.add_argument(
        "--excursion",
        type=float,
        default=2.0,
        help="max ‖x‖ allowed, in units of the banks' radius",
    )
    ap.add_argument("--shrink", type=float, default=0.5, help="‖x(H)‖ allowed, in units of ‖x0‖")
    ap.add_argument(
        "--w0",
        choices=["zero", "damping"],
        default=None,
        help='learner.initial_weights (default: the scenario\'s, "damping"; "zero" is W = 0, '
        "the paper scenarios' start before the damping start, with which docs/results.md "
        "measured this script's first results)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    W0 = {} if args.w0 is None else {"learner": {"initial_weights": args.w0}}

    LOG: list[str] = []

    def guarded_warm_start(sc, plant, bank_ctrl, res, w, bank, *, spec=None):
        """``runner.pi_warm_start`` with each round checked before the next one is recorded."""
        lrn = sc.learner
        ws = lrn.warm_start if spec is None else spec
        warm_ctrl = runner.warm_start_controller(sc, plant, bank_ctrl, res)
        radius = ws.radius
        x0s = protocol.sample_ball(
            args.starts, plant.n_state, radius, np.random.default_rng([sc.seed, 7])
        )
        X0 = protocol.start_states(x0s, plant.n_state)
        _, closed_loop = protocol.closed_loop_program(
            plant,
            bank_ctrl.basis,
            warm_ctrl.game,
            ZeroSignal(plant.n_input),
            ZeroSignal(plant.n_disturbance),
            args.horizon,
            0.004,
        )
        states = jax.jit(jax.vmap(lambda wv, x0: closed_loop(wv, x0)[0], in_axes=(None, 0)))
        accepted, kept = jnp.asarray(w), 0
        for i in range(1, ws.rounds + 1):
            w_i, _, _ = protocol.policy_iteration(
                plant, warm_ctrl, accepted, rounds=1, radius=radius, **bank
            )
            norms = np.linalg.norm(np.asarray(states(w_i, X0)), axis=2)
            peak, end = float(np.max(norms)), norms[:, -1] / np.linalg.norm(x0s, axis=1)
            ok = bool(np.all(np.isfinite(norms))) and peak <= args.excursion * radius
            ok = ok and bool(np.all(end <= args.shrink))
            LOG.append(
                f"round {i}: max ‖x‖ {peak:.3g}, worst ‖x(H)‖/‖x0‖ {float(np.max(end)):.3g} -> "
                + ("accepted" if ok else "rejected")
            )
            if not ok:
                break
            accepted, kept = w_i, i
        LOG.append(f"warm start: round {kept} ({'W0' if kept == 0 else 'accepted'})")
        return accepted, ws.rounds * lrn.bank.windows * sc.design.window

    for seed in (int(s) for s in args.seeds.split(",")):
        LOG.clear()
        t0 = time.perf_counter()
        sc = updated(scenario_for(2.2, args.protocol, seed=seed), W0)
        # the stage of the "quadratic-pi" warm start calls stages.pi_warm_start: the guarded
        # rounds replace it for this run only
        with mock.patch.object(stages, "pi_warm_start", guarded_warm_start):
            res = runner.run_scenario(sc)
        m = res.metrics
        norm = m.get("state_norm_at_deadline")
        print(
            f"seed {seed} ({args.protocol}): "
            + (f"‖x(2.2)‖ = {norm:.4f}" if norm is not None else f"{res.status}: {res.reason}")
            + f", entry {m.get('entry_time')} s, max|u| = {m.get('max_abs_u')}; "
            f"{time.perf_counter() - t0:.0f} s",
            flush=True,
        )
        for line in LOG:
            print("  " + line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
