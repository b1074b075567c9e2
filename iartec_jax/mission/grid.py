"""The navigation grid (thesis §3.2): one grid of square cells that is both the planner's map and
the key of the association store.

Frames:
- world: the simulator's frame (x, y on the ground, z up) [m], as in `sim.world`;
- grid: cell (iy, ix) (row = y, column = x) covers [origin + (ix, iy)·cell, origin + (ix+1, iy+1)·cell);
  cell (0, 0) has its lower-left corner at `origin`;
- planner: the convention of `plan.eikonal` — cell centres at (ix·cell, iy·cell), so a world point p
  is p − origin − cell/2 in the planner's frame.
The grid covers the world's class map (by default cells of 0.25 m). Units: m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class GridError(ValueError):
    """A point off the navigation grid or a bad cell size (the message names the point)."""


@dataclass(frozen=True)
class NavGrid:
    """origin (x, y) [m] of the corner of cell (0, 0); cell [m]; shape (H, W) = (rows, columns)."""

    origin: tuple
    cell: float
    shape: tuple

    @property
    def extent(self):
        """(x0, y0, x1, y1) [m] covered by the grid."""
        H, W = self.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + W * self.cell, y0 + H * self.cell)


def nav_grid(world, cell: float = 0.25) -> NavGrid:
    """The navigation grid over a sim World's class map, cells of `cell` [m] (the map's extent
    rounded up to whole cells)."""
    if not (isinstance(cell, (int, float)) and math.isfinite(cell) and cell > 0):
        raise GridError(f"navigation cell must be a positive number of metres, got {cell!r}")
    Hm, Wm = np.asarray(world.classes).shape
    wc = float(world.cell)
    H, W = int(math.ceil(Hm * wc / cell - 1e-6)), int(math.ceil(Wm * wc / cell - 1e-6))
    if min(H, W) < 2:
        raise GridError(f"the world ({Wm * wc:g} m × {Hm * wc:g} m) is smaller than 2 × 2 cells of {cell:g} m")
    o = np.asarray(world.origin, np.float64)
    return NavGrid(origin=(float(o[0]), float(o[1])), cell=float(cell), shape=(H, W))


def cell_index(grid: NavGrid, xy) -> np.ndarray:
    """(…, 2) int (ix, iy) of the cells containing points xy (…, 2) [m]; −1 for points off the grid."""
    xy = np.asarray(xy, np.float64)
    c = np.floor((xy - np.asarray(grid.origin)) / grid.cell).astype(np.int64)
    H, W = grid.shape
    off = (c[..., 0] < 0) | (c[..., 0] >= W) | (c[..., 1] < 0) | (c[..., 1] >= H)
    return np.where(off[..., None], -1, c)


def inside(grid: NavGrid, xy) -> np.ndarray:
    return cell_index(grid, xy)[..., 0] >= 0


def require_inside(grid: NavGrid, xy, what: str) -> None:
    """GridError naming `what` when the point lies off the grid."""
    if not bool(inside(grid, xy)):
        x0, y0, x1, y1 = grid.extent
        raise GridError(f"{what} ({xy[0]:g}, {xy[1]:g}) m lies off the map [{x0:g}, {x1:g}] × [{y0:g}, {y1:g}] m")


def cell_centres(grid: NavGrid) -> np.ndarray:
    """(H, W, 2) world coordinates [m] of the cell centres."""
    H, W = grid.shape
    iy, ix = np.mgrid[0:H, 0:W]
    return np.stack([grid.origin[0] + (ix + 0.5) * grid.cell, grid.origin[1] + (iy + 0.5) * grid.cell], -1)


def to_plan(grid: NavGrid, xy) -> np.ndarray:
    """World points (…, 2) [m] → the planner's frame (cell centres at (ix·cell, iy·cell))."""
    return np.asarray(xy, np.float64) - np.asarray(grid.origin) - grid.cell / 2


def from_plan(grid: NavGrid, p) -> np.ndarray:
    """Planner-frame points (…, 2) → world [m]."""
    return np.asarray(p, np.float64) + np.asarray(grid.origin) + grid.cell / 2


def true_classes(grid: NavGrid, world, samples: int = 4) -> np.ndarray:
    """(H, W) int: the world class covering most of each cell (samples × samples points per cell)."""
    H, W = grid.shape
    cm = np.asarray(world.classes)
    off = (np.arange(samples) + 0.5) / samples
    iy, ix = np.mgrid[0:H, 0:W]
    votes = np.zeros((H, W, int(cm.max()) + 1), np.int32)
    for oy in off:
        for ox in off:
            x = grid.origin[0] + (ix + ox) * grid.cell
            y = grid.origin[1] + (iy + oy) * grid.cell
            c = world_class_at(world, np.stack([x, y], -1))
            np.add.at(votes, (iy, ix, c), 1)
    return np.argmax(votes, -1)


def world_class_at(world, xy) -> np.ndarray:
    """World class index (…,) at points xy (…, 2) [m] (points off the map take the nearest edge cell,
    as in `sim.world`)."""
    cm = np.asarray(world.classes)
    c = np.floor((np.asarray(xy, np.float64) - np.asarray(world.origin, np.float64)) / float(world.cell)).astype(int)
    return cm[np.clip(c[..., 1], 0, cm.shape[0] - 1), np.clip(c[..., 0], 0, cm.shape[1] - 1)]
