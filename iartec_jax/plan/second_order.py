"""Second-order navigation function: `navigation(..., order=2)` (thesis §7.2's E* update made
second-order; an option beside the first-order E* scheme of `plan.eikonal`).

Two changes to the factored upwind update, both local:

- Along each axis, the one-sided derivative of τ = T/T0 is taken over two cells,
  σ(3τ_c − 4τ_1 + τ_2)/(2h), where the upwind neighbour n1 and the next cell n2 on that side are
  reached, T(n2) ≤ T(n1) (the stencil follows the flow) and the cost is smooth along c, n1, n2
  (second difference ≤ SMOOTH·J_c; blended with the first-order step up to twice that, so T is
  continuous in J). In the solve this is the first-order equation with the neighbour's τ
  replaced by (4τ_1 − τ_2)/3 and the cell size by 2h/3.
- Elsewhere the step is first order, and where it crosses a cost jump (J_1 ≠ J_c) it is charged
  half a cell of each medium: the derivative along the face is continuous, so the normal
  derivative is √(J_1² − g_t²) in the neighbour's half and g_n in this cell's (g: this cell's
  gradient). This is exact for a straight interface along the grid, where E*'s rule (the whole
  step at J_c) overestimates by up to h·J_c/2 and the error then travels with the rays.
  The correction depends on g, which the corrected solve changes: a fixed point, iterated
  INTERFACE_ITERATIONS times.

Sweeps replace values by their update (no min: the update is not monotone) and start from the
goal values alone; rounds end when one Jacobi pass moves no value by more than tol, or when the
sweeps cycle instead (small cost patches with large contrasts; see `solve2`). On a diagonal where
no cell has a neighbour of another cost the interface correction is zero and is skipped (the
whole update of a uniform region is the two-cell solve once). Measured in benchmarks/plan.py
against scikit-fmm order 2 and exact solutions.

Grid convention and units as in `plan.eikonal`: T [cost units], J [cost/m], h [m].
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from iartec_jax.plan import eikonal as E
from iartec_jax.plan import layout as L

INF = jnp.inf
# Passes of the interface fixed point. Its error alternates in sign and about halves per pass;
# on the benchmark's interface (256², slowness 1 | 2) the max error is 0.38 h after one pass,
# 0.064 h after two and 0.037 h after four, at 1, 1.5 and 2.8 times the solve time of one.
INTERFACE_ITERATIONS = 2
# Smoothness scale of the cost along a stencil: the two-cell stencil is used in full where the
# second difference |J_c − 2J_1 + J_2| ≤ SMOOTH·J_c, the first-order step with the interface
# correction where it is ≥ 2·SMOOTH·J_c, blended linearly between, so T is continuous in J. The
# blend's slope bounds ∂T/∂J there; 0.05 made it steep (finite differences over 1 % of J already
# left the linear range on random maps), 0.25 does not, and a jump by a factor 1.5 or more still
# gets the interface rule.
SMOOTH = 0.25


def _side(T1a, T2a, T01a, T02a, J1a, J2a, T1b, T2b, T01b, T02b, J1b, J2b, J):
    """One axis: the upwind side (smaller first-neighbour T; a = the −1 side, σ = +1). Returns σ,
    whether n1 is reached, the effective neighbour τ and stencil factor k of the blended stencil,
    the weight of the interface correction (1 − smoothness of the cost) and n1's cost."""
    use_a = T1a <= T1b
    pick = lambda x, y: jnp.where(use_a, x, y)                              # noqa: E731
    T1, T2, T01, T02, J1, J2 = (pick(T1a, T1b), pick(T2a, T2b), pick(T01a, T01b), pick(T02a, T02b),
                                pick(J1a, J1b), pick(J2a, J2b))
    sig = jnp.where(use_a, 1.0, -1.0)
    f1 = jnp.isfinite(T1)
    t1 = E._tau(T1, f1, T01)
    # smoothness of the cost along c, n1, n2 (1: smooth; 0: a jump)
    cj = jnp.isfinite(J1) & jnp.isfinite(J2) & jnp.isfinite(J) & (J > 0)
    z1, z2, jr = jnp.where(cj, J1, 0.0), jnp.where(cj, J2, 0.0), jnp.where(cj, J, 1.0)
    smooth = jnp.where(cj, jnp.clip(2.0 - jnp.abs(jr - 2.0 * z1 + z2) / (SMOOTH * jr), 0.0, 1.0), 0.0)
    avail = f1 & jnp.isfinite(T2) & (T2 <= T1) & cj
    w = jnp.where(avail, smooth, 0.0)
    t2 = E._tau(T2, avail, T02)
    k = 1.0 + 0.5 * w
    t = ((1.0 - w) * t1 + w * (2.0 * t1 - 0.5 * t2)) / k      # (1−w)(τ−t1) + w(1.5τ − 2t1 + t2/2) = k(τ − t)
    return sig, f1, t, k, 1.0 - smooth, J1


