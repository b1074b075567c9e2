"""Terrain world: a 2-D grid of terrain classes, each a soil plus a roughness heightfield.

A world is a grid of cells (row index = y, column = x, cell (0, 0) with its corner at `origin`),
each holding a terrain class; a class is a Bekker–Wong soil (the feet meet it through soil.penalty,
or through the PTP bed, see sim.rollout) with a contact damping, and a random roughness of given
amplitude (standard deviation) and correlation length. Rigid floor (tile) is a very stiff soil.
The heightfield is sampled on its own finer grid and read by bilinear interpolation; the class under
a point is the cell it falls in (points outside the map take the nearest edge cell).

`World` is a pytree (jit/vmap-able; its soils are differentiable leaves); class names stay outside
it, in the `names` tuple returned with it. Units: m, Pa, N·s/m.
"""
from __future__ import annotations

import math
from pathlib import Path

import chex
import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.io import read_json
from iartec_jax.soil import soils
from iartec_jax.soil.soilfit import is_fit
from iartec_jax.soil.bekker import BekkerSoil

_DEG = math.pi / 180.0

#: built-in terrain classes: soil (a built-in soil name or SI fields), damping [N·s/m], roughness
#: (height standard deviation [m]) and its correlation length [m], and where the values come from.
TERRAINS: dict[str, dict] = {
    "tile": dict(soil=dict(k_c=0.0, k_phi=1e8, n=1.0, c=0.0, phi=35 * _DEG, K=1e-3, gamma=2e4, k_e=1e10),
                 damping=80.0, roughness=0.0, correlation=0.1,
                 source="rigid floor as a very stiff soil (~3 mm under a 60 mm foot at a third of the "
                        "robot's weight); friction of rubber on tile; project choice"),
    "pavement": dict(soil=dict(k_c=0.0, k_phi=5e7, n=1.0, c=0.0, phi=38 * _DEG, K=2e-3, gamma=2.2e4, k_e=1e10),
                     damping=80.0, roughness=0.003, correlation=0.05,
                     source="asphalt or paving stones: a rigid floor slightly less stiff than tile, higher "
                            "friction, millimetre roughness; project choice"),
    "grass": dict(soil=dict(k_c=5.0e3, k_phi=1.2e6, n=0.7, c=4.0e3, phi=30 * _DEG, K=0.03, gamma=15e3, k_e=1e8),
                  damping=80.0, roughness=0.008, correlation=0.15,
                  source="no published Bekker set for turf: sandy loam (Wong Table 2.3) with root "
                         "cohesion and a compliant shear modulus; project choice"),
    "gravel": dict(soil=dict(k_c=0.0, k_phi=2.0e7, n=1.0, c=0.0, phi=40 * _DEG, K=0.008, gamma=17e3, k_e=1e9),
                   damping=80.0, roughness=0.012, correlation=0.04,
                   source="stiff cohesionless granular layer with a high friction angle and short-wavelength "
                          "roughness; project choice, not a measurement"),
    "sand": dict(soil="dry_sand", damping=80.0, roughness=0.004, correlation=0.3,
                 source="dry sand of the built-in soil table (Wong Table 2.3, LLL)"),
}
for _name in soils.SOILS:           # every published soil of the soil table is a (deformable) terrain
    TERRAINS.setdefault(_name, dict(soil=_name, damping=80.0, roughness=0.003, correlation=0.3,
                                    source=soils.SOILS[_name]["source"]))


class WorldError(ValueError):
    """An unknown terrain or a malformed world file (the message names the file and field)."""


@chex.dataclass(frozen=True)
class World:
    """classes (H, W) int32 class per cell; origin (2,) [m] corner of cell (0, 0); cell () [m];
    soil: BekkerSoil with fields (C,); damping (C,) [N·s/m]; height (Hh, Wh) [m] heightfield on a
    grid of spacing height_cell () [m] from origin."""

    classes: chex.Array
    origin: chex.Array
    cell: chex.Array
    soil: BekkerSoil
    damping: chex.Array
    height: chex.Array
    height_cell: chex.Array


