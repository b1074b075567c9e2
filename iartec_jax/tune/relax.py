"""Relaxations that make the mission's discrete steps differentiable, each with a temperature τ
whose limit τ → 0 is the exact step the mission loop takes.

- `sharpen(p, τ)`: a class distribution raised to 1/τ and renormalised. τ = 1 leaves it as the
  classifier gave it (soft class assignment); τ → 0 is the arg-max class (the hard class lookup).
- `soft_lookup(P, grid, xy, τ)`: the class distribution "at a point": a Gaussian-weighted mix of
  the 3 × 3 cells around it, weights ∝ exp(−|xy − centre|² / (2 (τ h)²)). τ → 0 is the cell that
  contains the point (on a square grid the nearest centre is the containing cell's).
- `soft_path(T, start, goal, h, n, step, τ)`: the path of `plan.path.descend` (steps of step·h
  against the gradient of the bilinear interpolant of T, straight to the goal within one cell of
  it) for a fixed number of steps, the gradient averaged over a ring of radius τh around the point
  (9-point stencil): smooth in the point and in T for τ > 0; τ = 0 is the exact descent's main
  branch (its 8-neighbour fallback for plateaus is not relaxed: a path that needs it is reported).
- `path_of(points, n)`: a `plan.follow.Path` of n points evenly spaced by arc length along a
  polyline, in jnp (differentiable), for the path-following law.
All points in metres; planner frame for T (cell centres at (ix·h, iy·h)). A temperature may be a
traced value (one compilation for a whole annealing schedule); it then counts as positive.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.plan import follow
from iartec_jax.plan.path import bilinear
from iartec_jax.sim.world import is_exact, soft_cell_lookup

_RING = np.array([[0.0, 0.0]] + [[np.cos(a), np.sin(a)] for a in np.arange(8) * np.pi / 4])


def sharpen(p, tau: float):
    """p (…, C) class distribution → p^(1/τ) / Σ p^(1/τ) (τ > 0); τ = 0: one-hot of the arg-max."""
    p = jnp.asarray(p)
    if is_exact(tau):
        return jax.nn.one_hot(jnp.argmax(p, -1), p.shape[-1], dtype=p.dtype)
    logp = jnp.log(jnp.clip(p, 1e-12, 1.0)) / tau
    return jax.nn.softmax(logp, axis=-1)


def soft_lookup(P, origin, h: float, xy, tau: float):
    """Class distribution (C,) at world point xy (2,) [m] of the per-cell distributions P (H, W, C)
    on cells of h [m] from `origin` (x, y) [m]: `sim.world.soft_cell_lookup`."""
    return soft_cell_lookup(P, origin, h, xy, tau)


def _bilinear_grad(T, p, h):
    """Gradient (2,) of the bilinear interpolant of T at p (planner frame) [T/m]."""
    return bilinear(T, p, h)[1]


def soft_path(T, start, goal, h: float, n: int, step: float = 0.5, tau: float = 0.0):
    """(points (n + 1, 2), reached) of the relaxed descent on T (H, W) (finite everywhere) from
    start (2,) to goal (2,), planner frame [m]: n steps of step·h; a point within one cell h of the
    goal jumps to the goal and stays there. `reached`: the last point is the goal."""
    T = jnp.asarray(T)
    goal = jnp.asarray(goal, T.dtype)
    ring = jnp.asarray(_RING, T.dtype) * (tau * h)

    def grad_at(p):
        if is_exact(tau):
            return _bilinear_grad(T, p, h)
        return jnp.mean(jax.vmap(lambda o: _bilinear_grad(T, p + o, h))(ring), 0)

    def body(p, _):
        g = grad_at(p)
        u = -g / jnp.sqrt(jnp.sum(g * g) + 1e-18)
        to_goal = goal - p
        near = jnp.sum(to_goal**2) <= h * h
        q = jnp.where(near, goal, p + step * h * u)
        return q, q

    start = jnp.asarray(start, T.dtype)
    last, pts = jax.lax.scan(body, start, None, length=n)
    return jnp.concatenate([start[None], pts]), jnp.all(last == goal)


def path_of(points, n: int) -> follow.Path:
    """follow.Path of n points evenly spaced by arc length along the polyline points (k, 2) [m]
    (repeated points allowed, e.g. a soft path parked at its goal); jnp, differentiable."""
    p = jnp.asarray(points)
    seg = jnp.sqrt(jnp.sum(jnp.diff(p, axis=0) ** 2, 1) + 1e-12)
    s = jnp.concatenate([jnp.zeros(1, p.dtype), jnp.cumsum(seg)])
    t = jnp.linspace(0.0, 1.0, n, dtype=p.dtype) * s[-1]
    k = jnp.clip(jnp.searchsorted(s, t, side="right") - 1, 0, len(s) - 2)
    a = jnp.clip((t - s[k]) / (s[k + 1] - s[k]), 0.0, 1.0)
    q = p[k] + a[:, None] * (p[k + 1] - p[k])
    d = jnp.diff(q, axis=0)
    ls = jnp.sqrt(jnp.sum(d**2, 1) + 1e-12)
    hd = jnp.unwrap(jnp.arctan2(d[:, 1], d[:, 0] + 1e-12))
    c_in = jnp.diff(hd) / (0.5 * (ls[1:] + ls[:-1]))
    c = jnp.concatenate([c_in[:1], c_in, c_in[-1:]])
    c = jnp.convolve(jnp.pad(c, 2, mode="edge"), jnp.ones(5, p.dtype) / 5, mode="valid")   # as make_path(smooth=2)
    return follow.Path(q, jnp.concatenate([jnp.zeros(1, p.dtype), jnp.cumsum(ls)]), hd, c)
