"""Built-in soil table (published Bekker–Wong values) and loading of user soil files.

Values are in SI units. Bekker parameters for the terrestrial soils are the classic values of
J.Y. Wong, *Theory of Ground Vehicles* (Table 2.3, after the Land Locomotion Laboratory and WES
measurements), as reproduced in the SCM terrain demos of Project Chrono; the lunar nominal soil is
the Apollo-era nominal set (Bekker; Wong). Where a source gives no Janosi modulus K, unit weight
gamma or elastic unloading stiffness k_e, the entry's ``placeholders`` lists those fields: their
values are typical magnitudes chosen by this project, not measurements.
"""
from __future__ import annotations

import math
from pathlib import Path

import jax.numpy as jnp

from iartec_jax.io import read_json
from iartec_jax.soil.bekker import BekkerSoil

_DEG = math.pi / 180.0

#: name -> dict(fields in SI, source, placeholders)
SOILS: dict[str, dict] = {
    "dry_sand": dict(
        k_c=0.99e3, k_phi=1528.43e3, n=1.1, c=1.04e3, phi=28.0 * _DEG, K=0.01, gamma=15.7e3, k_e=2e8,
        source="Wong, Theory of Ground Vehicles, Table 2.3 (LLL dry sand); as in Chrono SCM demos",
        placeholders=["K", "gamma", "k_e"],
    ),
    "sandy_loam": dict(
        k_c=5.27e3, k_phi=1515.04e3, n=0.7, c=1.72e3, phi=29.0 * _DEG, K=0.025, gamma=16.0e3, k_e=2e8,
        source="Wong, Theory of Ground Vehicles, Table 2.3 (LLL sandy loam, 11% moisture)",
        placeholders=["K", "gamma", "k_e"],
    ),
    "clayey_soil": dict(
        k_c=13.19e3, k_phi=692.15e3, n=0.5, c=4.14e3, phi=13.0 * _DEG, K=0.006, gamma=17.0e3, k_e=2e8,
        source="Wong, Theory of Ground Vehicles, Table 2.3 (Thailand clayey soil, 38% moisture)",
        placeholders=["K", "gamma", "k_e"],
    ),
    "snow": dict(
        k_c=4.37e3, k_phi=196.72e3, n=1.6, c=1.03e3, phi=19.7 * _DEG, K=0.04, gamma=3.0e3, k_e=5e7,
        source="Wong, Theory of Ground Vehicles, Table 2.3 (snow, U.S.)",
        placeholders=["K", "gamma", "k_e"],
    ),
    "lete_sand": dict(
        k_c=102e3, k_phi=5301e3, n=0.79, c=1.3e3, phi=31.1 * _DEG, K=0.012, gamma=15.7e3, k_e=2e8,
        source="Wong, LETE sand (as used in planetary-rover terramechanics and Chrono SCM tests)",
        placeholders=["gamma", "k_e"],
    ),
    "lunar_nominal": dict(
        k_c=1.4e3, k_phi=820e3, n=1.0, c=0.17e3, phi=35.0 * _DEG, K=0.018, gamma=2.6e3, k_e=1e8,
        source="Apollo lunar nominal soil (Bekker; Wong), g_moon unit weight",
        placeholders=["k_e"],
    ),
}

FIELDS = ("k_c", "k_phi", "n", "c", "phi", "K", "gamma", "k_e")

#: physically sensible ranges used for validation and property tests (SI units)
RANGES = dict(
    k_c=(-1e5, 1e6), k_phi=(1e3, 1e8), n=(0.1, 2.0), c=(0.0, 1e5), phi=(0.0, 50 * _DEG),
    K=(1e-4, 0.2), gamma=(0.0, 3e4), k_e=(1e5, 1e10),
)


class SoilError(ValueError):
    """Raised for an unknown soil name or a malformed soil file (message names the field)."""


def soil_from_dict(d: dict, where: str = "soil") -> BekkerSoil:
    """Build a BekkerSoil from a dict of SI fields (`phi` in rad, or `phi_deg` in degrees)."""
    d = dict(d)
    if "phi" not in d and "phi_deg" in d:
        d["phi"] = float(d.pop("phi_deg")) * _DEG
    vals = {}
    for f in FIELDS:
        if f not in d:
            raise SoilError(f"{where}: missing field '{f}' (need {', '.join(FIELDS)})")
        try:
            v = float(d[f])
        except (TypeError, ValueError):
            raise SoilError(f"{where}: field '{f}' is not a number: {d[f]!r}") from None
        lo, hi = RANGES[f]
        if not math.isfinite(v) or not (lo <= v <= hi):
            raise SoilError(f"{where}: field '{f}'={v!r} outside the accepted range [{lo}, {hi}] (SI units)")
        vals[f] = jnp.asarray(v, dtype=jnp.float32)
    return BekkerSoil(**vals)


def get_soil(name_or_path: str) -> BekkerSoil:
    """A built-in soil by name (see SOILS) or a JSON file with the fields of BekkerSoil (SI)."""
    if name_or_path in SOILS:
        return soil_from_dict(SOILS[name_or_path], where=f"soil '{name_or_path}'")
    p = Path(name_or_path)
    if p.suffix.lower() == ".json" or p.exists():
        d = read_json(p, SoilError, "soil file")
        if not isinstance(d, dict):
            raise SoilError(f"{p}: expected a JSON object with soil fields")
        return soil_from_dict(d, where=str(p))
    raise SoilError(f"unknown soil '{name_or_path}' (built-in: {', '.join(SOILS)}; or a .json file)")


def write_soil(path, fields: dict, extra: dict | None = None) -> None:
    """A soil JSON file (atomically) that `get_soil` reads: the FIELDS in SI units, phi_deg beside
    phi for people, and `extra` (provenance) keys."""
    import json

    from iartec_jax.io import atomic_write_text

    soil_from_dict(fields, where="soil to write")          # the file must read back
    d = {f: float(fields[f]) for f in FIELDS}
    d["phi_deg"] = d["phi"] / _DEG
    atomic_write_text(path, json.dumps({**d, **(extra or {})}, indent=1))
