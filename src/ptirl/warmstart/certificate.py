"""Steps 4 and 5 of App. B: lifted LQR, the input-constraint scaling, the certificate, and
the learner's start (critic weights and the saturating warm-start policy)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, final

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int, check_positive, check_real
from ptirl.basis import Basis
from ptirl.warmstart.checks import Policy, check_symmetric, check_u_bar, sample_ball
from ptirl.warmstart.edmd import KoopmanModel, PredictionStats
from ptirl.warmstart.lifting import Lifting

__all__ = [
    "Certificate",
    "GainScaling",
    "LiftedLQR",
    "WeightFit",
    "certify",
    "lifted_lqr",
    "lyapunov_solve",
    "scale_gain",
    "warm_start_policy",
    "warm_start_weights",
]


_EPS = float(np.finfo(np.float64).eps)
#: Cap on the ``tanh`` argument of the saturation knee: ``1 − tanh(10) ≈ 4e-9``, so the
#: saturated input stays a representable distance below ``ū`` (``tanh`` rounds to 1 near 19).
_KNEE_ARG_MAX = 10.0
#: Relative residual above which a Lyapunov or Riccati solution is not accepted.
_SOLVE_RTOL = 1e-8


@final
@dataclasses.dataclass(frozen=True, eq=False)
class LiftedLQR:
    """LQR on the lifted model: ``u = K z`` minimising ``∫ zᵀQ_z z + uᵀRu``.

    Attributes
    ----------
    K : (m, N) array
        ``K = −R⁻¹ B_Kᵀ P_are`` (sign convention ``u = K z``).
    P_are : (N, N) array
        Stabilising solution of the continuous algebraic Riccati equation.
    A_cl : (N, N) array
        ``A_K + B_K K``.
    closed_loop_max_real : float
        Largest real part of the eigenvalues of ``A_cl`` (``< 0``).
    riccati_residual : float
        ``‖A_KᵀP + PA_K − PB_KR⁻¹B_KᵀP + Q_z‖_F`` divided by the sum of the four terms'
        norms (a backward error).
    Q_z, R : arrays
    """

    K: np.ndarray
    P_are: np.ndarray
    A_cl: np.ndarray
    closed_loop_max_real: float
    riccati_residual: float
    Q_z: np.ndarray
    R: np.ndarray


def lifted_lqr(model: KoopmanModel, Q_z: ArrayLike, R: ArrayLike) -> LiftedLQR:
    """Design ``u = K_K z`` on ``ż = A_K z + B_K u`` by ``scipy.linalg.solve_continuous_are``.

    Parameters
    ----------
    model : KoopmanModel
    Q_z : (N, N) array
        Symmetric positive semidefinite lifted state weight (positive definite recommended:
        the lifted coordinates beyond ``x`` are otherwise free in the design).
    R : (m, m) array
        Symmetric positive definite input weight.

    Raises
    ------
    ValueError
        Bad weights, a Riccati equation without a stabilising solution (``(A_K, B_K)`` not
        stabilisable or ``(Q_z, A_K)`` not detectable), a backward error above ``1e-8`` or a
        closed loop that is not Hurwitz.
    """
    N, m = model.B_K.shape
    Q = check_symmetric("Q_z", Q_z, N, definite=False)
    R_ = check_symmetric("R", R, m, definite=True)
    A, B = model.A_K, model.B_K
    try:
        P = sla.solve_continuous_are(A, B, Q, R_)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            "lifted LQR failed: the Riccati equation has no stabilising solution "
            f"((A_K, B_K) not stabilisable or (Q_z, A_K) not detectable): {exc}"
        ) from None
    P = 0.5 * (P + P.T)
    K = -np.linalg.solve(R_, B.T @ P)
    terms = (A.T @ P, P @ A, -P @ B @ np.linalg.solve(R_, B.T @ P), Q)
    scale = sum(float(np.linalg.norm(t)) for t in terms)
    rel = float(np.linalg.norm(sum(terms))) / max(scale, _EPS)
    A_cl = A + B @ K
    max_real = float(np.max(np.linalg.eigvals(A_cl).real))
    if not (rel <= _SOLVE_RTOL and max_real < 0.0):
        raise ValueError(
            f"lifted LQR failed: Riccati backward error {rel:.3g} (allowed <= "
            f"{_SOLVE_RTOL:g}), closed-loop max Re λ = {max_real:.3g} (allowed < 0); the "
            "lifted model is probably ill-conditioned (try closure='carleman' or a smaller "
            "lifting)"
        )
    for a in (K, P, A_cl, Q, R_):
        a.setflags(write=False)
    return LiftedLQR(
        K=K,
        P_are=P,
        A_cl=A_cl,
        closed_loop_max_real=max_real,
        riccati_residual=rel,
        Q_z=Q,
        R=R_,
    )


@final
@dataclasses.dataclass(frozen=True, eq=False)
class GainScaling:
    """The input-constraint check ``K_K ψ(x) ∈ U`` on samples of ``Ω`` and the scaled gain.

    Attributes
    ----------
    scale : float
        ``s = min(1, (1 − constraint_margin)/ρ)`` with ``ρ = ratio_unscaled``.
    ratio_unscaled : float
        ``ρ = max_{x, j} |(K_K ψ(x))_j| / ū_j`` over the samples.
    ratio : float
        The same for ``gain = s K_K`` (``≤ 1 − constraint_margin``).
    gain : (m, N) array
    u_bar : (m,) array
    radius, constraint_margin : float
    n_check : int
        Samples of ``Ω`` (half on the sphere ``‖x‖ = radius``).
    c2 : float
        ``max ‖ψ(x)‖/‖x‖`` on the samples (norm equivalence; ``c1 = 1``).
    """

    scale: float
    ratio_unscaled: float
    ratio: float
    gain: np.ndarray
    u_bar: np.ndarray
    radius: float
    constraint_margin: float
    n_check: int
    c2: float


def scale_gain(
    model: KoopmanModel,
    lqr: LiftedLQR,
    *,
    u_bar: ArrayLike,
    radius: float,
    n_check: int = 4000,
    seed: int = 0,
    constraint_margin: float = 0.05,
) -> GainScaling:
    """Check ``K_K ψ(x) ∈ U`` on ``n_check`` samples of ``Ω = {‖x‖ ≤ radius}``; scale if not.

    Half the samples lie on the boundary sphere (where a mostly linear feedback peaks), half
    uniformly inside. With ``ρ = max |(K_K ψ(x))_j|/ū_j``, the applied gain is ``s K_K`` with
    ``s = 1`` if ``ρ ≤ 1 − constraint_margin`` and ``s = (1 − constraint_margin)/ρ``
    otherwise, so ``|(sK_K ψ(x))_j| ≤ (1 − constraint_margin) ū_j`` on every sample.
    """
    N, m = model.B_K.shape
    ub = check_u_bar(u_bar, m)
    r = check_positive("radius", radius)
    count = check_int("n_check", n_check, low=1)
    margin = check_real("constraint_margin", constraint_margin, low=0.0, high=1.0)
    if lqr.K.shape != (m, N):
        raise ValueError(f"lqr.K has shape {lqr.K.shape}; expected ({m}, {N}) for this model")
    Xc = sample_ball(model.lifting.n_state, r, count, seed, boundary_fraction=0.5)
    Zc = np.asarray(model.lifting(Xc), dtype=np.float64)
    rho = float(np.max(np.abs(Zc @ lqr.K.T) / ub))
    s = 1.0 if rho <= 1.0 - margin else (1.0 - margin) / rho
    gain = s * lqr.K
    gain.setflags(write=False)
    x_norm = np.linalg.norm(Xc, axis=1)
    nz = x_norm > 0.0
    return GainScaling(
        scale=s,
        ratio_unscaled=rho,
        ratio=float(np.max(np.abs(Zc @ gain.T) / ub)),
        gain=gain,
        u_bar=ub,
        radius=r,
        constraint_margin=margin,
        n_check=count,
        c2=float(np.max(np.linalg.norm(Zc[nz], axis=1) / x_norm[nz])),
    )


@final
@dataclasses.dataclass(frozen=True, eq=False)
class Certificate:
    """App. B's admissibility conditions on ``Ω = {‖x‖ ≤ radius}``, with every number.

    ``holds`` is true only if every condition was shown: the scaled lifted closed loop is
    Hurwitz, the Lyapunov equation was solved with ``P > 0`` and a backward error
    ``≤ 1e-8``, the scaled feedback is inside ``U`` on all ``n_check`` samples of ``Ω``, and
    ``2‖P‖c_K < λ_min(Q)``. These are *sampled* checks (``c_K`` and the constraint are maxima
    over finite samples), not a proof, and they concern the lifted predictor: the true
    closed loop inherits them only through ``‖ε_K‖ ≤ c_K‖z‖``.

    Attributes
    ----------
    holds : bool
    failures : tuple of str
        One sentence, with numbers, per failed condition.
    scale : float
        ``s ∈ (0, 1]``; the applied gain is ``gain = s K_K`` (:class:`GainScaling`).
    constraint_ratio_unscaled, constraint_ratio : float
        ``max |u_j|/ū_j`` over the samples for ``K_K`` and for ``s K_K``.
    constraint_margin, radius : float
    n_check : int
    closed_loop_max_real : float
        Largest real part of the eigenvalues of ``A_cl = A_K + B_K s K_K``.
    lyapunov_residual : float
        Backward error of ``A_clᵀP + PA_cl + Q = 0``.
    P_min_eig, norm_P, lambda_min_Q : float
        ``λ_min(P)``, ``‖P‖₂``, ``λ_min(Q)``.
    c_K : float
        Residual bound estimated on held-out data (:class:`PredictionStats`).
    lhs : float
        ``2‖P‖c_K``.
    decay_margin : float
        ``λ_min(Q) − 2‖P‖c_K``: ``V̇_K ≤ −decay_margin ‖z‖²`` when positive.
    c_K_allowed : float
        ``λ_min(Q) / (2‖P‖)``: the largest ``c_K`` this ``(P, Q)`` certifies.
    c1, c2 : float
        Norm-equivalence constants ``c1‖x‖ ≤ ‖ψ(x)‖ ≤ c2‖x‖`` on the samples (``c1 = 1``).
    validation_samples : int
    Q_choice : str
        ``"identity"``, ``"policy cost"`` (``Q_z + K_sᵀRK_s``) or ``"user"``.
    gain, P, Q : arrays
    """

    holds: bool
    failures: tuple[str, ...]
    scale: float
    constraint_ratio_unscaled: float
    constraint_ratio: float
    constraint_margin: float
    radius: float
    n_check: int
    closed_loop_max_real: float
    lyapunov_residual: float
    P_min_eig: float
    norm_P: float
    lambda_min_Q: float
    c_K: float
    lhs: float
    decay_margin: float
    c_K_allowed: float
    c1: float
    c2: float
    validation_samples: int
    Q_choice: str
    gain: np.ndarray = dataclasses.field(repr=False)
    P: np.ndarray = dataclasses.field(repr=False)
    Q: np.ndarray = dataclasses.field(repr=False)

    def numbers(self) -> dict[str, Any]:
        """The scalar fields as a JSON-friendly dict."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, np.ndarray):
                out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


