"""Research (not shipped): quadratic critic + sliding-variable cone terms for claim 3.

The basis of the built-in scenario is swapped for 10 quadratic monomials plus
``PowerBasis`` terms of the sliding variables ``s_i = v_i + c q_i`` (``c`` from the deadline:
``ln(‖x0‖/r_x)/T_X`` unless ``--slope``), optionally the full norm; ``--relative`` weights the
bank windows by ``1/max(|c_i|, floor)`` (relative Bellman error), ``--logfrac`` draws that share
of the bank starts at log-uniform radii. ``--learn-from 100`` freezes the policy after the
offline rounds. ``--no-sliding`` drops the sliding terms, ``--full`` adds the full norm,
``--qcones`` the position norms, ``--onpolicy`` starts that share of the policy-iteration bank
on closed-loop paths of the current policy, ``--pi-k`` enlarges the PI stacks. Results of the
session that wrote it: docs/results.md, "Is claim 3 reachable".

    python research/claim3_sliding.py --learn-from 100 --relative 0.05 --logfrac 0.5 --full
"""

import argparse
import contextlib
import math
import time
from unittest import mock

import numpy as np

from ptirl.basis import ConcatBasis, PolynomialBasis, PowerBasis
from ptirl.experiments import build, protocol, runner
from ptirl.experiments.scenario import BUILTIN, Scenario


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--deadline", type=float, default=2.2)
    ap.add_argument("--slope", type=float, default=None, help="default: ln(R/r_x)/T_X")
    ap.add_argument("--eps", type=float, default=0.03)
    ap.add_argument("--powers", type=float, nargs="+", default=[1.0])
    ap.add_argument("--full", action="store_true", help="also the full sliding norm")
    ap.add_argument("--qcones", action="store_true", help="also the position norms |q_i|")
    ap.add_argument("--pi", type=int, default=3)
    ap.add_argument("--ws", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--probe", type=float, default=4.0, help="probe amplitude [N·m] (input units)")
    ap.add_argument("--radius", type=float, default=2.0)
    ap.add_argument("--learn-from", type=float, default=0.0)
    ap.add_argument(
        "--relative", type=float, default=0.0, help="floor of |c| in 1/|c| weights; 0: off"
    )
    ap.add_argument(
        "--logfrac", type=float, default=0.0, help="share of bank starts log-uniform in r"
    )
    ap.add_argument("--rmin", type=float, default=0.01)
    ap.add_argument("--degrees", type=int, nargs="+", default=[2])
    ap.add_argument("--no-sliding", action="store_true", help="drop the sliding-variable terms")
    ap.add_argument(
        "--onpolicy", type=float, default=0.0, help="share of PI bank starts on closed-loop paths"
    )
    ap.add_argument("--path-time", type=float, default=3.0, help="length of those paths [s]")
    ap.add_argument("--pi-k", type=int, default=0, help="stack size of the PI rounds (0: k)")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)
    with contextlib.ExitStack() as patches:  # what the study replaces, restored on return
        return study(args, patches)


