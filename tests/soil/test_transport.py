"""PTP particle transport (Figs 4.5–4.6): conservation under random foot paths in both forms, the
pile ahead of a drag and the rut behind (mirror-symmetric), repose slumping, a vertical press
untouched by transport, bulldozing from the pile, smooth-form gradients against finite
differences and no NaN over the published soils."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from jax.test_util import check_grads

from iartec_jax.soil import objects, ptp, soils, transport
from tests.soil.test_ptp import params_for, random_foot_path, smooth_force_grads

SHAPE = objects.OBJECTS["S60"]
H = 0.006
GRID = ptp.make_grid((-0.066, 0.066), (-0.048, 0.048), 0.036, H, n_above=6)   # symmetric about x = 0


def _carrying(p, t=1.0):
    return p.replace(transport=jnp.asarray(t))


_RUNS = {}


def _run(params, traj, smooth, shape=SHAPE, grid=GRID, slump_every=1):
    key = (shape, smooth, traj.shape, grid, slump_every)
    if key not in _RUNS:
        _RUNS[key] = jax.jit(lambda p, s, tr: ptp.simulate(p, s, tr, 0.01, grid=grid, shape=shape, smooth=smooth,
                                                           slump_every=slump_every))
    return _RUNS[key](params, ptp.init_state(grid, pos0=traj[0, :3]), jnp.asarray(traj))


def _drag(direction=1.0, T=48, depth=0.018, drag=0.03):
    z = np.concatenate([np.linspace(0.003, -depth, T // 3), np.full(T - T // 3, -depth)])
    x = np.concatenate([np.zeros(T // 3), np.linspace(0.0, drag, T - T // 3)]) * direction
    return np.stack([x, np.zeros(T), z, np.zeros(T)], 1).astype(np.float32)


@pytest.mark.parametrize("smooth", [False, True])
@given(data=st.data())
def test_random_foot_paths_conserve_the_particles(smooth, data):
    traj = random_foot_path(np.random.default_rng(data.draw(st.integers(0, 10_000))), z_offset=-0.004, z_min=-0.025)
    share = data.draw(st.sampled_from([0.5, 1.0]))
    every = data.draw(st.sampled_from([1, 3]))              # slumping every step, or every third
    p = _carrying(params_for(), share)
    st0 = ptp.init_state(GRID, pos0=traj[0, :3])
    final, out = _run(p, traj, smooth, slump_every=every)
    N = np.asarray(final.N, np.float64)
    assert N.sum() == pytest.approx(float(np.sum(st0.N)), rel=1e-6)
    assert N.min() >= -1e-5 and np.isfinite(np.asarray(out.force)).all()
    if not smooth and share == 1.0:
        np.testing.assert_array_equal(N, np.round(N))       # whole particles in the discrete form


@pytest.mark.parametrize("smooth", [False, True])
def test_simulate_is_the_loop_of_steps_and_slumps_every_kth(smooth):
    """`simulate(slump_every=3)` (the slump a `lax.cond` branch on the step index) gives the forces
    of a loop of `ptp_step`s slumping, inlined, at steps 0, 3, 6, … only; k < 1 is refused."""
    p = _carrying(params_for(), 1.0)
    traj = _drag(T=18)
    step = jax.jit(lambda s, row, relax: ptp.ptp_step(p, s, row[:3], row[3], 0.01, grid=GRID, shape=SHAPE,
                                                      smooth=smooth, relax=relax), static_argnums=2)
    s, forces = ptp.init_state(GRID, pos0=traj[0, :3]), []
    for i, row in enumerate(jnp.asarray(traj)):
        s, out = step(s, row, i % 3 == 0)
        forces.append(out.force)
    _, out = _run(p, traj, smooth, slump_every=3)
    np.testing.assert_allclose(np.asarray(out.force), np.stack(forces), rtol=1e-5, atol=1e-4)
    with pytest.raises(ValueError, match="slump_every"):
        ptp.simulate(p, ptp.init_state(GRID), traj, 0.01, grid=GRID, shape=SHAPE, slump_every=0)


@pytest.mark.parametrize("smooth", [False, True])
def test_a_drag_leaves_a_pile_ahead_and_a_rut_behind(smooth):
    p = _carrying(params_for())
    fwd, _ = _run(p, _drag(+1.0), smooth)
    back, _ = _run(p, _drag(-1.0), smooth)
    s = np.asarray(transport.surface_height(fwd.N, GRID))
    j = s.shape[1] // 2                                      # the centre line y ≈ 0
    x = GRID.origin[0] + (np.arange(s.shape[0]) + 0.5) * H
    tip = 0.03 + SHAPE.half_extent_xy                        # the foot's front at the end [m]
    assert s[(x > tip) & (x < tip + 3 * H), j].max() >= H - 1e-6          # a pile of ≥ 1 cell in front
    assert s[(x > -0.01) & (x < 0.02), j].max() < -0.01                   # the rut it left behind
    assert np.all(s[x < -0.04, :] == 0.0) and np.all(s[x > tip + 4 * H, :] == 0.0)   # untouched far off
    # a drag the other way leaves the mirror image (the grid is symmetric about x = 0) up to where
    # the foot's window, whose edge columns do not slump, sits on the cell lattice (an even window
    # cannot be centred on a mirrored position) and the discrete form's tie between equal slopes:
    # everywhere within a cell, on few columns in the discrete form, the pile's
    # volume within 3 %, the rut the same (smooth: within a cell, its walls slump too)
    mirrored = np.asarray(transport.surface_height(back.N, GRID))[::-1]
    assert np.abs(mirrored - s).max() <= H + 1e-6
    assert smooth or (np.abs(mirrored - s) > 1e-5).mean() < 0.05
    pile = lambda a: np.maximum(a, 0.0).sum()               # noqa: E731
    assert pile(mirrored) == pytest.approx(pile(s), rel=0.03)
    np.testing.assert_allclose(np.minimum(mirrored, 0.0), np.minimum(s, 0.0), atol=H if smooth else 1e-5)
    # the legacy model (every displaced particle compacted beneath) leaves no pile
    legacy, _ = _run(params_for(), _drag(+1.0), smooth)
    assert float(np.asarray(transport.surface_height(legacy.N, GRID)).max()) <= 1e-6


@pytest.mark.parametrize("smooth", [False, True])
def test_a_heap_slumps_to_the_angle_of_repose(smooth):
    g = ptp.make_grid((0.0, 0.066), (0.0, 0.066), 0.03, H, n_above=8)
    N = np.zeros(g.shape)
    N[:, :, :5] = 1.0
    N[5, 5, 5:] = 1.0
    N[5, 5, -1] = 6.0                                        # 14 particles above the surface in one column
    tan_phi = 0.7
    M = jnp.moveaxis(jnp.asarray(N), -1, 0)                  # slump's cells are z first
    for _ in range(40):
        M = transport.slump(M, jnp.zeros(g.shape[:2]), tan_phi, g, smooth)
    M = np.moveaxis(np.asarray(M), 0, -1)
    assert M.sum() == pytest.approx(N.sum(), rel=1e-6)
    T = np.asarray(transport.surface_height(jnp.asarray(M), g)) / H   # surface in cells
    inner = (slice(1, -1), slice(1, -1))                     # the edge columns do not take part
    allowed = tan_phi + (1e-3 if smooth else 2.0)            # discrete: whole particles, ⌊excess/2⌋
    assert np.abs(np.diff(T, axis=0)[inner[0]][:, 1:-1]).max() <= allowed + 1e-4
    assert np.abs(np.diff(T, axis=1)[:, inner[1]][1:-1]).max() <= allowed + 1e-4
    assert T[5, 5] == T.max() and T[5, 5] < 14               # still a heap, lower than the column was
    if not smooth:
        np.testing.assert_array_equal(M, np.round(M))


def test_a_vertical_press_is_the_same_with_or_without_transport():
    z = np.linspace(0.004, -0.025, 40)
    traj = np.stack([0 * z + 0.001, 0 * z, z, 0 * z], 1).astype(np.float32)
    (a, fa), (b, fb) = _run(params_for(), traj, False), _run(_carrying(params_for()), traj, False)
    np.testing.assert_array_equal(np.asarray(a.N), np.asarray(b.N))
    np.testing.assert_allclose(np.asarray(fb.force), np.asarray(fa.force), rtol=1e-6, atol=1e-6)


def test_bulldozing_grows_with_the_pile_in_front():
    """A cuboid dragged at depth d with no shear (c = tan φ = 0 for the forces; slumping at φ 30°)
    meets the passive earth pressure of its front face measured from the front columns' own surface:
    Σ over the face's lines of w_j (B_c·D + ½B·D²), D the height of soil in front of the underside —
    at the end of the drag equal to the closed form on the state's surface, and rising above the
    no-pile value w(B_c·d + ½B·d²) as the pile grows (Eq 4.25: the pile's volume resists)."""
    shape = objects.OBJECTS["cuboid235"]
    h = 0.005
    grid = ptp.make_grid((-0.03, 0.1), (-0.03, 0.03), 0.05, h, n_above=8)
    B, B_c, d = 2e5, 3e3, 0.02
    p = _carrying(params_for(shape=shape, hz=h, L=20, B=B, B_c=B_c)).replace(c=jnp.asarray(0.0))
    T = 100
    z = np.concatenate([np.linspace(0.002, -d, 40), np.full(T - 40, -d)])
    x = np.concatenate([np.zeros(40), np.linspace(0.0, 0.05, T - 40)])
    traj = np.stack([x, 0 * x, z, 0 * x], 1).astype(np.float32)
    p_no_shear = p.replace(tan_phi=jnp.asarray(0.0))
    # slumping uses tan φ; the shear is switched off through tan φ too, so compare with the same run
    final, out = _run(p_no_shear, traj, False, shape, grid)
    fx = -np.asarray(out.force[:, 0])
    w = shape.dims[1]
    no_pile = w * (B_c * d + 0.5 * B * d * d)
    assert fx[-1] > 1.3 * no_pile and fx[-1] > fx[55]                      # the pile adds, and grows
    # the closed form on the final state: lines j across the face, D_j = surface ahead − underside
    s = np.asarray(transport.surface_height(final.N, grid))
    cx = grid.origin[0] + (np.arange(s.shape[0]) + 0.5) * h
    cy = grid.origin[1] + (np.arange(s.shape[1]) + 0.5) * h
    front = np.argmax(cx > 0.05 + shape.dims[0] / 2)
    lines = np.abs(cy) < w / 2
    D = s[front, lines] + d
    want = h * np.sum(B_c * D + 0.5 * B * D * D)
    assert fx[-1] == pytest.approx(want, rel=0.02), (fx[-1], want, D)


def test_smooth_gradients_with_transport_match_finite_differences(x64):
    traj = jnp.asarray(_drag(T=21, depth=0.013, drag=0.012), jnp.float64)
    base = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), _carrying(params_for(B_c=2e3), 0.8))

    def objective(share, B, tan_phi, z_off):
        p = base.replace(transport=share, B=B, tan_phi=tan_phi)
        tr = traj.at[:, 2].add(z_off)
        _, out = ptp.simulate(p, ptp.init_state(GRID, pos0=tr[0, :3], dtype=jnp.float64), tr, 0.01, grid=GRID,
                              shape=SHAPE, smooth=True)
        return jnp.sum(out.force[:, 2]) + 3.0 * jnp.sum(out.force[:, 0])

    args = (0.8, float(base.B), float(base.tan_phi), 0.0011)
    check_grads(objective, args, order=1, modes=["rev"], eps=1e-6, rtol=1e-3, atol=1e-3)