def _half_step(s_n, s, g_t, g_n, h):
    """Correction [cost units] to an upwind neighbour's T across a face where the cost jumps from
    s_n (neighbour) to s (this cell), given this cell's derivative along the face g_t and across
    it g_n: ½h(√(s_n² − g_t²) − g_n); 0 where s_n = s or s_n is inf."""
    use = jnp.isfinite(s_n) & (s_n != s)
    sn = jnp.where(use, s_n, 0.0)                     # no inf in the unused branch (NaN-free gradients)
    k = sn * sn - g_t * g_t
    root = jnp.sqrt(jnp.where(k > 0, k, 1.0))
    c = 0.5 * h * (jnp.where(k > 0, root, 0.0) - g_n)
    return jnp.where(use, c, 0.0)


def local_update2(Tc, nb, T0nb, Jnb, J, T0c, gy, gx, h, jumps: bool = True):
    """Second-order candidate T of every cell (vectors of one shape; inf where unreachable or an
    obstacle). nb, T0nb, Jnb: T, T0 and cost of the neighbours, each a tuple (up1, up2, down1,
    down2, left1, left2, right1, right2), up2 being two cells up. jumps=False: no cell's neighbour
    has another cost, so the interface correction (zero then) is not computed; the result is
    the same."""
    sy, fy, ty, ky, ay, Jy = _side(*nb[0:2], *T0nb[0:2], *Jnb[0:2], *nb[2:4], *T0nb[2:4], *Jnb[2:4], J)
    sx, fx, tx, kx, ax, Jx = _side(*nb[4:6], *T0nb[4:6], *Jnb[4:6], *nb[6:8], *T0nb[6:8], *Jnb[6:8], J)
    ok = jnp.isfinite(J)
    s = jnp.where(ok, J, 0.0)
    inv = jnp.where(T0c > 0, 1.0 / jnp.where(T0c > 0, T0c, 1.0), 0.0)           # T0c·Δτ = correction
    tau, Dy, Dx = _solve(sy, ty, fy, ky, sx, tx, fx, kx, s, T0c, gy, gx, h)
    for _ in range(INTERFACE_ITERATIONS if jumps else 0):
        cy = jnp.where(fy, ay * _half_step(Jy, s, Dx, Dy, h), 0.0)
        cx = jnp.where(fx, ax * _half_step(Jx, s, Dy, Dx, h), 0.0)
        tau, Dy, Dx = _solve(sy, ty + cy * inv, fy, ky, sx, tx + cx * inv, fx, kx, s, T0c, gy, gx, h)
    good = ok & jnp.isfinite(tau)
    T = E.causal(jnp.where(good, tau, 0.0) * T0c, jnp.minimum(jnp.minimum(nb[0], nb[2]), jnp.minimum(nb[4], nb[6])))
    return jnp.where(good, T, INF)


def _solve(sy, ty, fy, ky, sx, tx, fx, kx, s, T0c, gy, gx, h):
    """`eikonal._solve_local` with per-axis effective cell sizes h/k, given neighbour τ directly."""
    return E._solve_local_tau(sy, ty, fy, sx, tx, fx, s, T0c, gy, gx, h / ky, h / kx)


