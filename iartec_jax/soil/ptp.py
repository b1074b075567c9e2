"""Plastic terramechanics particle (PTP) model (thesis §4.3, Eq 4.23–4.28), in JAX.

The soil is a 3-D grid of volume cells; every cell below the surface (z < 0) starts with one
particle. A rigid foot moving through the grid displaces the particles of the cells it newly
occupies. In the model of the /1 and /2 fits (`PTPParams.transport` None) they all go down into
the first free cell beneath it (compaction). With transport, the share of them that the foot's
horizontal motion displaces is carried ahead instead, onto the soil of the first columns in
front — the pile, which slumps at the angle of repose (`soil.transport`) — while the vertical
share is compacted beneath; a foot moving down and sideways does both (it excavates). Nothing
pushes the particles back when the foot withdraws: ruts and piles stay in the state
(`transport.surface_height` per column).

Forces on the foot (Eq 4.23): every free cell directly beneath the foot (the "contact cells")
returns A_c·λ(N) upward, where N is its particle count and λ the lookup table (Eq 4.28); the
contact cells shear with Janosi–Hanamoto, τ = (c + λ tanφ)(1 − e^{−|j|/K}) against the slip j
accumulated in contact (Eq 4.24), slip of translation and of twist; the free cells in front of a
horizontally moving foot resist with a bulldozing pressure B_c + B·depth per unit face area
(Eq 4.25–4.26 in the passive-earth-pressure form: a cohesive part B_c = 2c√K_p and a frictional
part B = γK_p, see soil.soilfit), so the resistance per unit width is B_c·d + ½B·d² at depth d;
with transport the depth is measured from the front column's own surface, so the pile in front
raises the face and its weight the pressure (bulldozing from the pile), a rut lowers them. The
discrete form sums the pressure over the free cells of the face; the smooth form integrates it in
z in closed form at the first untouched column of each line (`_smooth_faces`). Shear: by default
every contact cell shears against the foot's slip; a state made with `init_state(point_slip=True)`
keeps each column's own shear displacement (`PTPState.j`).

Two forms share one code path:
* discrete (``smooth=False``): occupancy is 1 where a cell centre lies inside the foot, particles
  move in whole cells along the dominant motion axis, counts stay integral — the faithful model;
* smooth (``smooth=True``): occupancy is the cell's approximate volume fraction (a linear ramp of
  the signed distance), pushes are split between the motion axes in proportion, the velocity sign
  is a tanh — piecewise differentiable, for gradient fitting.

Both conserve the particle count exactly (up to float rounding), with or without transport. Units: m, s, N, Pa, rad.
Only a window of cells around the foot is updated per step (static size), so the cost of a step is
independent of the size of the soil bed.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp

from iartec_jax.soil import transport as cells
from iartec_jax.soil.objects import Shape, footprint


NO_FOOT = 1e3  # underside height [m] recorded for columns the foot does not cover
UNUSED = -(2**30)  # the world column recorded for cells of a moving bed that no foot has reached


class Grid(NamedTuple):
    """Static soil-bed geometry: min-corner `origin` (x, y, z) [m], cell size `h` (hx, hy, hz) [m],
    `shape` (nx, ny, nz) cells, `n_above` layers above the surface z = 0. With `wrap` the bed is a
    moving one (`moving_grid`): its nx × ny columns tile the whole plane periodically, column
    (i, j) holding the world column (I, J) ≡ (i, j) mod (nx, ny) that last used it."""

    origin: tuple
    h: tuple
    shape: tuple
    n_above: int
    wrap: bool = False


def make_grid(x_range, y_range, depth, h, n_above=1) -> Grid:
    """A grid covering [x0, x1] × [y0, y1] × [−depth, n_above·hz] with cubic (or given) cells."""
    hx, hy, hz = (h, h, h) if isinstance(h, (int, float)) else tuple(h)
    nx = max(1, int(math.ceil((x_range[1] - x_range[0]) / hx)))
    ny = max(1, int(math.ceil((y_range[1] - y_range[0]) / hy)))
    n_below = max(1, int(math.ceil(depth / hz)))
    nz = n_below + n_above
    return Grid((float(x_range[0]), float(y_range[0]), -n_below * hz), (hx, hy, hz), (nx, ny, nz), n_above)


def moving_grid(size_x: float, size_y: float, depth: float, h, n_above: int = 1, origin_xy=(0.0, 0.0)) -> Grid:
    """A moving bed of size_x × size_y [m] that goes wherever the feet go, at any distance from the
    origin: the plane's columns map onto its cells periodically, and a column is fresh soil when a
    foot first reaches it, or reaches it again after the bed's cell was taken by a column one
    period away (the deformation is kept while the robot stays within one period of it). Memory
    is that of the bed, whatever the world's size. Every foot window must fit inside it and the
    feet's spread must stay below size − window (the robot's deformations then never meet one
    period apart). `origin_xy` [m] places the cell lattice (that of a world bed with the same
    origin, so that the two beds give the same walks while nothing is one period away)."""
    x0, y0 = (float(v) for v in origin_xy)
    return make_grid((x0, x0 + size_x), (y0, y0 + size_y), depth, h, n_above)._replace(wrap=True)


@chex.dataclass(frozen=True)
class PTPParams:
    """PTP parameters. table: λ(N) [Pa] at N = 0, 1, …, L−1 (linear between, extrapolated past
    the end); c: cohesion [Pa]; tan_phi: tangent of the friction angle; K: shear modulus [m];
    B: frictional bulldozing coefficient [N/m^3] (pressure per metre of depth); k_e: elastic
    unloading stiffness of the smooth form [Pa/m]; table_c (optional): the cohesive part of λ
    [Pa·m] — with it, λ(N) = table(N) + table_c(N)/b, b the equivalent diameter of the current
    contact patch (Bekker's k_c/b term; b between two cells and the object's width); B_c
    (optional): cohesive bulldozing pressure [Pa] on the submerged front face (None: 0);
    transport (optional, in [0, 1]): the share of the particles a foot displaces *along its
    horizontal motion* that it carries ahead onto the pile (Figs 4.5–4.6; the rest is compacted
    beneath it), with bulldozing depths measured from each column's own soil surface (so a pile
    or a rut in front changes the resistance). None: the model of the /1 and /2 fits — every
    displaced particle compacted beneath, depths from z = 0."""

    table: chex.Array
    c: chex.Array
    tan_phi: chex.Array
    K: chex.Array
    B: chex.Array
    k_e: chex.Array
    table_c: chex.Array | None = None
    B_c: chex.Array | None = None
    transport: chex.Array | None = None


@chex.dataclass(frozen=True)
class PTPState:
    """Soil and foot state. N: particles per cell (nx, ny, nz); zb_prev: the foot's underside height
    per column at the last step (nx, ny) [m] (NO_FOOT where it did not cover the column; it defines
    the previous occupancy); zs: plastic surface height per column (nx, ny) [m] (the deepest the foot's
    underside has been there, 0 if untouched); pos: foot lowest point (3,) [m]; yaw [rad]; slip:
    translation slip in contact (2,) [m]; twist: rotation slip in contact [rad]; tag (moving beds
    only, (nx, ny, 2) int32): the world column (I, J) each cell column holds; j (optional, (nx, ny,
    2) [m]): the shear displacement of each column's soil under the foot — with it every contact
    column shears against its own displacement since it came into contact (Wong's j(x): a column
    the foot has just reached is unsheared), without it (None) all contact columns share the foot's
    slip and twist (the model of the /1–/3 fits)."""

    N: chex.Array
    zb_prev: chex.Array
    zs: chex.Array
    pos: chex.Array
    yaw: chex.Array
    slip: chex.Array
    twist: chex.Array
    tag: chex.Array | None = None
    j: chex.Array | None = None


class StepOut(NamedTuple):
    """Per-step outputs: force (3,) [N] and torque (3,) [N·m] of the soil on the foot (torque about
    the foot's lowest point); contact_area [m^2]; sinkage [m] (depth of the lowest point)."""

    force: jax.Array
    torque: jax.Array
    contact_area: jax.Array
    sinkage: jax.Array


def init_state(grid: Grid, pos0=(0.0, 0.0, 0.1), yaw0=0.0, dtype=jnp.float32, point_slip: bool = False) -> PTPState:
    """Undisturbed bed: one particle per cell below the surface, foot at `pos0`; floats of `dtype`;
    `point_slip`: shear per column against its own displacement (`PTPState.j`), else the foot's slip."""
    nx, ny, nz = grid.shape
    below = nz - grid.n_above
    col = jnp.concatenate([jnp.ones(below), jnp.zeros(grid.n_above)])
    N = jnp.broadcast_to(col, (nx, ny, nz)).astype(dtype)
    tag = jnp.full((nx, ny, 2), UNUSED, jnp.int32) if grid.wrap else None
    return PTPState(N=N, zb_prev=jnp.full((nx, ny), NO_FOOT, dtype), zs=jnp.zeros((nx, ny), dtype),
                    pos=jnp.asarray(pos0, dtype), yaw=jnp.asarray(yaw0, dtype), slip=jnp.zeros(2, dtype),
                    twist=jnp.asarray(0.0, dtype), tag=tag, j=jnp.zeros((nx, ny, 2), dtype) if point_slip else None)


def fresh_column(grid: Grid, dtype=jnp.float32):
    """The particle counts (nz,) of an undisturbed column: one per cell below the surface."""
    below = grid.shape[2] - grid.n_above
    return jnp.concatenate([jnp.ones(below, dtype), jnp.zeros(grid.n_above, dtype)])


def table_lookup(table, N, nonneg: bool = True):
    """λ(N): linear interpolation of `table` at particle counts N, linear extrapolation beyond.

    Written with hat functions (a weighted sum over the L entries) rather than a gather: the same
    piecewise-linear values and gradients, and it fuses into one kernel on CPU.
    """
    L = table.shape[0]
    Nc = jnp.clip(N, 0.0, L - 1.0)
    hats = jnp.maximum(1.0 - jnp.abs(Nc[..., None] - jnp.arange(L, dtype=table.dtype)), 0.0)
    inside = jnp.sum(hats * table, axis=-1)
    beyond = jnp.maximum(N - (L - 1.0), 0.0) * (table[-1] - table[-2])
    return jnp.maximum(inside + beyond, 0.0) if nonneg else inside + beyond


def window_size(grid: Grid, shape: Shape, margin_cells: int = 2) -> tuple[int, int]:
    """Static (wx, wy) of the updated window: the foot's footprint plus margins, capped by the grid."""
    r = shape.half_extent_xy
    wx = int(math.ceil(2 * r / grid.h[0])) + 2 * margin_cells
    wy = int(math.ceil(2 * r / grid.h[1])) + 2 * margin_cells
    return min(wx, grid.shape[0]), min(wy, grid.shape[1])


def _depth_datum(params: PTPParams, N, grid: Grid):
    """Height [m] bulldozing depths are measured from: z = 0 (transport None), else each column's own
    surface (`transport.surface_height` of the window's cells (nz, wx, wy), (wx, wy)). Both forms' faces use it."""
    return 0.0 if params.transport is None else cells.surface_height(N, grid, z_axis=0)


def _face_pressure(params: PTPParams, N, cz, grid: Grid):
    """Discrete form: bulldozing pressure B_c + B·depth [Pa] of each cell of the window N (nz, wx, wy)
    at cell-centre heights cz (nz, 1, 1) (without transport it depends on cz alone: (nz, 1, 1)),
    depth below `_depth_datum`."""
    B_c = 0.0 if params.B_c is None else params.B_c
    if params.transport is None:
        return params.B * jnp.maximum(-cz, 0.0) + jnp.where(cz < 0, B_c, 0.0)
    return params.B * jnp.maximum(_depth_datum(params, N, grid) - cz, 0.0) + B_c


class Columns(NamedTuple):
    """What a form (smooth or discrete) makes of the foot over the window's columns: cov (wx, wy)
    coverage weight; N (nz, wx, wy) the particles after the push (z first, as every cell array of
    the forms); zs (wx, wy) plastic surface [m]; chi (wx, wy) contact weight of each column; sigma
    (wx, wy) its normal stress [Pa]; contact () in [0, 1]; bull (4,) face-pressure sums behind the
    foot along +x, −x, +y, −y [Pa·cells]; direction (2,) sign of the horizontal motion (smooth:
    tanh(v/v0))."""

    cov: jax.Array
    N: jax.Array
    zs: jax.Array
    chi: jax.Array
    sigma: jax.Array
    contact: jax.Array
    bull: jax.Array
    direction: jax.Array


def _pressure(params: PTPParams, lam_arg, loaded, grid: Grid, shape: Shape):
    """λ of each column at its particle count `lam_arg` (Eq 4.27); with a cohesive table, λ_φ +
    λ_c/b for the contact width b of the loaded patch (weights `loaded`) [Pa]."""
    hx, hy, _ = grid.h
    if params.table_c is None:
        return table_lookup(params.table, lam_arg)
    area = jnp.maximum(hx * hy * jnp.sum(loaded), math.pi * min(hx, hy) ** 2)
    b = jnp.minimum(2.0 * jnp.sqrt(area / math.pi), max(shape.width, 2.0 * min(hx, hy)))
    return jnp.maximum(table_lookup(params.table, lam_arg, False) + table_lookup(params.table_c, lam_arg, False) / b, 0.0)


def _smooth_faces(params: PTPParams, N, cov, zb, zs, grid: Grid):
    """Smooth form's face-pressure sums (4,) [Pa·cells] behind the foot along +x, −x, +y, −y. The
    smooth form empties every column the foot touches above its underside, so along each line the
    soil the foot pushes is that of the first untouched column ahead of it: there the soil between
    the underside of the touched column behind and the soil top meets B_c + B·depth, integrated in
    z in closed form, ∫ (B_c + B(s − z)) dz, weighted by the line's coverage (the larger of the two
    columns' behind it). Inside the footprint, where the underside behind is the deeper one (a
    rounded foot), the soil between the two undersides counts too, weighted by both coverages.
    The soil top is the column's plastic surface (≤ 0) with depths from z = 0 (transport None),
    or its surface height, depths from there (transport). No cell quantisation of the face's depth."""
    hz = grid.h[2]
    B_c = 0.0 if params.B_c is None else params.B_c
    ref = _depth_datum(params, N, grid)
    top = jnp.minimum(zs, 0.0) if params.transport is None else ref      # the soil's top per column
    z_b = jnp.where(cov > 0, zb, 0.0)                      # finite where unused
    free = (cov <= 0).astype(cov.dtype)

    def F(a, b):                                           # ∫_a^min(b, top) (B_c + B (ref − z)) dz [Pa·m]
        hi = jnp.maximum(jnp.minimum(b, top), a)
        return B_c * (hi - a) + 0.5 * params.B * ((ref - a) ** 2 - (ref - hi) ** 2)

    sums = []
    for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
        cov_b, z_bb = cells.behind(cov, axis, sign), cells.behind(z_b, axis, sign)
        line = jnp.maximum(cov_b, cells.behind(cov_b, axis, sign))
        face = free * (cov_b > 0) * line * F(z_bb, top) + cov * cov_b * F(z_bb, z_b)
        sums.append(jnp.sum(face) / hz)
    return jnp.stack(sums)


def _smooth_columns(params, N, zb_prev, zs, d_xy, zb, cz, shares, vel, v0, grid: Grid, shape: Shape,
                    relax=True) -> Columns:
    """Smooth form: volume-fraction occupancy, fractional pushes (see module docstring); the window's
    cells N (nz, wx, wy), cell-centre heights cz (nz, 1, 1)."""
    hx, hy, hz = grid.h
    # column coverage weights the forces (continuous in x, y); inside any touched column the
    # occupancy is the vertical volume fraction below the underside (continuous in z)
    cov = jnp.clip(0.5 - d_xy / min(hx, hy), 0.0, 1.0)
    O = (cov > 0) * jnp.clip(0.5 + (cz - zb) / hz, 0.0, 1.0)
    occ = jnp.clip(0.5 + (cz - zb_prev) / hz, 0.0, 1.0)
    f = jnp.where(O > 0.999, 1.0, jnp.clip((O - occ) / (1.0 - occ + 1e-6), 0.0, 1.0))
    moved = N * f
    direction = jnp.tanh(vel / v0)
    N_new, down = cells.carry(params, N - moved, jnp.sum(moved, axis=0), cov, shares, direction, grid, True,
                              relax)
    Dz = cells.front(O, 0, -1)                                  # contact cells: free, foot above
    N_new = N_new + cells.deposit(Dz, down[None], 0, -1)
    zs_new = jnp.where(cov > 0, jnp.minimum(zs, zb), zs)
    bull = _smooth_faces(params, N_new, cov, zb, zs_new, grid)
    gap = jnp.maximum(zb - zs_new, 0.0)
    chi = cov * jnp.clip(1.0 - gap / (0.25 * hz), 0.0, 1.0) * (zs_new < 0)
    # relaxation: particles are conserved per column, so the compaction beneath the foot is the
    # depth of the column's plastic surface, N_front − 1 = −zs/hz in the continuous limit; the
    # column unloads elastically (k_e) as the underside rises above that surface
    lam_arg = 1.0 - zs_new / hz
    loaded = None
    if params.table_c is not None:   # the loaded patch: columns whose elastic pressure has not yet vanished
        lam_phi = jnp.maximum(table_lookup(params.table, lam_arg), 1.0)
        loaded = cov * jnp.clip(1.0 - params.k_e * gap / lam_phi, 0.0, 1.0) * (zs_new < 0)
    lam = _pressure(params, lam_arg, loaded, grid, shape)
    sigma = cov * jnp.maximum(lam - params.k_e * gap, 0.0)
    return Columns(cov, N_new, zs_new, chi, sigma, jnp.clip(jnp.sum(chi), 0.0, 1.0), bull, direction)


def _discrete_columns(params, N, zb_prev, zs, d_xy, zb, cz, shares, vel, v0, grid: Grid, shape: Shape,
                      relax=True) -> Columns:
    """Discrete form on column indices: the foot occupies cells k >= kb of each covered column
    (extruded underside), so pushes, contact cells and front faces are index ranges; the window's
    cells N (nz, wx, wy), cell-centre heights cz (nz, 1, 1)."""
    nz = N.shape[0]
    k = jnp.arange(nz)[:, None, None]
    covered = d_xy < 0
    kb = jnp.where(covered, jnp.sum(cz <= zb, axis=0), nz)
    kb_prev = jnp.sum(cz <= zb_prev, axis=0)
    newly = (k >= kb) & (k < kb_prev)
    moved = jnp.sum(jnp.where(newly, N, 0.0), axis=0)
    kd = jnp.maximum(kb - 1, 0)                            # first free cell beneath (or the bottom)
    direction = jnp.sign(vel)
    N_new, down = cells.carry(params, jnp.where(newly, 0.0, N), moved, covered.astype(N.dtype), shares, direction,
                              grid, False, relax)
    # index ranges as masks over k, not gathers (XLA:CPU runs a gather as a scalar loop): with the
    # face sums below, the 6-foot step of benchmarks/soil.py 10–17 % faster, transport unchanged
    at_kd = k == kd
    N_front = jnp.sum(jnp.where(at_kd, N_new, 0.0), axis=0) + down
    N_new = N_new + jnp.where(at_kd, down, 0.0)
    front = covered & (kb >= 1) & (kb <= nz - 1)
    if params.transport is not None:
        # particles carried ahead are not compacted beneath, but the underside still bears on soil
        # at its depth: the contact cell counts at least the cells of its sinkage below z = 0 (what
        # compacting them all would give), as the smooth form's λ(1 − zs/hz)
        N_front = jnp.maximum(N_front, jnp.where(front, (nz - grid.n_above) - kb + 1.0, 0.0))
    front_w = front.astype(N.dtype)
    chi = front_w * jnp.clip(N_front, 0.0, 1.0)
    # front faces: cells k in [kb(behind), kb(here)) are free here and occupied behind; the face
    # pressure x of the cells below kb, its tail sums Q[m] = Σ_{k ≥ m} x_k (a small triangular
    # matmul, z last: the matmul also makes XLA keep x, which the sums below would otherwise
    # recompute per direction), and per direction Q at kb(behind) picked by a mask (no gathers)
    x = jnp.where(k < kb, jnp.clip(N_new, 0.0, 1.0) * _face_pressure(params, N_new, cz, grid), 0.0)
    kb_pad = jnp.pad(kb, 1, constant_values=nz)            # no foot beyond the window edge
    behind = jnp.stack((kb_pad[:-2, 1:-1], kb_pad[2:, 1:-1], kb_pad[1:-1, :-2], kb_pad[1:-1, 2:]))   # +x, -x, +y, -y
    tri = (jnp.arange(nz)[:, None] >= jnp.arange(nz)[None, :]).astype(N.dtype)
    Q = jnp.moveaxis(x, 0, -1) @ tri                       # Q[…, m] = Σ_{k ≥ m} x[k]
    bull = jnp.sum(jnp.where(jnp.arange(nz) == jnp.minimum(behind, kb)[..., None], Q, 0.0), axis=(1, 2, 3))
    cov = covered.astype(N.dtype)
    zs_new = jnp.where(cov > 0, jnp.minimum(zs, zb), zs)
    sigma = front_w * _pressure(params, N_front, chi, grid, shape)   # λ(N) of the contact cells
    return Columns(cov, N_new, zs_new, chi, sigma, (jnp.sum(chi) > 0.5).astype(jnp.float32), bull, direction)


def ptp_step(params: PTPParams, state: PTPState, pos, yaw, dt, *, grid: Grid, shape: Shape,
             smooth: bool = False, v0: float = 1e-3, relax=True):
    """Advance the soil by one foot motion to pose (`pos` (3,) [m], `yaw` [rad]) over `dt` [s].

    The updated window extends `window_size`'s margin (2 cells) past the footprint, so the foot must
    move less than one cell per step (sub-sample or refine the trajectory otherwise).

    Args:
      params: PTPParams; state: PTPState; grid, shape, smooth: static (the form: `_smooth_columns`
      or `_discrete_columns`, the one place the two differ).
      v0: velocity scale [m/s] of the smooth sign in the bulldozing direction.
      relax: with transport, whether the pile slumps in this step (`transport.slump`): True,
      False or a traced boolean (`simulate` slumps every `slump_every`-th step).
    Returns:
      (new PTPState, StepOut).
    """
    hx, hy, hz = grid.h
    nx, ny, nz = grid.shape
    wx, wy = window_size(grid, shape)
    dtype = state.N.dtype
    pos = jnp.asarray(pos, dtype)
    yaw = jnp.asarray(yaw, dtype)
    zero = jnp.int32(0)
    delta = pos - state.pos
    dyaw = yaw - state.yaw

    # window start (cells), centred on the new foot position
    ix0 = jnp.floor((pos[0] - grid.origin[0]) / hx).astype(jnp.int32) - wx // 2
    iy0 = jnp.floor((pos[1] - grid.origin[1]) / hy).astype(jnp.int32) - wy // 2
    if params.transport is not None:
        # with pile transport the window leads the motion by a cell (the foot moves less than a cell
        # per step, so one cell of margin behind still holds its last footprint), so the pile in
        # front of the foot has columns to slump into
        ix0 = ix0 + jnp.sign(delta[0]).astype(jnp.int32)
        iy0 = iy0 + jnp.sign(delta[1]).astype(jnp.int32)
    if grid.wrap:
        # a moving bed: the window's world columns at their periodic cells; a cell that holds
        # another world column (or none yet) is fresh soil for this one
        if wx == nx or wy == ny:
            raise ValueError(f"moving bed of {nx} × {ny} cells: the foot window ({wx} × {wy}) must be smaller")
        Iw, Jw = ix0 + jnp.arange(wx), iy0 + jnp.arange(wy)
        at = (jnp.remainder(Iw, nx)[:, None], jnp.remainder(Jw, ny)[None, :])
        held = state.tag[at]
        fresh = (held[..., 0] != Iw[:, None]) | (held[..., 1] != Jw[None, :])
        N = jnp.where(fresh[..., None], fresh_column(grid, dtype), state.N[at])
        zb_prev = jnp.where(fresh, NO_FOOT, state.zb_prev[at]).astype(dtype)
        zs = jnp.where(fresh, 0.0, state.zs[at]).astype(dtype)
        j_col = None if state.j is None else jnp.where(fresh[..., None], 0.0, state.j[at]).astype(dtype)
    else:
        ix0, iy0 = jnp.clip(ix0, 0, nx - wx), jnp.clip(iy0, 0, ny - wy)
        N = jax.lax.dynamic_slice(state.N, (ix0, iy0, zero), (wx, wy, nz))
        zb_prev = jax.lax.dynamic_slice(state.zb_prev, (ix0, iy0), (wx, wy))
        zs = jax.lax.dynamic_slice(state.zs, (ix0, iy0), (wx, wy))
        j_col = None if state.j is None else jax.lax.dynamic_slice(state.j, (ix0, iy0, zero), (wx, wy, 2))

    cx = grid.origin[0] + (ix0 + jnp.arange(wx) + 0.5) * hx
    cy = grid.origin[1] + (iy0 + jnp.arange(wy) + 0.5) * hy
    cz = (grid.origin[2] + (jnp.arange(nz) + 0.5) * hz)[:, None, None]
    # the forms hold the window's cells z first (nz, wx, wy): XLA:CPU then sums over z with whole-
    # plane vector adds (with transport the step of benchmarks/soil.py 1.7× faster than z last in
    # the discrete form, 1.1× in the smooth one; without, the same); the state keeps z last
    N = jnp.moveaxis(N, -1, 0)
    # the foot is its lower surface extruded upward (its leg displaces soil too)
    c, s_ = jnp.cos(yaw), jnp.sin(yaw)
    dxw, dyw = (cx - pos[0])[:, None], (cy - pos[1])[None, :]
    d_xy, u = footprint(shape, c * dxw + s_ * dyw, -s_ * dxw + c * dyw)
    zb = pos[2] + u                                        # (wx, wy) underside height [m]
    vel = delta / jnp.maximum(dt, 1e-9)
    columns = _smooth_columns if smooth else _discrete_columns
    col = columns(params, N, zb_prev, zs, d_xy, zb, cz, cells.axis_shares(delta, smooth), vel[:2], v0, grid, shape,
                  relax)
    A_xy = hx * hy
    fz_col = A_xy * col.sigma

    slip = (state.slip + delta[:2]) * col.contact
    twist = (state.twist + dyaw) * col.contact
    rx = (cx - pos[0])[:, None] * jnp.ones((1, wy))
    ry = jnp.ones((wx, 1)) * (cy - pos[1])[None, :]
    if j_col is None:
        sx = slip[0] - twist * ry
        sy = slip[1] + twist * rx
    else:
        # each column's soil is displaced by this step's motion of the foot point above it while it
        # is loaded (σ > 0), and starts again from zero after (as the reference's ground points)
        held = (col.sigma > 0).astype(dtype)
        j_col = jnp.stack([(j_col[..., 0] + delta[0] - dyaw * ry) * held, (j_col[..., 1] + delta[1] + dyaw * rx) * held], -1)
        sx, sy = j_col[..., 0], j_col[..., 1]
    smag = jnp.sqrt(sx * sx + sy * sy + 1e-14)
    tau = (params.c * col.chi + col.sigma * params.tan_phi) * (1.0 - jnp.exp(-smag / params.K))
    fsx = -A_xy * tau * sx / smag
    fsy = -A_xy * tau * sy / smag

    g = col.direction
    gp, gm = jnp.maximum(g, 0.0), jnp.maximum(-g, 0.0)
    fbx = -(hy * hz) * (gp[0] * col.bull[0] - gm[0] * col.bull[1])
    fby = -(hx * hz) * (gp[1] * col.bull[2] - gm[1] * col.bull[3])

    fx = jnp.sum(fsx) + fbx
    fy = jnp.sum(fsy) + fby
    fz = jnp.sum(fz_col)
    tq = jnp.stack([jnp.sum(ry * fz_col), -jnp.sum(rx * fz_col), jnp.sum(rx * fsy - ry * fsx)])
    out = StepOut(force=jnp.stack([fx, fy, fz]), torque=tq, contact_area=A_xy * jnp.sum(col.chi),
                  sinkage=jnp.maximum(-pos[2], 0.0))

    zb_new = jnp.where(col.cov > 0, zb, NO_FOOT)
    N_out = jnp.moveaxis(col.N, 0, -1)
    if grid.wrap:
        tag = jnp.stack(jnp.broadcast_arrays(Iw[:, None], Jw[None, :]), -1)
        new = PTPState(N=state.N.at[at].set(N_out), zb_prev=state.zb_prev.at[at].set(zb_new),
                       zs=state.zs.at[at].set(col.zs), pos=pos, yaw=yaw, slip=slip, twist=twist,
                       tag=state.tag.at[at].set(tag), j=None if j_col is None else state.j.at[at].set(j_col))
    else:
        new = PTPState(N=jax.lax.dynamic_update_slice(state.N, N_out, (ix0, iy0, zero)),
                       zb_prev=jax.lax.dynamic_update_slice(state.zb_prev, zb_new, (ix0, iy0)),
                       zs=jax.lax.dynamic_update_slice(state.zs, col.zs, (ix0, iy0)),
                       pos=pos, yaw=yaw, slip=slip, twist=twist, tag=state.tag,
                       j=None if j_col is None else jax.lax.dynamic_update_slice(state.j, j_col, (ix0, iy0, zero)))
    return new, out


def simulate(params: PTPParams, state: PTPState, traj, dt, *, grid: Grid, shape: Shape, smooth=False,
             unroll: int = 1, slump_every: int = 1):
    """Drive the foot along `traj` (T, 4) rows (x, y, z, yaw) [m, rad]; `dt` [s] is a scalar or the
    (T,) time step ending at each row (lax.scan; `unroll` > 1 trades compile time for speed in long
    rollouts).

    With transport the pile slumps every `slump_every`-th step (static; steps 0, k, 2k, …; default
    every step). k > 1 trades the pile's relaxation for speed: each pass sheds what one pass does,
    so the pile relaxes k times slower per step of travel (the discrete form at most one cell per
    column a pass). Measured on the benchmark's six feet (`benchmarks/soil.py`, 2026-12-24): k = 4 is
    6 % cheaper than k = 1 and moves fx by 0.14 N rms (1.8 N at most of a 63 N peak); with no shear
    to hold it (tan φ = 0) the discrete pile stands taller, so keep k = 1 to fit or compare.

    Returns (final PTPState, StepOut with leading time axis T).
    """
    k = int(slump_every)
    if k < 1:
        raise ValueError(f"slump_every must be a whole number of steps ≥ 1, got {slump_every!r}")
    traj = jnp.asarray(traj, state.N.dtype)
    dts = jnp.broadcast_to(jnp.asarray(dt, state.N.dtype), traj.shape[:1])
    steps = jnp.arange(traj.shape[0], dtype=jnp.int32)

    def body(s, row):
        # a traced predicate even for k = 1: the pass is then a `lax.cond` branch, which XLA:CPU
        # compiles apart from the rest of the step — the same numbers, measured 25 % faster with
        # transport (benchmarks/soil.py) than the pass inlined when the cells were z last, 4 % with
        # them z first (2026-12-24)
        relax = (row[2] % k) == 0
        return ptp_step(params, s, row[0][:3], row[0][3], row[1], grid=grid, shape=shape, smooth=smooth,
                        relax=relax)

    return jax.lax.scan(body, state, (traj, dts, steps), unroll=unroll)


def grid_for(traj, shape: Shape, h, margin: float = 0.01, depth_cells: int = 3, n_above: int = 1) -> Grid:
    """A grid enclosing a trajectory (T, ≥3) of `shape` with horizontal `margin` [m] and
    `depth_cells` cells for compaction below its deepest point, `n_above` layers above the surface
    (room for a pile); cell size `h` [m] (scalar or 3)."""
    import numpy as np

    traj = np.asarray(traj)
    r = shape.half_extent_xy + margin
    deepest = max(0.0, -float(traj[:, 2].min()))
    return make_grid((traj[:, 0].min() - r, traj[:, 0].max() + r), (traj[:, 1].min() - r, traj[:, 1].max() + r),
                     deepest + depth_cells * (h if isinstance(h, (int, float)) else h[2]), h, n_above)
