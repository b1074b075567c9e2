"""E*-style navigation function (thesis §7.1–7.2, Eq 7.2–7.4): the travel cost T [cost units] to the
goal over a grid whose cell cost per metre is J = 1/(τΛ), solved by fast sweeping in JAX.

Grid convention: array index [row, col] = [y, x]; cell centres at (x, y) = (col·h, row·h) [m].
J (H, W) ≥ 0 per metre (inf = obstacle), goal cells have T = 0.

The local update is E*'s interpolated upwind update: with a, b the smaller of the two neighbours'
T along y and along x, solve (T−a)² + (T−b)² = (hJ)² and fall back to min(a, b) + hJ when the
two-sided solution is not upwind. It is written for the *factored* unknown τ = T/T0 (T0 = J_goal ·
distance to a point goal, Fomel–Luo–Zhao 2009); with T0 ≡ 1 it is exactly E*'s update. Factoring
removes the source singularity: a point goal in uniform cost is solved to rounding error, and the
error elsewhere keeps first order without the O(h log h) source loss (measured in
benchmarks/plan.py against scikit-fmm order 2).

Sweeps run along anti-diagonals: in a (+row, +col) Gauss–Seidel sweep the cells of one
anti-diagonal depend only on the previous one, so each diagonal is one vector update (a parallel
fast sweeping method, Detrixhe et al. 2013) inside a `lax.scan`. A round runs the four
orientations' sweeps together from the same field, stacked in one scan, and keeps the cell-wise
min (`together=True`, the default; measured 1.2–1.6× faster than one after another on the benchmark's maps, about
even on obstacle fields and mazes, which need more rounds); rounds until a Jacobi pass finds no
value its update would lower by more than `tol`.

Soft-min relaxation (optional, `mu` > 0 [cost units], plain scheme): each axis's upwind value is
−μ log(e^(−a/μ) + e^(−b/μ)) instead of min(a, b), so T and its gradient vary smoothly where the
upwind neighbour switches; T is lowered by at most μ log 2 per step. μ = 0 (default) is exact.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.plan.layout import ORIENTATIONS, diagonal, oriented_shear, oriented_unshear_min

INF = jnp.inf


class Factor(NamedTuple):
    """Factorisation T = T0·τ: T0 (H, W) and its gradient (gy, gx) [cost/m] in array axes; T0 ≡ 1,
    g ≡ 0 for the plain (E*) scheme."""

    T0: jax.Array
    gy: jax.Array
    gx: jax.Array


def plain_factor(shape) -> Factor:
    z = jnp.zeros(shape, jnp.float32)
    return Factor(jnp.ones(shape, jnp.float32), z, z)


def point_values(r, c, s0, h: float):
    """T0 = s0·h·√(r² + c²) and its gradient (gy, gx) [cost/m] at offsets (r, c) [cells] from a
    point goal of slowness s0 [cost/m] (gradient 0 at the goal itself)."""
    d = jnp.sqrt(r * r + c * c)
    safe = jnp.where(d > 0, d, 1.0)
    return s0 * h * d, jnp.where(d > 0, s0 * r / safe, 0.0), jnp.where(d > 0, s0 * c / safe, 0.0)


def factor_slowness(J, cell):
    """The slowness s0 [cost/m] of the point factor T0 = s0·|x − goal| for a goal in `cell` (row,
    col) of costs J (H, W): the goal cell's cost. Where that is 0 (free ground at the goal), T0
    would vanish everywhere and the factored update could reach no cell; any s0 > 0 gives the same
    field up to the discretisation (τ = T/T0 absorbs it), so the smallest positive finite cost of
    the map is taken, and 1 where there is none (T is then 0 wherever it is finite). jnp or numpy
    J; jit-able with a traced cell."""
    s = J[cell[0], cell[1]]
    pos = jnp.isfinite(J) & (J > 0)
    alt = jnp.where(jnp.any(pos), jnp.min(jnp.where(pos, J, jnp.inf)), 1.0)
    return jnp.where(s > 0, s, alt)


def point_factor(shape, goal_rc, s0, h: float) -> Factor:
    """T0 = s0·|x − goal| for a goal at fractional (row, col) `goal_rc`, slowness s0 [cost/m]."""
    r = jnp.arange(shape[0], dtype=jnp.float32)[:, None] - goal_rc[0]
    c = jnp.arange(shape[1], dtype=jnp.float32)[None, :] - goal_rc[1]
    return Factor(*point_values(r, c, s0, h))


class Source(NamedTuple):
    """A factor in closed form, for the sweeps to evaluate on each diagonal as they go
    (`point_values`, the expression `point_factor` uses) instead of reading sheared copies of the
    Factor's arrays (on a 1024² grid, up to half of a solve's time): a point goal at
    fractional (row, col) `rc` (2,) with slowness `s0` [cost/m], or `Source()` for the plain scheme
    (T0 ≡ 1, g ≡ 0, as `plain_factor`)."""

    rc: jax.Array | None = None
    s0: jax.Array | None = None


def factor_of(source: Source, shape, h: float) -> Factor:
    """The Factor arrays (H, W) of a closed-form factor: `point_factor` of its goal, or
    `plain_factor` for `Source()`."""
    return plain_factor(shape) if source.rc is None else point_factor(shape, source.rc, source.s0, h)


class Scheme(NamedTuple):
    """Options of the local update (static). mu > 0 [cost units]: soft-min relaxation (plain scheme
    only); 0 = E*'s update."""

    mu: float = 0.0


