"""Research: how far does the model-based search's result move with the last digits of its
arithmetic? Adam (``ptirl.experiments.model_based.minimise``, the protocol's settings) on
the protocol's first-round drift model (``examples/model-based.toml``'s scenario at
``--seed``: its excitation experiments and fit), three times from the model's LQR weights:
with the gradient's intermediates stored (``remat = false``), from the start perturbed by a
relative ``--eps``, and with ``remat`` (the same objective, the gradient to rounding). For
each pair: the first iteration at which the objectives part by more than 1e-6 of their
value, how far apart the best iterates end, the best objectives and the mean of the last
ten.

    python research/search_sensitivity.py [--seed 0] [--iterations 300] [--starts 64]
        [--eps 1e-15] [--nominal-draws 1]

Results of the session that wrote it: docs/results.md, "The model-based search's gradient".
"""

import argparse
from pathlib import Path

import numpy as np

import ptirl
from ptirl.basis import PolynomialBasis
from ptirl.experiments import build
from ptirl.experiments.model_based import (
    bounded_signals,
    deadline_objective,
    drift_model,
    excitation,
    minimise,
    training_draws,
)
from ptirl.experiments.references import lqr_weights
from ptirl.experiments.scenario import updated

ROOT = Path(__file__).resolve().parent.parent


def first_model(sc):
    """The protocol's first-round drift model of scenario ``sc`` and the objective's
    ingredients, drawn as ``model_based_search`` draws them: ``(model, basis, game, draws)``."""
    built = build.build_scenario(sc)
    plant, spec = built.plant, sc.learner.search
    rng = np.random.default_rng(sc.seed)
    radius = sc.learner.bank.radius
    data = excitation(plant, spec, radius, np.asarray(built.game.u_bar), rng)
    features = PolynomialBasis(plant.n_state, degrees=tuple(spec.model_degrees))
    _, model = drift_model(
        features, plant, [(data.X, data.U)], spec, model_radius=sc.simulation.omega_radius
    )
    attacks, disturbances, _ = bounded_signals(sc, plant.n_input, plant.n_disturbance)
    draws = training_draws(
        spec, plant.n_state, radius, attacks, disturbances, rng, x0=sc.simulation.x0
    )
    return model, built.basis, built.game, draws


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--eps", type=float, default=1e-15)
    ap.add_argument(
        "--nominal-draws",
        type=int,
        default=1,
        help="training draws from the run's start (1: the protocol of the documented numbers)",
    )
    args = ap.parse_args(argv)
    sc = ptirl.load_scenario(str(ROOT / "examples" / "model-based.toml"))
    search_update = {"starts": args.starts, "nominal_draws": min(args.nominal_draws, args.starts)}
    sc = updated(sc, {"seed": args.seed, "learner": {"search": search_update}})
    spec = sc.learner.search
    model, basis, game, draws = first_model(sc)
    w0 = np.asarray(lqr_weights(model, basis, game), dtype=np.float64)
    deadline = sc.design.deadline
    horizon = round((deadline + spec.tail) / spec.dt) * spec.dt

    def search(start, remat):
        objective = deadline_objective(
            model,
            basis,
            game,
            *draws,
            horizon=horizon,
            dt=spec.dt,
            deadline=deadline,
            r_x=sc.simulation.r_x,
            deadline_weight=spec.deadline_weight,
            remat=remat,
        )
        values = []

        def recorded(w):
            v, g = objective(w)
            values.append(float(v))
            return v, g

        best = minimise(recorded, start, maxiter=args.iterations, step=spec.step)
        return best, np.array(values)

    runs = {
        "stored gradient": search(w0, False),
        f"start x (1 + {args.eps:g})": search(w0 * (1 + args.eps), False),
        "remat": search(w0, True),
    }
    (base, base_values), *_ = runs.values()
    print(f"seed {args.seed}, {args.starts} draws, {args.iterations} iterations")
    for name, (best, values) in runs.items():
        print(
            f"{name}: best objective {best.fun:.6g}, mean of the last ten {values[-10:].mean():.6g}"
        )
    for name, (best, values) in list(runs.items())[1:]:
        apart = np.abs(values - base_values) > 1e-6 * np.abs(base_values)
        first = int(np.argmax(apart)) + 1 if apart.any() else None
        print(
            f"{name} against the stored gradient: parts at iteration {first}, best iterates "
            f"{np.max(np.abs(best.x - base.x)):.3g} apart (largest weight "
            f"{np.max(np.abs(base.x)):.3g})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
