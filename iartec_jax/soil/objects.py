"""Rigid test objects and feet: shapes, signed distance, underside height (SI units, metres).

A shape's frame has its origin at the object's lowest point, z up; yaw rotates it about z.
Built-in objects follow the names of the thesis's Table 8.1 (the dimensions are this project's
reading of the names: letter = kind, number = size in mm, documented in the README):

=============  =====================================================================
``S60``        prototype foot: sphere, diameter 60 mm
``S60F``       final foot: vertical capsule, sphere diameter 60 mm on a 40 mm shaft
``C60``        cylinder, diameter 60 mm, height 60 mm, flat end down
``D70``        disc, diameter 70 mm, thickness 10 mm
``B10``        box (cube) with 100 mm edges
``plate50``    flat plate, diameter 50 mm, thickness 5 mm (Fig 8.23)
``cuboid235``  cuboid 20 × 30 × 50 mm (x × y × z, Fig 8.24)
=============  =====================================================================
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

KINDS = ("sphere", "capsule", "cylinder", "box")


class Shape(NamedTuple):
    """A convex rigid shape. `kind` is static; `dims` are metres.

    sphere: (radius,); capsule: (radius, shaft_length); cylinder: (radius, height);
    box: (length_x, width_y, height_z).
    """

    kind: str
    dims: tuple

    @property
    def half_extent_xy(self) -> float:
        """Radius of the horizontal bounding circle [m]."""
        if self.kind == "box":
            return 0.5 * math.hypot(self.dims[0], self.dims[1])
        return float(self.dims[0])

    @property
    def height(self) -> float:
        """Total height of the shape [m]."""
        if self.kind == "sphere":
            return 2.0 * self.dims[0]
        if self.kind == "capsule":
            return 2.0 * self.dims[0] + self.dims[1]
        return float(self.dims[2] if self.kind == "box" else self.dims[1])

    @property
    def width(self) -> float:
        """Characteristic width b for Bekker's k_c/b term: the smaller horizontal dimension [m]."""
        if self.kind == "box":
            return float(min(self.dims[0], self.dims[1]))
        return 2.0 * float(self.dims[0])

    def to_dict(self) -> dict:
        names = {"sphere": ("radius",), "capsule": ("radius", "shaft_length"),
                 "cylinder": ("radius", "height"), "box": ("length_x", "width_y", "height_z")}[self.kind]
        return {"kind": self.kind, **{k: float(v) for k, v in zip(names, self.dims)}}


OBJECTS: dict[str, Shape] = {
    "S60": Shape("sphere", (0.030,)),
    "S60F": Shape("capsule", (0.030, 0.040)),
    "C60": Shape("cylinder", (0.030, 0.060)),
    "D70": Shape("cylinder", (0.035, 0.010)),
    "B10": Shape("box", (0.100, 0.100, 0.100)),
    "plate50": Shape("cylinder", (0.025, 0.005)),
    "cuboid235": Shape("box", (0.020, 0.030, 0.050)),
}


class ObjectError(ValueError):
    """Unknown object name or malformed shape spec (the message names the field)."""


def shape_from_dict(d: dict, where: str = "object") -> Shape:
    """Shape from a JSON-like spec, e.g. ``{"kind": "sphere", "radius": 0.03}`` (metres)."""
    if not isinstance(d, dict):
        raise ObjectError(f"{where}: expected a JSON object")
    kind = d.get("kind")
    need = {"sphere": ("radius",), "capsule": ("radius", "shaft_length"),
            "cylinder": ("radius", "height"), "box": ("length_x", "width_y", "height_z")}
    if kind not in need:
        raise ObjectError(f"{where}: field 'kind'={kind!r} must be one of {', '.join(KINDS)}")
    dims = []
    for f in need[kind]:
        if f not in d:
            raise ObjectError(f"{where}: missing field '{f}' for kind '{kind}'")
        try:
            v = float(d[f])
        except (TypeError, ValueError):
            raise ObjectError(f"{where}: field '{f}' is not a number") from None
        if not (math.isfinite(v) and 1e-4 <= v <= 1.0):
            raise ObjectError(f"{where}: field '{f}'={v} outside [1e-4, 1] m")
        dims.append(v)
    return Shape(kind, tuple(dims))


def get_object(name_or_path: str) -> Shape:
    """A built-in object by name (see OBJECTS), a JSON file, or an inline JSON spec."""
    if name_or_path in OBJECTS:
        return OBJECTS[name_or_path]
    s = name_or_path.strip()
    if s.startswith("{"):
        try:
            return shape_from_dict(json.loads(s), where="inline object spec")
        except json.JSONDecodeError as e:
            raise ObjectError(f"inline object spec: invalid JSON ({e.msg})") from None
    p = Path(name_or_path)
    if p.exists():
        try:
            d = json.loads(p.read_text())
        except json.JSONDecodeError as e:
            raise ObjectError(f"{p}: line {e.lineno}: invalid JSON ({e.msg})") from None
        return shape_from_dict(d, where=str(p))
    raise ObjectError(f"unknown object '{name_or_path}' (built-in: {', '.join(OBJECTS)}; or a JSON spec)")


def footprint(shape: Shape, x, y, xp=jnp):
    """Footprint of the shape seen from below, at points (x, y) of its frame [m].

    Returns (d_xy, u): d_xy the signed horizontal distance to the footprint outline (negative
    inside), u the height of the lower surface above the lowest point, clamped at the outline.
    Works with jax.numpy (default) or numpy (`xp=np`).
    """
    if shape.kind in ("sphere", "capsule", "cylinder"):
        r = shape.dims[0]
        rho2 = x * x + y * y
        d_xy = xp.sqrt(rho2 + 1e-20) - r
        if shape.kind == "cylinder":
            return d_xy, xp.zeros_like(d_xy)
        u = r - xp.sqrt(xp.maximum(r * r - rho2, 0.0) + 1e-20)
        return d_xy, u
    hx, hy = shape.dims[0] / 2, shape.dims[1] / 2
    qx, qy = xp.abs(x) - hx, xp.abs(y) - hy
    outside = xp.sqrt(xp.maximum(qx, 0.0) ** 2 + xp.maximum(qy, 0.0) ** 2 + 1e-20)
    d_xy = xp.where((qx > 0) | (qy > 0), outside, xp.maximum(qx, qy))
    return d_xy, xp.zeros_like(d_xy)


def underside(shape: Shape, x, y):
    """Height [m] of the shape's lower surface above its lowest point at (x, y) (shape frame).

    numpy; +inf outside the footprint.
    """
    d_xy, u = footprint(shape, np.asarray(x, dtype=float), np.asarray(y, dtype=float), xp=np)
    return np.where(d_xy <= 0, u, np.inf)