def _axis(Tn_a, Tn_b, T0n_a, T0n_b, mu: float = 0.0):
    """One axis: pick the upwind neighbour (smaller T; a = the −1 side, σ = +1); return σ, its T,
    whether it is finite and its T0."""
    use_a = Tn_a <= Tn_b
    Tn = jnp.where(use_a, Tn_a, Tn_b)
    if mu > 0:                              # soft-min relaxation (plain scheme only: T0 ≡ 1, σ drops out)
        fa, fb = jnp.isfinite(Tn_a), jnp.isfinite(Tn_b)
        za, zb = jnp.where(fa, Tn_a, 0.0), jnp.where(fb, Tn_b, 0.0)
        lo = jnp.minimum(za, zb)
        soft = lo - mu * jnp.log(jnp.exp(-(za - lo) / mu) + jnp.exp(-(zb - lo) / mu))
        Tn = jnp.where(fa & fb, soft, Tn)
    sig = jnp.where(use_a, 1.0, -1.0)
    return sig, Tn, jnp.isfinite(Tn), jnp.where(use_a, T0n_a, T0n_b)


def _tau(Tn, fin, T0n):
    return jnp.where(fin & (T0n > 0), jnp.where(fin, Tn, 0.0) / jnp.where(T0n > 0, T0n, 1.0), 1.0)


def _solve_local(sy, Ty, fy, T0y, sx, Tx, fx, T0x, s, T0c, gy, gx, h):
    """The factored upwind solve for τ_c; returns (τ_c or inf, |∂T/∂y|, |∂T/∂x| at the solution;
    0 along an axis the solution does not use)."""
    return _solve_local_tau(sy, _tau(Ty, fy, T0y), fy, sx, _tau(Tx, fx, T0x), fx, s, T0c, gy, gx, h, h,
                            fy & (~fx | (Ty <= Tx)))


