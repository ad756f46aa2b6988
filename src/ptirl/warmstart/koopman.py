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
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, final

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int, check_positive, check_real
from ptirl.basis import Basis, ConcatBasis, PolynomialBasis, RBFBasis, check_vanishes_at_origin
from ptirl.game import Game
from ptirl.plants.base import ControlAffinePlant
from ptirl.signals import MultiSineProbe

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

_EPS = float(np.finfo(np.float64).eps)
#: Cap on the ``tanh`` argument of the saturation knee: ``1 − tanh(10) ≈ 4e-9``, so the
#: saturated input stays a representable distance below ``ū`` (``tanh`` rounds to 1 near 19).
_KNEE_ARG_MAX = 10.0
#: Relative residual above which a Lyapunov or Riccati solution is not accepted.
_SOLVE_RTOL = 1e-8

Policy = Callable[[jax.Array], jax.Array]


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------


def _matrix(name: str, value: ArrayLike, shape: tuple[int, int]) -> np.ndarray:
    m = np.array(value, dtype=np.float64)
    if m.shape != shape:
        raise ValueError(f"{name} has shape {m.shape}; expected {shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} has non-finite entries; allowed: finite")
    return m


def _symmetric(name: str, value: ArrayLike, size: int, *, definite: bool) -> np.ndarray:
    m = _matrix(name, value, (size, size))
    scale = max(1.0, float(np.max(np.abs(m))))
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12 * scale):
        raise ValueError(f"{name} is not symmetric; allowed: {name} = {name}ᵀ")
    m = 0.5 * (m + m.T)
    lam = float(np.linalg.eigvalsh(m).min())
    if (lam <= 0.0) if definite else (lam < -1e-12 * scale):
        kind = "positive definite" if definite else "positive semidefinite"
        raise ValueError(f"{name} is not {kind} (smallest eigenvalue {lam:.3g}); allowed: {kind}")
    return m


def _u_bar(u_bar: ArrayLike, m: int) -> np.ndarray:
    v = np.array(u_bar, dtype=np.float64)
    if v.ndim == 0:
        v = np.full(m, float(v))
    if v.shape != (m,) or not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"u_bar = {v.tolist()}; allowed: a positive finite scalar or shape ({m},)")
    return v


