"""Particle transport in the PTP bed (thesis §4.3, Figs 4.5–4.6): the cell shifts and normalised
deposits both PTP forms use, and the pile — particles a foot displaces along its horizontal
motion carried ahead and laid on the soil in front, which then slumps at the angle of repose.

Every operation here moves particles between cells with weights that sum to one, so the count
is conserved exactly in the discrete form (integral counts stay integral) and to float rounding
in the smooth one; the smooth weights are piecewise linear in the state (differentiable).
Cell arrays are a window (nz, wx, wy), z leading and upward, as the PTP forms hold it (`soil.ptp`;
`PTPState.N` keeps z last): XLA:CPU then sums over z with whole-plane vector adds. Column arrays
are (wx, wy). Units: m, particles.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def behind(O, axis, sign):
    """O shifted so that element i holds O[i - sign] along `axis` (zero fill)."""
    n = O.shape[axis]
    pad = [(0, 0)] * O.ndim
    if sign > 0:
        pad[axis] = (1, 0)
        return jax.lax.slice_in_dim(jnp.pad(O, pad), 0, n, axis=axis)
    pad[axis] = (0, 1)
    return jax.lax.slice_in_dim(jnp.pad(O, pad), 1, n + 1, axis=axis)


def front(O, axis, sign):
    """Unnormalised front weights: free cells whose neighbour behind (along the motion) is occupied."""
    return (1.0 - O) * behind(O, axis, sign)


def deposit(D, mass_line, axis, sign):
    """Spread each line's moved mass over its front cells (normalised), or its end cell if none."""
    tot = jnp.sum(D, axis=axis, keepdims=True)
    n = D.shape[axis]
    idx = jax.lax.broadcasted_iota(jnp.int32, D.shape, axis)
    end = (idx == (n - 1 if sign > 0 else 0)).astype(D.dtype)
    ok = tot > 1e-6
    w = jnp.where(ok, D / jnp.where(ok, tot, 1.0), end)
    return w * mass_line


def axis_shares(delta, smooth: bool, eps: float = 1e-7):
    """How a step's displaced particles split between the motion axes (x, y, z) (3,): discrete
    form the dominant axis (ties to z), smooth form in proportion to √(d² + eps²) [m]."""
    a = jnp.abs(delta)
    if smooth:
        a = jnp.sqrt(delta * delta + eps * eps)
        return a / jnp.sum(a)
    k = jnp.argmax(jnp.stack([a[2], a[0], a[1]]))
    return jnp.stack([k == 1, k == 2, k == 0]).astype(delta.dtype)


def surface_height(N, grid, z_axis: int = -1):
    """Soil surface per column [m] of particle counts N, z along `z_axis` (the last, as in
    `PTPState.N` (nx, ny, nz); 0 for a cell window (nz, wx, wy)): the bed's bottom plus one cell
    height per cell that holds soil (min(N, 1)) — 0 for an undisturbed column, above 0 under a
    pile, below 0 in a rut (compaction N > 1 does not raise it)."""
    return grid.origin[2] + grid.h[2] * jnp.sum(jnp.clip(N, 0.0, 1.0), axis=z_axis)


def lay_on_top(N, col_mass, T=None):
    """Lay column masses (wx, wy) [particles] on each column's soil of N (nz, wx, wy), one cell height per particle
    from the surface up (the column's soil taken as contiguous from the bottom, T = Σ min(N, 1)
    cells high): cell k gains clip(T + m − k, 0, 1) − clip(T − k, 0, 1) (m ≥ 0). Integral masses on
    integral columns stay integral; what would rise past the bed's top stays in its top cell (the
    fills sum to clip(T + m, 0, nz) − clip(T, 0, nz), so the excess needs no second reduction).
    `T` (wx, wy): the columns' Σ min(N, 1) where the caller has it (None: summed here)."""
    nz = N.shape[0]
    if T is None:
        T = jnp.sum(jnp.clip(N, 0.0, 1.0), axis=0)
    m = col_mass
    k = jnp.arange(nz, dtype=N.dtype)[:, None, None]
    fill = jnp.clip(T + m - k, 0.0, 1.0) - jnp.clip(T - k, 0.0, 1.0)
    over = m - (jnp.clip(T + m, 0.0, nz) - jnp.clip(T, 0.0, nz))
    return N + fill + over * (k == nz - 1)


def ahead(mass, C, axis: int, sign: int):
    """Column masses `mass` (wx, wy) carried along `axis` in direction `sign` (static) to the first
    columns in front that the foot does not cover (coverage C in [0, 1]): the pile's feed of Fig
    4.6a (normalised weights, conserved)."""
    return deposit(front(C, axis, sign), jnp.sum(mass, axis=axis, keepdims=True), axis, sign)


def neighbours(a):
    """(next, previous) neighbour arrays of a (wx, wy) from one zero-padded copy: next[axis] holds
    a[i + 1] along that axis, previous[axis] a[i − 1] (0 past the edge), as `behind` (sign −1, +1)."""
    P = jnp.pad(a, ((1, 1), (1, 1)))
    return (P[2:, 1:-1], P[1:-1, 2:]), (P[:-2, 1:-1], P[1:-1, :-2])


