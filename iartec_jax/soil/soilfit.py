"""A fitted soil (`iartec soil fit`): one typed object, its one file format, and its conversions to
the Bekker soil of the simulation and to the PTP parameters of any cell height.

    λ(N, b) = (kphi_ref + kc_ref/b) ((N − 1) h_z / Z_REF)^n      (the fitted pressure law, Eq 4.27)
    kphi_ref = k_phi Z_REF^n [Pa],  kc_ref = k_c Z_REF^n [Pa·m]   (Bekker's k_phi, k_c)

The law is the normalised Bekker law at Z_REF = 0.02 m (kphi_ref and kc_ref are pressures there,
far less correlated with n than k_phi and k_c); c [Pa], tan φ, Janosi K [m], bulldozing B [Pa/m]
(frictional) and B_c [Pa] (cohesive) and unloading stiffness k_e [Pa/m] complete the PTP model. A
fit by `table` has tables and no law.

Bulldozing is passive earth pressure on the submerged front of a dragged foot (Rankine; Wong,
*Theory of Ground Vehicles*, ch. 2): p(u) = B_c + B·u at depth u, so the resistance per unit
width is B_c·d + ½·B·d² at depth d. For a published soil B = γ K_p (`rankine_B`) and
B_c = 2 c √K_p (`rankine_Bc`), K_p = tan²(45° + φ/2); a fit fits B and takes B_c from its fitted
c and φ. Drags at two depths are needed to separate the linear part from the quadratic one (and
both from shear): with one depth c and B trade off.

Particle transport (soil.ptp, soil.transport): `params.transport` is the share of the particles a
dragged foot carries ahead onto the pile (held fixed by a fit, `soil fit --transport`), null for the
model without transport.

File (JSON, format iartec-ptp-fit/3): object, density (cell sizes [m]), form, table_pa (λ_φ(N)
[Pa]), table_c_pa_m (λ_c(N) [Pa·m] or null), params (c, tan_phi, K, B, B_c, k_e, transport),
law (or null), soil (the Bekker fields, or null), provenance (logs with sha256, fit errors,
method, code version, time). Version 2 files (no transport field) read with transport null,
version 1 (before the cohesive bulldozing term) also with B_c = 0 — the models they were fitted
with. `read_fit` is its one reader, `write_fit` its one writer. Units: SI.
"""
from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from iartec_jax.io import atomic_write_json, read_json
from iartec_jax.soil.lookup import Z_REF, code_version
from iartec_jax.soil.objects import Shape, shape_from_dict

FORMAT = "iartec-ptp-fit/3"
#: formats read_fit accepts (see the module docstring for what the older ones read as)
FORMATS = ("iartec-ptp-fit/1", "iartec-ptp-fit/2", FORMAT)
TABLE_MARGIN = 6          # λ levels kept beyond the deepest sinkage of the fitted logs
PARAMS = ("c", "tan_phi", "K", "B", "B_c", "k_e")


class FitFileError(ValueError):
    """Malformed fit JSON; names the file and field."""


class Law(NamedTuple):
    """The fitted pressure law: kphi_ref [Pa], kc_ref [Pa·m] (pressures at Z_REF sinkage), n."""

    kphi_ref: float
    kc_ref: float
    n: float


def law_of_bekker(k_c, k_phi, n) -> Law:
    """The Law of Bekker's k_c [Pa/m^(n−1)], k_phi [Pa/m^n], n (jnp or float: differentiable)."""
    zr = Z_REF ** n
    return Law(kphi_ref=k_phi * zr, kc_ref=k_c * zr, n=n)


def bekker_of_law(law: Law) -> dict:
    """Bekker's k_c, k_phi, n of a Law (inverse of law_of_bekker)."""
    zr = Z_REF ** law.n
    return dict(k_c=law.kc_ref / zr, k_phi=law.kphi_ref / zr, n=law.n)


def rankine_B(gamma, phi):
    """Bulldozing coefficient B = γ tan²(45° + φ/2) [Pa/m] (Rankine passive pressure per depth) of a
    soil's unit weight γ [N/m³] and friction angle φ [rad]: the PTP B of a published soil."""
    return gamma * jnp.tan(jnp.pi / 4 + phi / 2) ** 2


