"""Path following for a unicycle (thesis §7.6–7.8): the path frame, the chained form, the
proportional input-scaling law and its integral variant, with pure pursuit and Stanley as baselines
in the same interface. Lengths [m], angles [rad], speeds [m/s], turn rates [rad/s].

Unicycle (Eq 7.22): ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω. Path frame (7.23): s the arc length of the
projection onto the path, d the signed lateral offset (left +), θ_e = θ − θ_path(s), c(s) the
curvature: ṡ = v cos θ_e / (1 − d c), ḋ = v sin θ_e, θ̇_e = ω − c ṡ.
Chained form (7.24–7.26): z1 = s, z2 = d, z3 = (1 − d c) tan θ_e, u1 = ṡ, u2 = ż3, so ż2 = u1 z3.
Input scaling (7.27): u2 = −k2 u1 z2 − k3 |u1| z3 — along s, z2'' + k3 z2' + k2 z2 = 0, so d decays
exponentially in distance travelled, whatever the speed. Stable for k2, k3 > 0 (7.28; as read
here, with the region where the transform holds: |θ_e| < π/2, 1 − d c > 0 along the way).
Integral variant (7.29–7.30): z0' = z2, u2 = −u1 (k1 z0 + k2 z2) − k3 |u1| z3; stable when
k1, k2, k3 > 0 and k2 k3 > k1 (7.31, Routh–Hurwitz of λ³ + k3 λ² + k2 λ + k1). z0 integrates
only while |d| < i_band (conditional integration: no wind-up during a large initial offset).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

CONTROLLERS = ("input-scaling", "pi", "pure-pursuit", "stanley")


class Path(NamedTuple):
    """A polyline path: points (N, 2) [m], arc length at each point (N,), segment headings (N−1,),
    curvature at each point (N,) [1/m]."""

    pts: jax.Array
    s: jax.Array
    heading: jax.Array
    curv: jax.Array


class Gains(NamedTuple):
    k1: float = 0.15           # integral gain [1/m³] (pi only; with k2 = 1, k3 = 2 a near-double real root)
    k2: float = 1.0            # [1/m²]
    k3: float = 2.0            # [1/m]  (k3² = 4 k2: critically damped in s)
    lookahead: float = 0.5     # pure pursuit [m]
    k_stanley: float = 2.0     # Stanley cross-track gain [1/s]
    k_heading: float = 2.0     # Stanley heading gain [1/s]
    v: float = 0.2             # forward speed command [m/s]
    v_max: float = 0.5
    w_max: float = 1.5         # turn-rate saturation [rad/s]
    te_max: float = 1.2        # |θ_e| beyond which the chained-form laws first realign [rad]
    i_band: float = 0.1        # the integral law integrates d only while |d| < i_band [m] (anti-windup)


def resample(points, ds: float | None, smooth: int = 0, n: int | None = None) -> np.ndarray:
    """Polyline resampled at arc-length spacing ds [m] (or at exactly n evenly spaced points), then
    (smooth > 0) its interior points averaged over ±smooth neighbours (ends kept): removes the grid
    steps of an extracted path."""
    p = np.asarray(points, np.float64)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(p, axis=0).T))]
    keep = np.r_[True, np.diff(s) > 1e-12]
    p, s = p[keep], s[keep]
    n = max(2, int(np.ceil(s[-1] / ds)) + 1) if n is None else int(n)
    t = np.linspace(0.0, s[-1], n)
    q = np.c_[np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])]
    if smooth > 0 and n > 2 * smooth + 2:
        k = np.ones(2 * smooth + 1) / (2 * smooth + 1)
        pad = np.pad(q, ((smooth, smooth), (0, 0)), mode="reflect", reflect_type="odd")
        q[1:-1] = np.c_[np.convolve(pad[:, 0], k, "valid"), np.convolve(pad[:, 1], k, "valid")][1:-1]
    return q


def make_path(points, smooth: int = 0) -> Path:
    """Path from a polyline (N ≥ 2, 2) [m]; duplicate points are dropped; curvature from heading
    changes per arc length (optionally averaged over ±smooth vertices)."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
        raise ValueError("path: expected at least 2 finite (x, y) points")
    keep = np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-9]
    p = p[keep]
    if len(p) < 2:
        raise ValueError("path: all points coincide")
    seg = np.diff(p, axis=0)
    ls = np.hypot(*seg.T)
    s = np.r_[0.0, np.cumsum(ls)]
    hd = np.unwrap(np.arctan2(seg[:, 1], seg[:, 0]))
    c = np.zeros(len(p))
    if len(p) > 2:
        c[1:-1] = np.diff(hd) / (0.5 * (ls[1:] + ls[:-1]))
        c[0], c[-1] = c[1], c[-2]
    if smooth > 0:
        k = np.ones(2 * smooth + 1) / (2 * smooth + 1)
        c = np.convolve(np.pad(c, smooth, mode="edge"), k, mode="valid")
    f = lambda a: jnp.asarray(a, jnp.float32)      # noqa: E731
    return Path(f(p), f(s), f(hd), f(c))


