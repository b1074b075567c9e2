"""Navigation function: exact solutions, scikit-fmm, hand-computed E* updates, gradients (finite
differences and Euler's identity), replanning equal to a full solve, bad input."""
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings

from iartec_jax.plan import analytic, eikonal, layout, mtcn, navfn


def test_point_goal_in_uniform_cost_is_exact_and_beats_skfmm():
    skfmm = pytest.importorskip("skfmm")
    n, h = 64, 1.0 / 64
    y, x = np.mgrid[0:n, 0:n] * h
    goal = (20 * h, 30 * h)
    T = np.asarray(navfn.navigation(np.ones((n, n)), goal, h))
    exact = analytic.point_uniform(x, y, *goal)
    np.testing.assert_allclose(T, exact, atol=1e-6)
    phi = np.ones((n, n))
    phi[30, 20] = 0
    S = skfmm.travel_time(phi, np.ones((n, n)), dx=h, order=2)
    assert np.abs(S - exact).mean() > 100 * np.abs(T - exact).mean()


def _numpy_e_star(J, h, goal):
    """Gauss–Seidel in plain numpy with E*'s update, iterated to convergence (goal: (row, col))."""
    n = J.shape[0]
    T = np.full((n, n), np.inf)
    T[goal] = 0.0
    for _ in range(60):
        for i in range(n):
            for j in range(n):
                if (i, j) == goal or not np.isfinite(J[i, j]):
                    continue
                a = min(T[i - 1, j] if i > 0 else np.inf, T[i + 1, j] if i < n - 1 else np.inf)
                b = min(T[i, j - 1] if j > 0 else np.inf, T[i, j + 1] if j < n - 1 else np.inf)
                hj = h * J[i, j]
                if np.isfinite(a) and np.isfinite(b) and abs(a - b) < hj:
                    t = 0.5 * (a + b + np.sqrt(2 * hj * hj - (a - b) ** 2))
                else:
                    t = min(a, b) + hj
                T[i, j] = min(T[i, j], t)
    return T


def _random_map():
    rng = np.random.default_rng(3)
    J = rng.uniform(1.0, 4.0, (14, 14))
    J[5:9, 6] = np.inf
    return J


def test_plain_scheme_matches_a_direct_numpy_e_star():
    J, h = _random_map(), 0.5
    T = _numpy_e_star(J, h, (2, 3))
    ours = np.asarray(navfn.navigation(J, (3 * h, 2 * h), h, factored=False))
    # the goal cell's 4 neighbours start at J·h in ours (cells within one cell of the goal)
    np.testing.assert_allclose(ours[np.isfinite(T)], T[np.isfinite(T)], rtol=2e-5)
    assert np.array_equal(np.isinf(ours), np.isinf(T))


@pytest.mark.parametrize("together, closed_form", [(True, False), (False, False), (True, True)])
def test_sweeps_together_or_in_turn_reach_the_numpy_field(together, closed_form):
    """The sweep order of a round is an explicit option; both orders converge to E*'s field, with
    the plain factor read from arrays or evaluated in closed form (`Source()`)."""
    J, h = _random_map(), 0.5
    T = _numpy_e_star(J, h, (2, 3))
    fixed = np.zeros(J.shape, bool)
    fixed[2, 3] = True
    one, zero = jnp.ones(J.shape), jnp.zeros(J.shape)
    T_init = jnp.where(jnp.asarray(fixed), 0.0, jnp.inf)
    ours, rounds = eikonal.sweep_solve(T_init, jnp.asarray(J), eikonal.Factor(one, zero, zero), jnp.asarray(fixed), h,
                                       1e-7, 64, together=together, source=eikonal.Source() if closed_form else None)
    ours = np.asarray(ours)
    np.testing.assert_allclose(ours[np.isfinite(T)], T[np.isfinite(T)], rtol=2e-5)
    assert np.array_equal(np.isinf(ours), np.isinf(T)) and 1 <= int(rounds) < 64