def ahead_split(mass, p, fronts, axis: int):
    """`ahead` of the share p (a scalar in [0, 1]) of `mass` (wx, wy) towards + along `axis` and
    of 1 − p towards −, with each line's mass summed once (`deposit` is linear in it); `fronts`
    (2, wx, wy): `front` towards + and −. Equal to ahead(p·mass, C, axis, 1) + ahead((1 − p)·mass,
    C, axis, −1) up to float rounding."""
    line = jnp.sum(mass, axis=axis, keepdims=True)
    return deposit(fronts[0], p * line, axis, 1) + deposit(fronts[1], (1.0 - p) * line, axis, -1)


def slump(N, C, tan_phi, grid, smooth: bool, rate: float = 0.2):
    """One relaxation pass of N (nz, wx, wy) at the angle of repose φ: a column that the foot does not cover and whose
    surface stands more than r = tanφ × spacing / hz cells above a neighbour's (along x or y)
    sheds soil from its top cell onto that neighbour. Smooth form: a share `rate` of each excess
    (together at most the top cell's content); discrete form: whole particles, ⌊excess / 2⌋ (at
    most what the column's highest soil cell holds) towards the steepest side only, so counts stay
    integral. The window's edge columns do not take part. Conserved: what leaves one column lands
    on its neighbour."""
    free = 1.0 - C
    S = jnp.clip(N, 0.0, 1.0)
    T = jnp.sum(S, axis=0)                                 # surface in cells
    if smooth:
        top = S * (1.0 - behind(S, 0, -1))                 # soil cells with no soil above
        per_top = 1.0 / jnp.maximum(jnp.sum(top, axis=0), 1e-6)   # their weights top × per_top sum to one
        content = jnp.sum(top * N, axis=0) * per_top
    else:                                                  # whole particles: the column's highest soil cell
        k = jax.lax.broadcasted_iota(jnp.int32, N.shape, 0)
        highest = jnp.max(jnp.where(N > 0, k, -1), axis=0)
        top = (k == highest).astype(N.dtype)               # one cell per column that holds soil, else none
        per_top = 1.0
        content = jnp.sum(top * N, axis=0)                 # (a mask, not a gather: a scalar loop on XLA:CPU)
    # neighbours zero past the window's edge: there the free share is 0, so no soil moves past it
    # (nor into the foot)
    (nTx, nTy), (pTx, pTy) = neighbours(T)
    (nFx, nFy), (pFx, pFy) = neighbours(free)
    excess = []
    for axis, (nT, nF, pT, pF) in enumerate(((nTx, nFx, pTx, pFx), (nTy, nFy, pTy, pFy))):
        r = tan_phi * grid.h[axis] / grid.h[2]
        # excess drops towards i + 1 and i − 1 where both columns of the pair are free
        excess += [jnp.maximum(T - nT - r, 0.0) * (free * nF), jnp.maximum(T - pT - r, 0.0) * (pF * free)]
    E = jnp.stack(excess)                                  # (4, wx, wy): +x, −x, +y, −y
    if smooth:
        flow = rate * E
        flow = flow * jnp.minimum(1.0, content / jnp.maximum(jnp.sum(flow, axis=0), 1e-9))
    else:                              # one direction, whole particles: capped by the top cell's (integral) content
        steepest = jax.nn.one_hot(jnp.argmax(E, axis=0), 4, axis=0, dtype=N.dtype)
        flow = steepest * jnp.minimum(jnp.floor(E / 2), jnp.floor(content))
    F = jnp.pad(flow, ((0, 0), (1, 1), (1, 1)))             # what goes to i ± 1 arrives from i ∓ 1
    came = F[0, :-2, 1:-1] + F[1, 2:, 1:-1] + F[2, 1:-1, :-2] + F[3, 1:-1, 2:]
    out = jnp.sum(flow, axis=0) * per_top
    # discrete: only the highest soil cell changes, so the surface after is known without a sum
    T_after = None if smooth else T - jnp.clip(content, 0.0, 1.0) + jnp.clip(content - out, 0.0, 1.0)
    return lay_on_top(N - top * out, came, T_after)


def carry(params, N, moved_col, C, shares, direction, grid, smooth: bool, relax=True):
    """Pile transport in the cells N (nz, wx, wy) of a form's displaced column masses `moved_col` (wx, wy): the share
    transport·(w_x, w_y) goes ahead (split between + and − by the motion's sign, `direction`
    (2,) in [−1, 1]) onto the pile, which then slumps at the angle of repose (`slump`) when
    `relax` (True, or a traced boolean: the pass is then a `lax.cond` branch, skipped while
    false); returns (N with the pile, the mass left to compact beneath)."""
    if params.transport is None:
        return N, moved_col
    t = jnp.clip(params.transport, 0.0, 1.0)
    pile = 0.0
    nxt, prv = neighbours(C)
    for axis in (0, 1):
        fronts = jnp.stack([(1.0 - C) * prv[axis], (1.0 - C) * nxt[axis]])   # `front` towards +, −
        pile = pile + ahead_split(t * shares[axis] * moved_col, 0.5 * (1.0 + direction[axis]), fronts, axis)
    N = lay_on_top(N, pile)
    relaxed = lambda M: slump(M, C, params.tan_phi, grid, smooth)   # noqa: E731
    if relax is True:
        N = relaxed(N)
    elif relax is not False:
        N = jax.lax.cond(relax, relaxed, lambda M: M, N)
    return N, moved_col * (1.0 - t * (shares[0] + shares[1]))
