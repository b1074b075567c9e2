"""Exact travel costs for verifying eikonal solvers (numpy; lengths [m], slowness [cost/m]).

- `point_uniform`: a point source in uniform slowness s: T = s·|x − x0|.
- `refraction`: a point source in a half-plane of slowness s1 below a straight horizontal interface
  y = y_i, slowness s2 ≥ s1 above it. Receivers on the source's side: direct ray s1·|x − x0|
  (with s2 ≥ s1 no path through the other medium is shorter). Receivers beyond it: the refracted
  ray, min over the crossing point p of s1·|x0 − p| + s2·|p − x| (Snell's law
  s1 sin θ1 = s2 sin θ2), found by bisection on the derivative of the convex 1-D cost.
"""
from __future__ import annotations

import numpy as np


def point_uniform(X, Y, x0, y0, s: float = 1.0):
    return s * np.hypot(np.asarray(X) - x0, np.asarray(Y) - y0)


def refraction(X, Y, x0, y0, y_i, s1: float, s2: float, iterations: int = 60):
    """Exact T at points (X, Y) for a source (x0, y0) with y0 < y_i, slowness s1 for y < y_i and
    s2 ≥ s1 for y ≥ y_i."""
    if not y0 < y_i or s2 < s1:
        raise ValueError("refraction: needs y0 < y_i and s2 ≥ s1 (no head waves)")
    X, Y = np.broadcast_arrays(np.asarray(X, np.float64), np.asarray(Y, np.float64))
    a = y_i - y0                                   # source depth below the interface
    b = np.maximum(Y - y_i, 0.0)                   # receiver height above it
    D = X - x0
    lo, hi = np.minimum(0.0, D), np.maximum(0.0, D)
    for _ in range(iterations):                    # bisection on f'(p), f(p) = s1·√(a²+p²) + s2·√(b²+(D−p)²)
        p = 0.5 * (lo + hi)
        g = s1 * p / np.hypot(a, p) - s2 * (D - p) / np.maximum(np.hypot(b, D - p), 1e-300)
        lo, hi = np.where(g < 0, p, lo), np.where(g < 0, hi, p)
    p = 0.5 * (lo + hi)
    t_ref = s1 * np.hypot(a, p) + s2 * np.hypot(b, D - p)
    return np.where(Y < y_i, s1 * np.hypot(X - x0, Y - y0), t_ref)


def linear_velocity(X, Y, x0, y0, v0: float, g: float):
    """Exact T at points (X, Y) from a source (x0, y0) in a medium of speed v(y) = v0 + g·(y − y0)
    [m/cost] (slowness 1/v), v > 0 on the domain: rays are circular arcs and
    T = arccosh(1 + g²·|x − x0|² / (2·v(y0)·v(y))) / g (g ≠ 0; g → 0 gives |x − x0| / v0)."""
    X, Y = np.broadcast_arrays(np.asarray(X, np.float64), np.asarray(Y, np.float64))
    v = v0 + g * (Y - y0)
    if (v <= 0).any():
        raise ValueError("linear_velocity: v(y) must stay positive on the domain")
    r2 = (X - x0) ** 2 + (Y - y0) ** 2
    if g == 0:
        return np.sqrt(r2) / v0
    return np.arccosh(1.0 + g * g * r2 / (2.0 * v0 * v)) / abs(g)
