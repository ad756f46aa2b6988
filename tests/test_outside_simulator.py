"""Your own simulator as the plant: ``docs/tutorials/outside_simulator.py``.

The tutorial's NumPy arm (no code shared with ptirl's plant) is a ``MeasuredPlant``: the
protocol of ``ptirl run paper-tp2.2`` measured on it gives the initial weights and the replay
stack of the protocol on ptirl's own arm (measured 1.1e-14 and 2.4e-15; asserted 1e-9). The
learning controller is then driven through ``init``/``step`` from a Python loop with
zero-order hold, the plant integrated by SciPy (RK45, rtol 1e-10) or by one hand-written RK4
step per sample, against ptirl's simulator (RK4 at dt = 1 ms). Tolerances, from the measured
differences over 0.3 s:

* critic frozen, RK4 outside: rounding (measured 2e-16 in x) -- asserted 1e-13;
* critic frozen, RK45 outside: ptirl's RK4 truncation error at 1 ms (measured 2e-12 in x,
  the same with DOP853 at rtol 1e-12, so it is RK4's error and not RK45's) -- asserted 2e-11;
* critic learning, either integrator: measured 2.5e-12 in x, 4e-11 in u, 7e-13 relative in
  W -- asserted 1e-10, 2e-9 and 1e-10 (the critic's implicit step is exact to about 1e-11;
  before it was, its stopping rule carried 1e-9 differences on, and the bounds were 1e-7,
  2e-5 and 1e-8).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent.parent / "docs" / "tutorials"))
import outside_simulator as tutorial

N_STEPS = 300


@pytest.fixture(scope="module")
def controller():
    return tutorial.build_controller()


def test_numpy_plant_matches_ptirl_plant() -> None:
    from ptirl.plants import TwoLinkManipulator
    from ptirl.signals import PaperAttack, PaperDisturbance

    arm = TwoLinkManipulator()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, u, t = rng.normal(size=4), rng.normal(size=2), float(rng.uniform(0, 3))
        ref = arm.dynamics(x, u, PaperAttack()(t), PaperDisturbance()(t))
        np.testing.assert_allclose(tutorial.manipulator_rhs(t, x, u), ref, rtol=1e-13, atol=1e-13)


@pytest.mark.slow
def test_the_protocol_on_the_outside_plant_is_the_protocol_on_ptirls_arm() -> None:
    d = tutorial.protocol_differences()
    assert d["weights"] < 1e-9 * d["scale"], d
    assert d["stack"] < 1e-9, d
    assert d["targets"] < 1e-9, d
    assert d["data_time"] == d["data_time_inside"] > 0, d


@pytest.mark.slow
def test_frozen_critic_paths_agree_to_the_integrator_error(controller) -> None:
    ctrl, state0 = controller
    frozen = replace(ctrl, critic=None)
    ref = tutorial.run_ptirl(frozen, state0, tutorial.X0, N_STEPS)
    same_step = tutorial.run_outside(frozen, state0, tutorial.X0, N_STEPS, method="rk4-step")
    adaptive = tutorial.run_outside(frozen, state0, tutorial.X0, N_STEPS)
    np.testing.assert_allclose(same_step["x"], ref.x, rtol=0, atol=1e-13)
    np.testing.assert_allclose(same_step["u"], ref.u, rtol=0, atol=1e-12)
    d = tutorial.differences(adaptive, ref)
    assert d["state"] < 2e-11, d
    assert d["input"] < 2e-10, d
    assert d["state"] > 1e-14, "RK45 and RK4 should differ by RK4's truncation error"


@pytest.mark.slow
def test_learning_controller_paths_agree(controller) -> None:
    ctrl, state0 = controller
    ref = tutorial.run_ptirl(ctrl, state0, tutorial.X0, N_STEPS)
    mine = tutorial.run_outside(ctrl, state0, tutorial.X0, N_STEPS)
    assert np.max(np.abs(ref.weights[-1] - ref.weights[0])) > 0.1  # the critic did learn
    assert np.all(np.abs(mine["u"]) < 8.0)
    d = tutorial.differences(mine, ref)
    assert d["state"] < 1e-10, d
    assert d["input"] < 2e-9, d
    assert d["weights"] < 1e-10, d
