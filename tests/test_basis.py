"""Critic bases: labels, values, φ(0) = 0, autodiff Jacobians against finite differences."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import final

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.basis import (
    Basis,
    ConcatBasis,
    PolynomialBasis,
    RBFBasis,
    check_vanishes_at_origin,
)


@final
@dataclasses.dataclass(frozen=True, eq=False)
class _UnshiftedRBF(Basis):
    """The paper's literal Gaussians: φ(0) ≠ 0."""

    centres: np.ndarray
    labels: tuple[str, ...] = ("g1", "g2", "g3")
    n_state: int = 2

    def _evaluate(self, x: jax.Array) -> jax.Array:
        c = jnp.asarray(self.centres)
        return jnp.exp(-jnp.sum((x[None, :] - c) ** 2, axis=1) / 2.0)


def _monomial_reference(label: str, x: np.ndarray) -> float:
    """Evaluate a label such as 'x1^2*x3' directly."""
    val = 1.0
    for factor in label.split("*"):
        m = re.fullmatch(r"x(\d+)(?:\^(\d+))?", factor)
        assert m is not None, label
        val *= x[int(m.group(1)) - 1] ** int(m.group(2) or 1)
    return val


def _central_differences(basis: Basis, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    phi = jax.jit(basis.__call__)
    cols = [
        (np.asarray(phi(x + h * e)) - np.asarray(phi(x - h * e))) / (2 * h) for e in np.eye(x.size)
    ]
    return np.stack(cols, axis=1)


def _bases() -> list[Basis]:
    return [
        PolynomialBasis(4, degrees=(2, 4)),
        RBFBasis.random_in_ball(n_state=4, n_centres=20, radius=2.0, width=1.2, seed=3),
        ConcatBasis(
            PolynomialBasis(4),
            RBFBasis.grid_in_box(lower=-np.ones(4), upper=np.ones(4), points_per_axis=2, width=0.8),
        ),
    ]


# --------------------------------------------------------------------------- polynomial


def test_polynomial_count_order_and_labels() -> None:
    b = PolynomialBasis(4, degrees=(2, 4))
    assert b.size == 45 == math.comb(5, 2) + math.comb(7, 4)
    assert b.labels[:5] == ("x1^2", "x1*x2", "x1*x3", "x1*x4", "x2^2")
    assert b.labels[9] == "x4^2"
    assert b.labels[10] == "x1^4"
    assert b.labels[-1] == "x4^4"
    for lab in ("x1*x3", "x1^2*x2^2", "x1*x2*x3*x4", "x2^3*x4"):
        assert lab in b.labels
    assert len(set(b.labels)) == 45
    assert PolynomialBasis(4, degrees=(4, 2)).labels == b.labels  # degrees sorted
    assert PolynomialBasis(2).labels == ("x1^2", "x1*x2", "x2^2")
    assert PolynomialBasis(3, degrees=(1,)).labels == ("x1", "x2", "x3")


def test_polynomial_values_match_labels() -> None:
    b = PolynomialBasis(4, degrees=(2, 3, 4))
    x = np.array([0.7, -1.3, 0.4, 2.1])
    got = b(x)
    assert got.shape == (b.size,)
    assert got.dtype == jnp.float64
    np.testing.assert_allclose(got, [_monomial_reference(lab, x) for lab in b.labels], rtol=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(n_state=4, degrees=(0, 2)), r"degrees\[i\] = 0 is outside its allowed range \[1"),
        (dict(n_state=4, degrees=(2, 2)), "distinct"),
        (dict(n_state=4, degrees=()), "non-empty"),
        (dict(n_state=0), r"n_state = 0 is outside its allowed range \[1"),
        (dict(n_state=2.5), "n_state = 2.5 is not an integer"),
    ],
)
def test_polynomial_rejects(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PolynomialBasis(**kwargs)  # type: ignore[arg-type]


def test_polynomial_jacobian_finite_at_origin() -> None:
    # x**e with e = 0 would give NaN derivatives at 0; products must not.
    b = PolynomialBasis(3, degrees=(1, 2, 3))
    jac = np.asarray(b.jacobian(np.zeros(3)))
    assert np.all(np.isfinite(jac))
    np.testing.assert_array_equal(jac[:3], np.eye(3))  # degree-1 rows
    np.testing.assert_array_equal(jac[3:], 0.0)


# --------------------------------------------------------------------------- RBF


def test_rbf_values_formula_and_vanishing() -> None:
    rng = np.random.default_rng(0)
    c = rng.standard_normal((6, 3))
    w = rng.uniform(0.5, 2.0, 6)
    b = RBFBasis(centres=c, widths=w)
    assert b.labels == ("rbf1", "rbf2", "rbf3", "rbf4", "rbf5", "rbf6")
    assert (b.size, b.n_state) == (6, 3)
    x = rng.standard_normal(3)
    ref = np.exp(-np.sum((x - c) ** 2, 1) / (2 * w**2)) - np.exp(-np.sum(c**2, 1) / (2 * w**2))
    np.testing.assert_allclose(b(x), ref, rtol=1e-13, atol=1e-16)
    np.testing.assert_array_equal(b(np.zeros(3)), np.zeros(6))
    check_vanishes_at_origin(b)
    scalar = RBFBasis(centres=c, widths=0.9)
    np.testing.assert_array_equal(scalar.widths, np.full(6, 0.9))
    assert RBFBasis(centres=c, widths=w, prefix="g").labels[0] == "g1"
    # a far, narrow centre (shift e^{-3200} underflows): direct branch, still φ(0) = 0
    far = RBFBasis(centres=np.array([[40.0, 40.0], [1.0, 0.0]]), widths=np.array([0.5, 1.0]))
    np.testing.assert_array_equal(far(np.zeros(2)), [0.0, 0.0])
    np.testing.assert_allclose(
        far(np.array([40.0, 40.0])), [1.0, np.exp(-(39**2 + 40**2) / 2) - np.exp(-0.5)]
    )
    assert np.all(np.isfinite(far.jacobian(np.array([40.0, 39.5]))))


def test_rbf_constructors_deterministic() -> None:
    a = RBFBasis.random_in_ball(n_state=4, n_centres=20, radius=2.0, width=1.0, seed=11)
    b = RBFBasis.random_in_ball(n_state=4, n_centres=20, radius=2.0, width=1.0, seed=11)
    c = RBFBasis.random_in_ball(4, 20, 2.0, 1.0, 12)  # positional, as the runner calls it
    np.testing.assert_array_equal(a.centres, b.centres)
    assert not np.allclose(a.centres, c.centres)
    assert a.centres.shape == (20, 4)
    assert np.all(np.linalg.norm(a.centres, axis=1) <= 2.0)
    grid = RBFBasis.grid_in_box(lower=[-1, -2], upper=[1, 2], points_per_axis=(3, 1), width=0.5)
    np.testing.assert_array_equal(grid.centres, [[-1, 0], [0, 0], [1, 0]])
    assert (
        RBFBasis.grid_in_box(lower=-np.ones(4), upper=np.ones(4), points_per_axis=3, width=1).size
        == 81
    )
    check_vanishes_at_origin(grid)  # a centre at the origin is fine once shifted


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(centres=np.zeros(3), widths=1.0), r"centres has shape \(3,\)"),
        (dict(centres=np.zeros((2, 3)), widths=[1.0, 2.0, 3.0]), r"widths has shape \(3,\)"),
        (dict(centres=np.zeros((2, 3)), widths=[1.0, -2.0]), "widths .* outside"),
        (dict(centres=np.full((2, 3), np.inf), widths=1.0), "non-finite"),
    ],
)
def test_rbf_rejects(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RBFBasis(**kwargs)  # type: ignore[arg-type]


def test_rbf_fields_immutable() -> None:
    b = RBFBasis(centres=np.ones((2, 2)), widths=1.0)
    with pytest.raises(ValueError, match="read-only"):
        b.centres[0, 0] = 5.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.prefix = "z"  # type: ignore[misc]


# --------------------------------------------------------------------------- shared


@pytest.mark.parametrize("basis", _bases(), ids=["poly24", "rbf20", "concat"])
def test_jacobian_matches_central_differences(basis: Basis) -> None:
    rng = np.random.default_rng(4)
    jac = jax.jit(basis.jacobian)
    for _ in range(3):
        x = rng.uniform(-1.5, 1.5, 4)
        got = np.asarray(jac(x))
        assert got.shape == (basis.size, 4)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, _central_differences(basis, x), rtol=1e-7, atol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("basis", _bases(), ids=["poly24", "rbf20", "concat"])
def test_vanishes_batches_and_jits(basis: Basis) -> None:
    check_vanishes_at_origin(basis)
    xs = np.random.default_rng(5).standard_normal((3, 2, 4))
    vals, jacs = basis(xs), basis.jacobian(xs)
    assert vals.shape == (3, 2, basis.size)
    assert jacs.shape == (3, 2, basis.size, 4)
    assert vals.dtype == jacs.dtype == jnp.float64
    np.testing.assert_allclose(vals[1, 0], basis(xs[1, 0]), rtol=1e-15)
    np.testing.assert_allclose(jacs[2, 1], basis.jacobian(xs[2, 1]), rtol=1e-15)
    # passed as a static argument (hash by identity) and closed over inside an outer jit
    w = jnp.arange(basis.size, dtype=jnp.float64)
    static = jax.jit(lambda b, x: b.jacobian(x).T @ w + w @ b(x), static_argnums=0)
    ref = basis.jacobian(xs[0, 0]).T @ w + w @ basis(xs[0, 0])
    np.testing.assert_allclose(static(basis, xs[0, 0]), ref, rtol=1e-14)
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 4\)"):
        basis(np.zeros(3))


