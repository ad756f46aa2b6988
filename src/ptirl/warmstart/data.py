"""Step 2 of App. B: measured trajectories under a bounded excitation or a feedback.

The plant is integrated by :func:`ptirl.simulate.closed_loop` (RK4, input held over each
sample interval); this stands in for the measurement, and the fit sees only the returned
states and inputs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import final

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401

# isort: split
import jax
import jax.numpy as jnp

from ptirl._checks import check_int, check_positive, check_real
from ptirl.plants.base import ControlAffinePlant
from ptirl.signals import MultiSineProbe
from ptirl.simulate import closed_loop, input_sequence, policy_law
from ptirl.warmstart.checks import Policy, check_u_bar

__all__ = ["ExcitationData", "closed_loop_rollout", "collect_excitation_data"]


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


@functools.partial(jax.jit, static_argnums=(0, 3, 4))
def _open_loop(
    plant: ControlAffinePlant, x0s: jax.Array, U: jax.Array, dt: float, substeps: int
) -> jax.Array:
    def one(x0: jax.Array, u_seq: jax.Array) -> jax.Array:
        res = closed_loop(
            plant,
            input_sequence,
            x0,
            dt=dt,
            n_samples=u_seq.shape[0],
            substeps=substeps,
            inputs=u_seq,
            record=lambda s: s.x_next,
        )
        return jnp.concatenate([x0[None, :], res.records], axis=0)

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
    def one(x0: jax.Array) -> tuple[jax.Array, jax.Array]:
        res = closed_loop(
            plant,
            policy_law(policy),
            x0,
            dt=dt,
            n_samples=n_steps,
            substeps=substeps,
            record=lambda s: (s.x_next, s.u),
        )
        xs, us = res.records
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
        ub = check_u_bar(u_bar, m)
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