def soil_from_fit(path) -> BekkerSoil:
    """The Bekker soil of a fit file from `iartec soil fit` (a path, or a shipped fit's name such as
    `S60F_lete_sand`: see soil.soilfit.fit_path): its fitted law p = (k_c/b + k_phi) z^n, c, φ, K,
    k_e; unit weight γ (not fitted) is the dry-sand value."""
    from iartec_jax.soil.soilfit import read_fit

    sf = read_fit(path)
    fields = sf.bekker(gamma=soils.SOILS["dry_sand"]["gamma"])
    if fields is None:
        raise soils.SoilError(f"{path}: a table fit (no pressure law) has no Bekker soil; fit with --method lm or adam")
    return soils.soil_from_dict(fields, where=f"{path}: field 'soil'")


def terrain_spec(entry, where: str = "terrain") -> dict:
    """A terrain class from a built-in name or a dict {name, soil, damping, roughness, correlation,
    like (a built-in terrain whose values fill the rest)}; soil is a built-in soil name, a soil JSON
    file, a fit file of `iartec soil fit` (fits/*.json), or SI fields. Returns the resolved dict with
    a BekkerSoil under 'bekker'."""
    if isinstance(entry, str):
        if entry not in TERRAINS:
            raise WorldError(f"{where}: unknown terrain '{entry}' (built-in: {', '.join(TERRAINS)})")
        spec = dict(TERRAINS[entry], name=entry)
    elif isinstance(entry, dict):
        base = TERRAINS.get(entry.get("like", ""), {})
        spec = {**base, **entry}
        if "name" not in spec or not isinstance(spec["name"], str):
            raise WorldError(f"{where}: a terrain object needs a string field 'name'")
        if "soil" not in spec:
            raise WorldError(f"{where}: terrain '{spec['name']}' needs a field 'soil' (name, file or fields)")
    else:
        raise WorldError(f"{where}: expected a terrain name or object, got {type(entry).__name__}")
    s = spec["soil"]
    try:
        if isinstance(s, str) and is_fit(s):
            spec["bekker"] = soil_from_fit(s)
        else:
            spec["bekker"] = soils.get_soil(s) if isinstance(s, str) else soils.soil_from_dict(s, where=f"{where}.soil")
    except (soils.SoilError, ValueError) as e:
        raise WorldError(f"{where}: {e}") from None
    for f, lo in (("damping", 0.0), ("roughness", 0.0), ("correlation", 1e-3)):
        v = spec.get(f, {"damping": 80.0, "roughness": 0.0, "correlation": 0.1}[f])
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo:
            raise WorldError(f"{where}: field '{f}' must be a number >= {lo}, got {v!r}")
        spec[f] = float(v)
    return spec


def _blur(a, h, sigma):
    """Separable Gaussian blur of a 2-D array (edges extended), width sigma [m] on spacing h [m]."""
    s = max(sigma / h, 1e-6)
    r = int(math.ceil(3 * s))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / s) ** 2)
    k /= k.sum()
    a = np.apply_along_axis(lambda v: np.convolve(np.pad(v, r, mode="edge"), k, "valid"), 0, a)
    return np.apply_along_axis(lambda v: np.convolve(np.pad(v, r, mode="edge"), k, "valid"), 1, a)


def _rough_field(shape, h, corr, rng):
    """Gaussian random field (shape) of unit standard deviation and correlation length corr [m] on
    a grid of spacing h [m] (white noise smoothed by a separable Gaussian filter)."""
    noise = rng.standard_normal(shape)
    s = max(corr / h, 1e-6)
    r = int(math.ceil(3 * s))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / s) ** 2)
    k /= k.sum()
    f = np.apply_along_axis(lambda v: np.convolve(np.pad(v, r, mode="wrap"), k, "valid"), 0, noise)
    f = np.apply_along_axis(lambda v: np.convolve(np.pad(v, r, mode="wrap"), k, "valid"), 1, f)
    return f / max(f.std(), 1e-12)


