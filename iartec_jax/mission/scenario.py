"""Mission worlds: the sim world format (`sim.world.load_world`: terrains, map, cell, origin, seed)
plus `start` [x, y, yaw], `goal` [x, y], optional `mtcn` {class: Λ} (learned from the robot's own
experience when absent), `unknown` (strategy for unseen cells, `plan.mtcn.STRATEGIES`), optional
`nav_cell` (navigation cell size, default 0.25 m), and per terrain object an optional `texture`
(a built-in texture name or an image path, relative to the world file) and `texture_size` (metres
of ground the image covers). Built-in scenarios: `default_mission` (thesis Figs 8.47–8.50: tile on
the straight line, grass beside it at β = 5) and `random_mission` (patches of five terrains).
Every field is validated; errors name the file and field. Units: m, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iartec_jax.io import read_json
from iartec_jax.mission import grid as G
from iartec_jax.mission import textures as TX
from iartec_jax.plan import mtcn as M
from iartec_jax.sim import world as W

#: terrain metric of the built-in scenarios, one Λ for every class the shipped visual model knows:
#: grass and tile as thesis Fig 8.49/8.50 reports the robot's behaviour (`plan.mtcn.FIG_8_49`), the
#: rest between them in the order of this project's simulated vibration and energy per metre
DEFAULT_MTCN = {"grass": 1.0, "tile": 0.25, "pavement": 0.3, "gravel": 0.6, "sand": 0.4}
RANDOM_TERRAINS = ("tile", "pavement", "grass", "sand", "gravel")


class MissionError(ValueError):
    """A malformed mission world (the message names the file and field)."""


@dataclass(frozen=True)
class Mission:
    """A world to walk: the sim World and its class names, start (x, y, yaw) [m, m, rad], goal
    (x, y) [m], Λ per class name (None: learn it), unknown-terrain strategy, one texture image path
    and its ground size [m] per class, navigation cell [m], and where it came from."""

    world: object
    names: tuple
    start: tuple
    goal: tuple
    mtcn: dict | None
    unknown: str
    textures: tuple
    texture_sizes: tuple
    nav_cell: float = 0.25
    source: str = "built-in"
    seed: int = 0

    @property
    def grid(self) -> G.NavGrid:
        return G.nav_grid(self.world, self.nav_cell)


def _num(v, where, lo=None, hi=None):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MissionError(f"{where}: expected a number, got {v!r}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise MissionError(f"{where}: {v!r} is outside [{lo}, {hi}]")
    return float(v)


def _point(v, n, where):
    if not isinstance(v, list) or len(v) != n:
        raise MissionError(f"{where}: expected a list of {n} numbers, got {v!r}")
    return tuple(_num(x, f"{where}[{i}]") for i, x in enumerate(v))


def _texture_of(entry, where: str, base: Path | None):
    """(image path, ground size [m]) of a terrain entry."""
    if isinstance(entry, dict):
        spec = entry.get("texture", entry.get("like") if entry.get("like") in TX.builtin() else entry.get("name"))
        size = _num(entry.get("texture_size", TX.TEXTURE_SIZE), f"{where}.texture_size", 1e-3)
    else:
        spec, size = entry, TX.TEXTURE_SIZE
    try:
        return TX.resolve(spec, f"{where}.texture", base), size
    except TX.TextureError as e:
        raise MissionError(f"{e} (give the terrain a 'texture' field)") from None


def check_mtcn(v, names, where):
    """Λ per class name of a mission's `mtcn` (None stays None); MissionError naming `where`."""
    if v is None:
        return None
    if not isinstance(v, dict) or not v:
        raise MissionError(f"{where}: expected an object {{class name: Λ in [0, 1]}}")
    out = {}
    for k, lam in v.items():
        if k not in names and k not in TX.builtin():
            raise MissionError(f"{where}.{k}: neither a terrain of this world ({', '.join(names)}) nor a "
                               f"built-in class ({', '.join(TX.builtin())})")
        out[k] = _num(lam, f"{where}.{k}", 0.0, 1.0)
    return out


def build(terrains, class_map, cell, origin, start, goal, *, mtcn=None, unknown="explore", nav_cell=0.25,
          seed=0, where="mission", base=None) -> Mission:
    """A Mission from its fields (as in the JSON file); validates them, naming `where`."""
    try:
        world, names = W.make_world(terrains, np.asarray(class_map), cell, origin, seed=seed, where=where)
    except W.WorldError as e:
        raise MissionError(str(e)) from None
    tex = [_texture_of(t, f"{where}.terrains[{i}]", base) for i, t in enumerate(terrains)]
    if unknown not in M.STRATEGIES:
        raise MissionError(f"{where}.unknown: must be one of {', '.join(M.STRATEGIES)}, got {unknown!r}")
    nav_cell = _num(nav_cell, f"{where}.nav_cell", 0.05, 5.0)
    try:
        g = G.nav_grid(world, nav_cell)
        G.require_inside(g, start[:2], f"{where}.start")
        G.require_inside(g, goal, f"{where}.goal")
    except G.GridError as e:
        raise MissionError(str(e)) from None
    if math.hypot(goal[0] - start[0], goal[1] - start[1]) < 2 * nav_cell:
        raise MissionError(f"{where}.goal: lies within two cells of the start")
    return Mission(world=world, names=tuple(names), start=tuple(start), goal=tuple(goal),
                   mtcn=check_mtcn(mtcn, names, f"{where}.mtcn"), unknown=unknown, textures=tuple(str(p) for p, _ in tex),
                   texture_sizes=tuple(s for _, s in tex), nav_cell=nav_cell, source=str(where), seed=int(seed))