def project(path: Path, xy):
    """(s, d, θ_path, c, c') of the nearest point of the path to xy (2,)."""
    a, b = path.pts[:-1], path.pts[1:]
    ab = b - a
    L2 = jnp.sum(ab * ab, 1)
    t = jnp.clip(jnp.sum((xy - a) * ab, 1) / L2, 0.0, 1.0)
    q = a + t[:, None] * ab
    dist2 = jnp.sum((xy - q) ** 2, 1)
    k = jnp.argmin(dist2)
    L = jnp.sqrt(L2[k])
    s = path.s[k] + t[k] * L
    th = path.heading[k]
    r = xy - q[k]
    d = jnp.cos(th) * r[1] - jnp.sin(th) * r[0]
    c = path.curv[k] + t[k] * (path.curv[k + 1] - path.curv[k])
    dc = (path.curv[k + 1] - path.curv[k]) / L
    return s, d, th, c, dc


def point_at(path: Path, s):
    """Point (2,) on the path at arc length s (clipped to the ends)."""
    s = jnp.clip(s, 0.0, path.s[-1])
    k = jnp.clip(jnp.searchsorted(path.s, s) - 1, 0, path.s.shape[0] - 2)
    t = (s - path.s[k]) / (path.s[k + 1] - path.s[k])
    return path.pts[k] + t * (path.pts[k + 1] - path.pts[k])


def wrap(a):
    return (a + jnp.pi) % (2 * jnp.pi) - jnp.pi


def command(name: str, g: Gains, path: Path, state, z0):
    """(v, ω, ż0 factor) of controller `name` at unicycle state (x, y, θ); z0 the integral state."""
    x, y, th = state
    s, d, thp, c, dc = project(path, jnp.stack([x, y]))
    te = wrap(th - thp)
    v = jnp.clip(g.v, -g.v_max, g.v_max)
    v = jnp.where(s >= path.s[-1] - 1e-3, 0.0, v)              # stop at the path's end
    if name in ("input-scaling", "pi"):
        # outside the chained form's domain (|θ_e| near π/2, 1 − dc ≤ 0): turn toward the path
        # direction first, slowing down (not part of the law; the law resumes inside it)
        align = (jnp.abs(te) > g.te_max) | (1.0 - d * c < 0.2)
        v = jnp.where(align, v * jnp.maximum(jnp.cos(te), 0.0), v)
        one_dc = jnp.maximum(1.0 - d * c, 1e-3)
        ce = jnp.cos(te)
        u1 = v * ce / one_dc
        z3 = one_dc * jnp.tan(jnp.clip(te, -1.5, 1.5))
        u2 = -g.k2 * u1 * d - g.k3 * jnp.abs(u1) * z3
        if name == "pi":
            u2 = u2 - g.k1 * u1 * z0
        ddot = v * jnp.sin(te)
        te_dot = (u2 + (ddot * c + d * dc * u1) * jnp.tan(jnp.clip(te, -1.5, 1.5))) * ce * ce / one_dc
        w = jnp.where(align, -g.k_heading * te + c * v, te_dot + c * u1)
        zdot = jnp.where(align | (jnp.abs(d) > g.i_band), 0.0, u1 * d)     # conditional integration (anti-windup)
    elif name == "pure-pursuit":
        tgt = point_at(path, s + g.lookahead)
        alpha = wrap(jnp.arctan2(tgt[1] - y, tgt[0] - x) - th)
        ld = jnp.maximum(jnp.hypot(tgt[0] - x, tgt[1] - y), 1e-3)
        w = v * 2.0 * jnp.sin(alpha) / ld
        zdot = 0.0
    elif name == "stanley":
        w = g.k_heading * wrap(-te - jnp.arctan2(g.k_stanley * d, jnp.abs(v) + 1e-3)) + c * v
        zdot = 0.0
    else:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    return v, jnp.clip(w, -g.w_max, g.w_max), zdot, (s, d, te)