def make_world(terrains, class_map, cell: float = 0.5, origin=None, *, height_cell: float = 0.02,
               seed: int = 0, where: str = "world"):
    """Build a World.

    Args: terrains: list of terrain names or objects (see terrain_spec), one per class index;
    class_map (H, W) ints indexing `terrains` (row = y, column = x); cell: cell size [m]; origin:
    (x, y) of the map's corner [m] (default: the map centred on x = 0 in y, starting 2 m behind x = 0);
    height_cell: heightfield spacing [m]; seed: roughness seed.
    Returns (World, names): names[i] is the name of class i.
    """
    specs = [terrain_spec(t, f"{where}.terrains[{i}]") for i, t in enumerate(terrains)]
    if not specs:
        raise WorldError(f"{where}: no terrains")
    cm = np.asarray(class_map)
    if cm.ndim != 2 or cm.size == 0 or not np.issubdtype(cm.dtype, np.integer):
        raise WorldError(f"{where}: the class map must be a non-empty 2-D grid of integers, got shape {cm.shape}")
    if cm.min() < 0 or cm.max() >= len(specs):
        raise WorldError(f"{where}: class map indices must lie in [0, {len(specs) - 1}]")
    if not (isinstance(cell, (int, float)) and math.isfinite(cell) and cell > 0):
        raise WorldError(f"{where}: cell must be a positive number of metres, got {cell!r}")
    H, W = cm.shape
    if origin is None:
        origin = default_origin(cm, cell)
    ox, oy = (float(v) for v in origin)
    nx, ny = int(math.ceil(W * cell / height_cell)) + 1, int(math.ceil(H * cell / height_cell)) + 1
    rng = np.random.default_rng(seed)
    yy, xx = np.meshgrid(np.arange(ny) * height_cell, np.arange(nx) * height_cell, indexing="ij")
    cls_at = cm[np.clip((yy / cell).astype(int), 0, H - 1), np.clip((xx / cell).astype(int), 0, W - 1)]
    # unit random field per class, scaled by the class's roughness; the amplitude map is blurred over
    # 5 cm (or the correlation length) so class edges carry no height steps
    amp = np.array([s["roughness"] for s in specs])[cls_at]
    amp = _blur(amp, height_cell, max(0.05, max(s["correlation"] for s in specs if s["roughness"] > 0)
                                      if any(s["roughness"] > 0 for s in specs) else 0.05))
    height = np.zeros((ny, nx))
    for i, s in enumerate(specs):
        if s["roughness"] > 0:
            near = _blur((cls_at == i).astype(float), height_cell, 0.05)
            if near.max() > 0:
                height += near * amp * _rough_field((ny, nx), height_cell, s["correlation"], rng)
    stacked = jax.tree_util.tree_map(lambda *v: jnp.stack(v), *[s["bekker"] for s in specs])
    f32 = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    world = World(classes=jnp.asarray(cm, jnp.int32), origin=f32([ox, oy]), cell=f32(cell), soil=stacked,
                  damping=f32([s["damping"] for s in specs]), height=f32(height), height_cell=f32(height_cell))
    return world, tuple(s["name"] for s in specs)


def uniform_world(terrain, length: float = 8.0, width: float = 4.0, cell: float = 0.5, seed: int = 0):
    """A world of one terrain, `length` [m] along x starting 2 m behind x = 0, `width` [m] across."""
    H, W = max(int(math.ceil(width / cell)), 1), max(int(math.ceil(length / cell)), 1)
    return make_world([terrain], np.zeros((H, W), int), cell, seed=seed)


def layout(terrains, class_map, cell: float, origin=None, *, height_cell: float = 0.02, seed: int = 0,
           where: str = "world") -> dict:
    """The soil-free description of a world (JSON-ready): terrains as {name, damping, roughness,
    correlation}, map, cell, origin, height_cell, seed. `from_layout` rebuilds the same world (the
    same roughness heightfield) with any soils: what a walk log records so that its walk can be
    replayed on other soils (soil identification)."""
    specs = [terrain_spec(t, f"{where}.terrains[{i}]") for i, t in enumerate(terrains)]
    cm = np.asarray(class_map)
    if origin is None:
        origin = default_origin(cm, cell)
    return dict(terrains=[{k: sp[k] for k in ("name", "damping", "roughness", "correlation")} for sp in specs],
                map=cm.astype(int).tolist(), cell=float(cell), origin=[float(v) for v in origin],
                height_cell=float(height_cell), seed=int(seed))


def from_layout(lay: dict, class_soils, where: str = "layout"):
    """(World, names) of a `layout` with `class_soils[i]` (a soil name or dict of SI fields) for
    class i."""
    try:
        terrains = [dict(t, soil=s) for t, s in zip(lay["terrains"], class_soils, strict=True)]
        return make_world(terrains, np.asarray(lay["map"], int), float(lay["cell"]), lay["origin"],
                          height_cell=float(lay["height_cell"]), seed=int(lay["seed"]), where=where)
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, WorldError):
            raise
        raise WorldError(f"{where}: not a world layout ({e})") from None