def _solve_local_tau(sy, ty, fy, sx, tx, fx, s, T0c, gy, gx, hy, hx, ref_y=None):
    """The solve given the neighbours' τ and per-axis cell sizes hy, hx [m] (the one-sided
    derivative of T along y is gy·τ_c + σ_y·T0c·(τ_c − t_y)/hy). ref_y: where to expand around t_y
    rather than t_x (default: the smaller)."""
    py, px = gy + sy * T0c / hy, gx + sx * T0c / hx
    # unknown τ_c = r + δ around r = the smaller neighbour's τ; derivative along an axis = p·δ + e
    if ref_y is None:
        ref_y = fy & (~fx | (ty <= tx))
    r = jnp.where(ref_y, ty, tx)
    r = jnp.where(fy | fx, r, 0.0)
    ey = gy * r + sy * T0c * (r - ty) / hy
    ex = gx * r + sx * T0c * (r - tx) / hx
    # two-sided: (py δ + ey)² + (px δ + ex)² = s², the larger root in a cancellation-free form
    A = px * px + py * py
    B = px * ex + py * ey
    Cm = ex * ex + ey * ey - s * s
    disc = B * B - A * Cm
    both = fx & fy & (disc >= 0) & (A > 0)
    sq = jnp.where(both, jnp.sqrt(jnp.where(both, disc, 1.0)), 0.0)          # no inf derivative at 0
    den = jnp.where(B > 0, B + sq, 1.0)
    d2 = jnp.where(B > 0, -Cm / jnp.where(den > 0, den, 1.0), (sq - B) / jnp.where(A > 0, A, 1.0))
    both = both & (sx * (px * d2 + ex) >= 0) & (sy * (py * d2 + ey) >= 0)

    def one(sig, f, p, e):
        okp = f & (jnp.abs(p) > 1e-12)
        d = (sig * s - e) / jnp.where(okp, p, 1.0)
        return jnp.where(okp & (r + d >= 0), d, INF)

    d1y, d1x = one(sy, fy, py, ey), one(sx, fx, px, ex)
    use_y = d1y <= d1x
    d = jnp.where(both, d2, jnp.minimum(d1y, d1x))
    fin = jnp.isfinite(d)
    dz = jnp.where(fin, d, 0.0)
    Dy = jnp.where(both | (~both & use_y & fin), jnp.abs(py * dz + ey), 0.0)
    Dx = jnp.where(both | (~both & ~use_y & fin), jnp.abs(px * dz + ex), 0.0)
    return jnp.where(fin, r + dz, INF), Dy, Dx


def local_update(Tc, up, down, left, right, J, T0c, T0u, T0d, T0l, T0r, gy, gx, h, scheme: Scheme = Scheme()):
    """E*'s upwind update of every cell given its four neighbours' T (vectors of one shape): with
    a, b the upwind neighbours' T, (T−a)² + (T−b)² = (hJ)², else min(a, b) + hJ (thesis Eq 7.4),
    in the factored unknown. Returns the candidate T (inf where unreachable or obstacle)."""
    sy, Ty, fy, T0y = _axis(up, down, T0u, T0d, scheme.mu)
    sx, Tx, fx, T0x = _axis(left, right, T0l, T0r, scheme.mu)
    ok = jnp.isfinite(J)
    s = jnp.where(ok, J, 0.0)
    tau = _solve_local(sy, Ty, fy, T0y, sx, Tx, fx, T0x, s, T0c, gy, gx, h)[0]
    good = ok & jnp.isfinite(tau)
    T = causal(jnp.where(good, tau, 0.0) * T0c, jnp.minimum(Ty, Tx))
    return jnp.where(good, T, INF)      # no inf·0 in gradients


def causal(T, upwind):
    """A cell's candidate T [cost units] raised to at least `upwind`, the smaller T of its
    upwind neighbours: the exact T has no minimum but at the goal, and the plain update never
    goes below it, but the factored one, not monotone, can; on maps of cost patches with large
    contrasts its values then fed each other down round after round (a 128² map of 16-cell
    patches, cost e^(1.5·N(0,1)): T 0.40 too low on average against scikit-fmm, where T is 0.8;
    0.07 with this bound) or never settled (256 rounds). Where the update is accurate the bound is
    inactive: fields unchanged bitwise on uniform, refraction, smooth and obstacle maps."""
    return jnp.maximum(T, upwind)


