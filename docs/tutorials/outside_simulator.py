"""Your own simulator as the plant: ptirl's data protocol on it, then the controller in your loop.

A plant ptirl cannot integrate (another simulator, a Python model, anything that can be set
to a state and stepped) is a :class:`ptirl.plants.host.MeasuredPlant`: ptirl *measures* it,
one sample at a time, ``x(t + dt) = measure(x, v, d, dt)`` with the input ``v = u + a`` and
the disturbance ``d`` held over the sample, and it gives the known maps ``g``, ``k`` as
numbers. ``prepare_scenario(scenario, plant=...)`` then runs the very protocol of
``ptirl run`` on it: the data bank, the warm start's policy iteration and the stack selection
(here, the paper's ``offline-pi`` protocol). The learner never gets a drift, and this plant
has none to give.

The plant below is the paper's arm (``sec:simulation``) written again in plain NumPy: it
shares no code with ptirl's JAX plant, and its own integrator (one RK4 step per sample) is in
``measure``. The protocol's results are compared with ptirl's own arm. Then the learning
controller is driven from a plain Python loop around SciPy's ``solve_ivp`` (zero-order hold),
as a digital controller with a D/A converter would apply it, and compared with ptirl's
compiled simulator.

Run it::

    python docs/tutorials/outside_simulator.py
"""

from __future__ import annotations

import time
from dataclasses import replace

import jax
import numpy as np
from scipy.integrate import solve_ivp

from ptirl import (
    BUILTIN,
    ControllerState,
    DecayingMultiSine,
    IRLController,
    PaperAttack,
    PaperDisturbance,
    TwoLinkManipulator,
    prepare_scenario,
    run_prepared,
)
from ptirl.plants.host import MeasuredPlant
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


def mass_inverse(x: np.ndarray) -> np.ndarray:
    """``M(q)⁻¹`` of the paper's arm for states ``x`` (..., 4): shape (..., 2, 2)."""
    c2 = np.cos(x[..., 1])
    m11, m12, m22 = 2.70 + 0.70 * c2, 0.80 + 0.35 * c2, 0.80 + 0.0 * c2
    det = m11 * m22 - m12 * m12
    return (
        np.stack([np.stack([m22, -m12], -1), np.stack([-m12, m11], -1)], -2) / det[..., None, None]
    )


def arm_rates(x: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """``ẋ`` of the paper's arm under joint torques (``u + a + d``), over leading axes."""
    q1, q2, dq1, dq2 = np.moveaxis(x, -1, 0)
    s2 = np.sin(q2)
    coriolis = np.stack(
        [-0.35 * s2 * dq2 * dq1 - 0.35 * s2 * (dq1 + dq2) * dq2, 0.35 * s2 * dq1**2], -1
    )
    damping = np.stack([0.12 * dq1, 0.08 * dq2], -1)
    g12 = 2.6 * np.sin(q1 + q2)
    gravity = np.stack([8.5 * np.sin(q1) + g12, g12], -1)
    qdd = np.einsum("...ij,...j->...i", mass_inverse(x), torque - coriolis - damping - gravity)
    return np.concatenate([x[..., 2:], qdd], axis=-1)


def manipulator_rhs(t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``ẋ = f(x) + g(x)(u + a(t)) + k(x) d(t)``: the arm under the paper's signals at ``t``."""
    return arm_rates(x, u + ATTACK(t) + DISTURBANCE(t))


class OutsideArm(MeasuredPlant):
    """The NumPy arm as a measured plant: set to ``x``, torques ``v + d`` held, one RK4 step.

    ``batched``: ``measure`` and the maps take a whole batch of states at once (the protocol
    measures its windows of a bank together).
    """

    n_state, n_input, n_disturbance = 4, 2, 2
    batched = True

    def measure(self, x: np.ndarray, v: np.ndarray, d: np.ndarray, dt: float) -> np.ndarray:
        torque = v + d  # the torque disturbance enters like the input
        k1 = arm_rates(x, torque)
        k2 = arm_rates(x + dt / 2 * k1, torque)
        k3 = arm_rates(x + dt / 2 * k2, torque)
        k4 = arm_rates(x + dt * k3, torque)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def known_input_map(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros((*x.shape[:-1], 2, 2)), mass_inverse(x)], axis=-2)

    def known_disturbance_map(self, x: np.ndarray) -> np.ndarray:
        return self.known_input_map(x)


# --------------------------------------------------------------------------- the controller


def build_controller(deadline: float = 2.2) -> tuple[IRLController, ControllerState]:
    """ptirl's controller with the design's gains, its replay stack and initial weights
    measured on the outside plant by the protocol of ``ptirl run`` (``paper-tp2.2``).

    The controller gets only what a real controller has: the known maps ``g``, ``k`` (from the
    outside plant, as numbers), the cost, the basis and the critic law.
    """
    prep = prepare_scenario(BUILTIN[f"paper-tp{deadline:g}"], plant=OutsideArm())
    return prep.controller, prep.controller.init(prep.weights, prep.stack)


def protocol_differences(deadline: float = 2.2, *, run: bool = False) -> dict[str, float]:
    """The protocol on the outside plant against ``ptirl run``'s on ptirl's own arm: largest
    differences in the initial weights of the run and in the replay stack, and the plant
    time each spent; with ``run``, also the 12 s runs of both (the outside plant holds the
    paper's attack and disturbance over each sample, ptirl's RK4 evaluates them at its
    stages): the weights at the end, and the largest differences along the way."""
    sc = BUILTIN[f"paper-tp{deadline:g}"]
    outside = prepare_scenario(sc, plant=OutsideArm())
    inside = prepare_scenario(sc)
    out = {
        "weights": float(np.max(np.abs(outside.weights - inside.weights))),
        "stack": float(np.max(np.abs(np.asarray(outside.stack.omega) - inside.stack.omega))),
        "targets": float(np.max(np.abs(np.asarray(outside.stack.target) - inside.stack.target))),
        "scale": float(np.max(np.abs(inside.weights))),
        "data_time": outside.data_time,
        "data_time_inside": inside.data_time,
    }
    if run:
        mine, ref = run_prepared(outside).trajectory, run_prepared(inside).trajectory
        out["final_weights"] = float(np.max(np.abs(mine.weights[-1] - ref.weights[-1])))
        out["run_weights"] = float(np.max(np.abs(mine.weights - ref.weights)))
        out["run_state"] = float(np.max(np.abs(mine.x - ref.x)))
    return out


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
    p = protocol_differences(run=True)
    print("the paper's protocol (`ptirl run paper-tp2.2`'s) measured on the outside plant,")
    print("against the same protocol on ptirl's own arm:")
    print(f"  plant time before t = 0: {p['data_time']:.1f} s ({p['data_time_inside']:.1f} s)")
    print(f"  initial weights of the run: largest difference {p['weights']:.1e},", end=" ")
    print(f"max |W| = {p['scale']:.3g}")
    print(f"  replay stack: regressors {p['stack']:.1e}, targets {p['targets']:.1e}")
    print("  the 12 s run under the paper's signals (held over each sample outside):")
    print(f"    weights at 12 s: largest difference {p['final_weights']:.1e}")
    print(f"    along the run: weights {p['run_weights']:.1e}, state {p['run_state']:.1e}")
    print()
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
the truncation error of ptirl's RK4 at 1 ms (about 1e-12 here). With the critic learning the
differences stay at that level: each implicit critic step is solved to about 1e-11 of its
minimiser (docs/results.md, "The critic's implicit step"), so the learning loop does not
amplify them."""
    )


if __name__ == "__main__":
    main()