def default_origin(class_map, cell: float) -> tuple:
    """The corner (x, y) [m] of a map given without an origin: centred on y = 0, starting 2 m behind
    x = 0 (so that a walk from (0, 0) heading +x crosses it)."""
    return (-2.0, -np.asarray(class_map).shape[0] * float(cell) / 2)


def require_on_map(xy, class_map, cell: float, origin, what: str) -> None:
    """WorldError naming `what` when the point xy [m] lies off the map of `class_map` (H, W) cells of
    `cell` [m] from `origin` (x, y) [m] (None: default_origin)."""
    H, W = np.asarray(class_map).shape
    ox, oy = default_origin(class_map, cell) if origin is None else (float(v) for v in origin)
    x1, y1 = ox + W * float(cell), oy + H * float(cell)
    if not (ox <= xy[0] < x1 and oy <= xy[1] < y1):
        raise WorldError(f"{what} ({xy[0]:g}, {xy[1]:g}) m lies off the map [{ox:g}, {x1:g}] × [{oy:g}, {y1:g}] m")


def _start_field(v, where: str) -> tuple:
    """(x, y, yaw) of a world file's 'start' ([x, y] or [x, y, yaw], metres and radians)."""
    ok = (isinstance(v, list) and len(v) in (2, 3)
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v))
    if not ok:
        raise WorldError(f"{where}: field 'start' must be [x, y] or [x, y, yaw] (finite numbers: m, m, rad), got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]) if len(v) == 3 else 0.0)


def read_world_file(path) -> dict:
    """The validated top-level fields of a world JSON file (terrains, map rows, cell, origin,
    height_cell, seed, start). `start` [x, y, yaw] (m, m, rad; default [0, 0, 0]) is where a walk
    in this world begins; it must lie on the map."""
    p = Path(path)
    d = read_json(p, WorldError, "world file")
    if not isinstance(d, dict):
        raise WorldError(f"{p}: expected a JSON object with fields terrains, map, cell")
    for f in ("terrains", "map", "cell"):
        if f not in d:
            raise WorldError(f"{p}: missing field '{f}'")
    if not isinstance(d["terrains"], list):
        raise WorldError(f"{p}: field 'terrains' must be a list")
    rows = map_rows(d["map"], str(p))
    if rows.min() < 0 or rows.max() >= len(d["terrains"]):
        raise WorldError(f"{p}: class map indices must lie in [0, {len(d['terrains']) - 1}] (one per terrain)")
    cell = d["cell"]
    if not (isinstance(cell, (int, float)) and not isinstance(cell, bool) and math.isfinite(cell) and cell > 0):
        raise WorldError(f"{p}: cell must be a positive number of metres, got {cell!r}")
    origin = d.get("origin")
    if origin is not None and not (isinstance(origin, list) and len(origin) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in origin)):
        raise WorldError(f"{p}: field 'origin' must be [x, y] (finite numbers, m), got {origin!r}")
    start = _start_field(d.get("start", [0.0, 0.0, 0.0]), str(p))
    require_on_map(start, rows, cell, origin, f"{p}: field 'start'" if "start" in d else
                   f"{p}: no field 'start' [x, y, yaw], and the default start")
    return dict(terrains=d["terrains"], map=rows, cell=cell, origin=origin,
                height_cell=float(d.get("height_cell", 0.02)), seed=int(d.get("seed", 0)), start=start)


def load_world(path, seed: int | None = None):
    """A world from JSON: {"terrains": [...], "map": [[class index, ...], ...] (rows = y),
    "cell": m, optional "origin": [x, y], "height_cell": m, "seed": int, "start": [x, y, yaw]}
    (see read_world_file)."""
    d = read_world_file(path)
    return make_world(d["terrains"], d["map"], d["cell"], d["origin"], height_cell=d["height_cell"],
                      seed=d["seed"] if seed is None else int(seed), where=str(path))