def jacobi_update2(T, J, fac: E.Factor, fixed, h):
    """The second-order local update applied to every cell at once."""
    p = jnp.pad(T, 2, constant_values=INF)
    q = jnp.pad(fac.T0, 2, constant_values=1.0)
    j = jnp.pad(J, 2, constant_values=INF)
    H, W = T.shape

    def nbrs(a):
        c = lambda dr, dc: a[2 + dr:2 + dr + H, 2 + dc:2 + dc + W]            # noqa: E731
        return (c(-1, 0), c(-2, 0), c(1, 0), c(2, 0), c(0, -1), c(0, -2), c(0, 1), c(0, 2))

    cand = local_update2(T, nbrs(p), nbrs(q), nbrs(j), J, fac.T0, fac.gy, fac.gx, h)
    return jnp.where(fixed, T, cand)


# ---- sheared sweeps (layout of `eikonal`: S[d, i] = A[i, d − i]) -----------------------------

class Sheared2(NamedTuple):
    """The static arrays of one second-order sweep orientation, sheared so that each row is one
    anti-diagonal (D, H; `prepare2` stacks K orientations on a leading axis): cost, fixed mask,
    T0 and its gradient (gy, gx); and per diagonal (D,)
    whether a cell on it has a neighbour of another cost (`jump`: the interface correction is
    computed only there)."""

    cost: jax.Array
    fixed: jax.Array
    T0: jax.Array
    gy: jax.Array
    gx: jax.Array
    jump: jax.Array


def _jumps(J, fixed):
    """(H, W) bool: cells (not fixed, finite cost) with a 4-neighbour of another finite cost."""
    p = jnp.pad(J, 1, constant_values=INF)
    ok = jnp.isfinite(J) & ~fixed
    nb = (p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:])
    return ok & functools.reduce(jnp.logical_or, [jnp.isfinite(n) & (n != J) for n in nb])


def prepare2(J, fac: E.Factor, fixed, orientations=L.ORIENTATIONS) -> Sheared2:
    """The Sheared2 arrays of the second-order sweeps in `orientations`, stacked on a leading
    axis (K, D, H) (jump: (K, D)), one orientation per row, in its own sweep order."""
    jumps = _jumps(J, fixed)
    out = []
    for fr, fc in orientations:
        gy = L.flip(fac.gy, fr, fc) * (-1.0 if fr else 1.0)
        gx = L.flip(fac.gx, fr, fc) * (-1.0 if fc else 1.0)
        out.append(Sheared2(L.shear(L.flip(J, fr, fc), INF), L.shear(L.flip(fixed, fr, fc), True),
                            L.shear(L.flip(fac.T0, fr, fc), 1.0), L.shear(gy, 0.0), L.shear(gx, 0.0),
                            jnp.any(L.shear(L.flip(jumps, fr, fc), False), axis=1)))
    return jax.tree.map(lambda *a: jnp.stack(a), *out)


def sweep_round2(T, prepared: Sheared2, h, orientations=L.ORIENTATIONS):
    """One Gauss–Seidel sweep per orientation, in turn (each from the field the one before left),
    as one `lax.scan` over the orientations: the sweep is compiled once, not once per
    orientation (its program is the largest part of a second-order solve's compile time). The
    field enters and leaves each sweep flipped into that orientation's order (`lax.switch`)."""
    flips = [functools.partial(L.flip, fr=fr, fc=fc) for fr, fc in orientations]

    def one(T, x):
        k, st = x
        return jax.lax.switch(k, flips, _sweep2(jax.lax.switch(k, flips, T), st, h)), None

    return jax.lax.scan(one, T, (jnp.arange(len(orientations)), prepared))[0]


def _nbrs(m1, m2, p1, p2, fill):
    """(up1, up2, down1, down2, left1, left2, right1, right2) of a diagonal from the diagonals
    d−1, d−2 (m) and d+1, d+2 (p): up k = m_k shifted down k places, left k = m_k, and so on."""
    f1, f2 = jnp.full((1,), fill, m1.dtype), jnp.full((2,), fill, m1.dtype)
    return (jnp.concatenate([f1, m1[:-1]]), jnp.concatenate([f2, m2[:-2]]),
            jnp.concatenate([p1[1:], f1]), jnp.concatenate([p2[2:], f2]), m1, m2, p1, p2)


