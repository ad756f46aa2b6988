"""Layer 4: data-driven warm starts for the learner.

* :mod:`~ptirl.warmstart.koopman` -- the Koopman/EDMD construction of an admissible initial
  policy and initial critic weights from measured data (paper App. B,
  ``app:koopman_warm_start``): :func:`koopman_warm_start` chains its steps,
  :mod:`~ptirl.warmstart.lifting` (``ψ``), :mod:`~ptirl.warmstart.data` (measured
  trajectories), :mod:`~ptirl.warmstart.edmd` (the lifted model) and
  :mod:`~ptirl.warmstart.certificate` (lifted LQR, constraint scaling, certificate, the
  learner's start); :mod:`~ptirl.warmstart.checks` holds their shared argument checks.
"""

from ptirl.warmstart.koopman import (
    Certificate,
    CertificateError,
    ExcitationData,
    GainScaling,
    KoopmanModel,
    LiftedLQR,
    Lifting,
    PredictionStats,
    WarmStart,
    WeightFit,
    certify,
    closed_loop_rollout,
    collect_excitation_data,
    fit_edmd,
    koopman_warm_start,
    lifted_lqr,
    sample_ball,
    scale_gain,
    warm_start_policy,
    warm_start_weights,
)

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
