"""What a mission's runs did, measured on the true map: walked length, the share of it on each
terrain, the α–β condition of the scenario (thesis §7.4, Eq 7.20) and the route each run took, the
remote map's accuracy and the agreement of remote and local classes. Units: m.

α–β for a mission world: D = |goal − start|; the line terrain is the true class covering most of
the straight segment start → goal; the better terrain is the class with the largest Λ above the
line terrain's among the world's classes; a = the shortest distance from the segment to ground of
the better terrain; β = D/a, α = Λ_better/Λ_line; the condition prefers the alternative iff
α > (β² + 4)/(β² − 4) (`plan.alpha_beta`). A run took the alternative when at least
`ALT_SHARE` of its walked length lies on the better terrain.
"""
from __future__ import annotations

import numpy as np

from iartec_jax.mission.grid import world_class_at
from iartec_jax.plan import alpha_beta

ALT_SHARE = 0.25


def smooth_track(xy, window: int) -> np.ndarray:
    """The body track (n, 2) averaged over a moving window of `window` samples (one gait cycle):
    the gait's side-to-side sway removed, start and end points kept."""
    p = np.asarray(xy, np.float64)
    if window <= 1 or len(p) <= window:
        return p
    k = np.ones(window) / window
    pad = np.pad(p, ((window // 2, window - 1 - window // 2), (0, 0)), mode="edge")
    q = np.c_[np.convolve(pad[:, 0], k, "valid"), np.convolve(pad[:, 1], k, "valid")]
    q[0], q[-1] = p[0], p[-1]
    return q


def path_length(xy) -> float:
    """Length [m] of a polyline (n, 2)."""
    p = np.asarray(xy, np.float64)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


def fraction_on(world, names, xy) -> dict:
    """{class name: share of the walked length (segment midpoints on the true map)}."""
    p = np.asarray(xy, np.float64)[:, :2]
    if len(p) < 2:
        return {n: 0.0 for n in names}
    seg = np.hypot(*np.diff(p, axis=0).T)
    cls = world_class_at(world, 0.5 * (p[1:] + p[:-1]))
    tot = max(seg.sum(), 1e-12)
    return {n: float(seg[cls == i].sum() / tot) for i, n in enumerate(names)}


def _segment_distance(pts, a, b):
    ab = b - a
    t = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.hypot(*(pts - (a + t[:, None] * ab)).T)


def alpha_beta_of(world, names, start, goal, lam: dict, step: float = 0.02) -> dict:
    """The α–β condition of a mission world under Λ per class name (see the module docstring).
    Returns dict(line, better, D, a, alpha, beta, alpha_star, condition) — condition None (and
    better None) when no class with a higher Λ than the line terrain's lies in the world."""
    s, g = np.asarray(start[:2], np.float64), np.asarray(goal, np.float64)
    D = float(np.hypot(*(g - s)))
    along = s + np.linspace(0, 1, max(int(D / step), 2))[:, None] * (g - s)
    line_cls = np.bincount(world_class_at(world, along), minlength=len(names))
    line = names[int(np.argmax(line_cls))]
    cm = np.asarray(world.classes)
    c = float(world.cell)
    ox, oy = (float(v) for v in np.asarray(world.origin))
    ys, xs = np.mgrid[0:int(round(cm.shape[0] * c / step)), 0:int(round(cm.shape[1] * c / step))]
    pts = np.stack([ox + (xs.ravel() + 0.5) * step, oy + (ys.ravel() + 0.5) * step], 1)
    cls = world_class_at(world, pts)
    lam_line = lam.get(line)
    cand = [(lam[n], n) for i, n in enumerate(names) if n in lam and lam_line is not None and lam[n] > lam_line
            and np.any(cls == i)]
    out = dict(line=line, better=None, D=D, a=None, alpha=None, beta=None, alpha_star=None, condition=None)
    if not cand:
        return out
    lb, better = max(cand)
    a = float(_segment_distance(pts[cls == names.index(better)], s, g).min())
    beta = D / max(a, 1e-9)
    alpha = lb / lam_line if lam_line > 0 else float("inf")
    star = float(alpha_beta.threshold(beta))
    out.update(better=better, a=a, alpha=float(alpha), beta=float(beta), alpha_star=star,
               condition="alternative" if alpha > star else "direct")
    return out


def route_of(fractions: dict, better) -> str:
    """'alternative' when ≥ ALT_SHARE of the walked length is on the better terrain, else 'direct'."""
    if better is None:
        return "direct"
    return "alternative" if fractions.get(better, 0.0) >= ALT_SHARE else "direct"


def map_accuracy(map_classes, true_classes, visual_classes, names) -> tuple[float | None, int]:
    """(share of seen cells whose remote class name is the true class name, number of seen cells)."""
    seen = np.asarray(map_classes) >= 0
    if not seen.any():
        return None, 0
    pred = np.asarray(visual_classes, object)[np.asarray(map_classes)[seen]]
    true = np.asarray(names, object)[np.asarray(true_classes)[seen]]
    return float(np.mean(pred == true)), int(seen.sum())
