"""Koopman/EDMD warm start: an admissible initial policy and critic from data (App. B).

The paper's learner needs an admissible initial policy ``u_{c,0} ∈ Ψ(Ω)``
(Definition ``def:admissible_secure_policy``). Its appendix B
(``app:koopman_warm_start``) builds one from measured data alone:

1. choose a lifting ``z = ψ(x)`` with ``ψ(0) = 0`` that contains the state, ``x = C_x z``
   (:class:`Lifting`);
2. excite the plant with a bounded input and record ``(x, u)``
   (:func:`collect_excitation_data`): only dimensions and measurements are used, never the
   maps ``f``, ``g``, ``k``;
3. identify a lifted linear predictor ``ż = A_K z + B_K u + ε_K`` by EDMD with control
   (Williams et al. 2015; Korda & Mezić 2018) and regularised least squares
   (:func:`fit_edmd`);
4. design ``u = K_K z`` on the lifted model (:func:`lifted_lqr`) and check App. B's
   conditions on ``Ω`` (:func:`certify`): the Lyapunov equation
   ``(A_K + B_K K_K)ᵀP + P(A_K + B_K K_K) = −Q``, ``K_K ψ(x) ∈ U`` on ``Ω`` (scaling
   ``K_K`` if needed), ``‖ε_K‖ ≤ c_K ‖z‖`` and ``2‖P‖c_K < λ_min(Q)``. Then
   ``V_K = zᵀPz`` satisfies ``V̇_K ≤ −[λ_min(Q) − 2‖P‖c_K]‖z‖² < 0``;
5. hand the learner its start (:func:`warm_start_weights`, :func:`warm_start_policy`).

:func:`koopman_warm_start` chains the steps. The checks are *empirical*: the constraint is
checked on a dense sample of ``Ω`` and ``c_K`` is the largest ratio observed on held-out
data, so a certificate that ``holds`` is a sampled certificate, not a proof; one that does
not hold is reported as such and the warm start is refused unless the caller asks to
proceed without it.

Numerical choices where the paper is silent (each configurable):

* **Continuous-time model.** The data are sampled with the input held over each interval
  (zero-order hold, as a digital actuator and ptirl's simulator apply it). EDMD fits the
  discrete map ``z_{k+1} ≈ A_d z_k + B_d u_k`` and the continuous model is its exact ZOH
  inverse, ``[[A_K, B_K], [0, 0]] = log([[A_d, B_d], [0, I]]) / dt`` (principal matrix
  logarithm). For a linear plant with the identity lifting this recovers ``(A, B)`` to
  rounding error, whereas central differences of ``ψ(x(t))`` carry an ``O(dt²)`` bias and an
  ``O(dt)`` error at every input jump.
* **Regularisation.** Ridge on the mean one-step loss:
  ``min (1/K) Σ_k ‖z_{k+1} − A_d z_k − B_d u_k‖² + λ ‖[A_d B_d]‖²_F`` (``K`` samples), solved
  as an augmented least-squares problem (no normal equations), ``λ = 1e-10`` by default. Its
  bias in ``A_K`` is ``O(λ / (σ_min² dt))`` (about ``1e-7`` on the linear test), so the
  exact-recovery check uses ``λ = 0``.
* **Extra rows.** ``closure="edmd"`` fits every row (Korda–Mezić). For control-affine plants
  the lifted observables evolve bilinearly, ``ψ̇_e = ∇ψ_e(x)(f + g u)`` (Bruder et al. 2021,
  cited in App. B); the fitted rows then carry a spurious input gain ``B_e ≠ 0`` and
  spurious unstable modes. On the manipulator with cubic monomials (``Ω = {‖x‖ ≤ 1}``)
  ``max |B_e| ≈ 3.3`` and ``max Re λ(A_K) ≈ 1.1``; the lifted LQR spent its authority on
  these modes, the constraint scaling fell to ``s ≈ 0.02`` and the scaled lifted loop was
  unstable. ``closure="carleman"`` fits only the state rows and closes the polynomial
  observables by the chain rule on the identified linear part (``B_e = 0``), see
  :func:`fit_edmd`.
* **Residual.** ``ε_K`` is estimated from the discrete one-step error
  ``e_k = z_{k+1} − A_d z_k − B_d u_k``: if ``ż = A_K z + B_K u + ε`` with ``u`` held, then
  ``e_k = ∫_0^dt e^{A_K(dt−s)} ε(t_k + s) ds``, so ``ε̄_k = Γ⁻¹ e_k`` with
  ``Γ = ∫_0^dt e^{A_K s} ds`` is a weighted average of ``ε`` over the interval (exact when ``ε``
  is constant on it). ``c_K`` is the largest ``‖ε̄_k‖ / min(‖z_k‖, ‖z_{k+1}‖)`` over held-out
  transitions starting in ``Ω``. By default the held-out data are closed-loop trajectories
  under the warm-start policy: App. B's bound is used along ``u = K_K z``, and under an
  independent excitation the ratio is unbounded near ``z = 0`` unless ``B_K`` equals the
  true input map.
* **Lyapunov weight.** Only ``λ_min(Q)/‖P‖`` matters, so :func:`certify` solves the Lyapunov
  equation for ``Q = I`` and for the policy cost ``Q = Q_z + K_sᵀRK_s`` and keeps the larger
  ratio (a user ``Q`` may be passed instead). The critic's initial weights always come from
  the policy-cost solution: the lifted quadratic cost-to-go of the applied gain.
* **Saturation outside the checked set.** :func:`warm_start_policy` applies ``K_s ψ(x)``
  exactly while ``|v_j| ≤ β ū_j`` (``β = 1 − constraint_margin``, which the constraint check
  guarantees on the sampled ``Ω``) and a C¹ ``tanh`` knee above it, so ``|u_j| < ū_j``
  everywhere, also outside ``Ω``.
* **Default lifting.** :func:`koopman_warm_start` defaults to the identity lifting. On the
  manipulator (``ū = 8``, paper weights, ``Ω = {‖x‖ ≤ 1}``, 40 fitting trajectories of 1 s) a
  cubic polynomial lifting with the Carleman closure predicts better (held-out one-step
  error relative to the one-step motion 0.032 against 0.124) and gives an equally good
  closed loop, but its certificate cannot hold: along ``u = K_K z`` the observables see the
  unmodelled ``∇ψ_e(x) g(x) K_K z``, so ``c_K ≈ 27`` against an allowed
  ``λ_min(Q)/(2‖P‖) ≈ 3.5e-4``. The identity lifting's certificate failed there too
  (``c_K ≈ 1.4 > 0.28``) but held on ``Ω = {‖x‖ ≤ 0.3}`` (``c_K ≈ 0.18 < 0.32``), and its
  ``ψᵀPψ`` is exactly quadratic, so a quadratic critic basis takes it without residual.

The steps live in :mod:`~ptirl.warmstart.lifting`, :mod:`~ptirl.warmstart.data`,
:mod:`~ptirl.warmstart.edmd` and :mod:`~ptirl.warmstart.certificate`; this module chains
them (:func:`koopman_warm_start`) and re-exports their public names.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, final

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split

from ptirl._checks import check_int, check_positive, check_real
from ptirl.basis import Basis
from ptirl.game import Game
from ptirl.plants.base import ControlAffinePlant
from ptirl.warmstart.certificate import (
    Certificate,
    GainScaling,
    LiftedLQR,
    WeightFit,
    certify,
    lifted_lqr,
    lyapunov_solve,
    scale_gain,
    warm_start_policy,
    warm_start_weights,
)
from ptirl.warmstart.checks import Policy, sample_ball
from ptirl.warmstart.data import ExcitationData, closed_loop_rollout, collect_excitation_data
from ptirl.warmstart.edmd import KoopmanModel, PredictionStats, fit_edmd
from ptirl.warmstart.lifting import Lifting

__all__ = [
    "Certificate",
    "CertificateError",
    "ExcitationData",
    "GainScaling",
    "KoopmanModel",
    "LiftedLQR",
    "Lifting",
    "PredictionStats",
    "WarmStart",
    "WeightFit",
    "certify",
    "closed_loop_rollout",
    "collect_excitation_data",
    "fit_edmd",
    "koopman_warm_start",
    "lifted_lqr",
    "sample_ball",
    "scale_gain",
    "warm_start_policy",
    "warm_start_weights",
]


@final
@dataclasses.dataclass(frozen=True, eq=False)
class WarmStart:
    """A Koopman warm start: critic weights, admissible policy and the evidence behind them.

    Attributes
    ----------
    weights : (N_critic,) array
        Initial critic weights (``Wᵀφ ≈ ψᵀP_Vψ``, ``P_V`` the lifted cost-to-go of the
        applied gain).
    weight_fit : WeightFit
    policy : callable
        ``x ↦ u`` (:func:`warm_start_policy`), JAX-traceable, ``|u_j| < ū_j``.
    model : KoopmanModel
    lqr : LiftedLQR
    scaling : GainScaling
    certificate : Certificate
    prediction : PredictionStats
        One-step prediction on held-out excitation trajectories.
    residual : PredictionStats
        The data that gave ``c_K`` (held-out closed-loop or excitation trajectories, restricted
        to ``‖x‖ ≤ omega_radius``).
    residual_data : str
        ``"closed_loop"`` or ``"excitation"``.
    data : ExcitationData
        The fitting data.
    data_time : float
        Total plant time used [s]: fitting, held-out excitation and (for
        ``residual_data = "closed_loop"``) closed-loop validation trajectories. The caller
        charges it to the informativity budget ``T_E`` (``eq:deadline_allocation``).
    """

    weights: np.ndarray
    weight_fit: WeightFit
    policy: Policy
    model: KoopmanModel
    lqr: LiftedLQR
    scaling: GainScaling
    certificate: Certificate
    prediction: PredictionStats
    residual: PredictionStats
    residual_data: str
    data: ExcitationData
    data_time: float

    def summary(self) -> dict[str, Any]:
        """Scalars of the construction, JSON-friendly (floats, ints, bools, strings, lists)."""
        m = self.model
        out: dict[str, Any] = {
            "lifted_dim": m.lifting.size,
            "closure": m.closure,
            "n_samples": m.n_samples,
            "n_unknowns": m.n_unknowns,
            "data_rank": m.rank,
            "data_condition": m.condition,
            "regularization": m.regularization,
            "logm_roundtrip_error": m.logm_roundtrip_error,
            "train_state_relative_error": m.train.state_relative_error,
            "heldout_state_relative_error": self.prediction.state_relative_error,
            "heldout_state_rmse": self.prediction.state_rmse,
            "heldout_state_max_error": self.prediction.state_max_error,
            "residual_data": self.residual_data,
            "residual_ratio_median": self.residual.ratio_median,
            "residual_ratio_p95": self.residual.ratio_p95,
            "lqr_closed_loop_max_real": self.lqr.closed_loop_max_real,
            "lqr_riccati_residual": self.lqr.riccati_residual,
            "weight_fit_relative_residual": self.weight_fit.relative_residual,
            "data_time": self.data_time,
        }
        out.update({f"certificate_{k}": v for k, v in self.certificate.numbers().items()})
        return out


class CertificateError(ValueError):
    """The App. B certificate failed.

    ``certificate`` holds every number; ``warm_start`` holds the (uncertified) result, or
    ``None`` when none could be built (the scaled lifted closed loop is not stable, so there
    is no quadratic cost-to-go to give the critic).
    """

    def __init__(
        self, message: str, certificate: Certificate, warm_start: WarmStart | None
    ) -> None:
        super().__init__(message)
        self.certificate = certificate
        self.warm_start = warm_start


def _default_Q_z(lifting: Lifting, Qx: np.ndarray, extra: float) -> np.ndarray:
    C = lifting.C_x
    lam = float(np.linalg.eigvalsh(Qx).min())
    return C.T @ Qx @ C + extra * lam * (np.eye(lifting.size) - C.T @ C)


class _Setup(NamedTuple):
    """The checked arguments of :func:`koopman_warm_start`."""

    n: int
    ub: np.ndarray
    radius: float
    n_traj: int
    h: float
    n_steps: int
    n_val: int
    extra: float
    lift: Lifting
    s0: int
    amplitude: float


def _setup(
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    omega_radius: float,
    n_traj: int,
    horizon: float,
    dt: float,
    seed: int,
    lifting: Lifting | None,
    excitation: float,
    n_validation: int | None,
    residual_data: str,
    extra_state_weight: float,
) -> _Setup:
    n, m = plant.n_state, plant.n_input
    if not isinstance(basis, Basis) or basis.n_state != n:
        raise ValueError(f"basis = {basis!r}; allowed: a Basis with n_state = {n}")
    ub = np.asarray(game.u_bar, dtype=np.float64)
    if ub.shape != (m,):
        raise ValueError(f"game.u_bar has shape {ub.shape}; the plant has {m} inputs")
    radius = check_positive("omega_radius", omega_radius)
    T = check_int("n_traj", n_traj, low=1)
    h = check_positive("dt", dt)
    hor = check_positive("horizon", horizon)
    n_steps = round(hor / h)
    if n_steps < 1 or abs(n_steps * h - hor) > 1e-9 * max(1.0, hor):
        raise ValueError(
            f"horizon = {hor:g} is not a positive multiple of dt = {h:g}; allowed: k·dt"
        )
    exc = check_real("excitation", excitation, low=0.0, high=1.0)
    if n_validation is None:
        n_val = max(2, T // 4)
    else:
        n_val = check_int("n_validation", n_validation, low=1)
    if residual_data not in ("closed_loop", "excitation"):
        raise ValueError(
            f"residual_data = {residual_data!r}; allowed: 'closed_loop' or 'excitation'"
        )
    extra = check_real("extra_state_weight", extra_state_weight, low=0.0, low_open=False)
    lift = Lifting.identity(n) if lifting is None else lifting
    if not isinstance(lift, Lifting) or lift.n_state != n:
        raise ValueError(f"lifting = {lift!r}; allowed: a Lifting with n_state = {n}")
    s0 = check_int("seed", seed, low=0)
    amplitude = exc * float(ub.min())
    return _Setup(n, ub, radius, T, h, n_steps, n_val, extra, lift, s0, amplitude)


def _excitation(plant: ControlAffinePlant, a: _Setup) -> tuple[ExcitationData, ExcitationData]:
    """The fitting and the held-out excitation data (seeds ``s0 + 2``, ``s0 + 3``)."""
    n, radius, h, ub = a.n, a.radius, a.h, a.ub
    data = collect_excitation_data(
        plant,
        sample_ball(n, radius, a.n_traj, a.s0),
        dt=h,
        n_steps=a.n_steps,
        amplitude=a.amplitude,
        seed=a.s0 + 2,
        u_bar=ub,
    )
    held_out = collect_excitation_data(
        plant,
        sample_ball(n, radius, a.n_val, a.s0 + 1),
        dt=h,
        n_steps=a.n_steps,
        amplitude=a.amplitude,
        seed=a.s0 + 3,
        u_bar=ub,
    )
    return data, held_out


def _residual(
    plant: ControlAffinePlant,
    model: KoopmanModel,
    policy: Policy,
    held_out: ExcitationData,
    a: _Setup,
    residual_data: str,
) -> tuple[PredictionStats, float]:
    """The data that give ``c_K`` (restricted to Ω) and the plant time they took."""
    if residual_data == "closed_loop":
        x0_cl = sample_ball(a.n, a.radius, a.n_val, a.s0 + 6, boundary_fraction=0.5)
        X_cl, U_cl = closed_loop_rollout(plant, policy, x0_cl, dt=a.h, n_steps=a.n_steps)
        if not np.all(np.isfinite(X_cl)):
            raise ValueError("the closed-loop validation trajectories became non-finite")
        return model.prediction_stats(X_cl, U_cl, within=a.radius), a.n_val * a.n_steps * a.h
    return model.prediction_stats(held_out.X, held_out.U, within=a.radius), 0.0


def koopman_warm_start(
    plant: ControlAffinePlant,
    basis: Basis,
    game: Game,
    *,
    omega_radius: float,
    n_traj: int,
    horizon: float,
    dt: float,
    seed: int,
    lifting: Lifting | None = None,
    Q_z: ArrayLike | None = None,
    R: ArrayLike | None = None,
    proceed_without_certificate: bool = False,
    closure: str = "carleman",
    excitation: float = 0.5,
    n_validation: int | None = None,
    residual_data: str = "closed_loop",
    regularization: float = 1e-10,
    extra_state_weight: float = 0.1,
    n_check: int = 4000,
    n_fit: int = 4000,
    constraint_margin: float = 0.05,
    lyapunov_Q: ArrayLike | None = None,
) -> WarmStart:
    """Build the App. B warm start from measured data: weights, policy and certificate.

    1. ``n_traj`` fitting and ``n_validation`` held-out trajectories of length ``horizon``
       from initial states uniform in ``Ω = {‖x‖ ≤ omega_radius}`` under a multi-sine input
       with ``|u_j| ≤ excitation · min ū`` (:func:`collect_excitation_data`).
    2. EDMD (:func:`fit_edmd`); one-step prediction on the held-out trajectories.
    3. Lifted LQR (:func:`lifted_lqr`) and the input-constraint scaling on ``Ω``
       (:func:`scale_gain`).
    4. ``c_K`` on held-out data restricted to ``Ω``: with ``residual_data = "closed_loop"``
       (default) from ``n_validation`` closed-loop trajectories under the warm-start policy
       (half of them starting on ``‖x‖ = omega_radius``); with ``"excitation"`` from the
       held-out excitation trajectories. App. B's argument needs ``‖ε_K‖ ≤ c_K‖z‖`` along
       the closed loop ``u = K_K z``; under an independent excitation input the ratio is
       unbounded near ``z = 0`` whenever ``B_K`` differs from the true input map, so the
       closed-loop data are the meaningful estimate.
    5. The App. B checks (:func:`certify`).
    6. Critic weights fitted to ``ψᵀP_Vψ`` (:func:`warm_start_weights`), ``P_V`` solving
       ``A_clᵀP_V + P_VA_cl = −(Q_z + K_sᵀRK_s)`` (the lifted cost-to-go of the applied gain
       ``K_s``, which equals the Riccati solution when ``s = 1``), and the saturating linear
       policy (:func:`warm_start_policy`).

    Parameters
    ----------
    plant : ControlAffinePlant
        Used only to generate the measured trajectories; the fit sees states and inputs
        only.
    basis : Basis
        The critic basis ``φ``.
    game : Game
        Supplies ``ū`` and the default weights
        ``Q_z = C_xᵀQxC_x + extra_state_weight·λ_min(Qx)(I − C_xᵀC_x)`` and ``R = diag(r)``
        (the local quadratic of ``U(u) ≈ r u²``).
    omega_radius, n_traj, horizon, dt, seed :
        ``Ω``'s radius, fitting trajectories, their length [s], sample interval [s], seed.
    lifting : Lifting, optional
        Defaults to ``Lifting.identity(n)`` (``ψ(x) = x``; module notes: on the manipulator
        only this lifting gave a certificate, and ``ψᵀPψ`` is then exactly quadratic).
    Q_z, R : arrays, optional
    proceed_without_certificate : bool
        If false (default) a failed certificate raises :class:`CertificateError`.
    closure : {"carleman", "edmd"}
        Passed to :func:`fit_edmd`; ``"carleman"`` by default because fully fitted extra rows
        carry spurious unstable, input-driven modes that make the lifted LQR useless.
    excitation : float
        Excitation amplitude as a fraction of ``min ū``, in ``(0, 1)``.
    n_validation : int, optional
        Held-out trajectories; defaults to ``max(2, n_traj // 4)``.
    residual_data : {"closed_loop", "excitation"}
    regularization, n_check, n_fit, constraint_margin, lyapunov_Q, extra_state_weight :
        Passed to :func:`fit_edmd`, :func:`scale_gain`, :func:`warm_start_weights`
        (``n_fit`` samples), :func:`certify`; ``extra_state_weight`` scales the default
        ``Q_z`` on the extra observables.

    Raises
    ------
    CertificateError
        (a ``ValueError``) naming every failed App. B condition with its numbers, unless
        ``proceed_without_certificate``; its ``warm_start`` attribute holds the result.
    ValueError
        Bad arguments or data (see the step functions).
    """
    a = _setup(
        plant, basis, game, omega_radius, n_traj, horizon, dt, seed, lifting,
        excitation, n_validation, residual_data, extra_state_weight,
    )  # fmt: skip
    ub, radius, h, lift, s0 = a.ub, a.radius, a.h, a.lift, a.s0
    data, held_out = _excitation(plant, a)
    model = fit_edmd(lift, data.X, data.U, h, regularization=regularization, closure=closure)
    prediction = model.prediction_stats(held_out.X, held_out.U)

    Qx = np.asarray(game.Qx, dtype=np.float64)
    Qz = _default_Q_z(lift, Qx, a.extra) if Q_z is None else Q_z
    R_ = np.diag(np.asarray(game.r, dtype=np.float64)) if R is None else R
    lqr = lifted_lqr(model, Qz, R_)
    scaling = scale_gain(
        model,
        lqr,
        u_bar=ub,
        radius=radius,
        n_check=n_check,
        seed=s0 + 4,
        constraint_margin=constraint_margin,
    )
    policy = warm_start_policy(lift, scaling.gain, ub, linear_limit=1.0 - scaling.constraint_margin)
    residual, validation_time = _residual(plant, model, policy, held_out, a, residual_data)
    data_time = data.duration + held_out.duration + validation_time
    cert = certify(model, lqr, scaling, residual, lyapunov_Q=lyapunov_Q)
    failed = "Koopman warm-start certificate failed (App. B): " + "; ".join(cert.failures) + "."
    if not cert.closed_loop_max_real < 0.0:
        # No stable lifted loop, hence no cost-to-go P_V for the critic: nothing to proceed with.
        if proceed_without_certificate:
            raise ValueError(failed + " No warm start can be built without a stable lifted loop.")
        raise CertificateError(failed, cert, None)
    gain = scaling.gain
    P_value, _ = lyapunov_solve(model.A_K + model.B_K @ gain, lqr.Q_z + gain.T @ lqr.R @ gain)
    fit = warm_start_weights(basis, lift, P_value, radius, n_fit, s0 + 5)
    ws = WarmStart(
        weights=fit.weights,
        weight_fit=fit,
        policy=policy,
        model=model,
        lqr=lqr,
        scaling=scaling,
        certificate=cert,
        prediction=prediction,
        residual=residual,
        residual_data=residual_data,
        data=data,
        data_time=data_time,
    )
    if not cert.holds and not proceed_without_certificate:
        raise CertificateError(
            failed + " Pass proceed_without_certificate=True to use the uncertified warm start.",
            cert,
            ws,
        )
    return ws
