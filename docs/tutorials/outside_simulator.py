"""Drive ptirl's learning controller from your own loop: SciPy's ``solve_ivp``, zero-order hold.

ptirl's controller is a pair of pure functions, ``init(weights, stack) -> state`` and
``step(state, t, x) -> (state, output)``: it needs a measured state and a clock, nothing
else. Here the plant is integrated by SciPy's adaptive RK45 (a stand-in for any other
simulator, or for hardware) between samples; the controller's input is held over each sample
interval (zero-order hold), as a digital controller with a D/A converter would apply it.

The plant model below is written again in plain NumPy from the paper (``sec:simulation``): it
shares no code with ptirl's JAX plant, so the comparison at the end is a check of both.

Run it::

    python docs/tutorials/outside_simulator.py
"""

from __future__ import annotations

import time
from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from ptirl import (
    ControllerState,
    DecayingMultiSine,
    DesignParameters,
    Game,
    IRLController,
    PaperAttack,
    PaperDisturbance,
    PolynomialBasis,
    PredefinedTimeCritic,
    TwoLinkManipulator,
)
from ptirl.design import design
from ptirl.experiments.protocol import build_stack
from ptirl.simulate import simulate

DT = 1e-3  # sample time of the controller [s]
X0 = np.array([1.470, -1.155, 0.420, -0.315])  # the paper's nominal initial state


# --------------------------------------------------------------------------- the "other" plant


def numpy_signal(sig: DecayingMultiSine):
    """The same multi-sine as a NumPy function of a float ``t``."""
    amp, freq, phase, decay = sig.amplitudes, sig.freqs, sig.phases, sig.decay
    return lambda t: np.exp(-decay * t) * np.sum(amp * np.sin(freq * t + phase), axis=1)


ATTACK = numpy_signal(PaperAttack())
DISTURBANCE = numpy_signal(PaperDisturbance())


