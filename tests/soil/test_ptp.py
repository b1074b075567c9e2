"""PTP model: against an independent loop-based numpy implementation of the discrete rules,
conservation and plasticity properties, smooth-form gradients against finite differences."""
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from jax.test_util import check_grads

from iartec_jax.soil import bekker, objects, ptp, soils

SHAPE = objects.OBJECTS["S60"]
H = 0.006
GRID = ptp.make_grid((-0.06, 0.06), (-0.05, 0.05), 0.04, H)


def params_for(name="dry_sand", shape=SHAPE, hz=H, L=16, B=2e5, k_e=1e8, B_c=None):
    s = soils.get_soil(name)
    N = jnp.arange(L, dtype=jnp.float32)
    table = bekker.bekker_pressure(jnp.maximum(N - 1, 0) * hz, shape.width, s.k_c, s.k_phi, s.n)
    return ptp.PTPParams(table=table, c=s.c, tan_phi=jnp.tan(s.phi), K=s.K, B=jnp.asarray(B), k_e=jnp.asarray(k_e),
                         B_c=None if B_c is None else jnp.asarray(B_c))


def np_reference(params, grid, shape, traj, dt):
    """Loop-based numpy implementation of the discrete PTP rules (independent of ptp.py)."""
    nx, ny, nz = grid.shape
    hx, hy, hz = grid.h
    table = np.asarray(params.table, float)
    lam = lambda n: max(np.interp(n, np.arange(len(table)), table) if n <= len(table) - 1 else  # noqa: E731
                        table[-1] + (n - len(table) + 1) * (table[-1] - table[-2]), 0.0)
    c, tphi, K, B = (float(v) for v in (params.c, params.tan_phi, params.K, params.B))
    B_c = 0.0 if params.B_c is None else float(params.B_c)
    N = np.zeros((nx, ny, nz))
    N[:, :, : nz - grid.n_above] = 1.0
    occ = np.zeros_like(N, dtype=bool)
    cz = grid.origin[2] + (np.arange(nz) + 0.5) * hz
    prev = traj[0].copy()
    slip = np.zeros(2)
    forces = []
    for row in traj:
        x, y, z = row[:3]
        delta = row[:3] - prev[:3]
        O = np.zeros_like(occ)
        for i in range(nx):
            for j in range(ny):
                px = grid.origin[0] + (i + 0.5) * hx - x
                py = grid.origin[1] + (j + 0.5) * hy - y
                if math.hypot(px, py) < shape.dims[0]:
                    zb = z + shape.dims[0] - math.sqrt(shape.dims[0] ** 2 - px * px - py * py)
                    O[i, j] = cz > zb
        for i in range(nx):
            for j in range(ny):
                col = O[i, j]
                if not col.any():
                    continue
                moved = sum(N[i, j, k] for k in range(nz) if col[k] and not occ[i, j, k])
                for k in range(nz):
                    if col[k] and not occ[i, j, k]:
                        N[i, j, k] = 0.0
                kf = int(np.argmax(col)) - 1
                N[i, j, max(kf, 0)] += moved
        fz, sig_cols = 0.0, []
        for i in range(nx):
            for j in range(ny):
                col = O[i, j]
                if col.any() and np.argmax(col) >= 1:
                    kf = int(np.argmax(col)) - 1
                    sig = lam(N[i, j, kf])
                    fz += hx * hy * sig
                    sig_cols.append((i, j, sig, min(max(N[i, j, kf], 0), 1)))
        contact = sum(ch for *_, ch in sig_cols) > 0.5
        slip = (slip + delta[:2]) if contact else np.zeros(2)
        sm = math.sqrt(slip @ slip + 1e-14)
        fx = fy = 0.0
        for i, j, sig, ch in sig_cols:
            tau = (c * ch + sig * tphi) * (1 - math.exp(-sm / K))
            fx -= hx * hy * tau * slip[0] / sm
            fy -= hx * hy * tau * slip[1] / sm
        # bulldozing along x for the direction of motion
        sgn = np.sign(delta[0] / dt)
        if sgn != 0:
            acc = 0.0
            for j in range(ny):
                for k in range(nz):
                    for i in range(nx):
                        behind = i - int(sgn)
                        if 0 <= behind < nx and O[behind, j, k] and not O[i, j, k]:
                            depth = max(-cz[k], 0)
                            acc += min(max(N[i, j, k], 0), 1) * (B * depth + (B_c if cz[k] < 0 else 0.0))
            fx -= sgn * hy * hz * acc
        forces.append((fx, fy, fz))
        occ = O
        prev = row.copy()
    return N, np.array(forces)


