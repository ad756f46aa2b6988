"""What the benchmarks share: the paper's controller at its sizes (``paper-tp2.2``: N = 10,
k = 200) with a stable fixed start ``w0`` and a replay stack from 600 windows under it, so
that every timed loop runs the whole horizon (the default protocol's outcome is not what is
timed), the median of repeated timings, and the machine header and output of a report."""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ptirl import BUILTIN, DesignResult, IRLController, PaperAttack, PaperDisturbance, Scenario
from ptirl.experiments import runner as R
from ptirl.experiments.protocol import build_stack
from ptirl.learner import ReplayStack
from ptirl.plants import ControlAffinePlant
from ptirl.simulate import make_simulator


@dataclass(frozen=True)
class PaperController:
    scenario: Scenario
    plant: ControlAffinePlant
    design: DesignResult
    controller: IRLController
    w0: jnp.ndarray
    stack: ReplayStack

    def records(self, n_samples: int) -> Any:
        """The per-sample records (``ptirl.simulate.StepRecord``) of ``n_samples`` samples of
        the closed loop from the scenario's x0 under the paper's attack and disturbance,
        starting from ``w0`` and the stack."""
        run = make_simulator(
            self.plant,
            self.controller,
            attack=PaperAttack(),
            disturbance=PaperDisturbance(),
            n_steps=n_samples - 1,
        )
        state0 = self.controller.init(self.w0, self.stack)
        return run(jnp.asarray(self.scenario.simulation.x0), state0)[1]


def paper_controller(name: str = "paper-tp2.2") -> PaperController:
    """The built-in scenario ``name``'s plant, design and controller, a fixed stable start and
    its stack."""
    sc = BUILTIN[name]
    plant = R.build_plant(sc)
    basis = R.build_basis(sc, plant.n_state)
    res = R.design_for(sc.design, n_basis=basis.size)
    game = R.build_game(sc, plant, res.lambda_x)
    dt = sc.simulation.dt
    ctrl = IRLController(
        basis=basis,
        game=game,
        input_map=plant.input_map,
        disturbance_map=plant.disturbance_map,
        critic=R.build_critic(sc, res),
        dt=dt,
        window_steps=round(sc.design.window / dt),
    )
    w0 = jnp.asarray([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])
    stack = build_stack(
        plant,
        ctrl,
        w0,
        k=sc.design.stack_size,
        n_windows=600,
        radius=1.0,
        rng=np.random.default_rng(0),
    )
    return PaperController(sc, plant, res, ctrl, w0, stack)


def median_seconds(fn: Callable[[], Any], repeat: int) -> float:
    """The median wall time of ``repeat`` calls of ``fn`` [s]."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def step_arguments(doc: str, steps: int) -> argparse.Namespace:
    """``--steps`` (default ``steps``), ``--repeat`` (3), ``--json FILE`` and ``--pin CPU``,
    parsed; with ``--pin`` the process runs on that CPU from here on (:func:`pin`)."""
    return parse_pinned(step_parser(doc, steps))


def step_parser(doc: str, steps: int) -> argparse.ArgumentParser:
    """The parser of :func:`step_arguments` before ``--pin``, for a benchmark that adds its
    own options (then :func:`parse_pinned`)."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--steps", type=int, default=steps)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    return ap


def parse_pinned(ap: argparse.ArgumentParser) -> argparse.Namespace:
    """``ap`` with ``--pin CPU`` added, parsed; with ``--pin`` the process runs on that CPU
    from here on (:func:`pin`)."""
    ap.add_argument(
        "--pin",
        type=int,
        default=None,
        metavar="CPU",
        help="run every thread on this CPU, as a real-time loop is run (Linux; what "
        "`taskset -c CPU` does from outside)",
    )
    args = ap.parse_args()
    if args.pin is not None:
        pin(args.pin)
    return args


def pin(cpu: int) -> None:
    """Every thread of this process, and the threads they start later (JAX's CPU runtime
    starts its pool at the first computation), on ``cpu``."""
    for tid in os.listdir("/proc/self/task"):
        os.sched_setaffinity(int(tid), {cpu})


def machine() -> dict[str, Any]:
    """The machine, device and JAX version a report was measured with."""
    return {
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "device": str(jax.devices()[0]),
        "cpus": ",".join(map(str, sorted(os.sched_getaffinity(0)))),
        "jax": jax.__version__,
    }


def report_out(report: dict[str, Any], path: Path | None) -> None:
    """Print ``report`` a line per key (floats to 4 digits) and write it as JSON to ``path``."""
    width = max(map(len, report)) + 2
    for key, value in report.items():
        print(
            f"{key:{width}s}{value:.4g}" if isinstance(value, float) else f"{key:{width}s}{value}"
        )
    if path is not None:
        path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