# ---- the sweeps, in the sheared layout of `plan.layout` ---------------------------------------

class Prepared(NamedTuple):
    """The static arrays of a solve's sweeps, per diagonal and orientation (K of them), (D, K, H):
    cost, fixed mask, and the factor T0, gy, gx in each orientation's axes (None when the sweeps
    evaluate a point goal's `Source` instead)."""

    cost: jax.Array
    fixed: jax.Array
    T0: jax.Array | None = None
    gy: jax.Array | None = None
    gx: jax.Array | None = None


def prepare(J, fac: Factor, fixed, orientations=ORIENTATIONS, source: Source | None = None) -> Prepared:
    """The sheared static arrays of the sweeps in `orientations`, computed once per solve (the
    factor's only without a `source`)."""
    cost, fix = oriented_shear(J, INF, orientations), oriented_shear(fixed, True, orientations)
    if source is not None:
        return Prepared(cost, fix)
    sy = jnp.asarray([-1.0 if fr else 1.0 for fr, _ in orientations], fac.gy.dtype)[:, None]
    sx = jnp.asarray([-1.0 if fc else 1.0 for _, fc in orientations], fac.gx.dtype)[:, None]
    return Prepared(cost, fix, oriented_shear(fac.T0, 1.0, orientations), sy * oriented_shear(fac.gy, 0.0, orientations),
                    sx * oriented_shear(fac.gx, 0.0, orientations))


def diagonal_factor(prep: Prepared, source: Source | None, d, orientations, H, W, h, dtype):
    """T0, gy, gx (K, H) on diagonal d of each orientation's sheared layout (fill beyond the
    grid: T0 = 1, g = 0, as `shear` fills the arrays): from the closed form of `source`, else read
    from `prep`."""
    if source is None:
        return diagonal(prep.T0, d, 1.0), diagonal(prep.gy, d, 0.0), diagonal(prep.gx, d, 0.0)
    K = len(orientations)
    if source.rc is None:                                 # plain: T0 ≡ 1 and g ≡ 0, fill included
        return jnp.ones((K, H), dtype), jnp.zeros((K, H), dtype), jnp.zeros((K, H), dtype)
    i = jnp.arange(H)
    j = d - i
    inside = (j >= 0) & (j < W)
    fr = jnp.asarray([o[0] for o in orientations])[:, None]
    fc = jnp.asarray([o[1] for o in orientations])[:, None]
    row = jnp.where(fr, H - 1 - i, i).astype(jnp.float32)
    col = jnp.where(fc, W - 1 - j, j).astype(jnp.float32)
    t0, gy, gx = (jnp.asarray(v, dtype) for v in point_values(row - source.rc[0], col - source.rc[1], source.s0, h))
    return (jnp.where(inside, t0, 1.0), jnp.where(inside, jnp.where(fr, -gy, gy), 0.0),
            jnp.where(inside, jnp.where(fc, -gx, gx), 0.0))


