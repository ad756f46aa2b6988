"""The simulation runs in compiled calls of a fixed length, the carry handed on, so that
Ctrl-C stops it between calls (issue 23, item 3); chained, the calls give the single scan's
trajectory bit for bit."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.experiments.run import prepare_scenario
from ptirl.experiments.scenario import load_scenario
from ptirl.simulate import chunk_length, make_simulator, simulate, to_trajectory
from test_cli_run import SMALL


def test_chunk_length_pads_less_than_one_sample_per_call() -> None:
    for n in (1, 7, 1000, 1001, 12001, 200_001):
        size = chunk_length(n)
        calls = -(-n // size)
        assert size <= 1000 or calls == 1
        assert calls * size - n < calls


@pytest.mark.slow
@pytest.mark.parametrize("chunk", [None, 333])
def test_chunked_simulation_is_the_single_scan_bit_for_bit(
    tmp_path: Path, chunk: int | None
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SMALL, encoding="utf-8")
    sc = load_scenario(str(path))
    prep = prepare_scenario(sc)
    c = prep.controller
    state0 = c.init(jnp.asarray(prep.weights), prep.stack)
    x0 = jnp.asarray(sc.simulation.x0, dtype=jnp.float64)
    n = round(sc.simulation.horizon / c.dt)
    one = make_simulator(prep.plant, c, attack=prep.attack, disturbance=prep.disturbance, n_steps=n)
    final_ref, recs = one(x0, state0)
    ref = to_trajectory(recs, c.dt)
    final, traj = simulate(
        prep.plant,
        c,
        x0,
        state0,
        attack=prep.attack,
        disturbance=prep.disturbance,
        t_final=sc.simulation.horizon,
        chunk=chunk,
    )
    assert len(traj.t) == n + 1
    for name, value in ref.arrays().items():
        assert np.array_equal(value, traj.arrays()[name]), name
    for a, b in zip(jax.tree.leaves(final_ref), jax.tree.leaves(final), strict=True):
        assert np.array_equal(a, b)
