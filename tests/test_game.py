"""The constrained game against quadrature, closed forms and a numerical min-max."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from ptirl.game import (
    UNROLLED_SOLVE_ORDER,
    Game,
    Saddle,
    control_penalty,
    control_penalty_preactivation,
    hamiltonian,
    running_cost,
    saddle_policies,
    spd_solve,
    state_penalty,
)

N, M, S = 4, 2, 3


def _spd(rng: np.random.Generator, k: int) -> np.ndarray:
    a = rng.standard_normal((k, k))
    return a @ a.T + k * np.eye(k)


@pytest.fixture(scope="module")
def game() -> Game:
    """A game with distinct per-channel weights and a 3-dim disturbance (s ≠ m ≠ n)."""
    rng = np.random.default_rng(7)
    return Game.create(
        u_bar=[8.0, 3.0],
        r=[0.06, 0.4],
        T=_spd(rng, M),
        S=_spd(rng, S),
        gamma_a=3.5,
        gamma_d=4.5,
        Qx=_spd(rng, N),
        lambda_x=41.37109,
        kappa1=0.6,
        kappa2=0.04,
        p_low=0.5,
        p_high=1.5,
    )


def _u_quad(u: np.ndarray, u_bar: np.ndarray, r: np.ndarray) -> float:
    """eq:nonquadratic_cost by adaptive quadrature of its integral definition."""
    total = 0.0
    for ul, ub, rl in zip(u, u_bar, r, strict=True):
        val, _ = scipy.integrate.quad(
            lambda s, ub=ub: np.arctanh(s / ub), 0.0, ul, epsabs=1e-13, epsrel=1e-13
        )
        total += 2.0 * ub * rl * val
    return total


def _u_numpy(u: np.ndarray, u_bar: np.ndarray, r: np.ndarray) -> float:
    z = u / u_bar
    return float(np.sum(2 * u_bar * r * (u * np.arctanh(z) + 0.5 * u_bar * np.log(1 - z * z))))


# --------------------------------------------------------------------------- Game


def test_paper_game_values_and_float64() -> None:
    g = Game.paper(lambda_x=41.37109)
    np.testing.assert_array_equal(g.Qx, np.diag([7.0, 6.0, 1.5, 1.2]))
    np.testing.assert_array_equal(g.R, 0.06 * np.eye(2))
    np.testing.assert_array_equal(g.T, 0.8 * np.eye(2))
    np.testing.assert_array_equal(g.S, np.eye(2))
    np.testing.assert_array_equal(g.u_bar, [8.0, 8.0])
    assert (float(g.gamma_a), float(g.gamma_d)) == (3.5, 4.5)
    assert (float(g.kappa1), float(g.kappa2), float(g.lambda_x)) == (0.6, 0.04, 41.37109)
    assert (float(g.p_low), float(g.p_high)) == (0.5, 1.5)
    assert (g.n_state, g.n_input, g.n_disturbance) == (4, 2, 2)
    for leaf in jax.tree_util.tree_leaves(g):
        assert leaf.dtype == jnp.float64


def test_game_is_a_pytree_through_jit() -> None:
    g = Game.paper(lambda_x=2.0)
    leaves, treedef = jax.tree_util.tree_flatten(g)
    assert len(leaves) == 12
    rebuilt = jax.tree_util.tree_unflatten(treedef, leaves)
    assert isinstance(rebuilt, Game)
    x = jnp.array([0.3, -0.2, 0.1, 0.4])
    jitted = jax.jit(lambda gg, xx: state_penalty(xx, gg))
    np.testing.assert_allclose(jitted(g, x), state_penalty(x, g), rtol=1e-15)
    doubled = jax.tree_util.tree_map(lambda v: v, g)
    assert isinstance(doubled, Game)


_GOOD = dict(
    u_bar=8.0,
    r=0.06,
    T=np.eye(2),
    S=np.eye(2),
    gamma_a=1.0,
    gamma_d=1.0,
    Qx=np.eye(4),
)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("T", np.array([[1.0, 0.5], [0.0, 1.0]]), "T .* not symmetric"),
        ("T", np.array([[1.0, 2.0], [2.0, 1.0]]), "T .* not positive definite"),
        ("S", np.ones(3), r"S has shape \(3,\)"),
        ("Qx", -np.eye(4), "Qx .* not positive definite"),
        ("Qx", np.full((4, 4), np.nan), "Qx .* non-finite"),
        ("u_bar", [8.0, -1.0], "u_bar .* outside its allowed range"),
        ("r", [1.0, 1.0, 1.0], r"r has shape \(3,\)"),
        ("gamma_a", 0.0, "gamma_a = 0 is outside"),
        ("gamma_d", math.inf, "gamma_d = inf is not finite"),
        ("lambda_x", -1.0, "lambda_x = -1 is outside"),
        ("kappa1", -0.1, "kappa1"),
        ("p_low", 1.0, r"p_low = 1 is outside its allowed range \(0, 1\)"),
        ("p_high", 1.0, r"p_high = 1 is outside its allowed range \(1, inf\)"),
    ],
)
def test_create_rejects_bad_fields(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Game.create(**{**_GOOD, field: value})  # type: ignore[arg-type]


# --------------------------------------------------------------------------- U(u)


def test_control_penalty_matches_quadrature(game: Game) -> None:
    rng = np.random.default_rng(0)
    u_bar, r = np.asarray(game.u_bar), np.asarray(game.r)
    fracs = np.concatenate(
        [rng.uniform(-1, 1, (40, 2)), [[0.0, 0.0], [1e-6, -1e-6], [0.999999, -0.9999999]]]
    )
    for frac in fracs:
        u = frac * u_bar
        got = float(control_penalty(u, game))
        np.testing.assert_allclose(got, _u_quad(u, u_bar, r), rtol=1e-10, atol=1e-14)


def test_control_penalty_boundary_and_outside(game: Game) -> None:
    u_bar, r = np.asarray(game.u_bar), np.asarray(game.r)
    limit = 2 * math.log(2) * u_bar**2 * r
    np.testing.assert_allclose(control_penalty(u_bar, game), limit.sum(), rtol=1e-15)
    np.testing.assert_allclose(
        control_penalty(np.array([-u_bar[0], 0.0]), game), limit[0], rtol=1e-15
    )
    assert float(control_penalty(1.01 * u_bar, game)) == math.inf
    # gradient inside the box is 2 ū r atanh(u/ū) (the barrier), and finite
    u = np.array([0.5, -2.9])
    grad = jax.grad(control_penalty)(jnp.asarray(u), game)
    np.testing.assert_allclose(grad, 2 * u_bar * r * np.arctanh(u / u_bar), rtol=1e-13)


def test_control_penalty_small_u_is_quadratic(game: Game) -> None:
    # U(u) = Σ r u² (1 + O(u²/ū²)): checks there is no cancellation for tiny u.
    u = np.array([1e-7, -3e-8])
    np.testing.assert_allclose(
        control_penalty(u, game), np.sum(np.asarray(game.r) * u**2), rtol=1e-9
    )


def test_preactivation_equals_closed_form(game: Game) -> None:
    u_bar = np.asarray(game.u_bar)
    s = np.stack([np.linspace(-15, 15, 61), np.linspace(12, -12, 61)], axis=1)
    closed = control_penalty(-u_bar * np.tanh(s), game)
    pre = control_penalty_preactivation(s, game)
    assert pre.shape == (61,)
    assert pre.dtype == jnp.float64
    np.testing.assert_allclose(pre, closed, rtol=1e-10, atol=1e-15)
    # independent NumPy closed form where it is well conditioned
    mid = np.abs(s).max(axis=1) < 5
    ref = [_u_numpy(-u_bar * np.tanh(si), u_bar, np.asarray(game.r)) for si in s[mid]]
    np.testing.assert_allclose(pre[mid], ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("s_val", [40.0, -40.0, 1e3, -1e3, 1e300])
def test_preactivation_finite_where_atanh_form_is_not(game: Game, s_val: float) -> None:
    s = jnp.full(2, s_val)
    u = -np.asarray(game.u_bar) * np.tanh(np.asarray(s))
    np.testing.assert_array_equal(np.abs(u), np.asarray(game.u_bar))  # tanh rounded to ±1
    with np.errstate(all="ignore"):  # the textbook atanh form breaks down there
        assert not np.isfinite(_u_numpy(u, np.asarray(game.u_bar), np.asarray(game.r)))
    val = float(control_penalty_preactivation(s, game))
    limit = float(2 * math.log(2) * jnp.sum(game.u_bar**2 * game.r))
    assert np.isfinite(val)
    np.testing.assert_allclose(val, limit, rtol=1e-13)  # U increases to its finite sup
    grad = jax.grad(control_penalty_preactivation)(s, game)
    assert np.all(np.isfinite(grad))


def test_preactivation_even_increasing_and_convex_in_u(game: Game) -> None:
    s = np.linspace(0.0, 25.0, 501)
    vals = np.asarray(control_penalty_preactivation(np.stack([s, 0 * s], 1), game))
    neg = np.asarray(control_penalty_preactivation(np.stack([-s, 0 * s], 1), game))
    np.testing.assert_array_equal(vals, neg)
    assert vals[0] == 0.0
    assert np.all(np.diff(vals) >= 0.0)
    # convex as a function of u on the open box
    u = np.linspace(-0.999, 0.999, 801) * float(game.u_bar[0])
    uu = np.asarray(control_penalty(np.stack([u, 0 * u], 1), game))
    assert np.all(uu[:-2] - 2 * uu[1:-1] + uu[2:] > 0.0)


@settings(max_examples=60, deadline=None)
# |u| below 1e-100 is mapped to 0: r u² underflows (XLA flushes subnormals to zero).
@given(
    st.lists(
        st.floats(-0.9999, 0.9999).map(lambda v: 0.0 if abs(v) < 1e-100 else v),
        min_size=2,
        max_size=2,
    )
)
def test_control_penalty_even_and_positive_definite(frac: list[float]) -> None:
    g = Game.paper(lambda_x=1.0)
    u = np.asarray(frac) * 8.0
    val = float(control_penalty(u, g))
    assert val == pytest.approx(float(control_penalty(-u, g)), rel=1e-14, abs=0.0)
    assert val >= 0.0
    assert (val > 0.0) == bool(np.any(u != 0.0))
    # U(u) ≥ r u² (atanh(z) ≥ z on [0, 1))
    assert val >= float(np.sum(0.06 * u**2)) * (1 - 1e-12)


# --------------------------------------------------------------------------- Q(x), ℓ


def test_state_penalty_formula_origin_and_gradient(game: Game) -> None:
    rng = np.random.default_rng(1)
    qx = np.asarray(game.Qx)
    lam, k1, k2 = 41.37109, 0.6, 0.04
    xs = rng.standard_normal((20, N))
    ref = [
        x @ qx @ x + lam * k1 * np.linalg.norm(x) ** 1.0 + lam * k2 * np.linalg.norm(x) ** 3.0
        for x in xs
    ]
    got = state_penalty(xs, game)
    assert got.shape == (20,)
    assert got.dtype == jnp.float64
    np.testing.assert_allclose(got, ref, rtol=1e-13)
    zero = jnp.zeros(N)
    assert float(state_penalty(zero, game)) == 0.0
    g0 = jax.grad(state_penalty)(zero, game)
    np.testing.assert_array_equal(g0, np.zeros(N))
    # gradient away from 0 against central differences
    x = xs[0]
    h = 1e-6
    fd = [
        (float(state_penalty(x + h * e, game)) - float(state_penalty(x - h * e, game))) / (2 * h)
        for e in np.eye(N)
    ]
    np.testing.assert_allclose(jax.grad(state_penalty)(jnp.asarray(x), game), fd, rtol=1e-7)


def test_running_cost_is_the_sum_of_its_terms(game: Game) -> None:
    rng = np.random.default_rng(2)
    x, s_u = rng.standard_normal(N), rng.standard_normal(M) * 3
    a, d = rng.standard_normal(M), rng.standard_normal(S)
    T, Sm = np.asarray(game.T), np.asarray(game.S)
    ref = (
        float(state_penalty(x, game))
        + float(control_penalty_preactivation(s_u, game))
        - 3.5**2 * a @ T @ a
        - 4.5**2 * d @ Sm @ d
    )
    got = running_cost(x, s_u, a, d, game)
    assert got.dtype == jnp.float64
    np.testing.assert_allclose(got, ref, rtol=1e-14)


# --------------------------------------------------------------------------- saddle


def _random_point(rng: np.random.Generator, scale: float) -> tuple[np.ndarray, ...]:
    return (
        rng.standard_normal(N),  # x
        scale * rng.standard_normal(N),  # ∇V
        rng.standard_normal(N),  # f
        rng.standard_normal((N, M)),  # g
        rng.standard_normal((N, S)),  # k
    )


@pytest.mark.parametrize("seed", range(6))
def test_saddle_matches_numerical_min_max(game: Game, seed: int) -> None:
    rng = np.random.default_rng(seed)
    x, gv, f, g, k = _random_point(rng, scale=[0.5, 3.0, 10.0][seed % 3])
    u_bar, r = np.asarray(game.u_bar), np.asarray(game.r)
    T, Sm = np.asarray(game.T), np.asarray(game.S)

    # H separates into a u-part, an a-part and a d-part: optimise each numerically.
    def h_u(u: np.ndarray) -> float:
        return _u_numpy(u, u_bar, r) + gv @ g @ u

    def h_u_grad(u: np.ndarray) -> np.ndarray:
        return 2 * u_bar * r * np.arctanh(u / u_bar) + g.T @ gv

    box = [(-ub * (1 - 1e-12), ub * (1 - 1e-12)) for ub in u_bar]
    res_u = scipy.optimize.minimize(
        h_u,
        np.zeros(M),
        jac=h_u_grad,
        bounds=box,
        method="L-BFGS-B",
        options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000},
    )
    res_a = scipy.optimize.minimize(
        lambda a: 3.5**2 * a @ T @ a - gv @ g @ a,
        np.zeros(M),
        method="BFGS",
        options={"gtol": 1e-11},
    )
    res_d = scipy.optimize.minimize(
        lambda d: 4.5**2 * d @ Sm @ d - gv @ k @ d,
        np.zeros(S),
        method="BFGS",
        options={"gtol": 1e-11},
    )
    sad = saddle_policies(gv, g, k, game)
    assert isinstance(sad, Saddle)
    for v in sad:
        assert v.dtype == jnp.float64
    np.testing.assert_allclose(sad.u, res_u.x, atol=1e-6 * u_bar.max())
    np.testing.assert_allclose(sad.a, res_a.x, atol=1e-6)
    np.testing.assert_allclose(sad.d, res_d.x, atol=1e-6)
    assert np.all(np.abs(np.asarray(sad.u)) < u_bar)
    np.testing.assert_allclose(sad.u, -u_bar * np.tanh(np.asarray(sad.s_u)), rtol=1e-15)

    # Saddle inequality through ptirl's own Hamiltonian:
    # H(u*, a, d) ≤ H(u*, a*, d*) ≤ H(u, a*, d*).
    def H(u: object, a: object, d: object) -> float:
        return float(hamiltonian(gv, f, g, k, x, u, a, d, game))

    h_star = H(sad.u, sad.a, sad.d)
    for _ in range(20):
        du = rng.uniform(-1, 1, M) * 0.3 * u_bar
        u_other = np.clip(np.asarray(sad.u) + du, -0.999 * u_bar, 0.999 * u_bar)
        assert H(u_other, sad.a, sad.d) >= h_star - 1e-9
        assert H(sad.u, sad.a + rng.standard_normal(M), sad.d + rng.standard_normal(S)) <= (
            h_star + 1e-9
        )


def test_hamiltonian_against_numpy(game: Game) -> None:
    rng = np.random.default_rng(11)
    x, gv, f, g, k = _random_point(rng, scale=2.0)
    u = rng.uniform(-0.9, 0.9, M) * np.asarray(game.u_bar)
    a, d = rng.standard_normal(M), rng.standard_normal(S)
    ref = (
        float(state_penalty(x, game))
        + _u_numpy(u, np.asarray(game.u_bar), np.asarray(game.r))
        - 3.5**2 * a @ np.asarray(game.T) @ a
        - 4.5**2 * d @ np.asarray(game.S) @ d
        + gv @ (f + g @ (u + a) + k @ d)
    )
    got = hamiltonian(gv, f, g, k, x, u, a, d, game)
    assert got.dtype == jnp.float64
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_saddle_policies_batch_and_jit(game: Game) -> None:
    rng = np.random.default_rng(3)
    gv = rng.standard_normal((5, N))
    g = rng.standard_normal((5, N, M))
    k = rng.standard_normal((5, N, S))
    batched = saddle_policies(gv, g, k, game)
    jitted = jax.jit(saddle_policies)(gv, g, k, game)
    for i in range(5):
        single = saddle_policies(gv[i], g[i], k[i], game)
        for b, j, s1 in zip(batched, jitted, single, strict=True):
            np.testing.assert_allclose(b[i], s1, rtol=1e-14)
            np.testing.assert_allclose(j[i], s1, rtol=1e-14)


@pytest.mark.parametrize("m", [1, 2, 3, UNROLLED_SOLVE_ORDER, UNROLLED_SOLVE_ORDER + 2])
def test_spd_solve_matches_scipy_for_written_out_and_library_orders(m: int) -> None:
    # both paths (written out up to UNROLLED_SOLVE_ORDER, LAPACK above) against SciPy's
    # Cholesky solve, with leading batch axes and an ill-conditioned matrix
    rng = np.random.default_rng(m)
    q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    for spectrum in (1.0 + rng.random(m), np.logspace(0, 8, m)):
        A = (q * spectrum) @ q.T
        A = 0.5 * (A + A.T)
        b = rng.standard_normal((3, 5, m))
        want = scipy.linalg.cho_solve(scipy.linalg.cho_factor(A), b.reshape(-1, m).T).T
        got = np.asarray(spd_solve(A, b)).reshape(-1, m)
        scale = np.linalg.cond(A) * np.max(np.abs(want))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * scale)
        jitted = np.asarray(jax.jit(spd_solve)(A, b[0, 0]))
        np.testing.assert_allclose(jitted, want[0], rtol=0, atol=1e-14 * scale)
    # written out, the solve is elementwise arithmetic: no library call (LAPACK on a CPU,
    # cuSOLVER on a GPU) left to run per step
    program = spd_solve.lower(A, b).as_text()
    assert ("stablehlo.custom_call" in program) == (m > UNROLLED_SOLVE_ORDER)
    with pytest.raises(ValueError, match="spd_solve needs M"):
        spd_solve(np.eye(m), np.zeros(m + 1))


def test_saddle_policies_shape_errors(game: Game) -> None:
    with pytest.raises(ValueError, match=r"g has shape \(4, 3\); expected \(..., 4, 2\)"):
        saddle_policies(np.zeros(N), np.zeros((N, 3)), np.zeros((N, S)), game)
    with pytest.raises(ValueError, match="grad_V has shape"):
        saddle_policies(np.zeros(3), np.zeros((N, M)), np.zeros((N, S)), game)
    with pytest.raises(ValueError, match=r"k has shape"):
        saddle_policies(np.zeros(N), np.zeros((N, M)), np.zeros((N, 2)), game)


@pytest.mark.slow
def test_outputs_float64_under_outer_jit_and_vmap(game: Game) -> None:
    rng = np.random.default_rng(5)
    x, gv, f, g, k = _random_point(rng, scale=1.0)
    u, a, d = 0.5 * np.asarray(game.u_bar), rng.standard_normal(M), rng.standard_normal(S)
    s_u = np.array([30.0, -0.2])

    def everything(x, gv, f, g, k, u, s_u, a, d):
        return (
            control_penalty(u, game),
            control_penalty_preactivation(s_u, game),
            state_penalty(x, game),
            running_cost(x, s_u, a, d, game),
            hamiltonian(gv, f, g, k, x, u, a, d, game),
            *saddle_policies(gv, g, k, game),
        )

    args = (x, gv, f, g, k, u, s_u, a, d)
    direct = everything(*args)
    closed = jax.jit(everything)(*args)
    batched = jax.vmap(everything)(*(np.stack([v, v]) for v in args))
    for d1, d2, d3 in zip(direct, closed, batched, strict=True):
        assert d1.dtype == d2.dtype == d3.dtype == jnp.float64
        np.testing.assert_allclose(d1, d2, rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(d3[1], d1, rtol=1e-14, atol=1e-300)


def test_policy_respects_the_bound_strictly_in_float64_for_huge_gradients() -> None:
    """``tanh`` rounds to exactly 1 for pre-activations above about 19; the saddle policy
    clips at ``PREACTIVATION_LIMIT`` so that ``|u| < ū`` holds for every gradient."""
    from ptirl.game import PREACTIVATION_LIMIT, Game, saddle_policies

    game = Game.paper(lambda_x=1.0)
    g = np.vstack([np.zeros((2, 2)), np.eye(2)])
    for scale in (1e2, 1e6, 1e300):
        grad = np.array([0.0, 0.0, scale, -scale])
        sad = saddle_policies(grad, g, g, game)
        assert np.all(np.abs(np.asarray(sad.u)) < 8.0)
        assert np.all(np.abs(np.asarray(sad.s_u)) <= PREACTIVATION_LIMIT)
    assert float(np.tanh(PREACTIVATION_LIMIT)) < 1.0
    assert float(np.tanh(20.0)) == 1.0  # why the clip is needed
