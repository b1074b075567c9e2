"""Second-order navigation function (`navigation(..., order=2)`): exact solutions (refraction at a
straight interface, a linear-velocity medium) against scikit-fmm order 2, the converged field is a
fixed point of the local update and equals plain Jacobi iteration of it (independent of the sheared
sweeps), gradients against finite differences and Euler's identity, replanning, bad input."""
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings

from iartec_jax.plan import analytic, eikonal, navfn, second_order


def _grid(n):
    h = 1.0 / n
    y, x = np.mgrid[0:n, 0:n] * h
    return h, x, y, (n // 2 * h, n // 4 * h)


def _skfmm(J, n, h):
    skfmm = pytest.importorskip("skfmm")
    phi = np.ones((n, n))
    phi[n // 4, n // 2] = 0
    return np.asarray(skfmm.travel_time(phi, 1.0 / J, dx=h, order=2))


@pytest.mark.parametrize("n", [64])
def test_refraction_beats_skfmm_in_mean_and_max(n):
    h, x, y, goal = _grid(n)
    yi = (n // 2 - 0.5) * h
    J = np.where(y < yi, 1.0, 2.0)
    exact = analytic.refraction(x, y, goal[0], goal[1], yi, 1.0, 2.0)
    e2 = np.abs(np.asarray(navfn.navigation(J, goal, h, order=2)) - exact)
    e1 = np.abs(np.asarray(navfn.navigation(J, goal, h)) - exact)
    es = np.abs(_skfmm(J, n, h) - exact)
    assert e2.mean() < 0.3 * es.mean() and e2.max() < 0.5 * es.max()
    assert e2.max() < 0.2 * e1.max()                      # the interface step is charged right
    assert e2.max() < 0.15 * h


def test_linear_velocity_reference():
    """T of v(y) = v0 + g(y − y0) satisfies |∇T| = 1/v and vanishes at the source."""
    x0, y0, v0, g = 0.3, 0.2, 1.4, 2.0
    X, Y = np.meshgrid(np.linspace(0.5, 1.0, 7), np.linspace(0.0, 1.0, 7))
    e = 1e-6
    T = lambda a, b: analytic.linear_velocity(a, b, x0, y0, v0, g)      # noqa: E731
    gx = (T(X + e, Y) - T(X - e, Y)) / (2 * e)
    gy = (T(X, Y + e) - T(X, Y - e)) / (2 * e)
    np.testing.assert_allclose(np.hypot(gx, gy), 1.0 / (v0 + g * (Y - y0)), rtol=1e-6)
    assert T(np.array(x0), np.array(y0)) == 0.0
    np.testing.assert_allclose(analytic.linear_velocity(X, Y, x0, y0, v0, 0.0), np.hypot(X - x0, Y - y0) / v0)
    with pytest.raises(ValueError, match="positive"):
        analytic.linear_velocity(X, Y, x0, y0, 0.1, -2.0)


def test_linear_velocity_converges_at_second_order():
    errs, sk = [], []
    for n in (32, 64, 128):
        h, x, y, goal = _grid(n)
        J = 1.0 / (1.0 + 2.0 * y)
        exact = analytic.linear_velocity(x, y, goal[0], goal[1], 1.0 + 2.0 * goal[1], 2.0)
        errs.append(np.abs(np.asarray(navfn.navigation(J, goal, h, order=2)) - exact).mean())
        sk.append(np.abs(_skfmm(J, n, h) - exact).mean())
    order = np.polyfit(np.log([1 / 32, 1 / 64, 1 / 128]), np.log(errs), 1)[0]
    assert order > 1.7, (order, errs)
    assert errs[-1] < 0.1 * sk[-1]


def _random_map(seed, n):
    rng = np.random.default_rng(seed)
    kind = seed % 3
    if kind == 0:
        J = rng.uniform(1.0, 3.0, (n, n))
    elif kind == 1:
        J = np.ones((n, n))
    else:
        J = np.where(rng.random((n // 6 + 1, n // 6 + 1)) < 0.5, 1.0, 3.0).repeat(6, 0).repeat(6, 1)[:n, :n]
    J[rng.random((n, n)) < 0.08] = np.inf
    goal = (n / 3 + 0.25, n / 2 - 0.4)                   # one goal per size: one compile for all maps
    gi, gj = int(round(goal[1])), int(round(goal[0]))
    J[gi - 1:gi + 2, gj - 1:gj + 2] = 1.0
    return J.astype(np.float32), goal


def _fixed_factor(J, goal):
    n = J.shape[0]
    fixed, dist = navfn.goal_cells(J.shape, goal, 1.0)
    gi, gj = int(round(goal[1])), int(round(goal[0]))
    fac = eikonal.point_factor(J.shape, jnp.array([goal[1], goal[0]], jnp.float32), float(J[gi, gj]), 1.0)
    init = np.where(fixed, np.where(fixed, J, 0) * dist, np.inf).astype(np.float32)
    return jnp.asarray(fixed), fac, jnp.asarray(init), n


@jax.jit
def _jacobi_steps(T, J, fac, fixed):
    def body(_, T):
        c = second_order.jacobi_update2(T, J, fac, fixed, 1.0)
        return jnp.where(jnp.isfinite(c), c, T)
    return jax.lax.fori_loop(0, 8 * T.shape[0], body, T)


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 10 ** 6))
def test_converged_field_is_the_fixed_point_of_jacobi_iteration(seed):
    """Sweeps and plain Jacobi iteration of the (padded, unsheared) local update reach the same
    field; it is a fixed point of the update; the reachable set is the first-order one."""
    J, goal = _random_map(seed, 28)
    fixed, fac, init, n = _fixed_factor(J, goal)
    T2 = np.asarray(navfn.navigation(J, goal, 1.0, order=2))
    Jj = jnp.asarray(J)
    T = np.asarray(_jacobi_steps(init, Jj, fac, fixed))
    fin = np.isfinite(T2)
    assert np.array_equal(np.isfinite(T), fin)
    assert np.array_equal(fin, np.isfinite(np.asarray(navfn.navigation(J, goal, 1.0))))
    np.testing.assert_allclose(T[fin], T2[fin], rtol=2e-5, atol=1e-5)
    res = np.asarray(second_order.jacobi_update2(jnp.asarray(T2), Jj, fac, fixed, 1.0))
    np.testing.assert_allclose(res[fin], T2[fin], rtol=2e-5, atol=1e-5)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10 ** 6), n=st.integers(3, 12))
def test_update_without_a_cost_jump_skips_the_interface_correction_exactly(seed, n):
    """Where no neighbour has another finite cost, the update computed without the interface
    correction (what the sweeps do on such diagonals) is bitwise the full update."""
    rng = np.random.default_rng(seed)
    J = np.full(n, rng.uniform(0.5, 3.0), np.float32)
    nb = tuple(np.where(rng.random(n) < 0.2, np.inf, rng.uniform(0, 5, n)).astype(np.float32) for _ in range(8))
    T0nb = tuple(rng.uniform(0.1, 5, n).astype(np.float32) for _ in range(8))
    Jnb = tuple(np.where(rng.random(n) < 0.2, np.inf, J).astype(np.float32) for _ in range(8))
    args = (np.float32(rng.uniform(0, 5, n)), nb, T0nb, Jnb, J, rng.uniform(0.1, 5, n).astype(np.float32),
            rng.normal(size=n).astype(np.float32), rng.normal(size=n).astype(np.float32), 0.7)
    full = np.asarray(second_order.local_update2(*args))
    np.testing.assert_array_equal(np.asarray(second_order.local_update2(*args, jumps=False)), full)
    # with neighbours of twice the cost the correction is there, and skipping it would be wrong
    a2 = args[:3] + (tuple(np.where(np.isfinite(x), 2 * J, np.inf).astype(np.float32) for x in Jnb),) + args[4:]
    assert np.any(np.asarray(second_order.local_update2(*a2, jumps=False)) != np.asarray(second_order.local_update2(*a2)))


@pytest.mark.parametrize("seed", [3, 4])
def test_sweeps_that_cycle_on_cost_patches_end_with_their_best_field(seed):
    """Small patches of strongly different cost: the non-monotone update's sweeps cycle instead of
    converging (found on these seeds). The rounds end after STALL_ROUNDS without a new smallest
    residual, the field returned is the one of that residual (checked with an independent Jacobi
    pass), and it is still nearer scikit-fmm's second-order field than the first-order one is."""
    n = 48
    J = np.exp(1.5 * np.random.default_rng(seed).normal(size=(n // 4, n // 4))).repeat(4, 0).repeat(4, 1)
    J = J.astype(np.float32)
    goal = (14.0, 19.0)
    fixed, dist = navfn.goal_cells(J.shape, (goal,), 1.0)
    fac = eikonal.point_factor(J.shape, jnp.array([19.0, 14.0], jnp.float32), float(J[19, 14]), 1.0)
    init = jnp.asarray(np.where(fixed, J * dist, np.inf).astype(np.float32))
    T, k, res = second_order.solve2(init, jnp.asarray(J), fac, jnp.asarray(fixed), 1.0, 1e-6, 64)
    T, k, res = np.asarray(T), int(k), float(res)
    assert second_order.STALL_ROUNDS < k < 24 and 1e-6 < res < 1e-2
    Tj = np.asarray(second_order.jacobi_update2(jnp.asarray(T), jnp.asarray(J), fac, jnp.asarray(fixed), 1.0))
    np.testing.assert_allclose(np.max(np.abs(Tj - T) / (1 + np.abs(T))), res, rtol=1e-3)
    np.testing.assert_array_equal(T, np.asarray(navfn.navigation(J, goal, 1.0, order=2)))
    skfmm = pytest.importorskip("skfmm")
    phi = np.ones((n, n))
    phi[19, 14] = -1
    S = np.asarray(skfmm.travel_time(phi, 1.0 / J.astype(np.float64), dx=1.0, order=2))
    T1 = np.asarray(navfn.navigation(J, goal, 1.0))
    assert np.abs(T - S).mean() < np.abs(T1 - S).mean()


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(4)
    J = jnp.asarray(rng.uniform(1.0, 3.0, (12, 12)), jnp.float32)
    f = jax.jit(lambda J: navfn.navigation(J, (2.0, 3.0), 1.0, order=2)[9, 10])
    g = np.asarray(jax.grad(f)(J))
    assert np.isfinite(g).all()
    for (i, j) in [(9, 10), (6, 7), (4, 4), (3, 2), (10, 2)]:
        e = 3e-3
        fd = (float(f(J.at[i, j].add(e))) - float(f(J.at[i, j].add(-e)))) / (2 * e)
        assert abs(g[i, j] - fd) < 5e-3 + 5e-2 * abs(fd), (i, j, g[i, j], fd)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10 ** 6))
def test_gradient_obeys_euler_identity(seed):
    """Both corrections are homogeneous of degree 1 in the costs, so Σ J·∂T/∂J = T."""
    J, goal = _random_map(seed, 16)
    Jj = jnp.asarray(J)
    T = np.asarray(navfn.navigation(Jj, goal, 1.0, order=2))
    ok = np.isfinite(T) & (T > 5)
    if not ok.any():
        return
    i, j = np.argwhere(ok)[0]
    g = np.asarray(jax.grad(lambda J: navfn.navigation(J, goal, 1.0, order=2)[i, j])(Jj))
    fin = np.isfinite(J)
    assert np.isfinite(g).all()
    np.testing.assert_allclose(np.sum(J[fin] * g[fin]), T[i, j], rtol=2e-4)


def test_replan_equals_a_full_solve():
    n, h = 96, 1.0 / 96
    goal = (48 * h, 24 * h)
    J = np.ones((n, n), np.float32)
    T = navfn.navigation(J, goal, h, order=2)
    for val in (5.0, np.inf, 0.5):
        J2 = J.copy()
        J2[55:62, 60:67] = val
        full = np.asarray(navfn.navigation(J2, goal, h, order=2))
        rep, info = navfn.replan(T, J, J2, goal, h, order=2)
        fin = np.isfinite(full)
        assert np.array_equal(np.isfinite(np.asarray(rep)), fin) and info["cells"] < n * n
        np.testing.assert_allclose(np.asarray(rep)[fin], full[fin], rtol=1e-4, atol=1e-6)


def test_jit_no_jit_and_bad_options():
    J = np.random.default_rng(5).uniform(1, 2, (4, 5))
    a = np.asarray(jax.jit(lambda J: navfn.navigation(J, (1.5, 1.2), 0.5, order=2))(J))
    with jax.disable_jit():
        b = np.asarray(navfn.navigation(J, (1.5, 1.2), 0.5, order=2))
    np.testing.assert_allclose(a, b, rtol=1e-5)
    with pytest.raises(navfn.PlanError, match="order"):
        navfn.navigation(J, (2.5, 1.2), 0.5, order=3)
    with pytest.raises(navfn.PlanError, match="softness"):
        navfn.navigation(J, (2.5, 1.2), 0.5, order=2, softness=0.1)