def lyapunov_solve(A_cl: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, float]:
    """``P`` with ``A_clᵀP + PA_cl = −Q`` and the backward error of the solution."""
    # solve_continuous_lyapunov(a, q) solves a X + X aᴴ = q.
    P = sla.solve_continuous_lyapunov(A_cl.T, -Q)
    P = 0.5 * (P + P.T)
    terms = (A_cl.T @ P, P @ A_cl, Q)
    scale = sum(float(np.linalg.norm(t)) for t in terms)
    return P, float(np.linalg.norm(sum(terms))) / max(scale, _EPS)


def certify(
    model: KoopmanModel,
    lqr: LiftedLQR,
    scaling: GainScaling,
    validation: PredictionStats,
    *,
    lyapunov_Q: ArrayLike | None = None,
) -> Certificate:
    """Check App. B's conditions for ``u = s K_K ψ(x)`` on ``Ω``.

    1. Constraint: ``scaling`` (:func:`scale_gain`) on the samples of ``Ω``.
    2. Stability of the scaled lifted loop ``A_cl = A_K + B_K s K_K``.
    3. Lyapunov: ``A_clᵀP + PA_cl = −Q`` by ``scipy.linalg.solve_continuous_lyapunov``. Only
       the ratio ``λ_min(Q)/‖P‖`` matters, so unless ``lyapunov_Q`` is given two candidates
       are solved — ``Q = I`` and the policy cost ``Q = Q_z + K_sᵀRK_s`` — and the one with
       the larger ratio is used (the choice does not look at ``c_K``).
    4. ``2‖P‖c_K < λ_min(Q)`` with ``c_K = validation.c_K`` (held-out data).

    Never raises for a failed condition: the result says which failed and by how much.
    """
    N, m = model.B_K.shape
    if not isinstance(scaling, GainScaling) or scaling.gain.shape != (m, N):
        raise ValueError(f"scaling = {scaling!r}; allowed: the GainScaling of this model")
    if not isinstance(validation, PredictionStats):
        raise ValueError(f"validation = {validation!r}; allowed: PredictionStats")
    gain = scaling.gain
    A_cl = model.A_K + model.B_K @ gain
    max_real = float(np.max(np.linalg.eigvals(A_cl).real))
    if lyapunov_Q is None:
        cost = lqr.Q_z + gain.T @ lqr.R @ gain
        candidates = [("identity", np.eye(N)), ("policy cost", 0.5 * (cost + cost.T))]
    else:
        candidates = [("user", check_symmetric("lyapunov_Q", lyapunov_Q, N, definite=True))]
    solved = []
    for name, Q in candidates:
        P, res = lyapunov_solve(A_cl, Q)
        ratio = float(np.linalg.eigvalsh(Q).min()) / max(float(np.linalg.norm(P, 2)), _EPS)
        solved.append((ratio, name, Q, P, res))
    _, choice, Q, P, lyap_res = max(solved, key=lambda c: c[0])
    eig_P = np.linalg.eigvalsh(P)
    lam_Q = float(np.linalg.eigvalsh(Q).min())
    norm_P = float(np.max(np.abs(eig_P)))
    c_K = validation.c_K
    lhs = 2.0 * norm_P * c_K
    margin = scaling.constraint_margin

    failures: list[str] = []
    if not max_real < 0.0:
        failures.append(
            f"the scaled lifted closed loop A_K + B_K·{scaling.scale:.4g}·K_K is not Hurwitz "
            f"(max Re λ = {max_real:.4g}; allowed < 0)"
        )
    if not float(eig_P.min()) > 0.0:
        failures.append(f"P is not positive definite (λ_min(P) = {eig_P.min():.4g})")
    if not lyap_res <= _SOLVE_RTOL:
        failures.append(
            f"the Lyapunov equation backward error {lyap_res:.3g} exceeds {_SOLVE_RTOL:g}"
        )
    if not scaling.ratio <= 1.0 - margin + 1e-12:
        failures.append(
            f"K_K ψ(x) ∉ U on Ω: max |u_j|/ū_j = {scaling.ratio:.4g} (allowed <= "
            f"{1.0 - margin:.4g})"
        )
    if not (lam_Q > 0.0 and lhs < lam_Q):
        failures.append(
            f"2‖P‖c_K = 2·{norm_P:.4g}·{c_K:.4g} = {lhs:.4g} is not < λ_min(Q) = {lam_Q:.4g} "
            f"(c_K would have to be < {lam_Q / (2.0 * norm_P):.4g})"
        )
    P.setflags(write=False)
    Q.setflags(write=False)
    return Certificate(
        holds=not failures,
        failures=tuple(failures),
        scale=scaling.scale,
        constraint_ratio_unscaled=scaling.ratio_unscaled,
        constraint_ratio=scaling.ratio,
        constraint_margin=margin,
        radius=scaling.radius,
        n_check=scaling.n_check,
        closed_loop_max_real=max_real,
        lyapunov_residual=lyap_res,
        P_min_eig=float(eig_P.min()),
        norm_P=norm_P,
        lambda_min_Q=lam_Q,
        c_K=c_K,
        lhs=lhs,
        decay_margin=lam_Q - lhs,
        c_K_allowed=lam_Q / (2.0 * norm_P) if norm_P > 0.0 else math.inf,
        c1=1.0,
        c2=scaling.c2,
        validation_samples=validation.n_samples,
        Q_choice=choice,
        gain=gain,
        P=P,
        Q=Q,
    )


