"""The sweep's draws: initial states (shells, a box in Ω, a list) and exogenous signals
(decaying multi-sines within the assumed bound), and how the batched loop gets each signal."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ptirl.experiments.batch import SignalParams, certified_bound, params_of
from ptirl.signals import DecayingMultiSine

if TYPE_CHECKING:
    from ptirl.experiments.sweep import InitialStateSpec, SignalFamilySpec

__all__ = [
    "nominal_signal",
    "resolve_family",
    "sample_initial_states",
    "sample_signal_params",
    "signal_kind",
]


def sample_signal_params(
    family: SignalFamilySpec, nominal: DecayingMultiSine, n: int, rng: np.random.Generator
) -> SignalParams:
    """``n`` draws of a signal family as stacked :class:`SignalParams` (leading axis n).

    ``"random"``: the nominal signal's frequencies, uniform phases in ``[0, 2π)``,
    amplitudes uniform in ``[−1, 1]`` rescaled so the certified bound is
    ``bound · U(amplitude_range)``, decay uniform in ``decay_range``. ``"nominal"``: the
    nominal signal repeated. ``"zero"``: zero amplitudes.
    """
    base = params_of(nominal)
    shape = base.amplitudes.shape
    if family.kind == "auto":
        raise ValueError("resolve kind = 'auto' against the scenario first (resolve_family)")
    if family.kind == "nominal":
        amp, ph, dec = (
            np.broadcast_to(base.amplitudes, (n, *shape)).copy(),
            np.broadcast_to(base.phases, (n, *shape)).copy(),
            np.full(n, base.decay),
        )
    elif family.kind == "zero":
        amp, ph, dec = np.zeros((n, *shape)), np.zeros((n, *shape)), np.zeros(n)
    else:
        bound = family.bound if family.bound is not None else nominal.bound
        raw = rng.uniform(-1.0, 1.0, size=(n, *shape))
        frac = rng.uniform(*family.amplitude_range, size=n)
        amp = raw * (bound * frac / certified_bound(raw))[:, None, None]
        ph = rng.uniform(0.0, 2.0 * math.pi, size=(n, *shape))
        dec = rng.uniform(*family.decay_range, size=n)
    freqs = np.broadcast_to(base.freqs, (n, *shape)).copy()
    return SignalParams(amp, freqs, ph, dec)


def sample_initial_states(
    spec: InitialStateSpec,
    n_runs: int,
    n_state: int,
    omega_radius: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Initial states and their group radius: ``(x0s (R, n), radius (R,))``.

    ``"shells"``: ``n_runs`` split as evenly as possible over the radii (the first radii get
    the remainder), directions uniform on the sphere; ``"balls"``: the same split, uniform in
    each ball ``‖x0‖ ≤ r`` (group radius ``r``). ``"box"``: rejection sampling of the
    box inside Ω; the group radius is ``‖x0‖``. ``"list"``: the points, cycled to ``n_runs``.
    """
    if spec.sampling in ("shells", "balls"):
        radii = np.asarray(spec.radii, dtype=float)
        if np.any(radii > omega_radius):
            raise ValueError(f"radii {radii.tolist()} exceed Ω's radius {omega_radius:g}")
        counts = np.full(len(radii), n_runs // len(radii))
        counts[: n_runs % len(radii)] += 1
        labels = np.repeat(radii, counts)
        z = rng.standard_normal((n_runs, n_state))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        if spec.sampling == "balls":  # the radius of a uniform point in the n-ball: r U^(1/n)
            return z * (labels * rng.uniform(size=n_runs) ** (1.0 / n_state))[:, None], labels
        return z * labels[:, None], labels
    if spec.sampling == "box":
        lo = np.asarray(spec.low, dtype=float)
        hi = np.asarray(spec.high, dtype=float)
        if lo.shape != (n_state,) or hi.shape != (n_state,) or np.any(lo > hi):
            raise ValueError(f"box low {lo.tolist()} / high {hi.tolist()}: need {n_state} values")
        out: list[np.ndarray] = []
        for _ in range(1000):
            cand = rng.uniform(lo, hi, size=(max(n_runs, 16), n_state))
            out.extend(cand[np.linalg.norm(cand, axis=1) <= omega_radius])
            if len(out) >= n_runs:
                x0s = np.asarray(out[:n_runs])
                return x0s, np.linalg.norm(x0s, axis=1)
        raise ValueError(f"the box [{lo.tolist()}, {hi.tolist()}] barely meets Ω")
    pts = np.asarray(spec.points, dtype=float)
    x0s = pts[np.arange(n_runs) % len(pts)]
    return x0s, np.linalg.norm(x0s, axis=1)


def resolve_family(family: SignalFamilySpec, scenario_signal: str) -> SignalFamilySpec:
    """``kind = "auto"``: ``"random"`` if the scenario has the paper's signal, else nominal."""
    if family.kind != "auto":
        return family
    kind = "random" if scenario_signal == "paper" else "nominal"
    return family.model_copy(update={"kind": kind})


def signal_kind(family: SignalFamilySpec, scenario_signal: str) -> str:
    """How the compiled loop gets the signal: traced parameters, zero, or the scenario's own
    (a user function, the same for every run)."""
    family = resolve_family(family, scenario_signal)
    if family.kind == "zero" or (family.kind == "nominal" and scenario_signal == "zero"):
        return "zero"
    if family.kind == "nominal" and scenario_signal != "paper":
        return "static"
    return "params"


def nominal_signal(dim: int, paper: Callable[[], DecayingMultiSine]) -> DecayingMultiSine:
    """The multi-sine whose frequencies (and, for ``"nominal"``, everything) the draws use:
    the paper's signal, its rows cycled for a plant with another number of channels."""
    sig = paper()
    if sig.dim == dim:
        return sig
    rows = np.arange(dim) % sig.dim
    return DecayingMultiSine(sig.amplitudes[rows], sig.freqs[rows], sig.phases[rows], sig.decay)
