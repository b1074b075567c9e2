"""Path extraction from a navigation function (thesis §7.2): gradient descent on T with bilinear
interpolation, from a start point to the goal.

Each step moves `step`·h [m] against the gradient of the bilinear interpolant of T in the current
cell. Where that step would not lower T (saddles, plateaus, the cell of the goal) or a corner of the
cell is an obstacle or unreachable, the path goes instead to the centre of the 8-neighbour with the
lowest T (discrete steepest descent, no corner cutting past obstacles; it always lowers T on a
navigation function), so the path never enters an obstacle cell and never stalls. It ends when within one cell of a goal; the
goal point is appended. Points are (x, y) [m], grid convention of `plan.eikonal`.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.plan.eikonal import cell_of

_NB = np.array([[-1, -1], [-1, 0], [-1, 1], [0, -1], [0, 1], [1, -1], [1, 0], [1, 1]])


def bilinear(T, p, h):
    """(value, gradient (2,), ok) of the bilinear interpolant of T at p = (x, y) [m] (planner frame; infinite
    corners count as 0); ok = all four corners finite."""
    H, W = T.shape
    x, y = p[0] / h, p[1] / h
    j0 = jnp.clip(jnp.floor(x), 0, W - 2).astype(jnp.int32)
    i0 = jnp.clip(jnp.floor(y), 0, H - 2).astype(jnp.int32)
    fx, fy = jnp.clip(x - j0, 0.0, 1.0), jnp.clip(y - i0, 0.0, 1.0)
    t00, t01, t10, t11 = T[i0, j0], T[i0, j0 + 1], T[i0 + 1, j0], T[i0 + 1, j0 + 1]
    ok = jnp.isfinite(t00) & jnp.isfinite(t01) & jnp.isfinite(t10) & jnp.isfinite(t11)
    z = lambda v: jnp.where(jnp.isfinite(v), v, 0.0)          # noqa: E731
    t00, t01, t10, t11 = z(t00), z(t01), z(t10), z(t11)
    val = (1 - fy) * ((1 - fx) * t00 + fx * t01) + fy * ((1 - fx) * t10 + fx * t11)
    gx = ((1 - fy) * (t01 - t00) + fy * (t11 - t10)) / h
    gy = ((1 - fx) * (t10 - t00) + fx * (t11 - t01)) / h
    return val, jnp.stack([gx, gy]), ok


def _lowest_neighbour(T, p, h):
    """Centre (x, y) [m] of the lowest-T cell among the nearest cell and its 8 neighbours."""
    H, W = T.shape
    i = jnp.clip(jnp.round(p[1] / h), 0, H - 1).astype(jnp.int32)
    j = jnp.clip(jnp.round(p[0] / h), 0, W - 1).astype(jnp.int32)
    nb = jnp.asarray(np.vstack([[0, 0], _NB]))
    ii, jj = jnp.clip(i + nb[:, 0], 0, H - 1), jnp.clip(j + nb[:, 1], 0, W - 1)
    v = T[ii, jj]
    # no corner cutting: a diagonal move needs both orthogonal cells it passes finite
    orth = jnp.isfinite(T[jnp.clip(i + nb[:, 0], 0, H - 1), j]) & jnp.isfinite(T[i, jnp.clip(j + nb[:, 1], 0, W - 1)])
    v = jnp.where(orth, v, jnp.inf)
    k = jnp.argmin(v)
    return jnp.stack([jj[k], ii[k]]).astype(jnp.float32) * h, v[k], T[i, j]


@functools.partial(jax.jit, static_argnames=("max_steps", "h", "step"))
def descend(T, start, goals, h: float, step: float = 0.5, max_steps: int = 4096):
    """(points (max_steps + 2, 2) [m], n_points, reached) of the descent from start (x, y) [m] on T
    (H, W) toward goal points (k, 2) [m]; points past n_points repeat the last one."""
    goals = jnp.asarray(goals, jnp.float32).reshape(-1, 2)
    start = jnp.asarray(start, jnp.float32)
    pts = jnp.zeros((max_steps + 2, 2), jnp.float32).at[0].set(start)

    def near_goal(p):
        d = jnp.sqrt(jnp.sum((goals - p) ** 2, 1))
        return jnp.min(d) <= h, goals[jnp.argmin(d)]

    def cond(c):
        p, k, pts, done = c
        return (k < max_steps) & ~done

    def body(c):
        p, k, pts, _ = c
        val, g, ok = bilinear(T, p, h)
        gn = jnp.sqrt(jnp.sum(g * g))
        q = p - step * h * g / jnp.where(gn > 0, gn, 1.0)
        vq, _, okq = bilinear(T, q, h)
        good = ok & okq & (gn > 1e-12) & (vq < val)
        centre, vbest, vhere = _lowest_neighbour(T, p, h)
        dn = jnp.sqrt(jnp.sum((centre - p) ** 2))
        q = jnp.where(good, q, centre)
        stuck = ~good & (dn < 1e-9) & ~(vbest < vhere)        # a local minimum that is not a goal
        pts = pts.at[k + 1].set(q)
        hit, _ = near_goal(q)
        return q, k + 1, pts, hit | stuck

    hit0, _ = near_goal(start)
    p, k, pts, _ = jax.lax.while_loop(cond, body, (start, jnp.int32(0), pts, hit0))
    reached, g = near_goal(p)
    pts = pts.at[k + 1].set(jnp.where(reached, g, p))
    n = k + 2
    idx = jnp.minimum(jnp.arange(max_steps + 2), n - 1)
    return pts[idx], n, reached


def extract(T, start, goal, h: float = 1.0, step: float = 0.5, max_steps: int | None = None) -> np.ndarray:
    """Path (n, 2) [m] from start (x, y) to the goal by descent on T. Raises ValueError when the
    start is outside the grid, in an obstacle, or cannot reach the goal (T = inf)."""
    T = jnp.asarray(T, jnp.float32)
    H, W = T.shape
    x, y = (float(v) for v in start)
    i, j = cell_of((x, y), (H, W), h, "start")
    if not np.isfinite(float(T[i, j])):
        raise ValueError(f"start ({x:g}, {y:g}) m is in an obstacle or cannot reach the goal (T = inf)")
    n_max = max_steps or int(8 * (H + W) / step)
    pts, n, reached = descend(T, jnp.array([x, y]), jnp.asarray(goal, jnp.float32), float(h), float(step), n_max)
    if not bool(reached):
        raise ValueError(f"path from ({x:g}, {y:g}) m did not reach the goal in {n_max} steps")
    return np.asarray(pts[: int(n)])


def length(path) -> float:
    """Length [m] of a polyline (n, 2)."""
    p = np.asarray(path, np.float64)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


class PathFileError(ValueError):
    """A path CSV that cannot be read; names the file and line."""


def write_path_csv(file, path) -> None:
    """A path (n, 2) [m] as CSV with header x,y (atomic): what `iartec plan solve --path-out` writes."""
    from iartec_jax.io import atomic_write_text

    atomic_write_text(file, "x,y\n" + "".join(f"{x:.6f},{y:.6f}\n" for x, y in np.asarray(path, float)))


def read_path_csv(file) -> np.ndarray:
    """The path (n ≥ 2, 2) [m] of a CSV with header x,y (extra columns ignored, blank lines
    skipped); PathFileError naming the file and line otherwise."""
    import csv

    try:
        with open(file, newline="") as f:
            rows = list(csv.reader(f))
    except OSError as e:
        raise PathFileError(f"{file}: cannot read ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise PathFileError(f"{file}: not a text file (expected CSV with header x,y)") from None
    if not rows or [c.strip() for c in rows[0][:2]] != ["x", "y"]:
        raise PathFileError(f"{file}: line 1: expected the header x,y")
    pts = []
    for k, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        try:
            x, y = float(r[0]), float(r[1])
        except (ValueError, IndexError):
            raise PathFileError(f"{file}: line {k}: expected two numbers x,y, got {','.join(r)!r}") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise PathFileError(f"{file}: line {k}: non-finite coordinate")
        pts.append((x, y))
    if len(pts) < 2:
        raise PathFileError(f"{file}: a path needs at least 2 points")
    return np.array(pts)