def _sweep2(T, static: Sheared2, h):
    """One second-order Gauss–Seidel sweep in the (+row, +col) order of T. Values are replaced by
    their update (not min'ed: the second-order update may raise a first-order value). The
    neighbouring diagonals d ± 1, d ± 2 are read by index, not from shifted copies."""
    H, W = T.shape
    D = H + W - 1
    St = L.shear(T, INF)
    at = lambda S, d, fill: L.diagonal(S, d, fill)                                # noqa: E731

    def step(carry, x):
        m1, m2 = carry
        d, tc, cost, fixed, T0, gy, gx, jump = x
        nb = _nbrs(m1, m2, at(St, d + 1, INF), at(St, d + 2, INF), INF)
        T0nb = _nbrs(*(at(static.T0, d + k, 1.0) for k in (-1, -2, 1, 2)), 1.0)
        Jnb = _nbrs(*(at(static.cost, d + k, INF) for k in (-1, -2, 1, 2)), INF)
        args = (tc, nb, T0nb, Jnb, cost, T0, gy, gx, h)
        cand = jax.lax.cond(jump, lambda a: local_update2(*a), lambda a: local_update2(*a, jumps=False), args)
        new = jnp.where(fixed | ~jnp.isfinite(cand), tc, cand)
        return (new, m1), new

    init = (jnp.full((H,), INF, T.dtype), jnp.full((H,), INF, T.dtype))
    _, out = jax.lax.scan(step, init, (jnp.arange(D), St, *static))
    return L.unshear(out, H, W)


# Rounds without a new smallest residual after which `solve2` ends (see there).
STALL_ROUNDS = 4


def solve2(T_init, J, fac: E.Factor, fixed, h: float, tol: float = 1e-6, max_rounds: int = 64,
           orientations=L.ORIENTATIONS):
    """Rounds of second-order sweeps (one per orientation) from T_init (the goal values, inf
    elsewhere; or a previous solution) until one Jacobi pass moves no value by more than
    tol·(1+|T|). The second-order update is not monotone: on maps of small cost patches with
    large contrasts its sweeps can end in a cycle among the update's discrete choices (which side
    is upwind, whether the two-cell stencil applies) at a few cells, with a residual of
    1e-5–1e-2 relative, instead of converging. So the rounds also end when STALL_ROUNDS rounds in a
    row have not lowered the largest relative residual |Φ(T) − T|/(1 + |T|), and the field of the
    smallest one is returned. Returns (T, rounds, residual: 0 when converged, else that smallest
    largest relative residual)."""
    prepared = prepare2(J, fac, fixed, orientations)

    def cond(c):
        return (c[1] < max_rounds) & c[2] & (c[5] < STALL_ROUNDS)

    def body(c):
        T, k, _, best, best_res, stale = c
        T = sweep_round2(T, prepared, h, orientations)
        Tj = jacobi_update2(T, J, fac, fixed, h)
        both = jnp.isfinite(Tj) & jnp.isfinite(T)
        d = jnp.where(both, jnp.abs(Tj - jnp.where(both, T, 0.0)), 0.0) / (1.0 + jnp.where(both, jnp.abs(T), 0.0))
        newly = jnp.any(jnp.isfinite(Tj) & ~jnp.isfinite(T))
        res = jnp.where(newly, jnp.inf, jnp.max(d))
        moved = res > tol
        better = res < best_res
        return (T, k + 1, moved, jnp.where(better, T, best), jnp.where(better, res, best_res),
                jnp.where(better, 0, stale + 1))

    inf = jnp.asarray(jnp.inf, T_init.dtype)
    init = (T_init, jnp.int32(0), jnp.bool_(True), T_init, inf, jnp.int32(0))
    T, k, moved, best, best_res, _ = jax.lax.while_loop(cond, body, init)
    return jnp.where(moved, best, T), k, jnp.where(moved, best_res, 0.0)
