"""Bring your own plant: an inverted pendulum, from the class to the certificate.

The five steps of using ptirl on a plant of your own:

1. write the plant as a class with ``drift``, ``input_map`` and ``disturbance_map``
   (``pendulum.py``: an inverted pendulum, unstable upright);
2. write a scenario that names it as ``"module:Class"`` (``pendulum.toml``), with the
   game, the deadline and the data protocol;
3. design the gains for the deadline with :mod:`ptirl.design`;
4. run the scenario and read the results;
5. read the certificate of :mod:`ptirl.design.certificates`: which radius the theory
   guarantees by the deadline, given bounds on the residuals.

The scenario runs from the command line as well, from this folder (the plant's module must
be importable, hence ``PYTHONPATH=.``)::

    PYTHONPATH=. ptirl run pendulum.toml

Where the paper's theory needs constants of the plant that the learner does not measure
(``v_bar``, ``L_V̇``, the residual bounds), this tutorial says for each one whether it is
*estimated* (from the nominal linearisation, from samples of Ω, or from the run) or
*assumed* (a value chosen, not derived). The linearisation uses the model: it is a design
step, as computing an initial admissible policy usually is; the learner itself still never
evaluates the drift.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.linalg

from ptirl import (
    DesignParameters,
    PolynomialBasis,
    certify,
    load_plant,
    load_scenario,
    run_scenario,
)
from ptirl.design import ResidualConstants, design, mismatch_coefficients

HERE = Path(__file__).resolve().parent

# 1. The plant: loaded the way the scenario loads it, checked at the origin (f(0) = 0).
plant = load_plant("pendulum:InvertedPendulum", mass=1.0, length=1.0, damping=0.1)
A, B = plant.linearization()
print("1. plant: InvertedPendulum, linearisation eigenvalues", np.round(np.linalg.eigvals(A), 3))

# 2. The scenario, and the initial weights in it: an admissible critic V̂ = xᵀPx, with P the
#    LQR solution of the nominal linearisation (estimated from the model).
scenario = load_scenario(HERE / "pendulum.toml")
Qx = np.diag(scenario.game.Qx)
R = np.diag(scenario.game.R)
P = scipy.linalg.solve_continuous_are(A, B, Qx, R)
w_lqr = [P[0, 0], 2 * P[0, 1], P[1, 1]]  # weights of the basis x1², x1·x2, x2²
lam_P = np.linalg.eigvalsh(P)
print(
    f"2. scenario {scenario.name}: LQR weights {np.round(w_lqr, 2).tolist()},",
    f"in the TOML {scenario.learner.initial_weights}",
)

# 3. The gains for the deadline. n_basis is the critic's size (3 quadratic monomials).
params = DesignParameters.model_validate({**scenario.design.model_dump(), "n_basis": 3})
res = design(params)
print(
    f"3. design for T_p = {res.T_p:g} s: T_W = {res.T_W:.3g} s, T_X = {res.T_X:.3g} s,",
    f"λx = {res.lambda_x:.4g}, α_c = {res.alpha_c:.4g} (binding: {res.alpha_binding})",
)
print(
    f"   v_bar = {params.v_bar:g} is the paper's V̄ = 1 (assumed); the linearisation's",
    f"λ_max(P) = {lam_P[-1]:.3g} would give",
)
honest = design(params.model_copy(update={"v_bar": float(lam_P[-1])}))
print(
    f"   λx = {honest.lambda_x:.4g}: a penalty so steep that the LQR start is far from the",
    "game's optimum (measured: the first policy iteration leaves Ω at 0.09 s)",
)
print("   σ_min = 0.05 is assumed here; the run recomputes α_c from the measured stack")

# 4. Run, and read the results.
result = run_scenario(scenario)
m = result.metrics
d = result.design
if result.status != "ok":
    raise SystemExit(f"the run failed: {result.reason}")
print(
    f"4. run: status {result.status}; the stack's σ_min = {m['sigma_min']:.3g} gives",
    f"α_c = {d.alpha_c:.4g} ({d.alpha_binding})",
)
entry = m["entry_time"]
print(
    f"   ‖x(T_p)‖ = {m['state_norm_at_deadline']:.3g}; entry into r_x = {m['r_x']:g}:",
    "never" if entry is None else f"{entry:.3g} s",
    f"; max |u| = {m['max_abs_u']:.4g}",
    f"(ū = {scenario.game.u_bar[0]:g}); final ‖x‖ = {m['final_state_norm']:.2g}",
)
print("   learned weights", np.round(result.trajectory.weights[-1], 3).tolist())

# 5. The certificate (certify chains eq:Delta_W ... eq:pointwise_x). Each constant is
#    estimated (E) or assumed (A):
traj = result.trajectory
settled = traj.t >= d.T_E + d.T_W
eps_Hm = float(np.max(np.abs(traj.residual[settled])))  # E: online residual after T_E + T_W
rng = np.random.default_rng(0)
x = rng.normal(size=(4000, 2))
x *= params.r_omega * np.sqrt(rng.uniform(size=(4000, 1))) / np.linalg.norm(x, axis=1)[:, None]
basis = PolynomialBasis(2, degrees=(2,))
phi_g = float(np.max(np.linalg.norm(np.asarray(basis.jacobian(x)), ord=2, axis=(1, 2))))  # E
g_bar = k_bar = 1.0  # E: ‖g(x)‖ = ‖k(x)‖ = 1/(m l²) = 1 everywhere
p_V = 2 * float(lam_P[-1]) * params.r_omega  # E: ‖∇V*‖ <= 2 λ_max(P) r_Ω (linearisation)
c_W, c_0 = mismatch_coefficients(
    p_V,
    g_bar,
    k_bar,
    phi_g,
    eps_g=0.1,  # A: gradient error of the basis
    u_bar=scenario.game.u_bar,
    R=scenario.game.R,
    T_mat=np.diag(scenario.game.T),
    S_mat=np.diag(scenario.game.S),
    gamma_a=scenario.game.gamma_a,
    gamma_d=scenario.game.gamma_d,
    a_r=1.5,
    d_r=0.3,  # A: |a − â| <= ā, |d − d̂| <= d̄
)
constants = ResidualConstants(
    eps_Hm=eps_Hm,
    Delta_H=0.1,  # A: attack/disturbance supply bound (rem:cost_induced_fixed_time)
    c_W=c_W,
    c_0=c_0,
    b1=1.0,  # A: Young splitting weights, free
    b2=1.0,
    v_lower=float(lam_P[0]),  # E: V* >= λ_min(P) ‖x‖² (linearisation)
)
cert = certify(d, constants)
print(
    f"5. certificate with ε_Hm = {eps_Hm:.3g} (E), p_V = {p_V:.3g} (E), ∇φ bound",
    f"{phi_g:.3g} (E), c_W = {c_W:.3g}, c_0 = {c_0:.3g}:",
)
print(f"   V̄_c = {cert.Vbar_c:.3g}, W̄_c = {cert.Wbar_c:.3g}, J̄ = {cert.Jbar:.3g}")
omega = scenario.simulation.omega_radius
verdict = f"(Ω has radius {omega:g}: vacuous)" if cert.r_x >= omega else "(inside Ω)"
print(
    f"   guaranteed from T_p on: ‖x‖ <= r_x = {cert.r_x:.3g} {verdict},",
    f"‖W̃‖ <= r_W = {cert.r_W:.3g}",
)
floor = np.sqrt(2 * params.l_vdot * d.T / constants.v_lower)
print(
    f"   whatever the residuals, r_x >= √(2 L_V̇ T / v̲) = {floor:.3g}",
    f"(L_V̇ = {params.l_vdot:g}, the paper's value, assumed)",
)
for scale in (1e-2, 1e-4):
    small = ResidualConstants(
        **{
            **constants.to_dict(),
            **{k: scale * getattr(constants, k) for k in ("eps_Hm", "Delta_H", "c_W", "c_0")},
        }
    )
    print(f"   with ε_Hm, Δ_H, c_W, c_0 all × {scale:g}: r_x = {certify(d, small).r_x:.3g}")
print(f"   measured: ‖x(T_p)‖ = {m['state_norm_at_deadline']:.3g}")