@final
@dataclasses.dataclass(frozen=True, eq=False)
class WeightFit:
    """Critic weights ``W`` with ``Wᵀφ(x) ≈ ψ(x)ᵀPψ(x)`` on samples of ``Ω``.

    ``relative_residual = ‖ΦW − v‖ / ‖v‖`` over the ``n_samples`` points (``v`` the target
    values); ``rank`` is the numerical rank of the basis matrix ``Φ``.
    """

    weights: np.ndarray
    relative_residual: float
    n_samples: int
    rank: int


def warm_start_weights(
    basis: Basis, lifting: Lifting, P: ArrayLike, radius: float, n_samples: int, seed: int
) -> WeightFit:
    """Least-squares critic weights for ``V̂(x) = Wᵀφ(x) ≈ ψ(x)ᵀPψ(x)`` on ``Ω`` (App. B).

    Points are uniform in ``‖x‖ ≤ radius``; ``W = argmin ‖ΦW − v‖`` with
    ``v_i = ψ(x_i)ᵀPψ(x_i)`` (``numpy.linalg.lstsq``). Raises ``ValueError`` for mismatched
    dimensions, fewer samples than basis functions, or a basis that is rank-deficient on the
    samples.
    """
    if not isinstance(basis, Basis):
        raise ValueError(f"basis = {basis!r}; allowed: a ptirl.basis.Basis")
    if basis.n_state != lifting.n_state:
        raise ValueError(
            f"basis.n_state = {basis.n_state} but lifting.n_state = {lifting.n_state}; "
            "allowed: equal"
        )
    P_ = check_symmetric("P", P, lifting.size, definite=False)
    count = check_int("n_samples", n_samples, low=1)
    if count < basis.size:
        raise ValueError(
            f"n_samples = {count} is below the {basis.size} critic basis functions; "
            f"allowed: >= {basis.size}"
        )
    Xs = sample_ball(lifting.n_state, radius, count, seed)
    Z = np.asarray(lifting(Xs), dtype=np.float64)
    v = np.einsum("ki,ij,kj->k", Z, P_, Z)
    Phi = np.asarray(basis(Xs), dtype=np.float64)
    W, _, rank, _ = np.linalg.lstsq(Phi, v, rcond=None)
    if rank < basis.size:
        raise ValueError(
            f"the critic basis is rank-deficient on {count} samples of Ω (rank {rank} of "
            f"{basis.size}); the warm-start weights are not unique"
        )
    denom = float(np.linalg.norm(v))
    rel = float(np.linalg.norm(Phi @ W - v)) / denom if denom > 0.0 else 0.0
    W = np.asarray(W, dtype=np.float64)
    W.setflags(write=False)
    return WeightFit(weights=W, relative_residual=rel, n_samples=count, rank=int(rank))