def test_check_vanishes_names_offending_labels() -> None:
    b = _UnshiftedRBF(centres=np.array([[0.0, 0.0], [1.0, 0.0], [40.0, 40.0]]))
    with pytest.raises(ValueError, match=r"g1 \(φ\(0\) = 1\), g2 \(φ\(0\) = 0.607\)") as info:
        check_vanishes_at_origin(b)
    assert "g3" not in str(info.value)  # exp(-1600) = 0 passes
    check_vanishes_at_origin(b, atol=1.0)
    nan = _UnshiftedRBF(centres=np.array([[np.nan, 0.0], [1.0, 0.0], [40.0, 40.0]]))
    with pytest.raises(ValueError, match=r"g1 \(φ\(0\) = nan\)"):
        check_vanishes_at_origin(nan, atol=1.0)


def test_concat_labels_and_errors() -> None:
    p2, p4 = PolynomialBasis(2), PolynomialBasis(2, degrees=(4,))
    rbf = RBFBasis(centres=np.ones((2, 2)), widths=1.0)
    cat = ConcatBasis(p2, rbf, p4)
    assert cat.labels == p2.labels + rbf.labels + p4.labels
    assert cat.size == 3 + 2 + 5
    x = np.array([0.3, -0.8])
    np.testing.assert_allclose(cat(x), np.concatenate([p2(x), rbf(x), p4(x)]), rtol=1e-15)
    with pytest.raises(ValueError, match="not unique"):
        ConcatBasis(rbf, RBFBasis(centres=np.zeros((1, 2)), widths=1.0))
    ConcatBasis(rbf, RBFBasis(centres=np.zeros((1, 2)), widths=1.0, prefix="wide"))
    with pytest.raises(ValueError, match=r"n_state \[2, 3\]"):
        ConcatBasis(p2, PolynomialBasis(3))
    with pytest.raises(ValueError, match="at least one"):
        ConcatBasis()