def map_rows(rows, where: str) -> np.ndarray:
    """The class map of a world file's field 'map' (a non-empty list of equal-length rows of
    integers) as an (H, W) int array; WorldError naming `where` otherwise."""
    if (not isinstance(rows, list) or not rows or not all(isinstance(r, list) for r in rows)
            or len({len(r) for r in rows}) != 1
            or not all(isinstance(v, int) and not isinstance(v, bool) for r in rows for v in r)):
        raise WorldError(f"{where}: field 'map' must be a non-empty list of equal-length rows of integers")
    return np.asarray(rows, int)


def ground(world: World, xy):
    """Ground height [m] (bilinear in the heightfield) and class index under points xy (..., 2) [m]."""
    u = (xy - world.origin) / world.height_cell
    ny, nx = world.height.shape
    u = jnp.stack([jnp.clip(u[..., 0], 0.0, nx - 1.001), jnp.clip(u[..., 1], 0.0, ny - 1.001)], -1)
    i0 = jnp.floor(u).astype(jnp.int32)
    f = u - i0
    hh = world.height
    x0, y0 = i0[..., 0], i0[..., 1]
    h = ((1 - f[..., 0]) * (1 - f[..., 1]) * hh[y0, x0] + f[..., 0] * (1 - f[..., 1]) * hh[y0, x0 + 1]
         + (1 - f[..., 0]) * f[..., 1] * hh[y0 + 1, x0] + f[..., 0] * f[..., 1] * hh[y0 + 1, x0 + 1])
    c = cell_of(world, xy)
    return h, world.classes[c[..., 1], c[..., 0]]


def cell_of(world: World, xy):
    """Map cell (ix, iy) (..., 2) int32 containing points xy (..., 2) [m], clipped to the map."""
    H, W = world.classes.shape
    c = jnp.floor((xy - world.origin) / world.cell).astype(jnp.int32)
    return jnp.stack([jnp.clip(c[..., 0], 0, W - 1), jnp.clip(c[..., 1], 0, H - 1)], -1)


def soil_at(world: World, cls):
    """The class's BekkerSoil and damping (fields indexed by the int array cls)."""
    return jax.tree_util.tree_map(lambda v: v[cls], world.soil), world.damping[cls]


def is_exact(tau) -> bool:
    """Whether a relaxation temperature asks for the exact step: a concrete number ≤ 0. A traced
    temperature (one jit serving several temperatures) is taken as positive."""
    if isinstance(tau, jax.core.Tracer):
        return False
    return float(tau) <= 0


def soft_cell_lookup(P, origin, h, xy, tau: float):
    """Cell values P (H, W, C) "at" a point xy (2,) [m] on cells of h [m] from `origin` (x, y) [m]:
    the Gaussian-weighted mix of the 3 × 3 cells around it, weights ∝ exp(−|xy − centre|² /
    (2 (τ h)²)); τ = 0 is the containing cell's value (points off the grid take the nearest edge
    cells). Smooth in xy for τ > 0 (the relaxation of a class lookup)."""
    H, W = P.shape[:2]
    u = (jnp.asarray(xy) - jnp.asarray(origin)) / h - 0.5            # in cell-centre units
    i0 = jnp.clip(jnp.round(u[1]), 0, H - 1).astype(jnp.int32)
    j0 = jnp.clip(jnp.round(u[0]), 0, W - 1).astype(jnp.int32)
    if is_exact(tau):
        return P[i0, j0]
    off = jnp.asarray([[di, dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)])
    ii, jj = jnp.clip(i0 + off[:, 0], 0, H - 1), jnp.clip(j0 + off[:, 1], 0, W - 1)
    d2 = (u[0] - jj) ** 2 + (u[1] - ii) ** 2
    w = jax.nn.softmax(-d2 / (2 * tau**2))
    return jnp.tensordot(w, P[ii, jj], axes=1)


def soft_soil_at(world: World, xy, tau: float):
    """The soil and damping under points xy (N, 2) [m] with class edges relaxed over τ cells
    (`soft_cell_lookup` of the class map one-hot; τ = 0 is `soil_at` of the class under each point)."""
    C = world.damping.shape[0]
    onehot = jax.nn.one_hot(world.classes, C, dtype=world.damping.dtype)
    w = jax.vmap(lambda p: soft_cell_lookup(onehot, world.origin, world.cell, p, tau))(xy)      # (N, C)
    return jax.tree_util.tree_map(lambda v: w @ v, world.soil), w @ world.damping