@pytest.mark.parametrize("n", [48, 96])
def test_refraction_error_below_skfmm(n):
    skfmm = pytest.importorskip("skfmm")
    h = 1.0 / n
    y, x = np.mgrid[0:n, 0:n] * h
    goal = (n // 2 * h, n // 4 * h)
    yi = (n // 2 - 0.5) * h
    J = np.where(y < yi, 1.0, 2.0)
    exact = analytic.refraction(x, y, goal[0], goal[1], yi, 1.0, 2.0)
    T = np.asarray(navfn.navigation(J, goal, h))
    phi = np.ones((n, n))
    phi[n // 4, n // 2] = 0
    S = skfmm.travel_time(phi, 1.0 / J, dx=h, order=2)
    assert np.abs(T - exact).mean() < 0.7 * np.abs(S - exact).mean()
    assert np.abs(T - exact).max() < 1.0 * h                     # first order at the interface


def _patches(n, blk, amp, seed):
    """n² cost map of blk-cell square patches, cost e^(amp·N(0,1))."""
    z = np.random.default_rng(seed).normal(size=(n // blk, n // blk))
    return np.exp(amp * z).repeat(blk, 0).repeat(blk, 1).astype(np.float32)


def _no_minimum_but_the_goal(T, fixed):
    """Every cell but the goal's is at least its lowest 4-neighbour (to rounding)."""
    p = np.pad(T, 1, constant_values=np.inf)
    lowest = np.minimum.reduce([p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
    return bool(np.all((T >= lowest * (1 - 1e-6)) | fixed))


def test_factored_scheme_does_not_spiral_down_on_high_contrast_patches():
    """On this map (found by search) the factored update's values fed each other below their
    upwind neighbours round after round: T 0.40 too low on average against scikit-fmm (mean T
    0.8). With the causal bound the field is a fixed point with no minimum but at the goal, and
    as near scikit-fmm as the plain scheme is."""
    skfmm = pytest.importorskip("skfmm")
    n, h, goal = 128, 1.0 / 128, (0.3, 0.4)
    J = _patches(n, 16, 1.5, 2)
    T = np.asarray(navfn.navigation(J, goal, h))
    plain = np.asarray(navfn.navigation(J, goal, h, factored=False))
    phi = np.ones((n, n))
    phi[51, 38] = -1
    S = np.asarray(skfmm.travel_time(phi, 1.0 / J.astype(np.float64), dx=h, order=2))
    assert np.abs(T - S).mean() < 0.1 * S.mean()
    assert np.abs(T - S).mean() < 1.5 * np.abs(plain - S).mean()
    fixed, _ = navfn.goal_cells(J.shape, (goal,), h)
    assert _no_minimum_but_the_goal(T, fixed)


def test_gradient_on_high_contrast_patches_obeys_euler_and_finite_differences():
    """On this patch map the field spiralled down before the causal bound, and its gradient was
    wrong by three orders of magnitude (Σ J·∂T/∂J = 161 for T = 37; ∂T/∂J 1629 where finite
    differences give 1.08)."""
    J = _patches(48, 4, 1.5, 3)
    f = jax.jit(lambda J: navfn.navigation(J, (14.0, 19.0), 1.0)[40, 40])
    Jj = jnp.asarray(J)
    g = np.asarray(jax.grad(f)(Jj))
    np.testing.assert_allclose(np.sum(J * g), float(f(Jj)), rtol=1e-3)
    for k in np.argsort(-np.abs(g).ravel())[:3]:
        i, j = divmod(int(k), 48)
        e = 1e-2 * J[i, j]
        fd = (float(f(Jj.at[i, j].add(e))) - float(f(Jj.at[i, j].add(-e)))) / (2 * e)
        assert abs(g[i, j] - fd) < 0.05 * abs(fd) + 1e-3, (i, j, g[i, j], fd)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 10 ** 6), amp=st.floats(0.5, 1.5), blk=st.sampled_from([2, 4, 8]))
def test_no_value_below_its_neighbours_but_at_the_goal(seed, amp, blk):
    """Random patch maps: every reachable cell but the goal's is at least its lowest neighbour
    (the exact field has no other minimum), in both orders and both schemes."""
    n, goal = 32, (11.0, 13.0)
    J = _patches(n, blk, amp, seed)
    fixed, _ = navfn.goal_cells(J.shape, (goal,), 1.0)
    for kw in (dict(), dict(factored=False), dict(order=2)):
        T = np.asarray(navfn.navigation(J, goal, 1.0, **kw))
        assert _no_minimum_but_the_goal(T, fixed), kw


def test_refraction_reference_obeys_snell():
    x0, y0, yi, s1, s2 = 0.0, 0.0, 1.0, 1.0, 1.7
    X, Y = np.array([2.0]), np.array([2.5])
    T = analytic.refraction(X, Y, x0, y0, yi, s1, s2)
    ps = np.linspace(0, 2, 200001)
    brute = s1 * np.hypot(ps, 1.0) + s2 * np.hypot(2.0 - ps, 1.5)
    np.testing.assert_allclose(T, brute.min(), rtol=1e-9)


def test_obstacles_unreachable_and_walls():
    J = np.ones((20, 20))
    J[:, 10] = np.inf                                            # a full wall: the right side is cut off
    T = np.asarray(navfn.navigation(J, (2.0, 3.0), 1.0))
    assert np.isinf(T[:, 10:]).all() and np.isfinite(T[:, :10]).all()
    with pytest.raises(navfn.PlanError, match="obstacle"):
        navfn.check_goal(J, (10.0, 4.0), 1.0)
    with pytest.raises(navfn.PlanError, match="outside"):
        navfn.navigation(J, (30.0, 4.0), 1.0)
    with pytest.raises(ValueError, match="NaN cost at row 1, column 2"):
        eikonal.validate_cost(np.where(np.arange(400).reshape(20, 20) == 22, np.nan, 1.0))
    with pytest.raises(ValueError, match="negative"):
        eikonal.validate_cost(-np.ones((3, 3)))


def test_free_ground_at_the_goal():
    """A goal cell of cost 0 (free ground): the factored scheme's T0 = J_goal·|x − goal| would vanish
    and, before `eikonal.factor_slowness`, the field was inf everywhere but the goal. In uniform
    cost 1 the field is the distance (as with J_goal = 1: the goal cell's cost enters only its own
    value, 0); a zero-cost strip through the goal is reached at cost 0 (and by the plain scheme
    beside it as a line source: the factored one, whose factor is the point's, is up to 15 % low
    five cells off it); an all-zero map is 0; replanning from such a field equals a full solve."""
    n, h = 24, 0.5
    goal = (5 * h, 7 * h)                                      # the centre of cell (7, 5)
    y, x = np.mgrid[0:n, 0:n] * h
    dist = np.hypot(x - goal[0], y - goal[1])
    J = np.ones((n, n), np.float32)
    J[7, 5] = 0.0
    strip = J.copy()
    strip[7, :] = 0.0
    for order in (1, 2):
        for factored in ((True, False) if order == 1 else (True,)):
            T = np.asarray(navfn.navigation(J, goal, h, factored=factored, order=order))
            assert np.isfinite(T).all() and T[7, 5] == 0.0
            one = np.asarray(navfn.navigation(np.ones((n, n)), goal, h, factored=factored, order=order))
            np.testing.assert_allclose(T, one, rtol=1e-6, atol=1e-6)
            if factored:
                np.testing.assert_allclose(T, dist, atol=1e-5)
            Ts = np.asarray(navfn.navigation(strip, goal, h, factored=factored, order=order))
            assert np.isfinite(Ts).all() and np.abs(Ts[7]).max() < 1e-6
            if not factored:                          # the plain scheme: the strip is a line source
                np.testing.assert_allclose(Ts[12], 5 * h, rtol=0.05)     # five cells from it
        assert not np.asarray(navfn.navigation(np.zeros((n, n)), goal, h, order=order)).any()
    J2 = J.copy()
    J2[14:18, 10:14] = 3.0
    rep = np.asarray(navfn.replan(navfn.navigation(J, goal, h), J, J2, goal, h)[0])
    np.testing.assert_allclose(rep, np.asarray(navfn.navigation(J2, goal, h)), rtol=1e-4, atol=1e-6)


def _start_cost(goal, start, h=1.0, **kw):
    i, j = start
    return lambda J: navfn.navigation(J, goal, h, **kw)[i, j]


@pytest.mark.parametrize("factored", [True, False])
def test_gradient_matches_finite_differences(factored):
    rng = np.random.default_rng(0)
    J = jnp.asarray(rng.uniform(1.0, 3.0, (12, 12)), jnp.float32)
    f = _start_cost((2.0, 3.0), (9, 10), factored=factored)
    g = np.asarray(jax.grad(f)(J))
    assert np.isfinite(g).all() and (g >= -1e-5).all()           # ≥ 0 up to float32 rounding
    for (i, j) in [(9, 10), (6, 7), (4, 4), (3, 2), (10, 2)]:
        e = 2e-2
        fd = (float(f(J.at[i, j].add(e))) - float(f(J.at[i, j].add(-e)))) / (2 * e)
        assert abs(g[i, j] - fd) < 3e-3 + 3e-2 * abs(fd), (i, j, g[i, j], fd)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10 ** 6), factored=st.booleans())
@example(seed=43, factored=True)          # a map where a sweep left a value below its final update
def test_gradient_obeys_euler_identity(seed, factored):
    """T is homogeneous of degree 1 in the costs, so Σ J·∂T/∂J = T (exact for the discrete scheme)."""
    rng = np.random.default_rng(seed)
    J = rng.uniform(0.5, 4.0, (16, 16))
    J[rng.random((16, 16)) < 0.1] = np.inf
    J[3, 4] = 1.0
    Jj = jnp.asarray(J, jnp.float32)
    T = np.asarray(navfn.navigation(Jj, (4.0, 3.0), 1.0, factored=factored))
    i, j = np.argwhere(np.isfinite(T) & (T > 5))[0] if (np.isfinite(T) & (T > 5)).any() else (3, 4)
    g = np.asarray(jax.grad(_start_cost((4.0, 3.0), (i, j), factored=factored))(Jj))
    assert np.isfinite(g).all()
    fin = np.isfinite(J)
    np.testing.assert_allclose(np.sum(J[fin] * g[fin]), T[i, j], rtol=1e-4, atol=1e-5)


def test_gradient_through_the_terrain_metric():
    classes = np.zeros((10, 14), int)
    classes[:, 5:9] = 1                                   # a band of class 1 between start and goal
    f = lambda lam: navfn.navigation(mtcn.metric_cost(lam, classes), (1.0, 5.0), 1.0)[5, 12]   # noqa: E731
    lam = jnp.array([1.0, 0.5])
    g = np.asarray(jax.grad(f)(lam))
    for c in range(2):
        e = 1e-2
        fd = (float(f(lam.at[c].add(e))) - float(f(lam.at[c].add(-e)))) / (2 * e)
        assert abs(g[c] - fd) < 2e-2 * abs(fd) + 1e-3
    assert g[1] < g[0] < 0                               # a better metric lowers the cost


@pytest.mark.parametrize("val", [6.0, np.inf, 0.4])
def test_replan_equals_a_full_solve(val):
    rng = np.random.default_rng(1)
    n = 96
    J = rng.uniform(1.0, 2.0, (n, n)).astype(np.float32)
    goal = (30.0, 40.0)
    T = navfn.navigation(J, goal, 1.0)
    for r, c in [(50, 60), (10, 80), (70, 5)]:
        J2 = J.copy()
        J2[r:r + 10, c:c + 10] = val
        full = np.asarray(navfn.navigation(J2, goal, 1.0))
        rep, info = navfn.replan(T, J, J2, goal, 1.0)
        rep = np.asarray(rep)
        assert np.array_equal(np.isfinite(rep), np.isfinite(full))
        fin = np.isfinite(full)
        # factored scheme: its non-monotone update's converged state depends a little on the sweep
        # order (the full solve sweeps all orientations together, replan one way): 2e-4 relative;
        # the plain scheme's exactness is checked on the random obstacle fields below
        np.testing.assert_allclose(rep[fin], full[fin], rtol=2e-4, atol=1e-5)
    same, info = navfn.replan(T, J, J, goal, 1.0)
    assert info["cells"] == 0 and np.array_equal(np.asarray(same), np.asarray(T))


def test_jit_and_no_jit_agree():
    J = np.random.default_rng(5).uniform(1, 2, (6, 9))
    a = np.asarray(jax.jit(lambda J: navfn.navigation(J, (2.5, 1.2), 0.5))(J))
    with jax.disable_jit():
        b = np.asarray(navfn.navigation(J, (2.5, 1.2), 0.5))
    np.testing.assert_allclose(a, b, rtol=1e-6)


def test_soft_min_relaxation():
    rng = np.random.default_rng(2)
    J = jnp.asarray(rng.uniform(1.0, 3.0, (14, 14)), jnp.float32)
    exact = np.asarray(navfn.navigation(J, (3.0, 3.0), 1.0, factored=False))
    soft = np.asarray(navfn.navigation(J, (3.0, 3.0), 1.0, softness=0.05))
    tiny = np.asarray(navfn.navigation(J, (3.0, 3.0), 1.0, softness=1e-4))
    assert (soft <= exact + 1e-5).all() and (exact - soft).max() > 1e-3
    np.testing.assert_allclose(tiny, exact, atol=2e-3)
    f = _start_cost((3.0, 3.0), (11, 12), softness=0.05)
    g = np.asarray(jax.grad(f)(J))
    assert np.isfinite(g).all()
    for (i, j) in [(11, 12), (7, 7), (5, 9)]:
        e = 2e-2
        fd = (float(f(J.at[i, j].add(e))) - float(f(J.at[i, j].add(-e)))) / (2 * e)
        assert abs(g[i, j] - fd) < 3e-3 + 3e-2 * abs(fd)
    with pytest.raises(navfn.PlanError, match="softness"):
        navfn.navigation(J, (3.0, 3.0), 1.0, softness=-1.0)


@pytest.mark.parametrize("seed", [16, 17, 22, 3])
@pytest.mark.parametrize("factored", [False, True])
def test_replan_on_random_obstacle_fields(seed, factored):
    """Plain scheme: equal to a full solve. Factored: the non-monotone update's converged state
    depends a little on the sweep order; within 2e-4 relative of a full solve."""
    rng = np.random.default_rng(100 + seed)
    n = 53 if seed % 2 else 101           # two sizes, odd and not a power of two: shared compilations
    J = rng.uniform(1.0, 3.0, (n, n)).astype(np.float32)
    J[rng.random((n, n)) < 0.05] = np.inf
    goal = (float(rng.uniform(2, n - 3)), float(rng.uniform(2, n - 3)))
    gi, gj = int(round(goal[1])), int(round(goal[0]))
    J[max(gi - 1, 0):gi + 2, max(gj - 1, 0):gj + 2] = 1.0
    T = navfn.navigation(J, goal, 1.0, factored=factored)
    J2 = J.copy()
    k = int(rng.integers(2, 15))
    r, c = rng.integers(0, n - k, 2)
    J2[r:r + k, c:c + k] = rng.choice([0.3, 4.0, np.inf, 1.0]) * rng.uniform(0.5, 1.5, (k, k))
    J2[max(gi - 1, 0):gi + 2, max(gj - 1, 0):gj + 2] = 1.0
    full = np.asarray(navfn.navigation(J2, goal, 1.0, factored=factored))
    rep = np.asarray(navfn.replan(T, J, J2, goal, 1.0, factored=factored)[0])
    fin = np.isfinite(full)
    assert np.array_equal(np.isfinite(rep), fin)
    np.testing.assert_allclose(rep[fin], full[fin], rtol=2e-4 if factored else 1e-5, atol=1e-5)


@pytest.mark.parametrize("val", [0.5])
def test_replan_lowering_fans_out_and_equals_a_full_solve(val):
    """A cheapened block draws paths through it and out in every direction: the one-way pass
    misses them, the fan stage (sweeps of the other orientations beyond the change) recovers them
    without full rounds, and the result equals a full solve."""
    n, h = 192, 1.0 / 192
    goal = (96 * h, 48 * h)
    J = np.ones((n, n), np.float32)
    T = navfn.navigation(J, goal, h, factored=False)
    J2 = J.copy()
    J2[105:115, 115:125] = val
    full = np.asarray(navfn.navigation(J2, goal, h, factored=False))
    rep, info = navfn.replan(T, J, J2, goal, h, factored=False)
    assert 1 in info["stages"] and 2 not in info["stages"] and info["cells"] <= n * n // 2
    np.testing.assert_allclose(np.asarray(rep), full, rtol=1e-5, atol=1e-6)
    # (the factored scheme's replan against its full solve: test_replan_on_random_obstacle_fields)


@settings(max_examples=40, deadline=None)
@given(H=st.integers(2, 25), W=st.integers(2, 25), h=st.floats(0.05, 3.0), k=st.integers(1, 3),
       u=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6), snap=st.booleans())
def test_goal_cells_against_brute_force(H, W, h, k, u, snap):
    g = np.c_[(np.array(u[:k]) * W - 0.5) * h, (np.array(u[3:3 + k]) * H - 0.5) * h]
    if snap:
        g = np.clip(np.round(g / h), 0, [W - 1, H - 1]) * h
    fixed, dist = navfn.goal_cells((H, W), g, h)
    rr, cc = np.mgrid[0:H, 0:W]
    D = np.min([np.hypot(cc - x / h, rr - y / h) * h for x, y in g], axis=0)
    ref = D <= h * (1 + 1e-6)
    assert np.array_equal(fixed, ref) and ref.any()
    np.testing.assert_allclose(dist[ref], D[ref], rtol=1e-12, atol=1e-12)


@settings(max_examples=6, deadline=None)           # each shape compiles the layout's ops afresh
@given(H=st.integers(1, 12), W=st.integers(1, 12), seed=st.integers(0, 100))
def test_shear_layout_against_loops(H, W, seed):
    """S[d, i] = A[i, d − i] (the anti-diagonal layout of the sweeps), fill outside; unshear inverts."""
    A = np.random.default_rng(seed).random((H, W)).astype(np.float32)
    S = np.asarray(layout.shear(jnp.asarray(A), np.inf))
    ref = np.full((H + W - 1, H), np.inf, np.float32)
    for i in range(H):
        for j in range(W):
            ref[i + j, i] = A[i, j]
    assert np.array_equal(S, ref)
    assert np.array_equal(np.asarray(layout.unshear(jnp.asarray(S), H, W)), A)
    M = A > 0.5
    Sb = np.asarray(layout.shear(jnp.asarray(M), True))
    refb = np.ones((H + W - 1, H), bool)
    for i in range(H):
        for j in range(W):
            refb[i + j, i] = M[i, j]
    assert np.array_equal(Sb, refb)
    # the four orientations (opposite ones from one shear reversed), back and min'ed
    K = layout.oriented_shear(jnp.asarray(A), np.inf)
    for k, (fr, fc) in enumerate(layout.ORIENTATIONS):
        Af = A[::-1 if fr else 1, ::-1 if fc else 1]
        assert np.array_equal(np.asarray(K[:, k]), np.asarray(layout.shear(jnp.asarray(Af), np.inf)))
    B = np.random.default_rng(seed + 1).random((4, H, W)).astype(np.float32)
    SB = jnp.stack([layout.shear(jnp.asarray(b[::-1 if fr else 1, ::-1 if fc else 1]), np.inf)
                    for b, (fr, fc) in zip(B, layout.ORIENTATIONS)], axis=1)
    assert np.array_equal(np.asarray(layout.oriented_unshear_min(SB, layout.ORIENTATIONS, H, W)), B.min(axis=0))
    # diagonals read by index, fill beyond the ends
    for d in (-2, -1, 0, H + W - 2, H + W - 1):
        row = np.asarray(layout.diagonal(K, jnp.int32(d), -7.0))
        assert np.array_equal(row, np.asarray(K[d]) if 0 <= d < H + W - 1 else np.full(row.shape, -7.0))


def test_point_source_in_closed_form_equals_its_arrays():
    """The sweeps' closed-form point factor (`Source`) gives the diagonals of `prepare`'s sheared
    arrays of `point_factor`, and the same solve, obstacles and all."""
    rng = np.random.default_rng(3)
    H, W, h = 13, 19, 0.1
    J = jnp.asarray(np.where(rng.random((H, W)) < 0.1, np.inf, 0.5 + rng.random((H, W))), jnp.float32)
    rc = jnp.asarray([4.3, 11.6], jnp.float32)
    J = J.at[4, 12].set(0.8)
    fac = eikonal.point_factor((H, W), rc, J[4, 12], h)
    src = eikonal.Source(rc, J[4, 12])
    fixed = jnp.zeros((H, W), bool).at[4, 12].set(True)
    prep = eikonal.prepare(J, fac, fixed)
    for d in range(-1, H + W):
        closed = eikonal.diagonal_factor(prep, src, jnp.int32(d), layout.ORIENTATIONS, H, W, h, jnp.float32)
        arrays = eikonal.diagonal_factor(prep, None, jnp.int32(d), layout.ORIENTATIONS, H, W, h, jnp.float32)
        for a, b in zip(closed, arrays):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
    T_init = jnp.where(fixed, J * fac.T0, jnp.inf)
    Ta = eikonal.sweep_solve(T_init, J, fac, fixed, h)[0]
    Tc = eikonal.sweep_solve(T_init, J, fac, fixed, h, source=src)[0]
    assert np.array_equal(np.isfinite(Ta), np.isfinite(Tc)) and np.isfinite(Ta).sum() > H * W // 2
    np.testing.assert_allclose(np.asarray(Tc)[np.isfinite(Ta)], np.asarray(Ta)[np.isfinite(Ta)], rtol=1e-6)


def test_replan_elsewhere_in_a_box_of_the_same_shape_reuses_the_compilation():
    """The near box's offset is traced: the same change moved to where the box has the same shape
    runs the compiled solve again (and still equals a full solve)."""
    n = 128
    J = np.random.default_rng(3).uniform(1.0, 2.0, (n, n)).astype(np.float32)
    goal = (8.0, 8.0)
    T = navfn.navigation(J, goal, 1.0, factored=False)
    sizes, shapes = [], []
    for r, c in [(75, 77), (81, 73), (78, 84)]:
        J2 = J.copy()
        J2[r:r + 4, c:c + 4] = 3.0
        rep, info = navfn.replan(T, J, J2, goal, 1.0, factored=False)
        sizes.append(navfn._box_solve._cache_size())
        r0, r1, c0, c1 = info["box"]
        shapes.append((r1 - r0, c1 - c0))
        np.testing.assert_allclose(np.asarray(rep), np.asarray(navfn.navigation(J2, goal, 1.0, factored=False)),
                                   rtol=1e-5, atol=1e-5)
    assert len(set(shapes)) == 1, shapes                   # boxes of one shape
    assert sizes[2] == sizes[0], sizes                     # no compilation after the first
