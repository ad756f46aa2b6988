"""Research (not shipped): the best saddle policy a basis can express, found with the model.

Question: is claim 3 out of reach because no critic weights W of the basis give a policy
``u = −ū tanh(½R⁻¹Ū⁻¹ gᵀ∇φᵀW)`` with ``‖x(2.2)‖ < 0.04``, or because learning does not find
them? This script optimises W directly (closed loop from the nominal x0 under the paper's
attack and disturbance, RK4 at ``--dt`` with the input held per step, ``jax.grad`` +
L-BFGS-B), starting from the weights the shipped protocol learns. It uses f: a diagnostic
of the policy class, not a learner.

    python research/policy_class.py --protocol warm-start --objective terminal
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from ptirl.experiments import runner
from ptirl.game import control_penalty, saddle_policies, state_penalty
from ptirl.studies.paper.config import scenario_for


def parser() -> argparse.ArgumentParser:
    """The options of the command line quoted in the docstring."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--protocol", default="warm-start")
    ap.add_argument("--objective", choices=["terminal", "cost", "tail"], default="terminal")
    ap.add_argument("--dt", type=float, default=2e-3)
    ap.add_argument("--horizon", type=float, default=2.2)
    ap.add_argument("--maxiter", type=int, default=200)
    ap.add_argument("--check-horizon", type=float, default=12.0)
    ap.add_argument(
        "--ball",
        type=float,
        default=None,
        help="also charge 1e3·mean(max(0, ‖x‖ − BALL)²) over the run, so that the weights found "
        "keep the state inside the ball ‖x‖ ≤ BALL (e.g. Ω's radius 2)",
    )
    ap.add_argument(
        "--extra",
        choices=["none", "sliding", "power"],
        default="none",
        help="terms added to the quadratic basis: sliding-variable cones √(s_i²+ε²)−ε and their "
        "1.5 powers (s_i = v_i + c q_i, c = ln(‖x0‖/r_x)/T_X), or (xᵀx)^{3/4} and ‖x‖ (power)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Run the study with the options ``argv`` (default: ``sys.argv[1:]``); 0 when done."""
    args = parser().parse_args(argv)

    sc = scenario_for(2.2, args.protocol)
    prep = runner.prepare_scenario(sc)
    plant, basis, game = prep.plant, prep.basis, prep.controller.game
    attack, dist = prep.attack, prep.disturbance
    x0 = jnp.asarray(sc.simulation.x0)
    w_learned = jnp.asarray(prep.weights)
    if args.extra != "none":
        from ptirl.basis import ConcatBasis, PowerBasis

        if args.extra == "sliding":
            c = np.log(np.linalg.norm(np.asarray(x0)) / sc.simulation.r_x) / prep.design.T_X
            mats = []
            for i in range(2):
                sv = np.zeros(4)
                sv[2 + i], sv[i] = 1.0, c
                mats.append(np.outer(sv, sv))
            extra = PowerBasis(tuple(mats), powers=(1.0, 1.5), eps=0.03, prefix="s")
        else:
            extra = PowerBasis((np.eye(4),), powers=(1.0, 1.5), eps=0.03, prefix="n")
        basis = ConcatBasis(basis, extra)
        w_learned = jnp.concatenate([w_learned, jnp.zeros(extra.size)])
    h = args.dt

    def policy(w, x):
        grad_v = basis.jacobian(x).T @ w
        return saddle_policies(grad_v, plant.input_map(x), plant.disturbance_map(x), game).u

    def closed_loop(w, horizon):
        n = round(horizon / h)

        def step(carry, _):
            x, t = carry
            u = policy(w, x)
            f = lambda x_, t_: plant.dynamics(x_, u, attack(t_), dist(t_))  # noqa: E731
            k1 = f(x, t)
            k2 = f(x + 0.5 * h * k1, t + 0.5 * h)
            k3 = f(x + 0.5 * h * k2, t + 0.5 * h)
            k4 = f(x + h * k3, t + h)
            x_new = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            return (x_new, t + h), (x_new, u)

        _, (xs, us) = jax.lax.scan(step, (x0, 0.0), None, length=n)
        return jnp.concatenate([x0[None], xs]), us

    def loss(w):
        xs, us = closed_loop(w, args.horizon)
        if args.ball is None:
            return objective(xs, us)
        excess = jnp.maximum(0.0, jnp.linalg.norm(xs, axis=1) - args.ball)
        return objective(xs, us) + 1e3 * jnp.mean(excess**2)

    def objective(xs, us):
        if args.objective == "terminal":
            return jnp.log(jnp.sum(xs[-1] ** 2) + 1e-12)
        if args.objective == "tail":  # stay small from 2.0 s to the horizon
            i0 = round(2.0 / h)
            return jnp.log(jnp.mean(jnp.sum(xs[i0:] ** 2, axis=1)) + 1e-12)
        rate = state_penalty(xs[:-1], game) + control_penalty(us, game)
        return jnp.sum(rate) * h

    vg = jax.jit(jax.value_and_grad(loss))
    check = jax.jit(lambda w: closed_loop(w, args.check_horizon)[0])

    def report(tag, w):
        xs = np.asarray(check(w))
        nrm = np.linalg.norm(xs, axis=1)
        t = np.arange(len(nrm)) * h
        print(
            f"{tag}: ‖x(2.2)‖ = {nrm[round(2.2 / h)]:.4g}, "
            f"entry {runner.entry_time(t, nrm, 0.04)}, "
            f"max‖x‖ {nrm.max():.3g}, loss {float(vg(w)[0]):.4g}"
        )

    report("learned", w_learned)
    t0 = time.perf_counter()
    sol = scipy.optimize.minimize(
        lambda v: tuple(np.asarray(a, dtype=float) for a in vg(jnp.asarray(v))),
        np.asarray(w_learned),
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": args.maxiter},
    )
    w_opt = jnp.asarray(sol.x)
    print(f"L-BFGS-B: {sol.nit} iterations, {sol.message}, {time.perf_counter() - t0:.0f} s")
    report("optimised", w_opt)
    print("W learned  ", np.round(np.asarray(w_learned), 3))
    print("W optimised", np.round(np.asarray(w_opt), 3))
    print("labels     ", " ".join(basis.labels))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