def warm_start_policy(
    lifting: Lifting, gain: ArrayLike, u_bar: ArrayLike, *, linear_limit: float = 0.95
) -> Policy:
    """The warm-start feedback ``x ↦ u``, JAX-traceable, with ``|u_j| < ū_j`` everywhere.

    With ``v = gain · ψ(x)`` (``gain = s K_K`` from :class:`Certificate`) and
    ``β = linear_limit``: ``u_j = v_j`` while ``|v_j| ≤ β ū_j`` — the designed linear
    feedback, which :func:`scale_gain` showed to hold on the sampled ``Ω`` when
    ``β = 1 − constraint_margin`` — and above the knee
    ``u_j = sign(v_j)[β ū_j + (1 − β) ū_j tanh((|v_j| − β ū_j)/((1 − β) ū_j))]``, a C¹
    saturation that stays strictly below ``ū_j`` (the ``tanh`` argument is capped at 10, so
    the gap to ``ū_j`` never rounds away). The input itself is never clipped.

    Accepts ``x`` of shape ``(n,)`` or ``(..., n)``; returns ``(..., m)``.
    """
    K = np.array(gain, dtype=np.float64)
    if K.ndim != 2 or K.shape[1] != lifting.size or not np.all(np.isfinite(K)):
        raise ValueError(f"gain has shape {K.shape}; expected finite (m, {lifting.size})")
    ub = check_u_bar(u_bar, K.shape[0])
    beta = check_real("linear_limit", linear_limit, low=0.0, high=1.0)
    K_j = jnp.asarray(K)
    knee = jnp.asarray(beta * ub)
    span = jnp.asarray((1.0 - beta) * ub)

    def policy(x: jax.Array) -> jax.Array:
        v = jnp.einsum("...k,mk->...m", lifting(x), K_j)
        a = jnp.abs(v)
        w = jnp.clip((a - knee) / span, 0.0, _KNEE_ARG_MAX)
        return jnp.where(a <= knee, v, jnp.sign(v) * (knee + span * jnp.tanh(w)))

    return policy