@given(name=st.sampled_from(list(soils.SOILS)), seed=st.integers(0, 1000))
def test_no_nan_with_transport_over_the_published_soils(name, seed):
    rng = np.random.default_rng(seed)
    traj = np.cumsum(rng.normal(size=(20, 4)) * np.array([0.003, 0.003, 0.004, 0.05]), 0).astype(np.float32)
    traj[:, 2] = np.clip(traj[:, 2], -0.03, 0.01)
    loss, grads = smooth_force_grads(_carrying(params_for(name)), jnp.asarray(traj), GRID)
    assert np.isfinite(float(loss))
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree_util.tree_leaves(grads))



@given(seed=st.integers(0, 10_000), p=st.floats(0.0, 1.0), fractional=st.booleans())
def test_one_deposit_for_both_signs_equals_the_two(seed, p, fractional):
    """`ahead_split` (one line sum, the ± fronts normalised together, as `carry` uses it) against
    the two one-sided `ahead` deposits it replaces, on random coverage (0/1 as in the discrete
    form, fractional as in the smooth one) and masses; the feed conserves the mass."""
    rng = np.random.default_rng(seed)
    C = rng.random((7, 9)) if fractional else (rng.random((7, 9)) < 0.3).astype(float)
    C = jnp.asarray(C, jnp.float32)
    mass = jnp.asarray(rng.random((7, 9)) * 3.0, jnp.float32)
    nxt, prv = transport.neighbours(C)
    for axis in (0, 1):
        np.testing.assert_array_equal(np.asarray(prv[axis]), np.asarray(transport.behind(C, axis, 1)))
        np.testing.assert_array_equal(np.asarray(nxt[axis]), np.asarray(transport.behind(C, axis, -1)))
        fronts = jnp.stack([transport.front(C, axis, 1), transport.front(C, axis, -1)])
        got = np.asarray(transport.ahead_split(mass, p, fronts, axis))
        ref = np.asarray(transport.ahead(p * mass, C, axis, 1) + transport.ahead((1 - p) * mass, C, axis, -1))
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)
        assert abs(got.sum() - float(mass.sum())) <= 1e-4 * float(mass.sum())