def make_traj(T=40, depth=0.02, drag=0.02):
    z = np.concatenate([np.linspace(0.003, -depth, T // 2), np.full(T - T // 2, -depth)])
    x = np.concatenate([np.zeros(T // 2), np.linspace(0, drag, T - T // 2)])
    return np.stack([x, np.zeros(T), z, np.zeros(T)], 1).astype(np.float32)


@pytest.mark.parametrize("B_c", [None, 3e3])
def test_discrete_matches_numpy_loops(maybe_jit, B_c):
    params = params_for(B_c=B_c)
    traj = make_traj()
    run = maybe_jit(lambda st, tr: ptp.simulate(params, st, tr, 0.01, grid=GRID, shape=SHAPE))
    final, out = run(ptp.init_state(GRID, pos0=traj[0, :3]), jnp.asarray(traj))
    N_ref, f_ref = np_reference(params, GRID, SHAPE, traj, 0.01)
    np.testing.assert_allclose(np.asarray(final.N), N_ref, atol=1e-5)
    np.testing.assert_allclose(np.asarray(out.force), f_ref, rtol=2e-4, atol=2e-3)
    assert float(np.max(f_ref[:, 2])) > 5.0 and float(np.min(f_ref[:, 0])) < -0.5


def test_flat_plate_quantises_bekker():
    shape = objects.OBJECTS["plate50"]
    h = 0.004
    grid = ptp.make_grid((-0.04, 0.04), (-0.04, 0.04), 0.05, h)
    params = params_for(shape=shape, hz=h, L=20)
    z = np.linspace(0.004, -0.03, 120)
    traj = np.stack([0 * z, 0 * z, z, 0 * z], 1)
    s = soils.get_soil("dry_sand")
    for smooth, tol in ((False, 0.2), (True, 0.06)):
        _, out = ptp.simulate(params, ptp.init_state(grid, traj[0, :3]), traj, 0.01, grid=grid, shape=shape, smooth=smooth)
        ref = np.asarray(bekker.bekker_pressure(-z, shape.width, s.k_c, s.k_phi, s.n)) * math.pi * 0.025**2
        sel = -z > 0.01
        rel = np.abs(np.asarray(out.force[sel, 2]) - ref[sel]) / ref[sel]
        assert rel.max() < tol, (smooth, rel.max())


def random_foot_path(rng, T: int = 30, z_offset: float = -0.005, z_min: float = -0.03):
    """A random walk of the foot pose (x, y, z, yaw) (T, 4) float32, its height clipped to [z_min, 0.01] m."""
    steps = rng.normal(size=(T, 4)) * np.array([0.002, 0.002, 0.003, 0.05])
    traj = np.cumsum(steps, axis=0) + np.array([0, 0, z_offset, 0])
    traj[:, 2] = np.clip(traj[:, 2], z_min, 0.01)
    return traj.astype(np.float32)


@pytest.mark.parametrize("smooth", [False, True])
@given(data=st.data())
def test_particles_conserved_and_plastic(smooth, data):
    traj = random_foot_path(np.random.default_rng(data.draw(st.integers(0, 10_000))))
    shape = data.draw(st.sampled_from([objects.OBJECTS[k] for k in ("S60", "cuboid235", "D70")]))
    params = params_for(shape=shape)
    st0 = ptp.init_state(GRID, pos0=traj[0, :3])
    final, out = _sim(params, st0, traj, shape, smooth)
    assert float(jnp.sum(final.N)) == pytest.approx(float(jnp.sum(st0.N)), rel=1e-5)
    assert bool(jnp.all(jnp.isfinite(out.force))) and bool(jnp.all(final.N >= -1e-6))
    # lift the foot clear: the deformation stays, the force vanishes
    up = np.concatenate([traj[-1:], traj[-1:] + np.array([0, 0, 0.08, 0], np.float32)])
    lifted, out2 = _sim(params, final, up, shape, smooth)
    np.testing.assert_allclose(np.asarray(lifted.N), np.asarray(final.N), atol=1e-4)
    assert float(jnp.abs(out2.force[-1]).max()) == 0.0


_SIMS = {}


def _sim(params, st0, traj, shape, smooth):
    key = (shape, smooth, traj.shape)
    if key not in _SIMS:
        _SIMS[key] = jax.jit(lambda p, s, t: ptp.simulate(p, s, t, 0.01, grid=GRID, shape=shape, smooth=smooth))
    return _SIMS[key](params, st0, traj)


def test_smooth_gradients_match_finite_differences(x64):
    traj = jnp.asarray(make_traj(T=30, depth=0.017, drag=0.013), jnp.float64)
    base = params_for()
    base = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), base)

    def objective(scale_table, c, tan_phi, K, B, z_off):
        p = base.replace(table=base.table * scale_table, c=c, tan_phi=tan_phi, K=K, B=B)
        tr = traj.at[:, 2].add(z_off)
        st0 = ptp.init_state(GRID, pos0=tr[0, :3], dtype=jnp.float64)
        _, out = ptp.simulate(p, st0, tr, 0.01, grid=GRID, shape=SHAPE, smooth=True)
        return jnp.sum(out.force[:, 2]) + 3.0 * jnp.sum(out.force[:, 0])

    args = (1.0, float(base.c), float(base.tan_phi), float(base.K), float(base.B), 0.0011)
    check_grads(objective, args, order=1, modes=["rev"], eps=1e-6, rtol=1e-3, atol=1e-3)


@given(name=st.sampled_from(list(soils.SOILS)), seed=st.integers(0, 1000),
       scale=st.floats(0.3, 3.0))
def test_no_nan_in_smooth_forces_or_gradients(name, seed, scale):
    rng = np.random.default_rng(seed)
    traj = np.cumsum(rng.normal(size=(20, 4)) * np.array([0.002, 0.002, 0.004, 0.05]), 0).astype(np.float32)
    traj[:, 2] = np.clip(traj[:, 2], -0.03, 0.01)
    params = params_for(name)
    params = params.replace(table=params.table * scale)
    loss, grads = smooth_force_grads(params, jnp.asarray(traj))
    assert np.isfinite(float(loss))
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree_util.tree_leaves(grads))


@functools.partial(jax.jit, static_argnums=2)
def smooth_force_grads(params, traj, grid=GRID):
    """Σ|force|² of the smooth form along `traj` on `grid` and its gradient in (params, traj)."""
    def loss(p, tr):
        _, out = ptp.simulate(p, ptp.init_state(grid, tr[0, :3]), tr, 0.01, grid=grid, shape=SHAPE, smooth=True)
        return jnp.sum(out.force**2)
    return jax.value_and_grad(loss, argnums=(0, 1))(params, traj)


def test_batch_of_feet_is_one_vmapped_call():
    params = params_for()
    traj = jnp.asarray(make_traj(T=20))
    offs = jnp.linspace(0, 0.004, 6)
    trajs = jnp.stack([traj.at[:, 2].add(-o) for o in offs])
    states = jax.vmap(lambda t: ptp.init_state(GRID, t[0, :3]))(trajs)
    f = jax.jit(jax.vmap(lambda s, t: ptp.simulate(params, s, t, 0.01, grid=GRID, shape=SHAPE)[1].force))
    forces = f(states, trajs)
    assert forces.shape == (6, 20, 3)
    assert float(forces[-1, 10, 2]) > float(forces[0, 10, 2])  # deeper foot, more support
    single = ptp.simulate(params, ptp.init_state(GRID, trajs[3, 0, :3]), trajs[3], 0.01, grid=GRID, shape=SHAPE)[1].force
    np.testing.assert_allclose(np.asarray(forces[3]), np.asarray(single), rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("smooth", [False, True])
def test_moving_bed_equals_a_world_bed_while_nothing_is_one_period_away(smooth):
    """A 0.6 m drag with a cycling depth over a moving bed of 0.15 m (the foot's window is 8 cells)
    gives the forces of a bed covering the whole drag, on the same cell lattice: the bed's memory is
    that of 0.15 m, not of the drag; and the moving bed's state holds the last period of the rut."""
    T = 600
    t = np.arange(T) * 0.002
    traj = np.stack([0.5 * t, 0.01 * np.sin(3 * t), -0.012 + 0.008 * np.sin(2 * np.pi * t), 0.2 * t], -1)
    traj = traj.astype(np.float32)
    params = params_for()
    world = ptp.make_grid((-0.06, 0.66), (-0.06, 0.06), 0.04, H)
    moving = ptp.moving_grid(0.15, 0.15, 0.04, H, origin_xy=world.origin[:2])
    assert ptp.window_size(moving, SHAPE)[0] < moving.shape[0]
    run = lambda g: ptp.simulate(params, ptp.init_state(g, traj[0, :3]), traj, 0.002, grid=g,  # noqa: E731
                                 shape=SHAPE, smooth=smooth)
    (sw, ow), (sm, om) = run(world), run(moving)
    np.testing.assert_allclose(np.asarray(om.force), np.asarray(ow.force), rtol=1e-5, atol=1e-5)
    assert sm.N.size * 3 < sw.N.size
    # each cell holds a world column congruent to it (the last one a foot window reached there),
    # with the world bed's soil of that column
    tag = np.asarray(sm.tag)
    used = tag[..., 0] != ptp.UNUSED
    assert used.sum() > 100
    i, j = np.nonzero(used)
    I, J = tag[used, 0], tag[used, 1]
    assert np.all(I % moving.shape[0] == i) and np.all(J % moving.shape[1] == j) and I.max() > 2 * moving.shape[0]
    np.testing.assert_allclose(np.asarray(sm.N)[used], np.asarray(sw.N)[I, J], atol=1e-6)


def test_moving_bed_gives_fresh_soil_one_period_away():
    """A foot pressed in, lifted, moved by exactly one period and pressed in again meets the cells
    of its first print, and finds fresh soil there: the same force as the first time."""
    period = 0.12
    moving = ptp.moving_grid(period, period, 0.04, H)
    down = np.linspace(0.004, -0.02, 12)
    press = lambda x: np.stack([np.full(12, x), np.full(12, 0.06), down, np.zeros(12)], 1)  # noqa: E731
    lift = lambda x: np.stack([np.full(6, x), np.full(6, 0.06), np.linspace(-0.02, 0.01, 6), np.zeros(6)], 1)  # noqa: E731
    hop = np.stack([np.linspace(0.06, 0.06 + period, 200), np.full(200, 0.06), np.full(200, 0.01), np.zeros(200)], 1)
    traj = np.concatenate([press(0.06), lift(0.06), hop, press(0.06 + period)]).astype(np.float32)
    _, out = ptp.simulate(params_for(), ptp.init_state(moving, traj[0, :3]), traj, 0.002, grid=moving, shape=SHAPE)
    f = np.asarray(out.force[:, 2])
    np.testing.assert_allclose(f[-12:], f[:12], rtol=1e-5, atol=1e-6)
    assert f[:12].max() > 1.0


def test_bulldozing_scales_like_passive_earth_pressure():
    """A cuboid (30 mm wide) dragged at depth d through the discrete bed resists with the passive
    earth pressure on its front face, w·(B_c·d + ½·B·d²) (no shear: c = tan φ = 0): the cohesive
    part linear in depth, the frictional part quadratic, as the closed form (Wong ch. 2) has it."""
    shape = objects.OBJECTS["cuboid235"]
    h = 0.005
    grid = ptp.make_grid((-0.03, 0.09), (-0.03, 0.03), 0.05, h)
    w = shape.dims[1]
    for B, B_c in ((2e5, 0.0), (0.0, 3e3), (2e5, 3e3)):
        p = params_for(shape=shape, hz=h, L=20, B=B, B_c=B_c).replace(c=jnp.asarray(0.0), tan_phi=jnp.asarray(0.0))
        for d in (0.015, 0.03):
            z = np.concatenate([np.linspace(0.002, -d, 40), np.full(60, -d)])
            x = np.concatenate([np.zeros(40), np.linspace(0.0, 0.05, 60)])
            traj = np.stack([x, 0 * x, z, 0 * x], 1).astype(np.float32)
            _, out = ptp.simulate(p, ptp.init_state(grid, traj[0, :3]), jnp.asarray(traj), 0.01, grid=grid, shape=shape)
            fx = -float(np.median(np.asarray(out.force[70:, 0])))
            want = w * (B_c * d + 0.5 * B * d * d)
            assert abs(fx - want) <= 0.05 * want, (B, B_c, d, fx, want)


@pytest.mark.parametrize("name, d", [("cuboid235", 0.013), ("plate50", 0.010), ("plate50", 0.022)])
def test_smooth_bulldozing_is_the_passive_earth_pressure_at_any_depth(name, d):
    """The smooth form's front face (closed-form depth integral at the first untouched column of
    each line) resists as w·(B_c·d + ½·B·d²) at depths that are no multiple of the cell (no shear:
    c = tan φ = 0): within 10 % for the cuboid's flat front and the plate's round one (the
    coverage ramp of a cell at the edge of a circle)."""
    shape = objects.OBJECTS[name]
    h = 0.004
    w = shape.dims[1] if shape.kind == "box" else 2 * shape.dims[0]       # the width across the drag
    B, B_c = 2e5, 3e3
    z = np.concatenate([np.linspace(0.002, -d, 40), np.full(80, -d)])
    x = np.concatenate([np.zeros(40), np.linspace(0.0, 0.03, 80)])
    traj = np.stack([x, 0 * x, z, 0 * x], 1).astype(np.float32)
    grid = ptp.grid_for(traj, shape, h)
    p = params_for(shape=shape, hz=h, L=20, B=B, B_c=B_c).replace(c=jnp.asarray(0.0), tan_phi=jnp.asarray(0.0))
    _, out = ptp.simulate(p, ptp.init_state(grid, traj[0, :3]), jnp.asarray(traj), 0.01, grid=grid, shape=shape,
                          smooth=True)
    fx = -float(np.median(np.asarray(out.force[80:, 0])))
    want = w * (B_c * d + 0.5 * B * d * d)
    assert abs(fx - want) <= 0.10 * want, (name, d, fx, want)


def test_point_slip_shears_like_the_reference_ground_points():
    """With a shear modulus K as long as the plate (snow, 40 mm), each column's own shear
    displacement (`init_state(point_slip=True)`: a column just reached is unsheared) gives the
    lateral force of the independent reference (soil.reference, per-point Janosi) with the
    reference's own soil parameters; the foot's one slip mobilises the whole patch and overshoots."""
    from iartec_jax.soil import fit, soilfit, testbed

    soil = soils.get_soil("snow")
    prof = testbed.Profile("drag", "plate50", (("z", 0.012, 0.0075), ("hold", 0.2, 0.0), ("x", 0.08, 0.0125)))
    log = dict(testbed.run_experiment(prof, soil, noise=0.0, seed=0), path="drag", sha256="-")
    law = soilfit.law_of_bekker(float(soil.k_c), float(soil.k_phi), float(soil.n))
    p = soilfit.with_bulldozing({**law._asdict(), "c": float(soil.c), "tan_phi": math.tan(float(soil.phi)),
                                 "K": float(soil.K), "B": float(soilfit.rankine_B(float(soil.gamma), float(soil.phi))),
                                 "k_e": float(soil.k_e)})
    case = fit.prepare(log, objects.OBJECTS["plate50"], 0.004, stride=1)
    params = fit.model_params(p, case)
    err = {}
    for point in (False, True):
        st0 = ptp.init_state(case.grid, pos0=case.traj[0, :3], point_slip=point)
        _, out = ptp.simulate(params, st0, case.traj, case.dt, grid=case.grid, shape=case.shape, smooth=True)
        err[point] = fit.nrmse(np.asarray(out.force[:, 0]), log["fx"])
    assert err[True] < 0.06 and err[True] < 0.5 * err[False], err
