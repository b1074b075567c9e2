"""Ground textures of a mission world: the built-in photographs per terrain class (CC0, shipped in
`iartec_jax/data/textures/`, see the README there), user images, and the top-down ground image of
a whole world (each map cell shows its class's texture, tiled at its physical size).

Images are float32 RGB in [0, 1]; the ground image has `px_per_m` pixels per metre, row = y,
column = x, covering the world's map extent. Units: m.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from iartec_jax.vision import views

DATA = Path(__file__).resolve().parent.parent / "data" / "textures"
TEXTURE_SIZE = 1.0       # metres of ground one built-in photograph covers per side
PX_PER_M = 128.0         # resolution of the rendered ground [px/m]


class TextureError(ValueError):
    """An unknown built-in texture or an unreadable image (the message names it)."""


def builtin() -> dict:
    """{class name: [image paths]} of the shipped photographs (sorted)."""
    if not DATA.is_dir():
        return {}
    return {d.name: sorted(p for p in d.iterdir() if p.suffix.lower() in views.EXTS)
            for d in sorted(DATA.iterdir()) if d.is_dir()}


def resolve(spec, where: str = "texture", base: Path | None = None) -> Path:
    """The image path of a texture spec: a built-in class name (its first photograph) or an image
    path (relative paths against `base`, the world file's folder)."""
    if not isinstance(spec, str) or not spec:
        raise TextureError(f"{where}: expected a built-in texture name or an image path, got {spec!r}")
    b = builtin()
    if spec in b and b[spec]:
        return b[spec][0]
    p = Path(spec)
    if not p.is_absolute() and base is not None:
        p = base / p
    if not p.is_file():
        raise TextureError(f"{where}: '{spec}' is neither a built-in texture ({', '.join(b)}) nor an image file")
    return p


def load(path, where: str = "texture") -> np.ndarray:
    try:
        return views.read_image(path)
    except views.ImageError as e:
        raise TextureError(f"{where}: {e}") from None


def ground_image(world, textures, sizes, px_per_m: float = PX_PER_M, seed: int = 0):
    """(image (Hp, Wp, 3) float32, extent (x0, y0, x1, y1) [m]) of the world seen from above: each
    pixel shows the texture of the class of the map cell it falls in. textures: one RGB image per
    class; sizes: metres of ground each covers per side; each class's tiling starts at a random
    offset (seeded)."""
    import cv2

    cm = np.asarray(world.classes)
    H, W = cm.shape
    c = float(world.cell)
    ox, oy = (float(v) for v in np.asarray(world.origin))
    Hp, Wp = int(round(H * c * px_per_m)), int(round(W * c * px_per_m))
    rng = np.random.default_rng(seed)
    ys = ((np.arange(Hp) + 0.5) / px_per_m / c).astype(int).clip(0, H - 1)
    xs = ((np.arange(Wp) + 0.5) / px_per_m / c).astype(int).clip(0, W - 1)
    cls = cm[ys[:, None], xs[None, :]]
    out = np.zeros((Hp, Wp, 3), np.float32)
    for k in np.unique(cls):
        tex, size = textures[int(k)], float(sizes[int(k)])
        n = max(4, int(round(size * px_per_m)))
        t = cv2.resize(np.asarray(tex, np.float32), (n, n), interpolation=cv2.INTER_AREA)
        dy, dx = rng.integers(0, n, 2)
        reps = (int(np.ceil((Hp + dy) / n)) + 1, int(np.ceil((Wp + dx) / n)) + 1, 1)
        tiled = np.tile(t, reps)[dy:dy + Hp, dx:dx + Wp]
        m = cls == k
        out[m] = tiled[m]
    return out, (ox, oy, ox + Wp / px_per_m, oy + Hp / px_per_m)
