"""PowerBasis: smoothed fractional powers of quadratic forms, φ(0) = 0, autodiff Jacobians."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from ptirl.basis import ConcatBasis, PolynomialBasis, PowerBasis, check_vanishes_at_origin


def _basis() -> PowerBasis:
    full = np.ones(4)
    pos = np.array([1.0, 1.0, 0.0, 0.0])
    dense = np.array(
        [[2.0, 0.3, 0.1, 0.0], [0.3, 1.0, 0.0, 0.2], [0.1, 0.0, 0.5, 0.0], [0.0, 0.2, 0.0, 0.4]]
    )
    return PowerBasis((full, pos, dense), powers=(1.5, 3.0), eps=1e-3)


def test_labels_order_and_size() -> None:
    b = _basis()
    assert b.size == 6
    assert b.n_state == 4
    assert b.labels == ("pw1^1.5", "pw1^3", "pw2^1.5", "pw2^3", "pw3^1.5", "pw3^3")


def test_vanishes_at_origin_with_zero_gradient() -> None:
    b = _basis()
    check_vanishes_at_origin(b, atol=0.0)
    assert np.all(np.asarray(b(np.zeros(4))) == 0.0)
    jac0 = np.asarray(b.jacobian(np.zeros(4)))
    assert np.all(np.isfinite(jac0))
    assert np.all(jac0 == 0.0)


def test_values_match_formula() -> None:
    b = _basis()
    rng = np.random.default_rng(1)
    x = rng.normal(size=(7, 4))
    got = np.asarray(b(x))
    assert got.dtype == np.float64
    assert got.shape == (7, 6)
    eps = 1e-3
    want = []
    for d in b.matrices:
        q = np.einsum("bi,ij,bj->b", x, d, x)
        for p in b.powers:
            want.append((q + eps**2) ** (p / 2) - eps**p)
    np.testing.assert_allclose(got, np.stack(want, axis=1), rtol=1e-12, atol=1e-15)
    # far from ε the term is the plain power of the (semi)norm
    np.testing.assert_allclose(
        got[:, 0], np.linalg.norm(x, axis=1) ** 1.5, rtol=1e-12, atol=2 * eps**1.5
    )


@pytest.mark.parametrize("scale", [1.0, 1e-2, 3e-3])
def test_jacobian_matches_central_differences(scale: float) -> None:
    b = ConcatBasis(PolynomialBasis(4, degrees=(2,)), _basis())
    rng = np.random.default_rng(2)
    jac = jax.jit(b.jacobian)
    for _ in range(5):
        x = scale * rng.normal(size=4)
        j = np.asarray(jac(x))
        assert j.shape == (16, 4)
        assert j.dtype == np.float64
        h = 1e-6 * scale
        fd = np.stack(
            [(np.asarray(b(x + h * e)) - np.asarray(b(x - h * e))) / (2 * h) for e in np.eye(4)],
            axis=1,
        )
        np.testing.assert_allclose(j, fd, rtol=1e-6, atol=1e-8 * max(1.0, np.max(np.abs(fd))))


def test_diagonal_constructor_groups() -> None:
    b = PowerBasis.diagonal(4, groups=((0, 1), (2, 3)), powers=(1.5,), eps=1e-3)
    x = np.array([3.0, 4.0, 0.0, 0.0])
    v = np.asarray(b(x))
    np.testing.assert_allclose(v[0], 5.0**1.5, rtol=0, atol=2e-3**1.5)
    assert v[1] == 0.0
    assert PowerBasis.diagonal(3).labels == ("pw1^1.5", "pw1^3")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(matrices=()), "at least one"),
        (dict(matrices=(np.array([1.0, -1.0]),)), "semidefinite"),
        (dict(matrices=(np.zeros(2),)), "semidefinite"),
        (dict(matrices=(np.array([[1.0, 1.0], [0.0, 1.0]]),)), "symmetric"),
        (dict(matrices=(np.ones(2), np.ones(3))), "dimensional"),
        (dict(matrices=(np.ones(2),), powers=(1.5, 1.5)), "distinct"),
        (dict(matrices=(np.ones(2),), powers=(0.0,)), "distinct"),
        (dict(matrices=(np.ones(2),), eps=0.0), "eps"),
    ],
)
def test_rejects(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PowerBasis(**kwargs)  # type: ignore[arg-type]


def test_fields_immutable() -> None:
    b = _basis()
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.eps = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        b.matrices[0][0, 0] = 5.0