def load_mission(path) -> Mission:
    """A Mission from a mission world JSON file (fields above; errors name the file and field)."""
    p = Path(path)
    d = read_json(p, MissionError, "mission world")
    if not isinstance(d, dict):
        raise MissionError(f"{p}: expected a JSON object")
    for f in ("terrains", "map", "cell", "start", "goal"):
        if f not in d:
            raise MissionError(f"{p}: missing field '{f}'")
    known = {"terrains", "map", "cell", "origin", "seed", "height_cell", "start", "goal", "mtcn", "unknown", "nav_cell"}
    extra = sorted(set(d) - known)
    if extra:
        raise MissionError(f"{p}: unknown field '{extra[0]}' (known: {', '.join(sorted(known))})")
    if not isinstance(d["terrains"], list) or not d["terrains"]:
        raise MissionError(f"{p}: field 'terrains' must be a non-empty list")
    try:
        rows = W.map_rows(d["map"], str(p))
    except W.WorldError as e:
        raise MissionError(str(e)) from None
    cell = _num(d["cell"], f"{p}: field 'cell'", 1e-3)
    origin = _point(d["origin"], 2, f"{p}: field 'origin'") if "origin" in d else None
    start = _point(d["start"], 3, f"{p}: field 'start'")
    goal = _point(d["goal"], 2, f"{p}: field 'goal'")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise MissionError(f"{p}: field 'seed' must be an integer")
    return build(d["terrains"], rows, cell, origin, start, goal, mtcn=d.get("mtcn"), unknown=d.get("unknown", "explore"),
                 nav_cell=d.get("nav_cell", 0.25), seed=seed, where=str(p), base=p.parent)


def default_mission(mtcn: bool = True, seed: int = 0) -> Mission:
    """Thesis Figs 8.47–8.50 in the Fig 7.3 layout: start (0, 0) heading +x, goal 5 m ahead, tile
    along the straight line, a 2 m band of grass beside it from a = 1 m (β = D/a = 5); Λ
    `DEFAULT_MTCN` (grass 1, tile 0.25 as `plan.mtcn.FIG_8_49`) or, with mtcn=False, none (learned)."""
    cell = 0.5
    ys = -2.0 + (np.arange(11) + 0.5) * cell                # rows y ∈ [−2, 3.5] m
    cm = np.where((ys >= 1.0) & (ys < 3.0), 1, 0)[:, None] * np.ones((1, 16), int)   # x ∈ [−1.5, 6.5] m
    return build(["tile", "grass"], cm, cell, (-1.5, -2.0), (0.0, 0.0, 0.0), (5.0, 0.0),
                 mtcn=dict(DEFAULT_MTCN) if mtcn else None, unknown="explore", seed=seed, where="default mission")


def random_mission(seed: int, size=(8.0, 6.0), n_patches: int = 9, cell: float = 0.5, terrains=None,
                   min_distance: float = 4.5, margin: float = 0.8) -> Mission:
    """A random world of Voronoi patches of `terrains` (default tile, pavement, grass, sand and
    gravel; every class present), start and goal at least `min_distance` [m] apart and `margin` [m]
    from the edges, Λ from DEFAULT_MTCN."""
    terrains = tuple(RANDOM_TERRAINS if terrains is None else terrains)
    rng = np.random.default_rng(seed)
    Lx, Ly = size
    H, Wc = int(round(Ly / cell)), int(round(Lx / cell))
    for _ in range(100):
        seeds = rng.uniform([0, 0], [Wc, H], (n_patches, 2))
        lab = rng.permutation(np.arange(n_patches) % len(terrains))
        yy, xx = np.mgrid[0:H, 0:Wc] + 0.5
        region = np.argmin((xx[..., None] - seeds[:, 0]) ** 2 + (yy[..., None] - seeds[:, 1]) ** 2, 2)
        cm = lab[region]
        if len(np.unique(cm)) == len(terrains):
            break
    m = margin
    while True:
        s = rng.uniform([m, m], [Lx - m, Ly - m])
        g = rng.uniform([m, m], [Lx - m, Ly - m])
        if np.hypot(*(g - s)) >= min_distance:
            break
    yaw = float(np.arctan2(g[1] - s[1], g[0] - s[0]) + rng.uniform(-0.3, 0.3))
    mtcn = {t: DEFAULT_MTCN[t] for t in terrains} if all(t in DEFAULT_MTCN for t in terrains) else None
    return build(list(terrains), cm, cell, (0.0, 0.0), (float(s[0]), float(s[1]), yaw), (float(g[0]), float(g[1])),
                 mtcn=mtcn, unknown="explore", seed=seed, where=f"random mission {seed}")