def rankine_Bc(c, tan_phi):
    """Cohesive bulldozing pressure B_c = 2 c √K_p = 2 c tan(45° + φ/2) [Pa] (Rankine passive
    pressure) of cohesion c [Pa] and tan φ; tan(45° + φ/2) = tan φ + sec φ."""
    return 2.0 * c * (tan_phi + jnp.sqrt(1.0 + tan_phi * tan_phi))


def with_bulldozing(p: dict) -> dict:
    """p with B_c: its own, else `rankine_Bc` of its c and tan_phi (fits fit B, not B_c)."""
    return p if "B_c" in p else {**p, "B_c": rankine_Bc(p["c"], p["tan_phi"])}


def n_levels_for(depth: float, h: float) -> int:
    """Table length for sinkages down to `depth` [m] at cell height h [m] (+ TABLE_MARGIN levels)."""
    return int(math.ceil(max(0.0, float(depth)) / h)) + TABLE_MARGIN


def quantise_law(law, hz, n_levels: int):
    """Tables (λ_φ [Pa], λ_c [Pa·m]) (n_levels,) of a law at cell height hz [m] (Eq 4.27), jnp and
    differentiable in the law: λ(N) = (kphi_ref, kc_ref) ((N − 1) h_z / Z_REF)^n, 0 for N ≤ 1."""
    N = jnp.arange(n_levels, dtype=jnp.float32)
    z = jnp.maximum(N - 1.0, 0.0) * hz
    shape_fn = jnp.where(z > 0, (jnp.where(z > 0, z, 1.0) / Z_REF) ** law.n, 0.0)
    return law.kphi_ref * shape_fn, law.kc_ref * shape_fn


def ptp_params_of(p: dict, hz, n_levels: int):
    """PTPParams of law-and-params values p (kphi_ref, kc_ref, n, c, tan_phi, K, B, k_e, and B_c,
    default `rankine_Bc`; jnp or float: differentiable), the law quantised to cell height hz [m]
    (Eq 4.27)."""
    from iartec_jax.soil.ptp import PTPParams

    p = with_bulldozing(p)
    tab, tab_c = quantise_law(Law(p["kphi_ref"], p["kc_ref"], p["n"]), hz, n_levels)
    return PTPParams(table=tab, table_c=tab_c, transport=transport_share(p.get("transport")), **{k: p[k] for k in PARAMS})


def transport_share(transport):
    """The particle-transport share of a params dict as PTPParams takes it (None: none)."""
    return None if transport is None else jnp.asarray(transport, jnp.float32)


@dataclass(frozen=True)
class SoilFit:
    """A fitted soil for one object `shape`: cell sizes h (3,) [m] of the fit, params (c, tan_phi,
    K, B, k_e) [SI], the law (or None for a table fit), the tables at h, the PTP form the fit used
    ("smooth" or "discrete"), provenance (logs, errors, method, code version, time)."""

    shape: Shape
    h: tuple
    params: dict
    law: Law | None
    table: np.ndarray
    table_c: np.ndarray | None = None
    form: str = "smooth"
    provenance: dict = field(default_factory=dict)

    def bekker(self, gamma: float | None = None) -> dict | None:
        """The Bekker soil fields (k_c, k_phi, n, c, phi, K, k_e, and gamma if given) of the fit, or
        None for a table fit (no law)."""
        if self.law is None:
            return None
        out = {k: float(v) for k, v in bekker_of_law(self.law).items()}
        out.update(c=float(self.params["c"]), phi=float(math.atan(self.params["tan_phi"])), K=float(self.params["K"]),
                   k_e=float(self.params["k_e"]))
        if gamma is not None:
            out["gamma"] = float(gamma)
        return out

    def ptp_params(self, hz: float | None = None, n_levels: int | None = None):
        """PTPParams at cell height hz [m] (default the fit's own): the law re-quantised to
        n_levels (default: the fit's depth range at hz), or the stored tables of a table fit
        (at the fit's own cell height only)."""
        from iartec_jax.soil.ptp import PTPParams

        h0 = float(self.h[2])
        hz = h0 if hz is None else float(hz)
        p = {k: jnp.asarray(v, jnp.float32) for k, v in with_bulldozing(self.params).items() if k in PARAMS}
        if self.law is None:
            if abs(hz - h0) > 1e-12:
                raise ValueError(f"a table fit holds λ at its own cell height {h0:g} m only (asked for {hz:g} m)")
            return PTPParams(table=jnp.asarray(self.table, jnp.float32), table_c=None if self.table_c is None else
                             jnp.asarray(self.table_c, jnp.float32), transport=transport_share(self.params.get("transport")),
                             **p)
        if n_levels is None:
            n_levels = max(int(math.ceil((len(self.table) - TABLE_MARGIN) * h0 / hz)), 0) + TABLE_MARGIN
        return ptp_params_of({**p, "transport": self.params.get("transport"),
                              **{k: jnp.asarray(v, jnp.float32) for k, v in self.law._asdict().items()}}, hz, n_levels)