def study(args: argparse.Namespace, patches: contextlib.ExitStack) -> int:
    """The study; its replacements of pipeline functions are entered into ``patches``."""
    # protocol's own functions are replaced (its policy iteration, the warm start's and the
    # offline rounds', calls them); the bank stage keeps the shipped ones it imported
    _sample = protocol.sample_ball

    def sample_ball(n, dim, radius, rng):
        x = _sample(n, dim, radius, rng)
        m = round(args.logfrac * n)
        if m:
            z = rng.standard_normal((m, dim))
            z /= np.linalg.norm(z, axis=1, keepdims=True)
            r = np.exp(rng.uniform(np.log(args.rmin), np.log(radius), size=(m, 1)))
            x[:m] = z * r
        return x

    patches.enter_context(mock.patch.object(protocol, "sample_ball", sample_ball))
    _select = protocol.select_informative

    def select_informative(omega, target, k):
        if args.relative > 0:
            import jax.numpy as jnp

            scale = 1.0 / jnp.maximum(jnp.abs(target), args.relative)
            scale = scale / jnp.median(scale)
            omega = omega * scale[:, None]
            target = target * scale
        return _select(omega, target, k)

    patches.enter_context(mock.patch.object(protocol, "select_informative", select_informative))

    _build_stack = protocol.build_stack

    def build_stack(plant, controller, weights, *, k, n_windows, radius, rng):
        """PI rounds only (runner keeps its own reference): on-policy starts, bigger stacks."""
        import dataclasses

        import jax
        import jax.numpy as jnp

        from ptirl.signals import ZeroSignal
        from ptirl.simulate import make_simulator

        k_eff = args.pi_k or k
        m = round(args.onpolicy * n_windows)
        if not m:
            return _build_stack(
                plant, controller, weights, k=k_eff, n_windows=n_windows, radius=radius, rng=rng
            )
        frozen = dataclasses.replace(controller, critic=None, recording="none", probe=None)
        n_steps = round(args.path_time / controller.dt)
        run = make_simulator(
            plant,
            frozen,
            attack=ZeroSignal(plant.n_input),
            disturbance=ZeroSignal(plant.n_disturbance),
            n_steps=n_steps,
        )
        starts = _sample(40, plant.n_state, radius, rng)
        state0 = frozen.init(jnp.asarray(weights), k=1)
        paths = np.asarray(jax.jit(jax.vmap(lambda x0: run(x0, state0)[1].x))(jnp.asarray(starts)))
        pick_p = rng.integers(0, paths.shape[0], size=m)
        pick_t = rng.integers(0, n_steps, size=m)
        x_path = paths[pick_p, pick_t]
        ok = np.linalg.norm(x_path, axis=1) < radius
        x0s = np.concatenate([x_path[ok], sample_ball(n_windows - int(ok.sum()), 4, radius, rng)])
        omega, target = protocol.collect_bank(plant, controller, weights, x0s)
        return select_informative(omega, target, k_eff)

    patches.enter_context(mock.patch.object(protocol, "build_stack", build_stack))

    base = BUILTIN[f"paper-tp{args.deadline:g}"].model_dump()
    base["seed"] = args.seed
    base["learner"].update(
        policy_iterations=args.pi,
        probe_amplitude=args.probe,
        learn_from=args.learn_from,
    )
    base["learner"]["warm_start"]["rounds"] = args.ws
    base["learner"]["bank"]["radius"] = args.radius
    sc = Scenario.model_validate(base)
    res = runner.design_for(sc.design)
    radius = float(np.linalg.norm(sc.simulation.x0))
    slope = args.slope if args.slope is not None else math.log(radius / sc.simulation.r_x) / res.T_X
    n = 4
    mats = []
    for i in range(0 if args.no_sliding else 2):
        s_vec = np.zeros(n)
        s_vec[2 + i] = 1.0
        s_vec[i] = slope
        mats.append(np.outer(s_vec, s_vec))
    if args.qcones:
        for i in range(2):
            e = np.zeros(n)
            e[i] = 1.0
            mats.append(np.outer(e, e))
    if args.full:
        mats.append(np.eye(n))
    extra = PowerBasis(tuple(mats), powers=tuple(args.powers), eps=args.eps, prefix="s")
    basis = ConcatBasis(PolynomialBasis(n, degrees=tuple(args.degrees)), extra)
    # the factory's build_scenario calls build.build_basis
    patches.enter_context(mock.patch.object(build, "build_basis", return_value=basis))
    print(f"T_X = {res.T_X:.3f}  slope = {slope:.3f}  N = {basis.size}")
    t0 = time.perf_counter()
    r = runner.run_scenario(sc)
    m = r.metrics
    print(
        f"status={r.status} |x(Tp)|={m.get('state_norm_at_deadline')} entry={m.get('entry_time')} "
        f"max|u|={m.get('max_abs_u')} smin={m.get('stack_sigma_min', None)} "
        f"[{time.perf_counter() - t0:.0f} s]"
    )
    traj = r.trajectory
    print("labels", basis.labels[-len(extra.labels) :])
    print("W(0)  extra", np.round(np.asarray(traj.weights[0])[-len(extra.labels) :], 3))
    print("W(end) extra", np.round(np.asarray(traj.weights[-1])[-len(extra.labels) :], 3))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
