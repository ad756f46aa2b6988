"""Plant models against independent NumPy physics; validation and loading of user plants."""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ptirl.game import Game, hamiltonian, saddle_policies
from ptirl.plants import (
    ControlAffinePlant,
    LinearPlant,
    TwoLinkManipulator,
    VamvoudakisLewis2010,
    load_plant,
    validate_plant,
)

# --------------------------------------------------------------------------- manipulator
# Independent NumPy transcription of the paper's model (sec:simulation), numbers inline.


def _np_M(q: np.ndarray) -> np.ndarray:
    c = np.cos(q[1])
    return np.array([[2.70 + 0.70 * c, 0.80 + 0.35 * c], [0.80 + 0.35 * c, 0.80]])


def _np_C(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    s = np.sin(q[1])
    return np.array([[-0.35 * qd[1] * s, -0.35 * (qd[0] + qd[1]) * s], [0.35 * qd[0] * s, 0.0]])


_NP_D = np.diag([0.12, 0.08])


def _np_G(q: np.ndarray) -> np.ndarray:
    s12 = 2.6 * np.sin(q[0] + q[1])
    return np.array([8.5 * np.sin(q[0]) + s12, s12])


def _np_drift(x: np.ndarray) -> np.ndarray:
    q, qd = x[:2], x[2:]
    qdd = np.linalg.solve(_np_M(q), -_np_C(q, qd) @ qd - _NP_D @ qd - _np_G(q))
    return np.concatenate([qd, qdd])


@pytest.fixture(scope="module")
def arm() -> TwoLinkManipulator:
    return TwoLinkManipulator()


def test_manipulator_satisfies_the_equations_of_motion(arm: TwoLinkManipulator) -> None:
    rng = np.random.default_rng(0)
    dyn = jax.jit(arm.dynamics)
    for _ in range(20):
        x = rng.uniform(-np.pi, np.pi, 4) * np.array([1, 1, 2, 2])
        u, a, tau = rng.uniform(-8, 8, 2), rng.standard_normal(2), rng.standard_normal(2)
        xdot = np.asarray(dyn(x, u, a, tau))
        q, qd, qdd = x[:2], x[2:], xdot[2:]
        np.testing.assert_array_equal(xdot[:2], qd)
        lhs = _np_M(q) @ qdd + _np_C(q, qd) @ qd + _NP_D @ qd + _np_G(q)
        np.testing.assert_allclose(lhs, u + a + tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(arm.drift(x)), _np_drift(x), rtol=1e-12, atol=1e-13)


def test_manipulator_maps_and_structure(arm: TwoLinkManipulator) -> None:
    rng = np.random.default_rng(1)
    x = rng.standard_normal(4)
    g, k = np.asarray(arm.input_map(x)), np.asarray(arm.disturbance_map(x))
    minv = np.linalg.inv(_np_M(x[:2]))
    np.testing.assert_array_equal(g[:2], 0.0)
    np.testing.assert_allclose(g[2:], minv, rtol=1e-13)
    np.testing.assert_array_equal(k, g)  # the torque disturbance enters like u
    np.testing.assert_allclose(
        arm.mass_matrix_inverse(x[:2]) @ arm.mass_matrix(x[:2]), np.eye(2), atol=1e-14
    )
    # Ṁ − 2C is skew-symmetric (passivity of the Euler–Lagrange model)
    q, qd = jnp.asarray(x[:2]), jnp.asarray(x[2:])
    _, mdot = jax.jvp(arm.mass_matrix, (q,), (qd,))
    skew = np.asarray(mdot - 2 * arm.coriolis_matrix(q, qd))
    np.testing.assert_allclose(skew + skew.T, 0.0, atol=1e-14)
    for out in (arm.drift(x), arm.input_map(x), arm.disturbance_map(x)):
        assert out.dtype == jnp.float64


def test_manipulator_origin_equilibrium_and_linearization(arm: TwoLinkManipulator) -> None:
    np.testing.assert_array_equal(arm.drift(np.zeros(4)), np.zeros(4))
    A, B = arm.linearization()
    assert A.dtype == B.dtype == np.float64
    assert (A.shape, B.shape) == ((4, 4), (4, 2))
    # closed form at q = q̇ = 0: A = [[0, I], [−M0⁻¹ ∂G/∂q, −M0⁻¹ D]], B = [0; M0⁻¹]
    m0inv = np.linalg.inv(np.array([[3.40, 1.15], [1.15, 0.80]]))
    dG = np.array([[8.5 + 2.6, 2.6], [2.6, 2.6]])
    A_ref = np.block([[np.zeros((2, 2)), np.eye(2)], [-m0inv @ dG, -m0inv @ _NP_D]])
    np.testing.assert_allclose(A, A_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(B, np.vstack([np.zeros((2, 2)), m0inv]), rtol=1e-13)
    # and against central differences of the NumPy drift, away from the origin too
    x0 = np.array([0.4, -0.7, 0.3, 0.9])
    h = 1e-6
    fd = np.stack([(_np_drift(x0 + h * e) - _np_drift(x0 - h * e)) / (2 * h) for e in np.eye(4)], 1)
    np.testing.assert_allclose(arm.linearization(x0)[0], fd, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(inertia_a=0.9), "not positive definite for all q2"),
        (dict(inertia_c=0.0), "inertia_c = 0 is outside"),
        (dict(damping2=-0.1), "damping2 = -0.1 is outside"),
        (dict(gravity1=float("nan")), "gravity1 = nan is not finite"),
    ],
)
def test_manipulator_rejects_bad_parameters(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TwoLinkManipulator(**kwargs)


# --------------------------------------------------------------------------- linear / benchmark


def test_linear_plant() -> None:
    rng = np.random.default_rng(2)
    A, B, E = rng.standard_normal((3, 3)), rng.standard_normal((3, 2)), rng.standard_normal((3, 1))
    p = LinearPlant(A, B, E)
    assert (p.n_state, p.n_input, p.n_disturbance) == (3, 2, 1)
    x, u, a, d = rng.standard_normal(3), rng.standard_normal(2), rng.standard_normal(2), [0.3]
    np.testing.assert_allclose(p.dynamics(x, u, a, d), A @ x + B @ (u + a) + E @ d, rtol=1e-14)
    A2, B2 = p.linearization()
    np.testing.assert_allclose(A2, A, rtol=1e-15)
    np.testing.assert_array_equal(B2, B)
    assert LinearPlant(A, B).disturbance_map(x).shape == (3, 1)
    validate_plant(p)
    with pytest.raises(ValueError, match=r"A has shape \(3, 2\)"):
        LinearPlant(B, B)
    with pytest.raises(ValueError, match=r"B has shape \(2, 2\); allowed: \(3, m\)"):
        LinearPlant(A, B[:2])
    with pytest.raises(ValueError, match=r"E has shape \(2, 1\)"):
        LinearPlant(A, B, E[:2])


def test_benchmark_known_value_solves_the_hjb() -> None:
    plant = VamvoudakisLewis2010()
    validate_plant(plant)
    rng = np.random.default_rng(3)
    xs = rng.uniform(-2, 2, (25, 2))
    # Unconstrained HJB with Q = I, R = 1: xᵀx + u*² + ∇V*ᵀ(f + g u*) = 0.
    grad_v = jax.jit(jax.vmap(jax.grad(plant.optimal_value)))(xs)
    f = jax.jit(jax.vmap(plant.drift))(xs)
    g = jax.jit(jax.vmap(plant.input_map))(xs)
    u = plant.optimal_control(xs)
    resid = (
        np.sum(xs**2, 1)
        + u[:, 0] ** 2
        + np.einsum("bn,bn->b", grad_v, f + (g @ u[:, :, None])[..., 0])
    )
    np.testing.assert_allclose(resid, 0.0, atol=1e-12)
    # Through ptirl's constrained game: ū → ∞ makes U(u) → u², γ → ∞ switches a, d off.
    game = Game.create(
        u_bar=1e5, r=1.0, T=np.eye(1), S=np.eye(1), gamma_a=1e6, gamma_d=1e6, Qx=np.eye(2)
    )
    k = jax.jit(jax.vmap(plant.disturbance_map))(xs)
    sad = jax.jit(saddle_policies)(grad_v, g, k, game)
    np.testing.assert_allclose(sad.u, u, rtol=1e-8, atol=1e-12)
    H = jax.jit(hamiltonian)(grad_v, f, g, k, xs, sad.u, sad.a, sad.d, game)
    np.testing.assert_allclose(H, 0.0, atol=1e-8)


# --------------------------------------------------------------------------- validate / load

_USER_MODULE = '''
import jax.numpy as jnp
import numpy as np

from ptirl.plants import ControlAffinePlant


class Pendulum:
    """Duck-typed (not a subclass): the interface is enough."""

    n_state = 2
    n_input = 1
    n_disturbance = 1

    def __init__(self, damping=0.1):
        self.damping = damping

    def drift(self, x):
        return jnp.array([x[1], -jnp.sin(x[0]) - self.damping * x[1]])

    def input_map(self, x):
        return jnp.array([[0.0], [1.0]])

    def disturbance_map(self, x):
        return jnp.array([[0.0], [1.0]])


class WrongShape(Pendulum):
    def input_map(self, x):
        return jnp.ones((2, 2))


class NotTraceable(Pendulum):
    def drift(self, x):
        return np.array([float(x[1]), -np.sin(float(x[0]))])


class NonFinite(Pendulum):
    def disturbance_map(self, x):
        return jnp.array([[jnp.nan], [1.0]])


class BadDims(Pendulum):
    n_input = 0


class Offset(Pendulum):
    def drift(self, x):
        return jnp.array([x[1] + 1.0, 0.0 * x[0]])


class NoMaps:
    n_state = 2

    def drift(self, x):
        return x


class Abstract(ControlAffinePlant):
    n_state = 1


def not_a_class(x):
    return x
'''

_MOD = "ptirl_test_user_plants"


@pytest.fixture(scope="module")
def user_module(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    root: Path = tmp_path_factory.mktemp("user_plants")
    (root / f"{_MOD}.py").write_text(textwrap.dedent(_USER_MODULE))
    sys.path.insert(0, str(root))
    yield _MOD
    sys.path.remove(str(root))
    sys.modules.pop(_MOD, None)


def test_load_plant_user_class_with_params(user_module: str) -> None:
    p = load_plant(f"{user_module}:Pendulum", damping=0.5)
    assert p.damping == 0.5  # type: ignore[attr-defined]
    np.testing.assert_allclose(p.drift(jnp.array([0.0, 1.0])), [1.0, -0.5])
    arm = load_plant("ptirl.plants.manipulator:TwoLinkManipulator", damping1=0.2)
    assert isinstance(arm, TwoLinkManipulator)
    assert arm.damping1 == 0.2


@pytest.mark.parametrize(
    ("attr", "params", "match"),
    [
        ("WrongShape", {}, r"WrongShape.input_map\(x\) returned shape \(2, 2\); expected \(2, 1\)"),
        ("NotTraceable", {}, r"NotTraceable.drift\(x\) is not a JAX-traceable array function"),
        ("NonFinite", {}, r"NonFinite.disturbance_map\(x\) has non-finite entries"),
        ("BadDims", {}, r"BadDims.n_input = 0; allowed: an integer >= 1"),
        ("Offset", {}, r"Offset.drift\(0\) = \[1.0, 0.0\]; allowed: f\(0\) = 0"),
        ("NoMaps", {}, r"class NoMaps lacks \['input_map', 'disturbance_map'\]"),
        ("not_a_class", {}, "'not_a_class' is a function, not a class"),
        ("Missing", {}, "has no attribute 'Missing'"),
        ("Pendulum", {"mass": 1.0}, r"cannot construct Pendulum\(\*\*\{'mass': 1.0\}\)"),
        ("Abstract", {}, "cannot construct Abstract"),
    ],
)
def test_load_plant_errors(
    user_module: str, attr: str, params: dict[str, float], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        load_plant(f"{user_module}:{attr}", **params)


@pytest.mark.parametrize(
    ("path", "match"),
    [
        ("no_such_module_xyz:Plant", "cannot import module 'no_such_module_xyz'"),
        ("ptirl.plants.manipulator", "allowed: 'package.module:ClassName'"),
        (":Plant", "allowed: 'package.module:ClassName'"),
    ],
)
def test_load_plant_bad_paths(path: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        load_plant(path)


@pytest.mark.parametrize(
    "plant",
    [TwoLinkManipulator(), VamvoudakisLewis2010(), LinearPlant(-np.eye(2), np.ones((2, 1)))],
    ids=["arm", "vl2010", "linear"],
)
def test_builtin_plants_validate_and_trace(plant: ControlAffinePlant) -> None:
    validate_plant(plant)
    x = np.linspace(0.3, -0.6, plant.n_state)
    validate_plant(plant, x)
    for method in ("drift", "input_map", "disturbance_map"):
        eager = getattr(plant, method)(x)
        jitted = jax.jit(getattr(plant, method))(x)
        assert eager.dtype == jitted.dtype == jnp.float64
        np.testing.assert_allclose(eager, jitted, rtol=1e-14)
    with pytest.raises(ValueError, match="validate_plant got x of shape"):
        validate_plant(plant, np.zeros(plant.n_state + 1))
