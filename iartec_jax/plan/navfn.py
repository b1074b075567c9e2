"""The navigation function T (thesis §7.1, E*): travel cost to the goal from every cell of a cost
grid, differentiable in the cost.

`navigation(cost, goal, h)` → T (H, W) [cost units; cost [1/m] × distance [m]]; grid convention of
`plan.eikonal` (index [row, col] = [y, x], cell centres at (col·h, row·h) [m]). The goal is one or
more points (x, y) [m]; cells whose centre lies within one cell of a goal start at J_goal·distance
(exact in locally uniform cost). With one goal the factored scheme is used (see `eikonal`).

Gradients: `jax.grad` of any function of T with respect to the cost uses the implicit-function
theorem at the converged solution: with Φ the local-update map (T = Φ(T, J) at convergence), the
adjoint λ = v + (∂Φ/∂T)ᵀ λ is summed along the upwind graph (a DAG: the series ends when the
cotangent has reached the goal) and dJ = (∂Φ/∂J)ᵀ λ. The upwind choices are frozen at the solution,
so the gradient is exact wherever no neighbour choice switches (checked against finite
differences in the tests).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.plan import eikonal as E
from iartec_jax.plan import layout as L
from iartec_jax.plan import second_order as S2


PlanError = E.PlanError


def goal_cells(shape, goals, h: float):
    """(fixed (H, W) bool, distance (H, W) [m]) for goal points (k, 2) = (x, y) [m]: the cells whose
    centre lies within one cell of a goal, and at those cells the distance to the nearest goal
    (0 elsewhere: only the goal cells' distances are used). Costs O(goals), not O(H·W)."""
    goals = np.asarray(goals, np.float64).reshape(-1, 2)
    H, W = shape
    fixed = np.zeros(shape, bool)
    dist = np.zeros(shape)
    for x, y in goals:
        E.cell_of((x, y), shape, h, "goal")
        r0, c0 = max(0, int(np.floor(y / h)) - 1), max(0, int(np.floor(x / h)) - 1)
        rr, cc = np.mgrid[r0:min(H, r0 + 4), c0:min(W, c0 + 4)]
        win = (slice(r0, r0 + rr.shape[0]), slice(c0, c0 + rr.shape[1]))
        d = np.hypot(cc - x / h, rr - y / h) * h
        near = d <= h * (1.0 + 1e-6)
        d = np.where(fixed[win], np.minimum(dist[win], d), d)
        fixed[win] |= near
        dist[win] = np.where(fixed[win], d, 0.0)
    return fixed, dist


class Statics(NamedTuple):
    """The static options of one navigation solve (hashable: a jit static): number of goal points,
    cell size h [m], factored scheme, grid shape, local-update scheme, order (1 or 2). The goal's
    position is not among them (it is traced: one compilation serves every goal)."""

    n_goals: int
    h: float
    factored: bool
    shape: tuple
    scheme: E.Scheme
    order: int


class Goal(NamedTuple):
    """The traced goal of a solve: fractional (row, col) `rc` (2,) of the (first) goal point and
    the (row, col) `cell` (2,) int32 nearest to it (its cost is the factored scheme's slowness, see
    `eikonal.factor_slowness`)."""

    rc: jax.Array
    cell: jax.Array


def _source(J, goal: Goal, st: Statics):
    """The factor in closed form: the point goal of the factored scheme (one goal), else the
    plain scheme's."""
    if st.factored and st.n_goals == 1:
        return E.Source(goal.rc, E.factor_slowness(J, goal.cell))
    return E.Source()


def _factor(J, goal: Goal, st: Statics):
    return E.factor_of(_source(J, goal, st), st.shape, st.h)


def _init(J, fixed, dist, st: Statics):
    """Start values of the goal cells: J·distance with J at each goal cell's own cost."""
    return jnp.where(fixed, jnp.where(fixed, J, 0.0) * dist, jnp.inf)


def _phi(T, J, fixed, dist, goal: Goal, st: Statics):
    fac = _factor(J, goal, st)
    new = S2.jacobi_update2(T, J, fac, fixed, st.h) if st.order == 2 else E.jacobi_update(T, J, fac, fixed, st.h, st.scheme)
    return jnp.where(fixed, _init(J, fixed, dist, st), new)


@functools.partial(jax.jit, static_argnums=(4, 5, 6))
def _primal(J, fixed, dist, goal: Goal, st: Statics, tol, max_rounds):
    """The solve, one compilation per grid shape and options."""
    T0 = _init(J, fixed, dist, st)
    fac = _factor(J, goal, st)
    if st.order == 2:
        return S2.solve2(T0, J, fac, fixed, st.h, tol, max_rounds)[0]
    return E.sweep_solve(T0, J, fac, fixed, st.h, tol, max_rounds, st.scheme, source=_source(J, goal, st))[0]


# The derivative rule wraps the two compiled programs (not the other way round): `jax.grad` outside
# a jit then runs the forward solve's own compilation and one compiled adjoint, instead of compiling
# the solve again as a linearised program and its transpose (3 compilations per shape → 2). Inside
# a jit, both are inlined into the caller's program as before.
@functools.partial(jax.custom_vjp, nondiff_argnums=(4, 5, 6))
def _solve(J, fixed, dist, goal: Goal, st: Statics, tol, max_rounds):
    return _primal(J, fixed, dist, goal, st, tol, max_rounds)


def _solve_fwd(J, fixed, dist, goal, st, tol, max_rounds):
    T = _primal(J, fixed, dist, goal, st, tol, max_rounds)
    return T, (T, J, fixed, dist, goal)


def _solve_bwd(st, tol, max_rounds, res, v):
    goal = res[-1]
    zero_goal = jax.tree_util.tree_map(lambda g: np.zeros(g.shape, jax.dtypes.float0) if g.dtype == jnp.int32
                                       else jnp.zeros_like(g), goal)
    return _adjoint(st, res, v), None, None, zero_goal


@functools.partial(jax.jit, static_argnums=0)
def _adjoint(st, res, v):
    """∂/∂J of ⟨v, T⟩: the adjoint series of the implicit-function gradient (module docstring)."""
    T, J, fixed, dist, goal = res
    _, vjp = jax.vjp(lambda T_, J_: _phi(T_, J_, fixed, dist, goal, st), T, J)
    v = jnp.where(jnp.isfinite(T), v, 0.0)
    n_max = T.size

    def cond(c):
        w, lam, k = c
        return (k < n_max) & (jnp.max(jnp.abs(w)) > 1e-10 * (1.0 + jnp.max(jnp.abs(lam))))

    def body(c):
        w, lam, k = c
        w = jnp.where(jnp.isfinite(T), vjp(w)[0], 0.0)
        return w, lam + w, k + 1

    _, lam, _ = jax.lax.while_loop(cond, body, (v, v, jnp.int32(0)))
    gJ = vjp(lam)[1]
    return jnp.where(jnp.isfinite(J), gJ, 0.0)


_solve.defvjp(_solve_fwd, _solve_bwd)


def navigation(cost, goal, h: float = 1.0, factored: bool = True, tol: float = 1e-6, max_rounds: int = 256,
               softness: float = 0.0, order: int = 1):
    """Navigation function T (H, W) of a cost grid J (H, W) [cost/m, inf = obstacle, ≥ 0] toward
    goal point(s) (x, y) [m] (shape (2,) or (k, 2)), cell size h [m]. Unreachable cells are inf.
    softness > 0 [cost units]: the soft-min relaxation of `eikonal` (plain scheme; smoother
    gradients, T lower by O(softness)); 0 = exact (default).
    order: 1 = E*'s first-order update (default; fastest); 2 = the second-order update of
    `plan.second_order` (two-cell stencils where the cost is smooth, half-cell charging across
    cost jumps; in benchmarks/plan.py its mean error is 0.08–0.09× scikit-fmm order 2's at a
    straight interface and 0.004–0.015× in a smooth medium, at 1.3–1.8× scikit-fmm's time, 3–4×
    in a smooth medium; on small high-contrast cost patches its rounds may end at a cycle, see
    `second_order.solve2`).
    jit-able (goal, h, factored, softness, order concrete; the goal's position enters the solve as
    a traced value, so one compilation serves every goal on a grid shape) and differentiable in
    `cost`."""
    if softness < 0:
        raise PlanError(f"softness must be ≥ 0, got {softness}")
    if order not in (1, 2):
        raise PlanError(f"order must be 1 or 2, got {order}")
    if softness > 0 and order == 2:
        raise PlanError("softness needs order=1 (the soft-min relaxation is of the first-order update)")
    if softness > 0:
        factored = False
    goals = tuple(map(tuple, np.asarray(goal, np.float64).reshape(-1, 2).tolist()))
    J = jnp.asarray(cost)
    if J.dtype != jnp.float64:                       # float64 stays float64 (gradient checks); else float32
        J = J.astype(jnp.float32)
    fixed, dist = goal_cells(J.shape, goals, h)
    (x, y) = goals[0]
    g = Goal(rc=jnp.asarray([y / h, x / h], jnp.float32), cell=jnp.asarray(E.cell_of((x, y), J.shape, h, "goal"), jnp.int32))
    st = Statics(len(goals), float(h), bool(factored), tuple(J.shape), E.Scheme(float(softness)), int(order))
    return _solve(J, jnp.asarray(fixed), jnp.asarray(dist, J.dtype), g, st, float(tol), int(max_rounds))


def check_goal(cost, goal, h: float):
    """Raise PlanError when a goal point is outside the grid or its cell is an obstacle."""
    c = np.asarray(cost)
    for x, y in np.asarray(goal, np.float64).reshape(-1, 2):
        r, k = E.cell_of((x, y), c.shape, h, "goal")
        if not np.isfinite(c[r, k]):
            raise PlanError(f"goal ({x:g}, {y:g}) m lies in an obstacle cell (row {r}, column {k})")


@functools.partial(jax.jit, static_argnames=("h", "tol", "max_rounds", "factored"))
def _box_solve2(T_prev, J, fixed, reset, goal_rc, s0, h, tol, max_rounds, factored):
    """Second-order rounds over the box from the held values (reset cells at inf)."""
    T_init = jnp.where(reset & ~fixed, jnp.inf, T_prev)
    fac = E.factor_of(E.Source(goal_rc, s0) if factored else E.Source(), J.shape, h)
    return S2.solve2(T_init, J, fac, fixed, h, tol, max_rounds)[:2]


@functools.partial(jax.jit, static_argnames=("h", "tol", "max_rounds", "orientations", "near_size", "factored"))
def _box_solve(T_prev, J, fixed, reset, goal_rc, s0, near_at, h, tol, max_rounds, orientations, near_size, factored):
    """Sweeps in the box. Where characteristics run one way (the box on one side of the goal),
    only the sweeps pointing away from the goal are needed — except next to the change, which is
    reached from all sides, and where paths fan out of a cheapened region. So, in stages, each
    ended by a Jacobi check: (0) one pass of those one-way sweeps over the box, full rounds on the
    small box `near` around the change (its rim held: values there are upper bounds), the one-way
    pass again; (1) `_fan`; (2) full rounds over the whole box. goal_rc: the (single) goal's
    fractional (row, col) relative to the box and s0 the factor's slowness (`eikonal.factor_slowness`);
    near_at (2,) int32: the near box's first (row, col) in the box (traced: a change elsewhere
    reuses the compilation), near_size its (rows, cols).
    Returns (T, rounds of sweeps over the box, the stage that converged)."""
    T_init = jnp.where(reset & ~fixed, jnp.inf, T_prev)
    src = E.Source(goal_rc, s0) if factored else E.Source()
    fac = E.factor_of(src, J.shape, h)
    T, k1 = E.sweep_solve(T_init, J, fac, fixed, h, tol, 1, orientations=orientations, with_status=True, source=src)[:2]
    stage = jnp.int32(2)
    if len(orientations) < 4:
        nh, nw = near_size
        cut = lambda x: jax.lax.dynamic_slice(x, (near_at[0], near_at[1]), (nh, nw))    # noqa: E731
        hold = jnp.zeros((nh, nw), bool).at[[0, -1], :].set(True).at[:, [0, -1]].set(True)
        src_near = src if src.rc is None else E.Source(src.rc - near_at.astype(src.rc.dtype), src.s0)
        Tn = E.sweep_solve(cut(T), cut(J), E.Factor(*(cut(x) for x in fac)), cut(fixed) | hold, h, tol, max_rounds,
                           with_status=True, source=src_near)[0]
        T = jax.lax.dynamic_update_slice(T, Tn, (near_at[0], near_at[1]))
        T, k3, ok = E.sweep_solve(T, J, fac, fixed, h, tol, 1, orientations=orientations, with_status=True, source=src)
        stage = jnp.where(ok, 0, 1)
        T, ok = jax.lax.cond(ok, lambda T: (T, ok),
                             lambda T: _fan(T, J, fac, fixed, h, tol, orientations, near_at, near_size, src), T)
        stage = jnp.where(ok, stage, 2)
        k1 = k1 + k3 + (stage > 0)
    else:
        ok = jnp.bool_(False)
    T2, k2 = jax.lax.cond(ok, lambda T: (E.polish(T, J, fac, fixed, h, tol), jnp.int32(0)),
                          lambda T: E.sweep_solve(T, J, fac, fixed, h, tol, max_rounds, source=src), T)
    return T2, k1 + k2, stage


def _fan(T, J, fac, fixed, h, tol, orientations, near_at, near_size, src):
    """Characteristics fanning out of the changed region (a lowered cost draws paths through it and
    out in every direction): one sweep of each orientation the one-way pass lacks, on the part of
    the box beyond the near box in that orientation's direction (plus one held cell upstream: the
    cells outside that part are held, and only the held ones border it, so the sweep there is the
    sweep of that part alone), then the one-way pass again for the cells where the two families
    meet. src: the factor in closed form (`eikonal.Source`). Returns (T, whether a Jacobi check then
    passes)."""
    H, W = T.shape
    a, c = near_at[0], near_at[1]
    b, d = a + near_size[0], c + near_size[1]
    rows = jnp.arange(H)[:, None]
    cols = jnp.arange(W)[None, :]
    for o in L.ORIENTATIONS:
        if o in orientations:
            continue
        r0, r1 = (jnp.maximum(a - 1, 0), H) if not o[0] else (0, jnp.minimum(b + 1, H))
        c0, c1 = (jnp.maximum(c - 1, 0), W) if not o[1] else (0, jnp.minimum(d + 1, W))
        inside = (rows >= r0) & (rows < r1) & (cols >= c0) & (cols < c1)
        held = ~inside
        held |= inside & (((rows == r0) & (r0 > 0) & (not o[0])) | ((rows == r1 - 1) & (r1 < H) & o[0]))
        held |= inside & (((cols == c0) & (c0 > 0) & (not o[1])) | ((cols == c1 - 1) & (c1 < W) & o[1]))
        T = E.sweep_round(T, E.prepare(J, fac, fixed | held, (o,), src), h, E.Scheme(), (o,), source=src)
    T, _, ok = E.sweep_solve(T, J, fac, fixed, h, tol, 1, orientations=orientations, with_status=True,
                             source=src)
    return T, ok


def _near(rr, cc, box, margin):
    """The changed cells' bounding box grown by `margin` (and to multiples of 16 cells), relative
    to `box`, clipped to it."""
    r0, r1, c0, c1 = box
    a, b = _bucket(max(r0, rr.min() - margin), min(r1, rr.max() + 1 + margin), r1, 16)
    c, d = _bucket(max(c0, cc.min() - margin), min(c1, cc.max() + 1 + margin), c1, 16)
    a, c = max(a, r0), max(c, c0)
    return (a - r0, b - r0, c - c0, d - c0)


def _orientations(box, goals, h):
    """Sweep orientations (row flipped, column flipped) consistent with characteristics running
    from the goals into the box: rows beyond every goal → only +row sweeps, and so on."""
    r0, r1, c0, c1 = box
    gr = [y / h for _, y in goals]
    gc = [x / h for x, _ in goals]
    rows = [False] if r0 >= max(gr) else [True] if r1 - 1 <= min(gr) else [False, True]
    cols = [False] if c0 >= max(gc) else [True] if c1 - 1 <= min(gc) else [False, True]
    return tuple(o for o in L.ORIENTATIONS if o[0] in rows and o[1] in cols)


def _bucket(lo, hi, n, q=32):
    """Grow [lo, hi) to a multiple of q cells (fewer compiles), inside [0, n)."""
    size = min(n, -(-(hi - lo) // q) * q)
    lo = max(0, min(lo, n - size))
    return lo, lo + size


def replan(T_prev, cost_prev, cost_new, goal, h: float = 1.0, factored: bool = True, tol: float = 1e-6,
           max_rounds: int = 256, margin: int = 8, order: int = 1):
    """Update the navigation function after a change of costs (E*'s replanning), from the previous
    solution T_prev of cost_prev. Returns (T, info). Cells whose value can depend on a changed cell
    (T_prev ≥ the smallest T_prev of the changed cells) are recomputed inside a box around the
    change, the box's rim held at T_prev; when a value next to the rim moves, the box grows to the
    grid edge on that side and the solve repeats, so the result equals a full solve: exactly (within
    tol) for the plain scheme; for the factored one within ~1e-4 relative, since that update is not
    monotone and its converged state depends slightly on the sweep order. order: as in
    `navigation` (order 2: second-order rounds over the box). Not differentiable.
    info: box (r0, r1, c0, c1) cells, rounds, grown (times the box grew), cells, stages (per box
    solve, the stage of `_box_solve` that converged: 0 one-way, 1 fan, 2 full rounds)."""
    Tp = np.asarray(T_prev, np.float32)
    Jn = np.asarray(cost_new, np.float32)
    changed = np.asarray(cost_prev, np.float32) != Jn
    H, W = Jn.shape
    if not changed.any():
        return jnp.asarray(Tp), dict(box=None, rounds=0, grown=0, cells=0, stages=[])
    goals = tuple(map(tuple, np.asarray(goal, np.float64).reshape(-1, 2).tolist()))
    fixed_goal, dist = goal_cells((H, W), goals, h)
    factored = bool(factored) and len(goals) == 1
    (gx_, gy_), = goals[:1]
    s0 = float(E.factor_slowness(Jn, E.cell_of((gx_, gy_), (H, W), h, "goal")))
    Tn = Tp.copy()
    Tn[fixed_goal] = Jn[fixed_goal] * dist[fixed_goal]
    rr, cc = np.nonzero(changed)
    r0, r1, c0, c1 = _shadow_box(rr, cc, goals, h, (H, W), margin)
    fin = np.isfinite(Tp[changed])
    t_star = float(Tp[changed][fin].min()) if fin.any() else -np.inf
    grown = rounds = 0
    stages = []
    while True:
        (r0, r1), (c0, c1) = _bucket(r0, r1, H), _bucket(c0, c1, W)
        sl = (slice(r0, r1), slice(c0, c1))
        # the outermost ring of the box is held fixed except where the box meets the grid edge
        hold = np.zeros((r1 - r0, c1 - c0), bool)
        if r0 > 0:
            hold[0, :] = True
        if r1 < H:
            hold[-1, :] = True
        if c0 > 0:
            hold[:, 0] = True
        if c1 < W:
            hold[:, -1] = True
        reset = (Tp[sl] >= t_star) | ~np.isfinite(Tp[sl])
        args = (jnp.asarray(Tn[sl]), jnp.asarray(Jn[sl]), jnp.asarray(hold | fixed_goal[sl]), jnp.asarray(reset),
                jnp.array([gy_ / h - r0, gx_ / h - c0], jnp.float32), jnp.float32(s0), float(h), float(tol),
                int(max_rounds))
        if order == 2:
            T_sub, k = _box_solve2(*args, factored)
            stage = 2
        else:
            a, b, c, d = _near(rr, cc, (r0, r1, c0, c1), margin)
            T_sub, k, stage = _box_solve(*args[:6], jnp.array([a, c], jnp.int32), *args[6:],
                                         _orientations((r0, r1, c0, c1), goals, h), (b - a, d - c), factored)
        T_sub = np.asarray(T_sub)
        rounds += int(k)
        stages.append(int(stage))
        # a value moved next to the held ring → cells outside may depend on it: grow that side
        ring2 = np.zeros_like(hold)
        ring2[1:-1, 1:-1] = True
        ring2[2:-2, 2:-2] = False
        old = Tp[sl]
        moved = ring2 & ~_close(T_sub, old, tol)
        grow = dict(top=r0 > 0 and moved[1].any(), bottom=r1 < H and moved[-2].any(),
                    left=c0 > 0 and moved[:, 1].any(), right=c1 < W and moved[:, -2].any())
        if not any(grow.values()):
            Tn[sl] = T_sub
            break
        grown += 1
        r0 = 0 if grow["top"] else r0                  # a shadow runs on to the edge: grow there at once
        r1 = H if grow["bottom"] else r1
        c0 = 0 if grow["left"] else c0
        c1 = W if grow["right"] else c1
    return jnp.asarray(Tn), dict(box=(r0, r1, c0, c1), rounds=rounds, grown=grown, cells=(r1 - r0) * (c1 - c0),
                                 stages=stages)


def _shadow_box(rr, cc, goals, h, shape, margin, spread=0.35):
    """Box around the changed cells and their shadow as seen from the nearest goal (straight rays
    from the goal through the change's corners, on to the grid edge, widened by ±`spread` rad for
    the first-order scheme's spreading dependence): where cells depending on the change lie in
    near-uniform cost. The growth loop of `replan` corrects a wrong guess."""
    H, W = shape
    corners = np.array([[rr.min(), cc.min()], [rr.min(), cc.max()], [rr.max(), cc.min()], [rr.max(), cc.max()]], float)
    g = np.array([(y / h, x / h) for x, y in goals])
    g = g[np.argmin(np.hypot(*(g - corners.mean(0)).T))]
    pts = [corners]
    for p, a in ((p, a) for p in corners for a in (-spread, 0.0, spread)):
        d0 = p - g
        d = np.array([np.cos(a) * d0[0] - np.sin(a) * d0[1], np.sin(a) * d0[0] + np.cos(a) * d0[1]])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.min([((H - 1) - p[0]) / d[0] if d[0] > 0 else (-p[0] / d[0] if d[0] < 0 else np.inf),
                        ((W - 1) - p[1]) / d[1] if d[1] > 0 else (-p[1] / d[1] if d[1] < 0 else np.inf)])
        if np.isfinite(t):
            pts.append((p + t * d)[None])
    P = np.concatenate(pts)
    return (max(0, int(P[:, 0].min()) - margin), min(H, int(np.ceil(P[:, 0].max())) + 1 + margin),
            max(0, int(P[:, 1].min()) - margin), min(W, int(np.ceil(P[:, 1].max())) + 1 + margin))


def _close(a, b, tol):
    fa, fb = np.isfinite(a), np.isfinite(b)
    both = fa & fb
    out = fa == fb
    out[both] = np.abs(a[both] - b[both]) <= 10 * tol * (1 + np.abs(b[both]))
    return out
