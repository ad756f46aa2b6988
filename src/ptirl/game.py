"""The input-constrained zero-sum game of the paper (§II-B).

The controller ``u`` minimises and the attacker ``a`` (matched, entering through ``g``) and
the disturbance ``d`` (entering through ``k``) maximise the cost ``eq:performance`` with
running cost ``eq:running_cost``::

    ℓ(x, u, a, d) = Q(x) + U(u) − γa² aᵀTa − γd² dᵀSd.

Everything here is a pure JAX function of float64 arrays, compiled with ``jax.jit`` (one
compilation per input shape; inside an outer ``jit`` the calls are inlined). Vectors carry
their index on the last axis, so leading (batch) axes broadcast; ``jax.vmap`` works as well.
The drift ``f`` is never evaluated here: the Hamiltonian takes its *value* at ``x`` as an
argument, so the learner can call the game without seeing the plant.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_positive, check_real

__all__ = [
    "PREACTIVATION_LIMIT",
    "UNROLLED_SOLVE_ORDER",
    "Game",
    "Saddle",
    "control_penalty",
    "control_penalty_preactivation",
    "hamiltonian",
    "running_cost",
    "saddle_policies",
    "spd_solve",
    "state_penalty",
]

_LOG2 = math.log(2.0)
#: Largest |pre-activation| used for ``u = −ū tanh s``: float64 ``tanh(18) < 1`` strictly,
#: so ``|u| < ū`` holds exactly, while ``tanh(s) == 1.0`` for ``s ≳ 19.1``.
PREACTIVATION_LIMIT = 18.0


def _spd(name: str, value: ArrayLike) -> np.ndarray:
    """A float64 symmetric positive-definite matrix, or ``ValueError``."""
    m = np.asarray(value, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] == 0:
        raise ValueError(f"{name} has shape {m.shape}; allowed: a non-empty square matrix")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} = {m.tolist()} has non-finite entries; allowed: finite")
    scale = max(1.0, float(np.max(np.abs(m))))
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12 * scale):
        raise ValueError(f"{name} = {m.tolist()} is not symmetric; allowed: {name} = {name}ᵀ")
    lam = float(np.linalg.eigvalsh(m).min())
    if lam <= 0.0:
        raise ValueError(
            f"{name} = {m.tolist()} is not positive definite (smallest eigenvalue {lam:g}); "
            "allowed: all eigenvalues > 0"
        )
    return m


def _positive_vector(name: str, value: ArrayLike, m: int) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.ndim == 0:
        v = np.full(m, float(v))
    if v.shape != (m,):
        raise ValueError(
            f"{name} has shape {v.shape}; allowed: a scalar or shape ({m},) matching T"
        )
    if not np.all(np.isfinite(v)) or np.any(v <= 0.0):
        raise ValueError(f"{name} = {v.tolist()} is outside its allowed range (0, inf)")
    return v


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class Game:
    """Weights of the constrained zero-sum game; a JAX pytree (all fields are data).

    Build it with :meth:`Game.create` (validated) or :meth:`Game.paper`; the plain
    constructor does no checking so that JAX can rebuild the pytree from tracers.

    Attributes
    ----------
    u_bar : (m,) array
        Actuator bounds ``ū``: the admissible set is ``|u_l| < ū_l`` (``eq:input_set``).
    r : (m,) array
        Diagonal of ``R`` (``eq:input_matrices``).
    T : (m, m) array
        Symmetric positive-definite attack weight.
    S : (s, s) array
        Symmetric positive-definite disturbance weight.
    gamma_a, gamma_d : scalar arrays
        Attenuation levels ``γa``, ``γd`` (``eq:running_cost``).
    Qx : (n, n) array
        Symmetric positive-definite quadratic state weight.
    lambda_x, kappa1, kappa2 : scalar arrays
        State-penalty gain ``λx`` (``eq:lambda_x``) and the two power weights ``κ1``, ``κ2``.
    p_low, p_high : scalar arrays
        Exponents ``γ1 ∈ (0, 1)`` and ``ν > 1`` of ``‖x‖^{2γ1}`` and ``‖x‖^{2ν}`` in ``Q(x)``
        (Remark ``rem:cost_induced_fixed_time``).
    """

    u_bar: jax.Array
    r: jax.Array
    T: jax.Array
    S: jax.Array
    gamma_a: jax.Array
    gamma_d: jax.Array
    Qx: jax.Array
    lambda_x: jax.Array
    kappa1: jax.Array
    kappa2: jax.Array
    p_low: jax.Array
    p_high: jax.Array

    @classmethod
    def create(
        cls,
        *,
        u_bar: ArrayLike,
        r: ArrayLike,
        T: ArrayLike,
        S: ArrayLike,
        gamma_a: float,
        gamma_d: float,
        Qx: ArrayLike,
        lambda_x: float = 0.0,
        kappa1: float = 0.0,
        kappa2: float = 0.0,
        p_low: float = 0.5,
        p_high: float = 1.5,
    ) -> Game:
        """Validate the weights and convert them to float64 arrays.

        ``u_bar`` and ``r`` may be scalars (broadcast to the ``m`` of ``T``). Raises
        ``ValueError`` naming the field, its value and the allowed range.
        """
        T_ = _spd("T", T)
        m = T_.shape[0]
        u_bar_ = _positive_vector("u_bar", u_bar, m)
        r_ = _positive_vector("r", r, m)
        S_ = _spd("S", S)
        Qx_ = _spd("Qx", Qx)
        scalars = {
            "gamma_a": check_positive("gamma_a", gamma_a),
            "gamma_d": check_positive("gamma_d", gamma_d),
            "lambda_x": check_real("lambda_x", lambda_x, low=0.0, low_open=False),
            "kappa1": check_real("kappa1", kappa1, low=0.0, low_open=False),
            "kappa2": check_real("kappa2", kappa2, low=0.0, low_open=False),
            "p_low": check_real("p_low", p_low, low=0.0, high=1.0),
            "p_high": check_real("p_high", p_high, low=1.0),
        }
        as64 = {k: jnp.asarray(v, dtype=jnp.float64) for k, v in scalars.items()}
        return cls(
            u_bar=jnp.asarray(u_bar_),
            r=jnp.asarray(r_),
            T=jnp.asarray(T_),
            S=jnp.asarray(S_),
            Qx=jnp.asarray(Qx_),
            **as64,
        )

    @classmethod
    def paper(cls, *, lambda_x: float) -> Game:
        """The game of the paper's experiment (``sec:simulation``).

        ``Qx = diag(7, 6, 1.5, 1.2)``, ``R = 0.06 I2``, ``T = 0.8 I2``, ``γa = 3.5``,
        ``γd = 4.5``, ``ū = 8``, ``κ1 = 0.6``, ``κ2 = 0.04``, state-penalty exponents 0.5
        and 1.5. ``λx`` is left to the caller because it follows from the deadline
        ``T_p`` (``eq:lambda_x``; 41.37109 for ``T_p = 2.2`` s, 7.931245 for 10 s).

        Notes
        -----
        The paper writes ``S = I4``, but its disturbance ``τ_d`` is a 2-vector torque that
        enters the manipulator through ``M⁻¹``. We take the disturbance map
        ``k(x) = [0; M(q)⁻¹]`` (4×2, see
        :class:`ptirl.plants.manipulator.TwoLinkManipulator`) and therefore ``S = I2``.
        """
        return cls.create(
            u_bar=8.0,
            r=0.06,
            T=0.8 * np.eye(2),
            S=np.eye(2),
            gamma_a=3.5,
            gamma_d=4.5,
            Qx=np.diag([7.0, 6.0, 1.5, 1.2]),
            lambda_x=lambda_x,
            kappa1=0.6,
            kappa2=0.04,
            p_low=0.5,
            p_high=1.5,
        )

    @property
    def n_state(self) -> int:
        """State dimension ``n``."""
        return int(self.Qx.shape[-1])

    @property
    def n_input(self) -> int:
        """Input (and attack) dimension ``m``."""
        return int(self.T.shape[-1])

    @property
    def n_disturbance(self) -> int:
        """Disturbance dimension ``s``."""
        return int(self.S.shape[-1])

    @property
    def R(self) -> jax.Array:
        """``R = diag(r)`` (``eq:input_matrices``)."""
        return jnp.diag(self.r)


class Saddle(NamedTuple):
    """Saddle policies at one state (``eq:u_hat``–``eq:d_hat``).

    ``s_u`` is the control pre-activation: ``u = −Ū tanh(s_u)``.
    """

    u: jax.Array
    a: jax.Array
    d: jax.Array
    s_u: jax.Array


def _as64(x: Any) -> jax.Array:
    return jnp.asarray(x, dtype=jnp.float64)


def _quadratic(v: jax.Array, M: jax.Array) -> jax.Array:
    return jnp.einsum("...i,ij,...j->...", v, M, v)


def _last_axis(name: str, v: jax.Array, size: int) -> None:
    if v.ndim < 1 or v.shape[-1] != size:
        raise ValueError(f"{name} has shape {v.shape}; expected (..., {size})")


#: Largest order of ``T`` and ``S`` whose solves are written out (:func:`spd_solve`).
UNROLLED_SOLVE_ORDER = 8


@jax.jit
def spd_solve(M: ArrayLike, b: ArrayLike) -> jax.Array:
    """``M⁻¹ b`` along the last axis of ``b`` (leading axes broadcast) for a symmetric
    positive-definite ``M`` (m, m), as :func:`saddle_policies` solves with ``T`` and ``S``.
    ``M`` is not checked: :class:`Game` checks its ``T`` and ``S``; written out, an
    indefinite ``M`` gives NaN and only the lower triangle is read.

    Up to ``m = UNROLLED_SOLVE_ORDER`` the Cholesky factorisation and the two triangular
    solves are written out as elementwise operations, which XLA fuses into the caller's
    kernels; above it, ``jnp.linalg.solve``. LAPACK's factorisation is a library call with
    its pivoting loops on every evaluation: inside a compiled loop over constant ``T`` and
    ``S`` XLA hoists it, but one compiled controller step called from Python paid it at
    every sample (most of the step's policy part; docs/results.md, "Performance", "The step
    from a Python loop"). The result agrees with LAPACK's to rounding (tests/test_game.py).
    """
    M, b = _as64(M), _as64(b)
    m = M.shape[-1]
    if M.shape != (m, m) or b.shape[-1:] != (m,):
        raise ValueError(f"spd_solve needs M (m, m) and b (..., m); got {M.shape}, {b.shape}")
    if m > UNROLLED_SOLVE_ORDER:
        return jnp.linalg.solve(M, b[..., None])[..., 0]
    L: dict[tuple[int, int], jax.Array] = {}
    for j in range(m):
        diag = M[j, j] - sum((L[j, k] * L[j, k] for k in range(j)), jnp.zeros(()))
        L[j, j] = jnp.sqrt(diag)
        for i in range(j + 1, m):
            off = M[i, j] - sum((L[i, k] * L[j, k] for k in range(j)), jnp.zeros(()))
            L[i, j] = off / L[j, j]
    y: list[jax.Array] = []
    for i in range(m):  # L y = b
        y.append((b[..., i] - sum((L[i, k] * y[k] for k in range(i)), jnp.zeros(()))) / L[i, i])
    x: list[jax.Array] = [jnp.zeros(())] * m
    for i in reversed(range(m)):  # Lᵀ x = y
        rest = sum((L[k, i] * x[k] for k in range(i + 1, m)), jnp.zeros(()))
        x[i] = (y[i] - rest) / L[i, i]
    return jnp.stack(jnp.broadcast_arrays(*x), axis=-1)


def _s_tanh_minus_log_cosh(s: jax.Array) -> jax.Array:
    """``s tanh s − log cosh s`` to full relative precision for every real ``s``."""
    a = jnp.abs(s)
    # |s| < 1: direct form, log cosh via log1p of e^{-2|s|} (no overflow of cosh).
    near = a * jnp.tanh(a) - (a + jnp.log1p(jnp.exp(-2.0 * a)) - _LOG2)
    # |s| ≥ 1: with e = e^{-2|s|}, 1 − tanh|s| = 2e/(1 + e), so the value is
    # log 2 − log(1 + e) − 2|s| e/(1 + e); avoids cancelling |s| against |s|.
    e = jnp.exp(-2.0 * a)
    far = _LOG2 - jnp.log1p(e) - 2.0 * a * e / (1.0 + e)
    return jnp.where(a < 1.0, near, far)


@jax.jit
def control_penalty(u: ArrayLike, game: Game) -> jax.Array:
    """Non-quadratic control penalty ``U(u)`` of ``eq:nonquadratic_cost``.

    Closed form of ``2 Σ_l ū_l r_l ∫_0^{u_l} atanh(σ/ū_l) dσ``::

        U(u) = Σ_l ū_l² r_l [2 z_l atanh z_l + log(1 − z_l²)],  z = u/ū.

    Parameters
    ----------
    u : (..., m) array
        Control; the penalty is defined on the open box ``|u_l| < ū_l``.
    game : Game

    Returns
    -------
    (...) float64 array
        ``U(u)``. On the boundary ``|u_l| = ū_l`` the integral converges and the continuous
        limit ``2 log 2 · ū_l² r_l`` is used; outside the closed box the value is ``+inf``.
        Prefer :func:`control_penalty_preactivation` for policies ``u = −ū tanh s``.

    Examples
    --------
    The penalty is zero at ``u = 0`` and finite on the boundary ``|u| = ū``:

    >>> from ptirl.game import Game, control_penalty
    >>> game = Game.paper(lambda_x=0.0)
    >>> float(control_penalty([0.0, 0.0], game))
    0.0
    >>> round(float(control_penalty([8.0, -8.0], game)), 6)  # 2 · 2 log 2 · ū² r
    10.646741
    """
    u = _as64(u)
    _last_axis("u", u, game.n_input)
    z = u / game.u_bar
    inside = jnp.abs(z) < 1.0
    # Double `where`: keep the discarded branch finite so gradients stay NaN-free.
    zs = jnp.where(inside, z, 0.0)
    per_channel = game.u_bar**2 * game.r
    # log(1 − z²): as log1p(−z²) for small |z| (no cancellation against 2 z atanh z ≈ 2z²),
    # as log1p(−z) + log1p(z) near the boundary (1 − z is exact there, 1 − z² is not).
    log_1mz2 = jnp.where(jnp.abs(zs) < 0.5, jnp.log1p(-zs * zs), jnp.log1p(-zs) + jnp.log1p(zs))
    inner = per_channel * (2.0 * zs * jnp.arctanh(zs) + log_1mz2)
    edge = jnp.where(jnp.abs(z) == 1.0, 2.0 * _LOG2 * per_channel, jnp.inf)
    return jnp.sum(jnp.where(inside, inner, edge), axis=-1)


@jax.jit
def control_penalty_preactivation(s: ArrayLike, game: Game) -> jax.Array:
    """``U(−Ū tanh s)`` computed from the pre-activation ``s`` (``eq:nonquadratic_cost``).

    With ``u = −ū tanh s`` one has ``atanh(u/ū) = −s`` and ``1 − (u/ū)² = 1/cosh² s``, so::

        U(−Ū tanh s) = Σ_l ū_l² r_l (2 s_l tanh s_l − 2 log cosh s_l).

    This is finite for every real ``s``, whereas ``tanh`` rounds to ±1 in float64 for
    ``|s| ≳ 19`` and the ``atanh`` form then returns ``inf``/``NaN``. It increases to
    ``2 log 2 Σ ū_l² r_l`` as ``|s| → ∞``.

    Parameters
    ----------
    s : (..., m) array
    game : Game

    Returns
    -------
    (...) float64 array
    """
    s = _as64(s)
    _last_axis("s", s, game.n_input)
    per = 2.0 * game.u_bar**2 * game.r * _s_tanh_minus_log_cosh(s)
    return jnp.sum(per, axis=-1)


def _safe_power(r2: jax.Array, p: jax.Array) -> jax.Array:
    # (xᵀx)^p with value 0 and derivative 0 at x = 0 (a valid subgradient for p = 1/2).
    pos = r2 > 0.0
    return jnp.where(pos, jnp.where(pos, r2, 1.0) ** p, 0.0)


@jax.jit
def state_penalty(x: ArrayLike, game: Game) -> jax.Array:
    """State penalty of Remark ``rem:cost_induced_fixed_time``.

    ``Q(x) = xᵀQx x + λx κ1 ‖x‖^{2 p_low} + λx κ2 ‖x‖^{2 p_high}``.

    Parameters
    ----------
    x : (..., n) array
    game : Game

    Returns
    -------
    (...) float64 array
        ``Q(x)``; ``Q(0) = 0`` and ``jax.grad`` at ``x = 0`` returns 0 (the ``‖x‖`` term is
        not differentiable there; 0 is a subgradient).
    """
    x = _as64(x)
    _last_axis("x", x, game.n_state)
    r2 = jnp.sum(x * x, axis=-1)
    return (
        _quadratic(x, game.Qx)
        + game.lambda_x * game.kappa1 * _safe_power(r2, game.p_low)
        + game.lambda_x * game.kappa2 * _safe_power(r2, game.p_high)
    )


@jax.jit
def running_cost(x: ArrayLike, s_u: ArrayLike, a: ArrayLike, d: ArrayLike, game: Game) -> jax.Array:
    """Running cost ``ℓ`` of ``eq:running_cost`` with ``u = −Ū tanh(s_u)``.

    ``ℓ = Q(x) + U(−Ū tanh s_u) − γa² aᵀTa − γd² dᵀSd``.

    Parameters
    ----------
    x : (..., n) array
    s_u : (..., m) array
        Control pre-activation (see :class:`Saddle`).
    a : (..., m) array
    d : (..., s) array
    game : Game

    Returns
    -------
    (...) float64 array
    """
    a = _as64(a)
    d = _as64(d)
    _last_axis("a", a, game.n_input)
    _last_axis("d", d, game.n_disturbance)
    return (
        state_penalty(x, game)
        + control_penalty_preactivation(s_u, game)
        - game.gamma_a**2 * _quadratic(a, game.T)
        - game.gamma_d**2 * _quadratic(d, game.S)
    )


def _check_maps(grad_V: jax.Array, g: jax.Array, k: jax.Array, game: Game) -> None:
    n, m, s = game.n_state, game.n_input, game.n_disturbance
    _last_axis("grad_V", grad_V, n)
    if g.ndim < 2 or g.shape[-2:] != (n, m):
        raise ValueError(f"g has shape {g.shape}; expected (..., {n}, {m})")
    if k.ndim < 2 or k.shape[-2:] != (n, s):
        raise ValueError(f"k has shape {k.shape}; expected (..., {n}, {s})")


@jax.jit
def saddle_policies(grad_V: ArrayLike, g: ArrayLike, k: ArrayLike, game: Game) -> Saddle:
    """Pointwise saddle policies for a value gradient (``eq:u_hat``, ``eq:a_hat``, ``eq:d_hat``).

    ``s_u = ½ R⁻¹Ū⁻¹ gᵀ∇V``, ``u = −Ū tanh(s_u)``, ``a = T⁻¹gᵀ∇V / (2γa²)`` and
    ``d = S⁻¹kᵀ∇V / (2γd²)``. With ``∇V = ∇φᵀŴ`` these are the learned policies; with
    ``∇V*`` the ideal ones (``eq:optimal_saddle_policies``: ``eq:u_star``, ``eq:a_star``,
    ``eq:d_star``). ``|u_l| < ū_l`` holds by construction (``eq:learned_saturation_theorem``),
    also in float64: ``s_u`` is clipped to ``±PREACTIVATION_LIMIT`` (18),
    where ``1 − tanh 18 ≈ 4.6e-16`` is still representable (``tanh`` rounds to exactly 1
    from about 19.1 on). The returned ``s_u`` is the clipped pre-activation.

    Parameters
    ----------
    grad_V : (..., n) array
    g : (..., n, m) array
        Input map ``g(x)``.
    k : (..., n, s) array
        Disturbance map ``k(x)``.
    game : Game

    Returns
    -------
    Saddle
        ``(u, a, d, s_u)``, float64.
    """
    grad_V, g, k = _as64(grad_V), _as64(g), _as64(k)
    _check_maps(grad_V, g, k, game)
    gV = jnp.einsum("...nm,...n->...m", g, grad_V)
    kV = jnp.einsum("...ns,...n->...s", k, grad_V)
    s_u = jnp.clip(0.5 * gV / (game.r * game.u_bar), -PREACTIVATION_LIMIT, PREACTIVATION_LIMIT)
    u = -game.u_bar * jnp.tanh(s_u)
    a = spd_solve(game.T, gV) / (2.0 * game.gamma_a**2)
    d = spd_solve(game.S, kV) / (2.0 * game.gamma_d**2)
    return Saddle(u=u, a=a, d=d, s_u=s_u)


@jax.jit
def hamiltonian(
    grad_V: ArrayLike,
    f: ArrayLike,
    g: ArrayLike,
    k: ArrayLike,
    x: ArrayLike,
    u: ArrayLike,
    a: ArrayLike,
    d: ArrayLike,
    game: Game,
) -> jax.Array:
    """Hamiltonian of ``eq:Hamiltonian``.

    ``H = Q(x) + U(u) − γa² aᵀTa − γd² dᵀSd + ∇Vᵀ[f + g(u + a) + k d]``, with ``f``, ``g``,
    ``k`` the values of the plant maps at ``x``.

    Parameters
    ----------
    grad_V, f, x : (..., n) arrays
    g : (..., n, m) array
    k : (..., n, s) array
    u : (..., m) array
        Control, ``|u_l| < ū_l`` (``+inf`` outside the closed box, see
        :func:`control_penalty`).
    a : (..., m) array
    d : (..., s) array
    game : Game

    Returns
    -------
    (...) float64 array
    """
    grad_V, f, g, k = _as64(grad_V), _as64(f), _as64(g), _as64(k)
    u, a, d = _as64(u), _as64(a), _as64(d)
    _check_maps(grad_V, g, k, game)
    _last_axis("f", f, game.n_state)
    _last_axis("a", a, game.n_input)
    _last_axis("d", d, game.n_disturbance)
    xdot = f + jnp.einsum("...nm,...m->...n", g, u + a) + jnp.einsum("...ns,...s->...n", k, d)
    return (
        state_penalty(x, game)
        + control_penalty(u, game)
        - game.gamma_a**2 * _quadratic(a, game.T)
        - game.gamma_d**2 * _quadratic(d, game.S)
        + jnp.sum(grad_V * xdot, axis=-1)
    )