def sample_ball(
    n_state: int, radius: float, n_samples: int, seed: int, *, boundary_fraction: float = 0.0
) -> np.ndarray:
    """Points of the ball ``Ω = {‖x‖ ≤ radius}``, shape ``(n_samples, n_state)``, float64.

    A fraction ``boundary_fraction`` of the points lies on the sphere ``‖x‖ = radius`` (where
    a mostly linear feedback is largest); the rest are uniform in the ball. Deterministic
    given ``seed`` (``numpy.random.default_rng``).
    """
    n = check_int("n_state", n_state, low=1)
    r = check_positive("radius", radius)
    count = check_int("n_samples", n_samples, low=1)
    frac = check_real(
        "boundary_fraction", boundary_fraction, low=0.0, high=1.0, low_open=False, high_open=False
    )
    rng = np.random.default_rng(check_int("seed", seed, low=0))
    d = rng.standard_normal((count, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rho = r * rng.uniform(size=(count, 1)) ** (1.0 / n)
    n_boundary = round(frac * count)
    rho[:n_boundary] = r
    return d * rho


# --------------------------------------------------------------------------------------
# 1. Lifting
# --------------------------------------------------------------------------------------


@final
@dataclasses.dataclass(frozen=True, eq=False)
class Lifting:
    """A lifting ``z = ψ(x)`` with ``ψ(0) = 0`` that contains the state, ``x = C_x z`` (App. B).

    App. B assumes the lifting contains the original state and is norm-equivalent on ``Ω``,
    ``c1‖x‖ ≤ ‖ψ(x)‖ ≤ c2‖x‖``. Containing the state gives ``c1 = 1`` (``C_x`` selects
    components, so ``‖x‖ = ‖C_x z‖ ≤ ‖z‖``); ``c2`` is estimated by :func:`scale_gain`.

    Parameters
    ----------
    basis : Basis
        The components of ``ψ``. Each state coordinate ``x_i`` must be one of them (found
        numerically, so any order works; the constructors below put ``x`` first, giving
        ``C_x = [I 0]``). Raises ``ValueError`` if ``ψ(0) ≠ 0`` or if a state coordinate is
        missing.

    Attributes
    ----------
    C_x : (n, N) array
        Selection matrix with ``x = C_x ψ(x)``.
    state_index : tuple of int
        ``state_index[i]`` is the component of ``ψ`` equal to ``x_{i+1}``.
    """

    basis: Basis
    C_x: np.ndarray = dataclasses.field(init=False, repr=False)
    state_index: tuple[int, ...] = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        basis = self.basis
        if not isinstance(basis, Basis):
            raise ValueError(f"Lifting got {basis!r}; allowed: a ptirl.basis.Basis")
        try:
            check_vanishes_at_origin(basis)
        except ValueError as exc:
            raise ValueError(f"lifting violates ψ(0) = 0 (App. B): {exc}") from None
        n, N = basis.n_state, basis.size
        pts = np.random.default_rng(0).uniform(-1.5, 1.5, size=(64, n))
        vals = np.asarray(basis(pts), dtype=np.float64)
        index: list[int] = []
        missing: list[str] = []
        for i in range(n):
            err = np.max(np.abs(vals - pts[:, i : i + 1]), axis=0)
            j = int(np.argmin(err))
            if err[j] <= 1e-12:
                index.append(j)
            else:
                missing.append(f"x{i + 1}")
        if missing:
            raise ValueError(
                f"the lifting does not contain the state: no component of ψ equals "
                f"{', '.join(missing)} (App. B needs x = C_x ψ(x)); use Lifting.polynomial, "
                "Lifting.rbf or Lifting.identity, which put x first"
            )
        C = np.zeros((n, N))
        C[np.arange(n), index] = 1.0
        C.setflags(write=False)
        object.__setattr__(self, "C_x", C)
        object.__setattr__(self, "state_index", tuple(index))

    @property
    def n_state(self) -> int:
        """State dimension ``n``."""
        return self.basis.n_state

    @property
    def size(self) -> int:
        """Lifted dimension ``N``."""
        return self.basis.size

    @property
    def labels(self) -> tuple[str, ...]:
        """One name per component of ``ψ``."""
        return self.basis.labels

    def __call__(self, x: ArrayLike) -> jax.Array:
        """``ψ(x)``: shape ``(..., N)`` for ``x`` of shape ``(..., n)``; JAX-traceable."""
        return self.basis(x)

    @classmethod
    def identity(cls, n_state: int) -> Lifting:
        """``ψ(x) = x`` (``N = n``): EDMD is then plain linear system identification."""
        return cls(PolynomialBasis(n_state, degrees=(1,)))

    @classmethod
    def polynomial(cls, n_state: int, degrees: Sequence[int] = (3,)) -> Lifting:
        """``ψ(x) = [x; monomials of the given total degrees]``, each degree ``≥ 2``."""
        degs = tuple(check_int("degrees[i]", d, low=2) for d in degrees)
        if not degs:
            raise ValueError("degrees is empty; allowed: one or more integers >= 2")
        return cls(PolynomialBasis(n_state, degrees=(1, *degs)))

    @classmethod
    def rbf(
        cls, n_state: int, n_centres: int, radius: float, width: float, seed: int = 0
    ) -> Lifting:
        """``ψ(x) = [x; shifted Gaussian RBFs]`` with centres uniform in ``‖c‖ ≤ radius``.

        The RBFs are shifted by their value at 0 (:class:`ptirl.basis.RBFBasis`), so
        ``ψ(0) = 0``.
        """
        rbf = RBFBasis.random_in_ball(n_state, n_centres, radius, width, seed, prefix="psi")
        return cls(ConcatBasis(PolynomialBasis(n_state, degrees=(1,)), rbf))


# --------------------------------------------------------------------------------------
# 2. Data
# --------------------------------------------------------------------------------------


@final
@dataclasses.dataclass(frozen=True, eq=False)
class ExcitationData:
    """Measured trajectories: states ``X`` (T, K+1, n) and held inputs ``U`` (T, K, m).

    ``U[i, k]`` is the input held over ``[t_k, t_{k+1})``, ``t_k = k·dt``; ``amplitude``
    bounds every ``|U[i, k, j]|``.
    """

    X: np.ndarray
    U: np.ndarray
    dt: float
    amplitude: float

    @property
    def n_traj(self) -> int:
        """Number of measured trajectories."""
        return int(self.X.shape[0])

    @property
    def n_steps(self) -> int:
        """Input samples per trajectory."""
        return int(self.U.shape[1])

    @property
    def duration(self) -> float:
        """Total excitation time ``n_traj · n_steps · dt`` [s] (to be charged to ``T_E``)."""
        return self.n_traj * self.n_steps * self.dt


def _rk4_zoh(plant: ControlAffinePlant, x: jax.Array, u: jax.Array, h: float) -> jax.Array:
    def rhs(z: jax.Array) -> jax.Array:
        return plant.drift(z) + plant.input_map(z) @ u

    k1 = rhs(x)
    k2 = rhs(x + 0.5 * h * k1)
    k3 = rhs(x + 0.5 * h * k2)
    k4 = rhs(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@functools.partial(jax.jit, static_argnums=(0, 3, 4))
def _open_loop(
    plant: ControlAffinePlant, x0s: jax.Array, U: jax.Array, dt: float, substeps: int
) -> jax.Array:
    h = dt / substeps

    def one(x0: jax.Array, u_seq: jax.Array) -> jax.Array:
        def body(x: jax.Array, u: jax.Array) -> tuple[jax.Array, jax.Array]:
            x_next = jax.lax.fori_loop(0, substeps, lambda _, z: _rk4_zoh(plant, z, u, h), x)
            return x_next, x_next

        _, xs = jax.lax.scan(body, x0, u_seq)
        return jnp.concatenate([x0[None, :], xs], axis=0)

    return jax.vmap(one)(x0s, U)


@functools.partial(jax.jit, static_argnums=(0, 1, 3, 4, 5))
def _closed_loop(
    plant: ControlAffinePlant,
    policy: Policy,
    x0s: jax.Array,
    dt: float,
    n_steps: int,
    substeps: int,
) -> tuple[jax.Array, jax.Array]:
    h = dt / substeps

    def one(x0: jax.Array) -> tuple[jax.Array, jax.Array]:
        def body(x: jax.Array, _: Any) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
            u = policy(x)
            x_next = jax.lax.fori_loop(0, substeps, lambda _, z: _rk4_zoh(plant, z, u, h), x)
            return x_next, (x_next, u)

        _, (xs, us) = jax.lax.scan(body, x0, None, length=n_steps)
        return jnp.concatenate([x0[None, :], xs], axis=0), us

    return jax.vmap(one)(x0s)


def _initial_states(x0s: ArrayLike, n: int) -> np.ndarray:
    x0 = np.array(x0s, dtype=np.float64)
    if x0.ndim == 1:
        x0 = x0[None, :]
    if x0.ndim != 2 or x0.shape[1] != n or x0.shape[0] == 0:
        raise ValueError(f"x0s has shape {x0.shape}; expected (n_traj, {n}) with n_traj >= 1")
    if not np.all(np.isfinite(x0)):
        raise ValueError("x0s has non-finite entries; allowed: finite")
    return x0


def collect_excitation_data(
    plant: ControlAffinePlant,
    x0s: ArrayLike,
    *,
    dt: float,
    n_steps: int,
    amplitude: float,
    seed: int,
    u_bar: ArrayLike | None = None,
    n_freqs: int = 5,
    freq_band: tuple[float, float] = (0.2, 20.0),
    substeps: int = 1,
) -> ExcitationData:
    """Excite the plant from each ``x0`` with a bounded multi-sine input (App. B, data bank).

    Trajectory ``i`` receives ``u(t) = (amplitude/K) Σ_k sin(ω_ik t + φ_ikj)``
    (:class:`ptirl.signals.MultiSineProbe`, ``K = n_freqs``), sampled at ``t_k = k·dt`` and
    held over each interval (zero-order hold), so ``|u_j| ≤ amplitude``. The frequencies
    ``ω_ik`` are drawn log-uniformly in ``freq_band`` (rad/s) and the phases uniformly, per
    trajectory, from ``seed``. There is no attack and no disturbance. The plant is integrated
    by RK4 with ``substeps`` steps per interval; this stands in for the measurement — the
    EDMD fit sees only the returned ``X`` and ``U``.

    Parameters
    ----------
    plant : ControlAffinePlant
    x0s : (n_traj, n) array
        Initial states (in ``Ω``).
    dt : float
        Sample interval [s].
    n_steps : int
        Samples per trajectory; ``X`` has ``n_steps + 1`` states per trajectory.
    amplitude : float
        Input bound per channel; must be ``< min ū`` when ``u_bar`` is given.
    seed : int
    u_bar : float or (m,) array, optional
        Actuator bounds to check ``amplitude`` against (``|u_j| < ū_j``).
    n_freqs : int
    freq_band : (float, float)
        ``0 < low ≤ high``, rad/s.
    substeps : int

    Returns
    -------
    ExcitationData

    Raises
    ------
    ValueError
        Bad arguments, or a trajectory that became non-finite.
    """
    n, m = plant.n_state, plant.n_input
    x0 = _initial_states(x0s, n)
    h = check_positive("dt", dt)
    K = check_int("n_steps", n_steps, low=1)
    amp = check_positive("amplitude", amplitude)
    if u_bar is not None:
        ub = _u_bar(u_bar, m)
        if amp >= float(ub.min()):
            raise ValueError(
                f"amplitude = {amp:g} is outside its allowed range (0, {ub.min():g}): the "
                "excitation must respect |u_j| < ū_j"
            )
    nf = check_int("n_freqs", n_freqs, low=1)
    lo = check_positive("freq_band[0]", freq_band[0])
    hi = check_real("freq_band[1]", freq_band[1], low=lo, low_open=False)
    sub = check_int("substeps", substeps, low=1)
    rng = np.random.default_rng(check_int("seed", seed, low=0))
    t = jnp.arange(K, dtype=jnp.float64) * h
    inputs = []
    for _ in range(x0.shape[0]):
        freqs = np.sort(np.exp(rng.uniform(math.log(lo), math.log(hi), size=nf)))
        probe = MultiSineProbe(
            amplitude=amp,
            freqs=tuple(float(w) for w in freqs),
            phases=rng.uniform(0.0, 2.0 * math.pi, size=(m, nf)),
            dim=m,
        )
        inputs.append(np.asarray(jax.vmap(probe)(t)))
    U = np.stack(inputs).astype(np.float64)
    # The multi-sine bound is exact, but keep |u| <= amplitude against rounding.
    U = np.clip(U, -amp, amp)
    X = np.asarray(_open_loop(plant, jnp.asarray(x0), jnp.asarray(U), h, sub), dtype=np.float64)
    if not np.all(np.isfinite(X)):
        bad = sorted({int(i) for i in np.nonzero(~np.isfinite(X))[0]})
        raise ValueError(
            f"excitation trajectories {bad} became non-finite; reduce amplitude, n_steps·dt "
            "or the initial states"
        )
    X.setflags(write=False)
    U.setflags(write=False)
    return ExcitationData(X=X, U=U, dt=h, amplitude=amp)


def closed_loop_rollout(
    plant: ControlAffinePlant,
    policy: Policy,
    x0s: ArrayLike,
    *,
    dt: float,
    n_steps: int,
    substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``u = policy(x)`` (zero-order hold) from each ``x0``, without attack/disturbance.

    Returns ``(X, U)`` of shapes ``(T, n_steps + 1, n)`` and ``(T, n_steps, m)``. ``policy``
    must be JAX-traceable (e.g. from :func:`warm_start_policy`).
    """
    x0 = _initial_states(x0s, plant.n_state)
    h = check_positive("dt", dt)
    K = check_int("n_steps", n_steps, low=1)
    sub = check_int("substeps", substeps, low=1)
    X, U = _closed_loop(plant, policy, jnp.asarray(x0), h, K, sub)
    return np.asarray(X, dtype=np.float64), np.asarray(U, dtype=np.float64)


# --------------------------------------------------------------------------------------
# 3. EDMD with control
# --------------------------------------------------------------------------------------


@final
@dataclasses.dataclass(frozen=True, eq=False)
class PredictionStats:
    """One-step prediction quality of a lifted model on a data set.

    Attributes
    ----------
    n_samples : int
        Transitions used (those with ``min(‖z_k‖, ‖z_{k+1}‖) > 0``).
    state_rmse, state_max_error : float
        RMS and largest ``‖x_{k+1} − C_x(A_d z_k + B_d u_k)‖``.
    state_relative_error : float
        ``‖X_err‖_F / ‖X_{k+1} − X_k‖_F``: the one-step error relative to the one-step motion
        (relative to ``‖x‖`` the one-step error is trivially small for small ``dt``).
    lifted_relative_error : float
        The same in ``z``.
    c_K : float
        ``max_k ‖ε̄_k‖ / min(‖z_k‖, ‖z_{k+1}‖)`` with ``ε̄_k = Γ⁻¹ e_k`` (module notes).
    ratio_median, ratio_p95 : float
        Median and 95th percentile of the same ratio.
    """

    n_samples: int
    state_rmse: float
    state_max_error: float
    state_relative_error: float
    lifted_relative_error: float
    c_K: float
    ratio_median: float
    ratio_p95: float


@final
@dataclasses.dataclass(frozen=True, eq=False)
class KoopmanModel:
    """A lifted linear predictor ``ż = A_K z + B_K u`` fitted by EDMD (App. B).

    Attributes
    ----------
    lifting : Lifting
    A_K, B_K : (N, N), (N, m) arrays
        Continuous-time model (ZOH inverse of ``A_d``, ``B_d``).
    C_x : (n, N) array
        ``x = C_x z``.
    dt : float
    A_d, B_d : arrays
        The discrete map ``z_{k+1} ≈ A_d z_k + B_d u_k``: the least-squares fit for
        ``closure="edmd"``, the ZOH map of the closed model for ``"carleman"`` (whose state
        rows equal the fitted ones).
    regularization : float
        ``λ`` of the ridge term.
    closure : str
        ``"edmd"`` (all rows fitted) or ``"carleman"`` (state rows fitted, extra rows by the
        chain rule; :func:`fit_edmd`).
    closure_residual : float
        Relative residual of the chain-rule closure (0 for ``"edmd"``).
    n_samples, n_unknowns, rank : int
        Transitions, unknowns per row of ``[A_d B_d]`` (``N + m``), and the numerical rank of
        the column-scaled data matrix ``[Z; U]``.
    condition : float
        Condition number of the column-scaled data matrix.
    logm_roundtrip_error : float
        ``‖expm(L dt) − M‖_F / ‖M‖_F`` for the ZOH logarithm.
    train : PredictionStats
        On the fitting data (in-sample).
    """

    lifting: Lifting
    A_K: np.ndarray
    B_K: np.ndarray
    C_x: np.ndarray
    dt: float
    A_d: np.ndarray
    B_d: np.ndarray
    regularization: float
    closure: str
    closure_residual: float
    n_samples: int
    n_unknowns: int
    rank: int
    condition: float
    logm_roundtrip_error: float
    train: PredictionStats

    def prediction_stats(
        self, X: ArrayLike, U: ArrayLike, *, within: float | None = None
    ) -> PredictionStats:
        """One-step prediction errors and the residual ratio on trajectories ``(X, U)``.

        ``within`` keeps only the transitions that start in ``‖x_k‖ ≤ within`` (the set on
        which a certificate is claimed).
        """
        X_, U_ = _trajectories(X, U, self.lifting.n_state, self.B_K.shape[1])
        r = None if within is None else check_positive("within", within)
        return _prediction_stats(self, X_, U_, within=r)


def _trajectories(X: ArrayLike, U: ArrayLike, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    X_ = np.asarray(X, dtype=np.float64)
    U_ = np.asarray(U, dtype=np.float64)
    if X_.ndim == 2:
        X_ = X_[None]
    if U_.ndim == 2:
        U_ = U_[None]
    if X_.ndim != 3 or X_.shape[2] != n or X_.shape[1] < 2:
        raise ValueError(f"X has shape {X_.shape}; expected (n_traj, n_steps + 1, {n})")
    expected = (X_.shape[0], X_.shape[1] - 1, m)
    if U_.shape != expected:
        raise ValueError(f"U has shape {U_.shape}; expected {expected} to match X")
    if not (np.all(np.isfinite(X_)) and np.all(np.isfinite(U_))):
        raise ValueError("X or U has non-finite entries; allowed: finite")
    return X_, U_


def _pairs(
    lifting: Lifting, X: np.ndarray, U: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Z = np.asarray(lifting(X), dtype=np.float64)
    N, m = Z.shape[-1], U.shape[-1]
    return Z[:, :-1].reshape(-1, N), Z[:, 1:].reshape(-1, N), U.reshape(-1, m)


def _zoh_log(A_d: np.ndarray, B_d: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    N, m = B_d.shape
    eig = np.linalg.eigvals(A_d)
    scale = max(1.0, float(np.max(np.abs(eig))))
    on_axis = eig[(np.abs(eig.imag) <= 1e-12 * scale) & (eig.real <= 1e-12 * scale)]
    if on_axis.size:
        raise ValueError(
            f"the fitted A_d has eigenvalue(s) {np.sort(on_axis.real).tolist()} on the closed "
            "negative real axis, so [[A_d, B_d], [0, I]] has no real principal logarithm and "
            f"no continuous-time model exists for dt = {dt:g}; use a shorter dt, more "
            "excitation or a different lifting"
        )
    M = np.block([[A_d, B_d], [np.zeros((m, N)), np.eye(m)]])
    L = np.asarray(sla.logm(M))
    if np.iscomplexobj(L):
        if np.max(np.abs(L.imag)) > 1e-8 * max(1.0, float(np.max(np.abs(L.real)))):
            raise ValueError(
                "the ZOH matrix logarithm of the fitted model is complex; use a shorter dt"
            )
        L = L.real
    roundtrip = float(np.linalg.norm(sla.expm(L) - M) / np.linalg.norm(M))
    L = L / dt
    return L[:N, :N].copy(), L[:N, N:].copy(), roundtrip


def _gamma(A_K: np.ndarray, dt: float) -> np.ndarray:
    """``Γ = ∫_0^dt e^{A_K s} ds`` from one matrix exponential."""
    N = A_K.shape[0]
    E = sla.expm(np.block([[A_K, np.eye(N)], [np.zeros((N, 2 * N))]]) * dt)
    return E[:N, N:]


def _prediction_stats(
    model: KoopmanModel, X: np.ndarray, U: np.ndarray, *, within: float | None = None
) -> PredictionStats:
    Zk, Zn, Uk = _pairs(model.lifting, X, U)
    if within is not None:
        inside = np.linalg.norm(X[:, :-1].reshape(-1, X.shape[-1]), axis=1) <= within
        if not np.any(inside):
            raise ValueError(f"no transition starts inside ‖x‖ <= {within:g}")
        Zk, Zn, Uk = Zk[inside], Zn[inside], Uk[inside]
    E = Zn - Zk @ model.A_d.T - Uk @ model.B_d.T
    Ex = E @ model.C_x.T
    dX = (Zn - Zk) @ model.C_x.T
    eps_bar = np.linalg.solve(_gamma(model.A_K, model.dt), E.T).T
    denom = np.minimum(np.linalg.norm(Zk, axis=1), np.linalg.norm(Zn, axis=1))
    keep = denom > 0.0
    if not np.any(keep):
        raise ValueError("every sample has z = 0; the residual ratio ‖ε_K‖/‖z‖ is undefined")
    ratio = np.linalg.norm(eps_bar[keep], axis=1) / denom[keep]
    ex_norm = np.linalg.norm(Ex, axis=1)

    def rel(num: np.ndarray, den: np.ndarray) -> float:
        d = float(np.linalg.norm(den))
        return float(np.linalg.norm(num)) / d if d > 0.0 else math.inf

    return PredictionStats(
        n_samples=int(np.count_nonzero(keep)),
        state_rmse=float(np.sqrt(np.mean(ex_norm**2))),
        state_max_error=float(ex_norm.max()),
        state_relative_error=rel(Ex, dX),
        lifted_relative_error=rel(E, Zn - Zk),
        c_K=float(ratio.max()),
        ratio_median=float(np.median(ratio)),
        ratio_p95=float(np.quantile(ratio, 0.95)),
    )


def _closure_matrix(lifting: Lifting, A_xx: np.ndarray) -> tuple[np.ndarray, float]:
    """``L`` with ``∇ψ_e(x) A_xx x = L ψ_e(x)`` on the extra observables ``ψ_e``, and its residual.

    The identity is exact when ``ψ_e`` contains every monomial of each of its degrees (a
    linear flow maps degree-``d`` monomials into their span). ``L`` is obtained by least
    squares over random points, and the relative residual tells whether the identity holds.
    """
    n, N = lifting.n_state, lifting.size
    extra = [j for j in range(N) if j not in lifting.state_index]
    pts = np.random.default_rng(1).uniform(-1.0, 1.0, size=(max(200, 4 * len(extra)), n))
    J = np.asarray(lifting.basis.jacobian(pts), dtype=np.float64)[:, extra, :]
    target = np.einsum("kei,ij,kj->ke", J, A_xx, pts)
    Ze = np.asarray(lifting(pts), dtype=np.float64)[:, extra]
    L = np.linalg.lstsq(Ze, target, rcond=None)[0].T
    denom = float(np.linalg.norm(target))
    res = float(np.linalg.norm(Ze @ L.T - target)) / denom if denom > 0.0 else 0.0
    return L, res


def _carleman(
    lifting: Lifting, theta_x: np.ndarray, A_K0: np.ndarray, B_K0: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Continuous model whose state rows reproduce the fitted discrete state rows ``theta_x``
    and whose extra rows are the chain-rule closure of its own linear state dynamics.

    Fixed point on the state rows ``[A_x, B_x]``: with the closure rows built from the
    current ``A_xx``, correct ``[A_x, B_x]`` by the mismatch of the ZOH map's state rows
    with ``theta_x`` divided by ``dt`` (the map is ``I + dt·(·) + O(dt²)``, so this converges
    like a contraction with rate ``O(dt‖A_K‖)``).
    """
    N = lifting.size
    m = B_K0.shape[1]
    sx = list(lifting.state_index)
    extra = [j for j in range(N) if j not in lifting.state_index]
    A_x, B_x = A_K0[sx].copy(), B_K0[sx].copy()
    res = 0.0
    for _ in range(100):
        L, res = _closure_matrix(lifting, A_x[:, sx])
        A = np.zeros((N, N))
        A[sx] = A_x
        A[np.ix_(extra, extra)] = L
        B = np.zeros((N, m))
        B[sx] = B_x
        Md = sla.expm(np.block([[A, B], [np.zeros((m, N + m))]]) * dt)[:N]
        mismatch = theta_x - Md[sx]
        A_x += mismatch[:, :N] / dt
        B_x += mismatch[:, N:] / dt
        if np.max(np.abs(mismatch)) <= 1e-14 * max(1.0, float(np.max(np.abs(theta_x)))):
            break
    else:
        raise ValueError(
            "closure='carleman': the state rows did not converge (|mismatch| = "
            f"{np.max(np.abs(mismatch)):.3g}); use a shorter dt"
        )
    A[sx], B[sx] = A_x, B_x
    return A, B, res


def fit_edmd(
    lifting: Lifting,
    X: ArrayLike,
    U: ArrayLike,
    dt: float,
    *,
    regularization: float = 1e-10,
    closure: str = "edmd",
) -> KoopmanModel:
    """Fit ``ż = A_K z + B_K u`` by EDMD with control (Korda & Mezić 2018; App. B).

    With ``z_k = ψ(x_k)`` over all transitions ``k`` of all trajectories, solve the ridge
    problem

    ``min_{A_d, B_d} (1/K) Σ_k ‖z_{k+1} − A_d z_k − B_d u_k‖² + λ ‖[A_d B_d]‖²_F``

    (augmented least squares, ``λ = regularization ≥ 0``), then take the zero-order-hold
    inverse ``[[A_K, B_K], [0, 0]] = log([[A_d, B_d], [0, I]]) / dt``.

    Parameters
    ----------
    lifting : Lifting
    X : (n_traj, n_steps + 1, n) array
        Measured states.
    U : (n_traj, n_steps, m) array
        Inputs held over each interval.
    dt : float
    regularization : float
        ``λ ≥ 0``; ``0`` gives plain least squares.
    closure : {"edmd", "carleman"}
        ``"edmd"`` (default): every row of ``[A_K B_K]`` is fitted (Korda–Mezić).
        ``"carleman"``: only the state rows ``x = C_x z`` are fitted from the data (the same
        least-squares rows as ``"edmd"``, converted so the ZOH model reproduces them); the rows
        of the extra observables ``ψ_e`` are closed by the chain rule,
        ``d/dt ψ_e(x) ≈ ∇ψ_e(x) A_xx x = L ψ_e(x)``, with ``B_e = 0`` (``∇ψ_e(0) = 0`` for
        monomials of degree ``≥ 2``, so the input does not act on them to first order at the
        origin) — a truncated Carleman linearisation of the identified state dynamics. It
        avoids the spurious unstable, input-driven modes that the fitted extra rows carry
        when the true lifted dynamics are bilinear (Bruder et al. 2021, cited in App. B),
        and needs extra observables closed under linear flows (all monomials of each degree,
        :meth:`Lifting.polynomial`); the closure residual is checked.

    Raises
    ------
    ValueError
        Too little data (fewer transitions than the ``N + m`` unknowns per row), rank-deficient
        data (a never-excited input, a constant feature, or collinear features: the numerical
        rank of the column-scaled ``[Z; U]`` is reported), a fitted ``A_d`` with no real
        logarithm, or a lifting that the Carleman closure does not fit.
    """
    if not isinstance(lifting, Lifting):
        raise ValueError(f"lifting = {lifting!r}; allowed: a Lifting")
    if closure not in ("edmd", "carleman"):
        raise ValueError(f"closure = {closure!r}; allowed: 'edmd' or 'carleman'")
    h = check_positive("dt", dt)
    lam = check_real("regularization", regularization, low=0.0, low_open=False)
    U_arr = np.asarray(U, dtype=np.float64)
    m = int(U_arr.shape[-1]) if U_arr.ndim >= 2 else 0
    if m < 1:
        raise ValueError(f"U has shape {U_arr.shape}; expected (n_traj, n_steps, m)")
    X_, U_ = _trajectories(X, U_arr, lifting.n_state, m)
    Zk, Zn, Uk = _pairs(lifting, X_, U_)
    N = lifting.size
    n_samples, n_unknowns = Zk.shape[0], N + m
    if n_samples < n_unknowns:
        raise ValueError(
            f"too little data: {n_samples} transitions (n_traj × n_steps = {X_.shape[0]} × "
            f"{U_.shape[1]}) for {n_unknowns} unknowns per row of [A_d B_d] (N = {N} lifted "
            f"coordinates + m = {m} inputs); collect at least {n_unknowns} transitions"
        )
    Phi = np.hstack([Zk, Uk])
    names = [*lifting.labels, *(f"u{j + 1}" for j in range(m))]
    col_scale = np.sqrt(np.mean(Phi**2, axis=0))
    dead = [names[j] for j in np.nonzero(col_scale == 0.0)[0]]
    if dead:
        raise ValueError(
            f"rank-deficient data: {', '.join(dead)} is identically zero over the data, so "
            f"the rank of [Z; U] is at most {n_unknowns - len(dead)} of {n_unknowns}; excite "
            "every input and start from several initial states"
        )
    sv = np.linalg.svd(Phi / col_scale, compute_uv=False)
    tol = max(Phi.shape) * _EPS * sv[0]
    rank = int(np.count_nonzero(sv > tol))
    if rank < n_unknowns:
        raise ValueError(
            f"rank-deficient data: the column-scaled data matrix [Z; U] has rank {rank} of "
            f"{n_unknowns} (singular values below {tol:.2g}: "
            f"{np.array2string(sv[rank:], precision=2)}); excite every input and start from "
            "several initial states"
        )
    root = math.sqrt(n_samples)
    lhs = np.vstack([Phi / root, math.sqrt(lam) * np.eye(n_unknowns)]) if lam > 0 else Phi
    rhs = np.vstack([Zn / root, np.zeros((n_unknowns, N))]) if lam > 0 else Zn
    theta = np.linalg.lstsq(lhs, rhs, rcond=None)[0].T
    A_d, B_d = theta[:, :N].copy(), theta[:, N:].copy()
    A_K, B_K, roundtrip = _zoh_log(A_d, B_d, h)
    closure_res = 0.0
    if closure == "carleman" and lifting.n_state < N:
        A_K, B_K, closure_res = _carleman(lifting, theta[list(lifting.state_index)], A_K, B_K, h)
        if closure_res > 1e-8:
            raise ValueError(
                "closure='carleman' needs extra observables closed under linear flows (all "
                "monomials of each degree, Lifting.polynomial); the chain-rule projection "
                f"residual is {closure_res:.3g} (allowed <= 1e-8)"
            )
        Md = sla.expm(np.block([[A_K, B_K], [np.zeros((m, N + m))]]) * h)
        A_d, B_d = Md[:N, :N], Md[:N, N:]
    for a in (A_K, B_K, A_d, B_d):
        a.setflags(write=False)
    partial = KoopmanModel(
        lifting=lifting,
        A_K=A_K,
        B_K=B_K,
        C_x=lifting.C_x,
        dt=h,
        A_d=A_d,
        B_d=B_d,
        regularization=lam,
        closure=closure,
        closure_residual=closure_res,
        n_samples=n_samples,
        n_unknowns=n_unknowns,
        rank=rank,
        condition=float(sv[0] / sv[-1]),
        logm_roundtrip_error=roundtrip,
        train=None,  # type: ignore[arg-type]  # filled just below
    )
    return dataclasses.replace(partial, train=_prediction_stats(partial, X_, U_))


# --------------------------------------------------------------------------------------
# 4. Design and certificate
# --------------------------------------------------------------------------------------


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
    Q = _symmetric("Q_z", Q_z, N, definite=False)
    R_ = _symmetric("R", R, m, definite=True)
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
    ub = _u_bar(u_bar, m)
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


def _lyapunov(A_cl: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, float]:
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
        candidates = [("user", _symmetric("lyapunov_Q", lyapunov_Q, N, definite=True))]
    solved = []
    for name, Q in candidates:
        P, res = _lyapunov(A_cl, Q)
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


# --------------------------------------------------------------------------------------
# 5. The learner's start
# --------------------------------------------------------------------------------------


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
    P_ = _symmetric("P", P, lifting.size, definite=False)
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
    ub = _u_bar(u_bar, K.shape[0])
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


# --------------------------------------------------------------------------------------
# 6. The chain
# --------------------------------------------------------------------------------------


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

    data = collect_excitation_data(
        plant,
        sample_ball(n, radius, T, s0),
        dt=h,
        n_steps=n_steps,
        amplitude=amplitude,
        seed=s0 + 2,
        u_bar=ub,
    )
    held_out = collect_excitation_data(
        plant,
        sample_ball(n, radius, n_val, s0 + 1),
        dt=h,
        n_steps=n_steps,
        amplitude=amplitude,
        seed=s0 + 3,
        u_bar=ub,
    )
    model = fit_edmd(lift, data.X, data.U, h, regularization=regularization, closure=closure)
    prediction = model.prediction_stats(held_out.X, held_out.U)

    Qx = np.asarray(game.Qx, dtype=np.float64)
    Qz = _default_Q_z(lift, Qx, extra) if Q_z is None else Q_z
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
    data_time = data.duration + held_out.duration
    if residual_data == "closed_loop":
        x0_cl = sample_ball(n, radius, n_val, s0 + 6, boundary_fraction=0.5)
        X_cl, U_cl = closed_loop_rollout(plant, policy, x0_cl, dt=h, n_steps=n_steps)
        if not np.all(np.isfinite(X_cl)):
            raise ValueError("the closed-loop validation trajectories became non-finite")
        residual = model.prediction_stats(X_cl, U_cl, within=radius)
        data_time += n_val * n_steps * h
    else:
        residual = model.prediction_stats(held_out.X, held_out.U, within=radius)
    cert = certify(model, lqr, scaling, residual, lyapunov_Q=lyapunov_Q)
    failed = "Koopman warm-start certificate failed (App. B): " + "; ".join(cert.failures) + "."
    if not cert.closed_loop_max_real < 0.0:
        # No stable lifted loop, hence no cost-to-go P_V for the critic: nothing to proceed with.
        if proceed_without_certificate:
            raise ValueError(failed + " No warm start can be built without a stable lifted loop.")
        raise CertificateError(failed, cert, None)
    gain = scaling.gain
    P_value, _ = _lyapunov(model.A_K + model.B_K @ gain, lqr.Q_z + gain.T @ lqr.R @ gain)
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
