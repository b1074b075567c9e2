"""PTP lookup tables λ(N) (thesis §8.2.6, Fig 4.8, Eq 4.27) and their JSON files with provenance.

Quantisation (Eq 4.27): a cell holding N particles beneath a foot has been compacted by N − 1
cells of height h_z, so λ(N) = p((N − 1) h_z) with p the fitted pressure–sinkage curve.
The curve is fitted to the loading branch of a penetration log by least squares over the object's
true footprint (each footprint point sinks by its own local depth).
Units: m, Pa, N.
"""
from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

import numpy as np
import scipy.optimize

from iartec_jax.io import atomic_write_json, read_json
from iartec_jax.soil.objects import Shape, shape_from_dict, underside

FORMAT = "iartec-ptp-fit/1"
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


# ----------------------------------------------------------------------------------------------
# fit files
# ----------------------------------------------------------------------------------------------
class FitFileError(ValueError):
    """Malformed fit JSON; names the file and field."""


def save_fit(path, *, shape: Shape, h, table, params: dict, table_c=None, law: dict | None = None, soil: dict | None,
             logs: list[dict], errors: dict, method: str, smooth: bool) -> dict:
    """Write a fitted PTP model atomically as JSON: lookup tables λ_φ(N) [Pa] (`table_pa`) and,
    optionally, λ_c(N) [Pa·m] (`table_c_pa_m`, divided by the contact patch's diameter), parameters
    and provenance."""
    doc = {
        "format": FORMAT,
        "object": shape.to_dict(),
        "density": {"cell_size_m": [float(v) for v in h], "particles_per_m3": 1.0 / float(np.prod(h))},
        "form": "smooth" if smooth else "discrete",
        "table_pa": [float(v) for v in np.asarray(table)],
        "table_c_pa_m": None if table_c is None else [float(v) for v in np.asarray(table_c)],
        "params": {k: float(v) for k, v in params.items()},
        # the fitted pressure law λ(N, b) = (kphi_ref + kc_ref/b)((N − 1)h/Z_REF)^n: re-quantisable
        "law": None if law is None else {**{k: float(v) for k, v in law.items()}, "z_ref_m": Z_REF},
        "soil": soil,
        "provenance": {
            "logs": [{"path": lg["path"], "sha256": lg["sha256"], "rows": int(len(lg["t"]))} for lg in logs],
            "fit_error_nrmse": errors,
            "method": method,
            "code_version": code_version(),
            "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        },
    }
    atomic_write_json(path, doc)
    return doc


def load_fit(path) -> dict:
    """Read and validate a fit file; returns the document with `shape` (Shape) and `h` (tuple) added."""
    path = Path(path)
    doc = read_json(path, FitFileError, "fit file")
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise FitFileError(f"{path}: field 'format' must be '{FORMAT}'")
    for key in ("object", "density", "table_pa", "params"):
        if key not in doc:
            raise FitFileError(f"{path}: missing field '{key}'")
    shape = shape_from_dict(doc["object"], where=f"{path}: field 'object'")
    h = doc["density"].get("cell_size_m")
    if not (isinstance(h, list) and len(h) == 3 and all(isinstance(v, (int, float)) and v > 0 for v in h)):
        raise FitFileError(f"{path}: field 'density.cell_size_m' must be 3 positive numbers")
    table = doc["table_pa"]
    if not (isinstance(table, list) and len(table) >= 2 and all(isinstance(v, (int, float)) and math.isfinite(v)
                                                                 for v in table)):
        raise FitFileError(f"{path}: field 'table_pa' must be a list of ≥2 finite numbers")
    tc = doc.get("table_c_pa_m")
    if tc is not None and not (isinstance(tc, list) and len(tc) == len(table)
                               and all(isinstance(v, (int, float)) and math.isfinite(v) for v in tc)):
        raise FitFileError(f"{path}: field 'table_c_pa_m' must be null or {len(table)} finite numbers")
    for k in ("c", "tan_phi", "K", "B"):
        v = doc["params"].get(k)
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise FitFileError(f"{path}: field 'params.{k}' must be a finite number ≥ 0")
    law = doc.get("law")
    if law is not None:
        for k in ("kphi_ref", "kc_ref", "n"):
            if not isinstance(law, dict) or not isinstance(law.get(k), (int, float)) or not math.isfinite(law[k]):
                raise FitFileError(f"{path}: field 'law.{k}' must be a finite number")
        if abs(float(law.get("z_ref_m", Z_REF)) - Z_REF) > 1e-12:
            raise FitFileError(f"{path}: field 'law.z_ref_m' must be {Z_REF}")
        doc["law"] = {k: float(law[k]) for k in ("kphi_ref", "kc_ref", "n")}
    doc["shape"] = shape
    doc["h"] = tuple(float(v) for v in h)
    return doc