def _sweeps(T, prep: Prepared, h, scheme: Scheme, orientations, source: Source | None = None):
    """The Gauss–Seidel sweeps of all `orientations` from the same T at once, in one scan over
    the anti-diagonals (each step a (K, H) vector update: a diagonal depends only on the previous
    one), then the cell-wise min (a parallel fast-sweeping round). The diagonals d ± 1 are read by
    index, not from shifted copies."""
    H, W = T.shape
    D = H + W - 1
    K = len(orientations)
    St = oriented_shear(T, INF, orientations)

    def factor(d):
        return diagonal_factor(prep, source, d, orientations, H, W, h, T.dtype)

    infc = jnp.full((K, 1), INF, T.dtype)
    onec = jnp.ones((K, 1), T.dtype)

    def step(carry, x):
        prev, t0p, t0c, gyc, gxc = carry
        d, tc, jc, fc = x
        tn = diagonal(St, d + 1, INF)
        t0n, gyn, gxn = factor(d + 1)
        up = jnp.concatenate([infc, prev[:, :-1]], axis=1)
        down = jnp.concatenate([tn[:, 1:], infc], axis=1)
        t0u = jnp.concatenate([onec, t0p[:, :-1]], axis=1)
        t0d = jnp.concatenate([t0n[:, 1:], onec], axis=1)
        cand = local_update(tc, up, down, prev, tn, jc, t0c, t0u, t0d, t0p, t0n, gyc, gxc, h, scheme)
        new = jnp.where(fc, tc, jnp.minimum(tc, cand))
        return (new, t0c, t0n, gyn, gxn), new

    init = (jnp.full((K, H), INF, T.dtype), factor(-1)[0], *factor(0))
    xs = (jnp.arange(D), St, prep.cost, prep.fixed)
    _, out = jax.lax.scan(step, init, xs)
    return oriented_unshear_min(out, orientations, H, W)


def sweep_round(T, prepared: Prepared, h, scheme: Scheme = Scheme(), orientations=ORIENTATIONS, together: bool = True,
                source: Source | None = None):
    """One sweep per orientation (default four: (+,+), (−,+), (−,−), (+,−)): with `together` all
    from the same T at once, keeping the cell-wise min (see `_sweeps`), else in turn
    (Gauss–Seidel across sweeps). Both converge to the same field; they differ in speed."""
    if together or len(orientations) == 1:
        return _sweeps(T, prepared, h, scheme, orientations, source)
    for k, o in enumerate(orientations):
        one = Prepared(*(None if a is None else a[:, k:k + 1] for a in prepared))
        T = _sweeps(T, one, h, scheme, (o,), source)
    return T


def sweep_solve(T_init, J, fac: Factor, fixed, h: float, tol: float = 1e-6, max_rounds: int = 64,
                scheme: Scheme = Scheme(), orientations=ORIENTATIONS, with_status: bool = False,
                together: bool = True, source: Source | None = None):
    """Rounds of four sweeps from T_init until no cell's local update would lower it by more than
    tol·(1+|T|) (checked by one Jacobi pass, cheaper than a verifying round of sweeps: if no cell
    can change in a Jacobi pass, none can in a Gauss–Seidel sweep). Returns (T, rounds), and with
    `with_status` also whether it converged. `orientations`: the sweeps of a round (a subset
    suffices where all characteristics run one way, e.g. a region on one side of the goal);
    `together`: see sweep_round; `source`: `fac` in closed form (the point goal it was made from
    by `point_factor`, or `Source()` for `plain_factor`), for the sweeps to evaluate instead of
    reading `fac`'s arrays (see `Source`); `fac` still serves the Jacobi check."""
    prepared = prepare(J, fac, fixed, orientations, source)

    def cond(c):
        _, k, change, _ = c
        return (k < max_rounds) & change

    def body(c):
        T, k, _, _ = c
        Tn = sweep_round(T, prepared, h, scheme, orientations, together, source)
        lower, higher = gaps(Tn, J, fac, fixed, h, tol, scheme)
        return Tn, k + 1, lower, higher

    T, k, lower, higher = jax.lax.while_loop(cond, body, (T_init, jnp.int32(0), jnp.bool_(True), jnp.bool_(False)))
    if with_status:
        return T, k, ~lower
    return polish(T, J, fac, fixed, h, tol, scheme, start=higher), k


def gaps(T, J, fac: Factor, fixed, h, tol: float = 1e-6, scheme: Scheme = Scheme()):
    """(lower, higher): whether one Jacobi pass finds a cell its local update would lower by more
    than tol·(1+|T|) (T is not yet converged), and one clearly (1e-4 relative) below its update
    (rounding-level gaps are left alone; see `polish`)."""
    Tc = jacobi_update(T, J, fac, fixed, h, scheme)
    fin, fn = jnp.isfinite(Tc), jnp.isfinite(T)
    both = fin & fn
    diff = jnp.where(both, Tc - jnp.where(both, T, 0.0), 0.0)
    scale = 1.0 + jnp.where(both, jnp.abs(T), 0.0)
    lower = jnp.any(diff < -tol * scale) | jnp.any(fin & ~fn)
    higher = jnp.any(diff > 1e-4 * scale) | jnp.any(fn & ~fin)
    return lower, higher


