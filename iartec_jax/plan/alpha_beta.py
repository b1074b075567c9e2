"""The α–β rule (thesis §7.4, Eq 7.15–7.21): when does a terrain-aware planner leave the straight
line for a detour over better terrain?

Geometry (Fig 7.3, as reconstructed here): start S and goal G a distance D apart on terrain of cost
α per metre (relative to the better terrain, α = J_worse/J_better = Λ_better/Λ_worse ≥ 1); better
terrain (cost 1) begins at distance a from the line SG, on one side, parallel to it. β = D/a.
- direct route: cost α·D;
- alternative: to the better terrain, along it, back — cheapest when the legs leave at the critical
  angle (Snell: sin θ = 1/α from the normal), cost D + 2a·√(α² − 1).
The alternative is cheaper iff α > (β² + 4)/(β² − 4) with β > 2 (for β ≤ 2 the direct route always
wins): from α·D = D + 2a√(α² − 1) ⇔ (α − 1)β² = 4(α + 1).

`planner_route` builds that geometry on a grid and asks the planner (navigation function + path
extraction) which route it takes, to verify the rule (tests, and `experiments/` for figures).
Lengths [m], costs per metre.
"""
from __future__ import annotations

import numpy as np

from iartec_jax.plan import navfn, path


def threshold(beta):
    """α*(β) = (β² + 4)/(β² − 4) for β > 2, inf for β ≤ 2 (Eq 7.20)."""
    b = np.asarray(beta, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b > 2, (b * b + 4) / np.where(b > 2, b * b - 4, 1.0), np.inf)


def prefers_alternative(alpha, beta):
    """True where the detour over the better terrain is cheaper than the straight line."""
    return np.asarray(alpha) > threshold(beta)


def direct_cost(alpha, D):
    return np.asarray(alpha) * D


def alternative_cost(alpha, D, a):
    """Cheapest route that touches the better terrain: D + 2a√(α² − 1) with the legs at the critical
    angle when they fit (D ≥ 2a/√(α² − 1)); otherwise the two legs meet on its edge,
    2α√((D/2)² + a²) (then never cheaper than the direct route)."""
    al = np.asarray(alpha, np.float64)
    r = np.sqrt(np.maximum(al * al - 1, 0.0))
    with np.errstate(divide="ignore"):
        fits = D * r >= 2 * a
    return np.where(fits, D + 2 * a * r, 2 * al * np.hypot(D / 2, a))


def geometry(alpha: float, beta: float, D_cells: int = 96, margin: int = 12, h: float = 1.0):
    """(cost grid, start (x, y), goal (x, y), a [m]) of the Fig 7.3 layout: start and goal on row
    `margin`, D_cells apart; rows whose centre lies beyond a = D/β from that line (toward larger
    y) are the better terrain (cost 1), the rest cost α. The grid shape and the goal do not depend
    on (α, β) (one compile for any number of draws); β ≤ 2·D_cells/(H − margin) keeps a in the grid."""
    H = margin + D_cells + margin
    W = D_cells + 2 * margin
    a = D_cells / beta
    y = np.arange(H)[:, None] - margin
    J = np.where(y >= a, 1.0, float(alpha)) * np.ones((1, W))
    return J, (margin * h, margin * h), ((margin + D_cells) * h, margin * h), a * h


def planner_route(alpha: float, beta: float, D_cells: int = 96, margin: int = 12) -> str:
    """"direct" or "alternative": whether the planner's path from start to goal reaches the better
    terrain (comes within half a cell of it)."""
    J, start, goal, a = geometry(alpha, beta, D_cells, margin)
    T = navfn.navigation(J, goal, 1.0)
    P = path.extract(T, start, goal, 1.0)
    return "alternative" if np.max(P[:, 1] - margin) >= a - 0.5 else "direct"
