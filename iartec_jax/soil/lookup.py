"""PTP lookup tables λ(N) (thesis §8.2.6, Fig 4.8, Eq 4.27); their fit files are `soil.soilfit`.

Quantisation (Eq 4.27): a cell holding N particles beneath a foot has been compacted by N − 1
cells of height h_z, so λ(N) = p((N − 1) h_z) with p the fitted pressure–sinkage curve.
The curve is fitted to the loading branch of a penetration log by least squares over the object's
true footprint (each footprint point sinks by its own local depth).
Units: m, Pa, N.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.optimize

from iartec_jax.soil.objects import Shape, underside

Z_REF = 0.02  # reference sinkage of the normalised Bekker form [m]


def code_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("iartec-jax")
    except PackageNotFoundError:  # pragma: no cover
        return "unknown"


def quantise(p_ref, n, hz, n_levels: int) -> np.ndarray:
    """λ(N) = p_ref ((N − 1) h_z / Z_REF)^n for N = 0 … n_levels − 1 (0 for N ≤ 1) [Pa] (Eq 4.27)."""
    N = np.arange(n_levels, dtype=float)
    z = np.maximum(N - 1.0, 0.0) * hz
    return p_ref * (z / Z_REF) ** n


def footprint_force(shape: Shape, depth, p_ref, n, h=1e-3) -> np.ndarray:
    """Normal force [N] of a pressure law p = p_ref (δ/Z_REF)^n integrated over the footprint, each
    point at its local sinkage δ, for lowest-point depths `depth` (array) [m], virgin loading."""
    r = shape.half_extent_xy
    g = np.arange(-r, r + h, h)
    X, Y = np.meshgrid(g, g, indexing="ij")
    u = underside(shape, X, Y)
    u = u[np.isfinite(u)]
    d = np.maximum(np.asarray(depth, float)[:, None] - u[None, :], 0.0)
    return (p_ref * (d / Z_REF) ** n).sum(axis=1) * h * h


def loading_branch(z, fz):
    """Indices of virgin-loading samples: depth at a new maximum and positive force."""
    depth = -np.asarray(z, float)
    run_max = np.maximum.accumulate(depth)
    return np.nonzero((depth >= run_max - 1e-9) & (depth > 1e-4) & (np.asarray(fz) > 0))[0]


def fit_curve(shape: Shape, z, fz):
    """Fit p_ref [Pa] and n to the loading branch of a log (least squares in relative force).

    Returns dict(p_ref, n, nrmse) — nrmse over the loading samples, relative to their range.
    """
    idx = loading_branch(z, fz)
    if idx.size < 5:
        raise ValueError("log has fewer than 5 loading samples below the surface; cannot fit a curve")
    idx = idx[np.linspace(0, idx.size - 1, min(idx.size, 80)).round().astype(int)]
    depth, f = -np.asarray(z)[idx], np.asarray(fz)[idx]
    scale = max(f.max() - f.min(), 1e-9)

    def res(th):
        return (footprint_force(shape, depth, math.exp(th[0]), th[1]) - f) / scale

    sol = scipy.optimize.least_squares(res, x0=[math.log(2e4), 1.0], bounds=([0.0, 0.1], [30.0, 2.5]))
    return dict(p_ref=float(math.exp(sol.x[0])), n=float(sol.x[1]), nrmse=float(np.sqrt(np.mean(sol.fun**2))))