def simulate(name: str, g: Gains, path: Path, start, dt: float = 0.02, steps: int = 2000):
    """Closed-loop unicycle run from start (x, y, θ): dict of (steps,) arrays t, x, y, θ, v, ω, s,
    d, θ_e. RK2 (midpoint) integration, zero-order hold on the commands. jit/vmap-able over start."""
    def f(st, v, w):
        return jnp.stack([v * jnp.cos(st[2]), v * jnp.sin(st[2]), w])

    def step(carry, _):
        st, z0 = carry
        v, w, zdot, (s, d, te) = command(name, g, path, st, z0)
        mid = st + 0.5 * dt * f(st, v, w)
        st2 = st + dt * f(mid, v, w)
        return (st2, z0 + dt * zdot), jnp.stack([st[0], st[1], st[2], v, w, s, d, te])

    _, out = jax.lax.scan(step, (jnp.asarray(start, jnp.float32), jnp.float32(0.0)), None, length=steps)
    keys = ("x", "y", "theta", "v", "omega", "s", "d", "theta_e")
    res = {k: out[:, i] for i, k in enumerate(keys)}
    res["t"] = jnp.arange(steps) * dt
    return res


def metrics(res, tol: float = 0.01) -> dict:
    """Final and max |d| [m], convergence distance [m] (travelled until |d| stays < tol), overshoot
    [m] (largest |d| on the far side of the path after the first crossing)."""
    d = np.asarray(res["d"])
    v = np.asarray(res["v"])
    dist = np.r_[0.0, np.cumsum(np.abs(v[:-1]) * np.diff(np.asarray(res["t"])))]
    bad = np.nonzero(np.abs(d) >= tol)[0]
    conv = None if (len(bad) and bad[-1] == len(d) - 1) else float(dist[bad[-1] + 1] if len(bad) else 0.0)
    sgn = np.sign(d[0]) if d[0] != 0 else 1.0
    crossed = np.nonzero(np.sign(d) == -sgn)[0]
    over = float(np.max(np.abs(d[crossed]))) if len(crossed) else 0.0
    return dict(final_d=float(abs(d[-1])), max_d=float(np.max(np.abs(d))), converged_after=conv,
                overshoot=over, max_v=float(np.max(np.abs(v))), max_omega=float(np.max(np.abs(res["omega"]))))


def stable_gains(g: Gains, integral: bool = False) -> bool:
    """Eq 7.28 (k2, k3 > 0) or, for the integral law, Eq 7.31 (k1, k2, k3 > 0 and k2 k3 > k1)."""
    ok = g.k2 > 0 and g.k3 > 0
    return bool(ok and g.k1 > 0 and g.k2 * g.k3 > g.k1) if integral else bool(ok)


def in_region(d0: float, te0: float, g: Gains, c_max: float) -> bool:
    """Whether a start (d0, θ_e0) lies in the region where the input-scaling law is guaranteed to
    converge, as read here: |θ_e0| < π/2 and the linear solution z2(s) of z2'' + k3 z2' + k2 z2 = 0
    from (d0, tan θ_e0) keeps |d| c_max < 1 (the chained transform valid all the way)."""
    if not abs(te0) < np.pi / 2:
        return False
    z3 = np.tan(te0)
    lam = np.roots([1.0, g.k3, g.k2])
    s = np.linspace(0, 50.0 / max(g.k3, 1e-6), 4000)
    if np.iscomplexobj(lam) and abs(lam[0].imag) > 1e-12 or abs(lam[0] - lam[1]) > 1e-9:
        A = np.array([[1, 1], lam], complex)
        a = np.linalg.solve(A, [d0, z3])
        z = np.real(a[0] * np.exp(lam[0] * s) + a[1] * np.exp(lam[1] * s))
    else:
        r = lam[0].real
        z = (d0 + (z3 - r * d0) * s) * np.exp(r * s)
    return bool(np.max(np.abs(z)) * c_max < 1.0)


def follow_polyline(name: str, g: Gains, points, start, dt: float = 0.02, smooth: int = 0, margin: float = 1.5):
    """Follow a polyline (n, 2) [m] from start (x, y, θ) with controller `name` at speed g.v [m/s]:
    the path (resampled at its median spacing and smoothed over `smooth` points when smooth > 0),
    a step budget of `margin` × (path length + distance to its first point) / v plus 100 steps of
    dt [s]. Returns (simulate's dict as numpy, metrics, steps). ValueError for a degenerate path."""
    pts = np.asarray(points, float)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    ds = float(np.median(seg[seg > 0])) if (seg > 0).any() else 1.0
    P = make_path(resample(pts, ds, smooth=smooth) if smooth else pts)
    L = float(np.sum(seg)) + float(np.hypot(start[0] - pts[0, 0], start[1] - pts[0, 1]))
    steps = int(np.ceil(margin * L / g.v / dt)) + 100
    res = jax.jit(lambda s: simulate(name, g, P, s, dt, steps))(np.asarray(start, np.float32))
    res = {k: np.asarray(v) for k, v in res.items()}
    return res, metrics(res), steps