def from_result(res, shape: Shape, h, logs, *, table=None, table_c=None) -> SoilFit:
    """The SoilFit of a fit result (soil.fit.FitResult: params with kphi_ref, kc_ref, n unless
    `table` is given) on `logs` (read_log dicts with path, sha256) at cell sizes h (3,) [m]; the
    tables reach TABLE_MARGIN levels below the logs' deepest sinkage."""
    p = with_bulldozing(res.params)
    h = tuple(float(v) for v in h)
    law = None if table is not None else Law(float(p["kphi_ref"]), float(p["kc_ref"]), float(p["n"]))
    if law is not None:
        depth = max(-float(np.min(lg["z"])) for lg in logs)
        table, table_c = (np.asarray(t, float) for t in quantise_law(law, h[2], n_levels_for(depth, h[2])))
    prov = dict(logs=[{"path": lg["path"], "sha256": lg["sha256"], "rows": int(len(lg["t"]))} for lg in logs],
                fit_error_nrmse=res.errors, method=res.method, code_version=code_version(),
                created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
    params = {k: float(p[k]) for k in PARAMS}
    if p.get("transport") is not None:
        params["transport"] = float(p["transport"])
    return SoilFit(shape=shape, h=h, params=params, law=law, table=np.asarray(table, float),
                   table_c=None if table_c is None else np.asarray(table_c, float), provenance=prov)


def with_provenance(sf: SoilFit, **changes) -> SoilFit:
    """A copy of sf with provenance fields replaced (e.g. how to regenerate each log)."""
    return replace(sf, provenance={**sf.provenance, **changes})


def write_fit(path, sf: SoilFit) -> dict:
    """Write a SoilFit atomically as JSON (the format above); returns the document."""
    soil = sf.bekker()
    if soil is not None:
        soil["note"] = "k_c and k_phi are well separated only by logs of objects of different widths"
    doc = {
        "format": FORMAT,
        "object": sf.shape.to_dict(),
        "density": {"cell_size_m": [float(v) for v in sf.h], "particles_per_m3": 1.0 / float(np.prod(sf.h))},
        "form": sf.form,
        "table_pa": [float(v) for v in np.asarray(sf.table)],
        "table_c_pa_m": None if sf.table_c is None else [float(v) for v in np.asarray(sf.table_c)],
        "params": {**{k: float(with_bulldozing(sf.params)[k]) for k in PARAMS},
                   "transport": None if sf.params.get("transport") is None else float(sf.params["transport"])},
        "law": None if sf.law is None else {**sf.law._asdict(), "z_ref_m": Z_REF},
        "soil": soil,
        "provenance": sf.provenance,
    }
    atomic_write_json(path, doc)
    return doc


def shipped_fits() -> list:
    """Names of the fits installed with the package (`fits/` in the repository: S60F_<soil>)."""
    from importlib import resources

    return sorted(p.name[:-5] for p in resources.files("iartec_jax.fits").iterdir() if p.name.endswith(".json"))


def fit_path(name_or_path) -> Path:
    """The file of a fit: an existing path, else a shipped fit's name (`S60F_lete_sand`, with or
    without `.json`, or `fits/S60F_lete_sand.json` as written in the repository)."""
    p = Path(name_or_path)
    if p.exists():
        return p
    from importlib import resources

    stem = p.name[:-5] if p.name.endswith(".json") else p.name
    if (p.parent == Path(".") or p.parent.name == "fits") and stem in shipped_fits():
        return Path(str(resources.files("iartec_jax.fits") / f"{stem}.json"))
    return p


def is_fit(name_or_path) -> bool:
    """Whether a string names a fit file (a path, or a shipped fit's name) of this format."""
    p = fit_path(name_or_path)
    if p.suffix.lower() != ".json" or not p.is_file():
        return False
    try:
        d = read_json(p, FitFileError, "fit file")
    except FitFileError:
        return False
    return isinstance(d, dict) and str(d.get("format", "")).startswith(FORMAT.split("/")[0] + "/")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def read_fit(path) -> SoilFit:
    """Read and validate a fit file (a path, or the name of a shipped fit: see fit_path); errors
    name the file and field."""
    path = fit_path(path)
    doc = read_json(path, FitFileError, "fit file")
    if not isinstance(doc, dict) or doc.get("format") not in FORMATS:
        raise FitFileError(f"{path}: field 'format' must be one of {', '.join(repr(f) for f in FORMATS)}")
    for key in ("object", "density", "table_pa", "params"):
        if key not in doc:
            raise FitFileError(f"{path}: missing field '{key}'")
    shape = shape_from_dict(doc["object"], where=f"{path}: field 'object'")
    h = doc["density"].get("cell_size_m") if isinstance(doc["density"], dict) else None
    if not (isinstance(h, list) and len(h) == 3 and all(_finite(v) and v > 0 for v in h)):
        raise FitFileError(f"{path}: field 'density.cell_size_m' must be 3 positive numbers")
    table = doc["table_pa"]
    if not (isinstance(table, list) and len(table) >= 2 and all(_finite(v) for v in table)):
        raise FitFileError(f"{path}: field 'table_pa' must be a list of ≥2 finite numbers")
    tc = doc.get("table_c_pa_m")
    if tc is not None and not (isinstance(tc, list) and len(tc) == len(table) and all(_finite(v) for v in tc)):
        raise FitFileError(f"{path}: field 'table_c_pa_m' must be null or {len(table)} finite numbers")
    params = doc["params"] if isinstance(doc["params"], dict) else {}
    for k in ("c", "tan_phi", "K", "B"):
        if not _finite(params.get(k)) or params[k] < 0:
            raise FitFileError(f"{path}: field 'params.{k}' must be a finite number ≥ 0")
    if doc["format"] != FORMATS[0]:
        if not _finite(params.get("B_c")) or params["B_c"] < 0:
            raise FitFileError(f"{path}: field 'params.B_c' must be a finite number ≥ 0")
        B_c = float(params["B_c"])
    else:
        B_c = 0.0                  # version 1: fitted without the cohesive bulldozing term
    transport = params.get("transport") if doc["format"] == FORMAT else None   # versions 1, 2: none
    if transport is not None and not (_finite(transport) and 0 <= transport <= 1):
        raise FitFileError(f"{path}: field 'params.transport' must be null or a number in [0, 1]")
    k_e = params.get("k_e", 1e8)
    if not _finite(k_e) or k_e <= 0:
        raise FitFileError(f"{path}: field 'params.k_e' must be a finite number > 0")
    law = doc.get("law")
    if law is not None:
        for k in Law._fields:
            if not isinstance(law, dict) or not _finite(law.get(k)):
                raise FitFileError(f"{path}: field 'law.{k}' must be a finite number")
        if abs(float(law.get("z_ref_m", Z_REF)) - Z_REF) > 1e-12:
            raise FitFileError(f"{path}: field 'law.z_ref_m' must be {Z_REF}")
        law = Law(*(float(law[k]) for k in Law._fields))
    form = doc.get("form", "smooth")
    if form not in ("smooth", "discrete"):
        raise FitFileError(f"{path}: field 'form' must be 'smooth' or 'discrete'")
    fitted = {**{k: float(params[k]) for k in PARAMS[:4]}, "B_c": B_c, "k_e": float(k_e)}
    if transport is not None:
        fitted["transport"] = float(transport)
    return SoilFit(shape=shape, h=tuple(float(v) for v in h), params=fitted,
                   law=law, table=np.asarray(table, float), table_c=None if tc is None else np.asarray(tc, float),
                   form=form, provenance=doc.get("provenance") or {})