def manipulator_rhs(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``ẋ = f(x) + g(x)(u + a(t)) + k(x) d(t)`` of the paper's two-link arm, in NumPy."""
    q1, q2, dq1, dq2 = x
    c2, s2 = np.cos(q2), np.sin(q2)
    m11, m12, m22 = 2.70 + 0.70 * c2, 0.80 + 0.35 * c2, 0.80
    coriolis = np.array(
        [-0.35 * s2 * dq2 * dq1 - 0.35 * s2 * (dq1 + dq2) * dq2, 0.35 * s2 * dq1**2]
    )
    damping = np.array([0.12 * dq1, 0.08 * dq2])
    gravity = np.array([8.5 * np.sin(q1) + 2.6 * np.sin(q1 + q2), 2.6 * np.sin(q1 + q2)])
    torque = u + ATTACK(t) + DISTURBANCE(t) - coriolis - damping - gravity
    mass = np.array([[m11, m12], [m12, m22]])
    return np.concatenate([[dq1, dq2], np.linalg.solve(mass, torque)])


# --------------------------------------------------------------------------- the controller


def build_controller(deadline: float = 2.2) -> tuple[IRLController, ControllerState]:
    """ptirl's controller with the design's gains and a replay stack measured beforehand.

    The controller gets only what a real controller has: the known input and disturbance maps
    ``g``, ``k`` (functions of ``x``), the cost, the basis and the critic law.
    """
    res = design(DesignParameters(deadline=deadline))
    arm = TwoLinkManipulator()
    ctrl = IRLController(
        basis=PolynomialBasis(4, degrees=(2,)),
        game=Game.paper(lambda_x=res.lambda_x),
        input_map=arm.input_map,
        disturbance_map=arm.disturbance_map,
        critic=PredefinedTimeCritic.from_design(res),
        dt=DT,
        window_steps=round(res.T / DT),
    )
    w0 = jnp.asarray([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])
    # The data bank (40 windows of T = 50 ms from states in ‖x‖ <= 1, the 20 most informative
    # kept) is measured with ptirl's simulator for brevity; on a real plant you would record
    # the same windows with this very loop before switching the critic on.
    stack = build_stack(arm, ctrl, w0, k=20, n_windows=40, radius=1.0, rng=np.random.default_rng(0))
    return ctrl, ctrl.init(w0, stack)


# --------------------------------------------------------------------------- the loop


def rk4_step(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One classical RK4 step of length ``DT`` with ``u`` held."""
    k1 = manipulator_rhs(t, x, u)
    k2 = manipulator_rhs(t + DT / 2, x + DT / 2 * k1, u)
    k3 = manipulator_rhs(t + DT / 2, x + DT / 2 * k2, u)
    k4 = manipulator_rhs(t + DT, x + DT * k3, u)
    return x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def run_outside(
    ctrl: IRLController,
    state: ControllerState,
    x0: np.ndarray,
    n_steps: int,
    *,
    method: str = "RK45",
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> dict[str, np.ndarray]:
    """The plain Python loop: sample, ``step``, hold ``u``, integrate one interval, repeat.

    ``method`` is a ``solve_ivp`` method (adaptive, to ``rtol``/``atol``), or ``"rk4-step"``
    for one classical RK4 step per interval written out by hand (what ptirl's simulator does).
    """
    step = jax.jit(ctrl.step)  # compiled once; the loop itself is ordinary Python
    x = np.asarray(x0, dtype=np.float64)
    xs, us, ws = [], [], []
    for j in range(n_steps + 1):
        t = j * DT
        state, out = step(state, t, x)  # the controller sees (t, x) only
        u = np.asarray(out.u)
        xs.append(x)
        us.append(u)
        ws.append(np.asarray(state.weights))
        if j == n_steps:
            break
        if method == "rk4-step":
            x = rk4_step(t, x, u)
        else:
            sol = solve_ivp(
                manipulator_rhs, (t, t + DT), x, method=method, rtol=rtol, atol=atol, args=(u,)
            )
            x = sol.y[:, -1]
    return {"x": np.array(xs), "u": np.array(us), "weights": np.array(ws)}


def run_ptirl(ctrl: IRLController, state: ControllerState, x0: np.ndarray, n_steps: int):
    """The same controller and stack in ptirl's compiled simulator (RK4 at ``dt``)."""
    _, traj = simulate(
        TwoLinkManipulator(),
        ctrl,
        x0,
        state,
        attack=PaperAttack(),
        disturbance=PaperDisturbance(),
        t_final=n_steps * DT,
    )
    return traj


def differences(mine: dict[str, np.ndarray], traj) -> dict[str, float]:
    """Largest differences in state, input and (relative) weights between the two paths."""
    return {
        "state": float(np.max(np.abs(mine["x"] - traj.x))),
        "input": float(np.max(np.abs(mine["u"] - traj.u))),
        "weights": float(
            np.max(np.abs(mine["weights"] - traj.weights)) / np.max(np.abs(traj.weights))
        ),
    }


def main() -> None:
    n_steps = 300  # 0.3 s: the critic's fast transient and the first swing of the arm
    ctrl, state0 = build_controller()
    t0 = time.perf_counter()
    mine = run_outside(ctrl, state0, X0, n_steps)
    wall = time.perf_counter() - t0
    traj = run_ptirl(ctrl, state0, X0, n_steps)
    print(f"own loop (solve_ivp RK45, rtol 1e-10, zero-order hold), {n_steps} samples:")
    print(f"  ‖x(0.3 s)‖  = {np.linalg.norm(mine['x'][-1]):.6f}")
    print(f"  ū − max|u| = {8.0 - np.max(np.abs(mine['u'])):.1e}  (|u| < ū = 8 always)")
    print(f"  wall time   = {wall:.1f} s  (Python loop, one solve_ivp call per sample)")
    print(f"ptirl simulator (RK4, dt = 1 ms): ‖x(0.3 s)‖ = {np.linalg.norm(traj.x[-1]):.6f}")
    print()
    print("largest difference to ptirl's simulator over 0.3 s:")
    print(f"  {'critic':<9} {'own integrator':<24} {'state':>8} {'input':>8} {'weights':>8}")
    frozen = replace(ctrl, critic=None)
    traj_frozen = run_ptirl(frozen, state0, X0, n_steps)
    rows = [
        ("frozen", "solve_ivp RK45 1e-10", run_outside(frozen, state0, X0, n_steps), traj_frozen),
        (
            "frozen",
            "one RK4 step / sample",
            run_outside(frozen, state0, X0, n_steps, method="rk4-step"),
            traj_frozen,
        ),
        ("learning", "solve_ivp RK45 1e-10", mine, traj),
        (
            "learning",
            "one RK4 step / sample",
            run_outside(ctrl, state0, X0, n_steps, method="rk4-step"),
            traj,
        ),
    ]
    for critic, name, run, ref in rows:
        d = differences(run, ref)
        print(f"  {critic:<9} {name:<24} {d['state']:8.1e} {d['input']:8.1e} {d['weights']:8.1e}")
    print(
        """
With the critic frozen, the same RK4 step outside agrees to rounding, and RK45 differs by
the truncation error of ptirl's RK4 at 1 ms (about 1e-12 here). With the critic learning,
both integrators differ by about 1e-9 in the state: each implicit critic step is solved to
a relative Newton step of 1e-12, so loops whose states differ by rounding can stop after
different iterations, and the learning loop carries that on; the integrator no longer
matters at that level."""
    )


if __name__ == "__main__":
    main()