def polish(T, J, fac: Factor, fixed, h, tol: float = 1e-6, scheme: Scheme = Scheme(), start=True):
    """Jacobi passes T ← Φ(T) (no min) from the swept solution until it is a fixed point of the
    local update (the factored update is not monotone: a sweep can keep a value below what its
    final neighbours give; the gradient needs T = Φ(T)). Ends at once when already consistent."""
    H, W = T.shape

    def cond(c):
        _, k, ch = c
        return ch & (k < 2 * (H + W))

    def body(c):
        T, k, _ = c
        Tn = jacobi_update(T, J, fac, fixed, h, scheme)
        Tn = jnp.where(jnp.isfinite(Tn) | ~jnp.isfinite(T), Tn, T)
        both = jnp.isfinite(Tn) & jnp.isfinite(T)
        d = jnp.where(both, jnp.abs(Tn - jnp.where(both, T, 0.0)), 0.0)
        ch = jnp.any(d > tol * (1.0 + jnp.where(both, jnp.abs(Tn), 0.0))) | jnp.any(jnp.isfinite(Tn) != jnp.isfinite(T))
        return Tn, k + 1, ch

    T, _, _ = jax.lax.while_loop(cond, body, (T, jnp.int32(0), jnp.asarray(start)))
    return T


def jacobi_update(T, J, fac: Factor, fixed, h, scheme: Scheme = Scheme()):
    """The local update applied to every cell at once (the fixed-point map of the sweeps)."""
    p = jnp.pad(T, 1, constant_values=INF)
    q = jnp.pad(fac.T0, 1, constant_values=1.0)
    cand = local_update(T, p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:], J, fac.T0,
                        q[:-2, 1:-1], q[2:, 1:-1], q[1:-1, :-2], q[1:-1, 2:], fac.gy, fac.gx, h, scheme)
    return jnp.where(fixed, T, cand)


class PlanError(ValueError):
    """Bad planning input: a point outside the grid or in an obstacle, a bad cost map."""


def cell_of(point, shape, h: float, what: str = "point"):
    """(row, col) of the cell nearest to point (x, y) [m]; PlanError when it lies outside the grid
    (beyond half a cell from the outer cell centres)."""
    x, y = (float(v) for v in point)
    H, W = shape
    if not (-0.5 <= x / h <= W - 0.5 and -0.5 <= y / h <= H - 0.5):
        raise PlanError(f"{what} ({x:g}, {y:g}) m lies outside the grid [0, {(W - 1) * h:g}] × [0, {(H - 1) * h:g}] m")
    return min(max(int(round(y / h)), 0), H - 1), min(max(int(round(x / h)), 0), W - 1)


def validate_cost(cost, name: str = "cost") -> np.ndarray:
    """Check a cost map given by a user: 2-D, no NaN, no negative values (inf = obstacle)."""
    c = np.asarray(cost, np.float64)
    if c.ndim != 2 or min(c.shape) < 2:
        raise ValueError(f"{name}: expected a 2-D grid of at least 2×2 cells, got shape {c.shape}")
    if np.isnan(c).any():
        r, k = np.argwhere(np.isnan(c))[0]
        raise ValueError(f"{name}: NaN cost at row {r}, column {k} (use inf for obstacles)")
    if (c < 0).any():
        r, k = np.argwhere(c < 0)[0]
        raise ValueError(f"{name}: negative cost {c[r, k]:g} at row {r}, column {k}")
    return c
