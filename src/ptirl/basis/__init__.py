"""Critic basis functions ``φ`` with ``φ(0) = 0`` and autodiff Jacobians (``eq:value_approx``)."""

from ptirl.basis.base import Basis, ConcatBasis, check_vanishes_at_origin
from ptirl.basis.polynomial import PolynomialBasis
from ptirl.basis.power import PowerBasis
from ptirl.basis.rbf import RBFBasis

__all__ = [
    "Basis",
    "ConcatBasis",
    "PolynomialBasis",
    "PowerBasis",
    "RBFBasis",
    "check_vanishes_at_origin",
]