def _numpy_slump_discrete(N, C, tan_phi, h, hz):
    """One discrete repose pass written cell by cell (N (nz, wx, wy) whole particles): the steepest
    excess towards a free 4-neighbour inside the window, ⌊excess / 2⌋ particles capped by the
    highest soil cell's count, laid on the neighbour's soil from its surface up."""
    nz, wx, wy = N.shape
    T = np.clip(N, 0, 1).sum(0)
    out, came = N.copy(), np.zeros((wx, wy))
    for i in range(wx):
        for j in range(wy):
            E = []
            for di, dj, axis in ((1, 0, 0), (-1, 0, 0), (0, 1, 1), (0, -1, 1)):
                a, b = i + di, j + dj
                inside = 0 <= a < wx and 0 <= b < wy
                E.append(max(T[i, j] - T[a, b] - tan_phi * h[axis] / hz, 0.0) * (1 - C[i, j]) * (1 - C[a, b])
                         if inside else 0.0)
            d = int(np.argmax(E))
            soil = np.nonzero(N[:, i, j] > 0)[0]
            f = min(np.floor(E[d] / 2), np.floor(N[soil[-1], i, j])) if len(soil) else 0.0
            if f > 0:
                out[soil[-1], i, j] -= f
                di, dj = ((1, 0), (-1, 0), (0, 1), (0, -1))[d]
                came[i + di, j + dj] += f
    for i in range(wx):
        for j in range(wy):
            m, top = came[i, j], np.clip(out[:, i, j], 0, 1).sum()
            for k in range(nz):
                out[k, i, j] += np.clip(top + m - k, 0, 1) - np.clip(top - k, 0, 1)
            out[nz - 1, i, j] += m - (np.clip(top + m, 0, nz) - np.clip(top, 0, nz))
    return out


@given(seed=st.integers(0, 10_000), tan_phi=st.floats(0.0, 1.2))
def test_the_discrete_slump_equals_a_cell_by_cell_reference(seed, tan_phi):
    """Any whole-particle bed, columns with gaps included (the pass's surface after the shed is
    not summed again but known from the one cell that changed)."""
    rng = np.random.default_rng(seed)
    g = ptp.make_grid((0.0, 5 * H), (0.0, 4 * H), 4 * H, H, n_above=3)
    nz, wx, wy = g.shape[2], g.shape[0], g.shape[1]
    height = rng.integers(0, nz + 1, (wx, wy))                 # columns of soil, some cells compacted
    N = (np.arange(nz)[:, None, None] < height) * rng.integers(1, 3, (nz, wx, wy)) * (rng.random((nz, wx, wy)) < 0.9)
    N = N.astype(np.float32)                                   # and a few gaps
    C = (rng.random((wx, wy)) < 0.2).astype(np.float32)
    got = np.asarray(transport.slump(jnp.asarray(N), jnp.asarray(C), tan_phi, g, False))
    np.testing.assert_array_equal(got, _numpy_slump_discrete(N.astype(np.float64), C, tan_phi, g.h, g.h[2]))
