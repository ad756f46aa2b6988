"""Step 3 of App. B: EDMD with control, ``ż = A_K z + B_K u`` from measured data.

See :mod:`ptirl.warmstart.koopman` for the numerical choices (ZOH logarithm, ridge,
Carleman closure, the residual estimate).
"""

from __future__ import annotations

import dataclasses
import math
from typing import final

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split

from ptirl._checks import check_positive, check_real
from ptirl.warmstart.lifting import Lifting

__all__ = ["KoopmanModel", "PredictionStats", "fit_edmd"]


_EPS = float(np.finfo(np.float64).eps)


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
