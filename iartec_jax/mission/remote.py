"""Remote acquisition (thesis §3.2.1): the head camera sees the ground ahead; the visual classifier
labels the ground under each visible navigation cell; the labels are fused into a remote map.

- `head_camera`: the pinhole camera of the 2-DoF head of `sim.crex` (at the front of the body),
  posed from the simulated body's position and heading, panned and tilted by the head's joints;
- `render`: the camera image of the world's ground image (`vision.camera.render_ground`) with
  lighting (gain, gamma, colour cast), defocus blur and sensor noise;
- `cell_patches`: image → ground projection (flat ground, `vision.camera`): every cell of the
  navigation grid whose four corners project into the image is warped to a square patch (the
  inverse perspective view of that cell) with a confidence = visible share × resolution share
  (camera pixels on the cell / patch pixels, capped at 1): far cells are seen by few pixels;
- `classify_patches`: the visual model (`vision.terrain`) → class probabilities per patch
  (softmax of the SVM decision values) and, where the model has a reject option
  (`vision.unknown`), whether each patch shows a material it was not trained on;
- `RemoteMap` / `fuse`: per cell, the confidence-weighted mean class distribution of every view
  of it so far, the summed confidence, and the confidence-weighted share of views rejected as
  unknown terrain (`unknown_share`); `map_classes` → class per cell, or UNKNOWN where the cell
  is not seen enough or most of what was seen of it was rejected ("seen unknown").
Units: m, rad, px.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from iartec_jax.mission.grid import NavGrid
from iartec_jax.vision import camera

UNKNOWN = -1
BUCKET = 128


@dataclass(frozen=True)
class HeadCamera:
    """Intrinsics and mounting of the head camera: image size (W, H) [px], horizontal field of view
    [rad], tilt (pitch down) [rad], the pans [rad] of one look (a scan of several pans when more
    than one), the steeper tilt [rad] of the survey look before the robot sets off (the ground
    just ahead of and beside the feet), and the camera's offset from the body centre (forward, up) [m] (the head of
    `sim.crex`: 5 cm ahead of the body's front face plus 5 cm to the optical centre, 2 cm up)."""

    size: tuple = (480, 360)
    fov: float = 1.75
    tilt: float = 0.32
    pans: tuple = (-0.8, 0.0, 0.8)
    survey_tilt: float = 0.65
    forward: float = 0.525
    up: float = 0.02

    @property
    def K(self):
        W, H = self.size
        f = (W / 2) / np.tan(self.fov / 2)
        return camera.intrinsics(f, f, (W - 1) / 2, (H - 1) / 2)


def head_camera(head: HeadCamera, body_pos, body_yaw, pan: float = 0.0, tilt: float | None = None) -> camera.Camera:
    """The head camera at the body pose (position (3,) [m], heading [rad]), panned by `pan` [rad],
    tilted by `tilt` [rad] (default head.tilt)."""
    x, y, z = (float(v) for v in np.asarray(body_pos))
    c, s = np.cos(body_yaw), np.sin(body_yaw)
    pos = np.array([x + head.forward * c, y + head.forward * s, z + head.up])
    return camera.look_from(head.K, pos, pitch=head.tilt if tilt is None else tilt, yaw=float(body_yaw) + pan)


@dataclass(frozen=True)
class Degradation:
    """Image effects: lighting gain range, gamma range, colour-cast spread, defocus blur σ [px],
    additive noise σ (intensity units of [0, 1])."""

    gain: tuple = (0.75, 1.2)
    gamma: tuple = (0.85, 1.15)
    cast: float = 0.04
    blur: float = 0.8
    noise: float = 0.015


def render(cam: camera.Camera, ground, extent, size, rng, deg: Degradation = Degradation()) -> np.ndarray:
    """RGB float32 (H, W, 3) in [0, 1]: the camera's view of the ground image (sky = mid grey),
    with lighting, blur and noise drawn from `rng`."""
    import cv2

    W, H = size
    img = np.asarray(camera.render_ground(cam, jnp.asarray(ground), extent, (H, W), supersample=2, background=0.6))
    g = rng.uniform(*deg.gain)
    gam = rng.uniform(*deg.gamma)
    cast = 1.0 + rng.normal(0.0, deg.cast, 3)
    img = np.clip(g * cast * img, 0.0, 1.0) ** gam
    if deg.blur > 0:
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), deg.blur)
    img = img + rng.normal(0.0, deg.noise, img.shape)
    return np.clip(img, 0.0, 1.0).astype(np.float32)


class Patches(NamedTuple):
    """cells (n, 2) int (ix, iy); patches (n, P, P, 3) float32; confidence (n,) in (0, 1]."""

    cells: np.ndarray
    patches: np.ndarray
    confidence: np.ndarray


def cell_patches(cam: camera.Camera, image, grid: NavGrid, patch: int, min_px: float = 40.0,
                 max_range: float = 6.0) -> Patches:
    """Inverse-perspective patches (patch × patch px) of the navigation cells seen in `image`.

    A cell is taken when all four corners lie in front of the camera within `max_range` [m] of it
    and its projection covers at least `min_px` image pixels; its patch is the perspective warp of
    the image onto the cell's square. confidence = (share of the patch inside the image) ×
    min(1, projected area / patch²)."""
    import cv2

    H, W = grid.shape
    h = grid.cell
    img = np.asarray(image, np.float32)
    Hi, Wi = img.shape[:2]
    c = -np.asarray(cam.R, np.float64).T @ np.asarray(cam.T, np.float64)        # optical centre
    iy, ix = np.mgrid[0:H, 0:W]
    x0 = grid.origin[0] + ix * h
    y0 = grid.origin[1] + iy * h
    corners = np.stack([np.stack([x0, y0], -1), np.stack([x0 + h, y0], -1), np.stack([x0 + h, y0 + h], -1),
                        np.stack([x0, y0 + h], -1)], 2)                              # (H, W, 4, 2)
    near = np.hypot(x0 + h / 2 - c[0], y0 + h / 2 - c[1]) <= max_range
    sel = np.argwhere(near)
    if not len(sel):
        return Patches(np.zeros((0, 2), int), np.zeros((0, patch, patch, 3), np.float32), np.zeros(0))
    pts = corners[sel[:, 0], sel[:, 1]].reshape(-1, 2)
    # the pinhole projection of vision.camera.project, in numpy (the number of corners varies per view)
    K, R, T = (np.asarray(a, np.float64) for a in cam)
    Xc = np.c_[pts, np.zeros(len(pts))] @ R.T + T
    z = Xc[:, 2]
    uvw = Xc @ K.T
    uv = (uvw[:, :2] / np.where(np.abs(z) > 1e-12, z, 1e-12)[:, None]).reshape(-1, 4, 2)
    z = z.reshape(-1, 4)
    front = np.all(z > 0.05, 1)
    u, v = uv[..., 0], uv[..., 1]
    area = 0.5 * np.abs(np.sum(u * np.roll(v, -1, 1) - np.roll(u, -1, 1) * v, 1))
    # clip the quad to the image: the visible share is measured on the patch below
    touches = (u.max(1) > 0) & (u.min(1) < Wi - 1) & (v.max(1) > 0) & (v.min(1) < Hi - 1)
    ok = front & touches & (area >= min_px)
    src = np.float32([[0, 0], [patch, 0], [patch, patch], [0, patch]])
    ones = np.ones((Hi, Wi), np.float32)
    cells, out, conf = [], [], []
    for k in np.nonzero(ok)[0]:
        M = cv2.getPerspectiveTransform(src, uv[k].astype(np.float32))
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        p = cv2.warpPerspective(img, M, (patch, patch), flags=flags, borderMode=cv2.BORDER_REFLECT)
        vis = float(cv2.warpPerspective(ones, M, (patch, patch), flags=flags, borderMode=cv2.BORDER_CONSTANT,
                                        borderValue=0).mean())
        if vis < 0.5:
            continue
        cells.append((sel[k, 1], sel[k, 0]))
        out.append(p)
        conf.append(vis * min(1.0, area[k] / patch ** 2))
    if not cells:
        return Patches(np.zeros((0, 2), int), np.zeros((0, patch, patch, 3), np.float32), np.zeros(0))
    return Patches(np.asarray(cells, int), np.stack(out).astype(np.float32), np.asarray(conf))


class PatchClasses(NamedTuple):
    """The visual model's view of patches: probs (n, C) class probabilities; unknown (n,) bool,
    whether its reject option calls the patch's material new (all False without one)."""

    probs: np.ndarray
    unknown: np.ndarray


def classify_patches(model, patches) -> PatchClasses:
    """Class probabilities (softmax of decision values) of patches (n, P, P, 3) under a visual
    model, and its reject option's verdict per patch."""
    from iartec_jax.classify import nodes, novelty
    from iartec_jax.vision import terrain

    n = len(patches)
    if not n:
        return PatchClasses(np.zeros((0, len(model.classes)), np.float32), np.zeros(0, bool))
    # pad to a multiple of BUCKET patches: few distinct shapes, so the feature ops compile once each
    pad = (-n) % BUCKET
    x = np.concatenate([patches, np.repeat(patches[-1:], pad, 0)]) if pad else patches
    F = terrain.features(model.spec, model.vocabs, x)[:n]
    d = np.asarray(model.estimator.decision_function(np.asarray(nodes.normalize(model.norm, F))))
    if d.ndim == 1:
        d = np.stack([-d, d], 1)
    p = np.exp(d - d.max(1, keepdims=True))
    unk = (np.asarray(novelty.is_unknown(model.novelty, F)) if getattr(model, "novelty", None) is not None
           else np.zeros(n, bool))
    return PatchClasses((p / p.sum(1, keepdims=True)).astype(np.float32), unk.astype(bool))


class RemoteMap(NamedTuple):
    """Per cell: mass (H, W, C) confidence-weighted sum of class distributions; weight (H, W)
    summed confidence; unknown (H, W) summed confidence of the views rejected as unknown terrain."""

    mass: np.ndarray
    weight: np.ndarray
    unknown: np.ndarray


def empty_map(grid: NavGrid, n_classes: int) -> RemoteMap:
    return RemoteMap(np.zeros(grid.shape + (n_classes,), np.float64), np.zeros(grid.shape, np.float64),
                     np.zeros(grid.shape, np.float64))


def fuse(m: RemoteMap, cells, probs, confidence, unknown=None) -> RemoteMap:
    """Add views of cells (n, 2) (ix, iy) with distributions (n, C), confidences (n,) and
    reject verdicts (n,) bool (default none rejected)."""
    mass, weight, unk = m.mass.copy(), m.weight.copy(), m.unknown.copy()
    if len(cells):
        ix, iy = np.asarray(cells)[:, 0], np.asarray(cells)[:, 1]
        conf = np.asarray(confidence, np.float64)
        np.add.at(mass, (iy, ix), np.asarray(probs) * conf[:, None])
        np.add.at(weight, (iy, ix), conf)
        if unknown is not None:
            np.add.at(unk, (iy, ix), conf * np.asarray(unknown, bool))
    return RemoteMap(mass, weight, unk)


def unknown_share(m: RemoteMap) -> np.ndarray:
    """(H, W) the confidence-weighted share of a cell's views rejected as unknown terrain (0 unseen)."""
    return np.where(m.weight > 0, m.unknown / np.maximum(m.weight, 1e-12), 0.0)


def seen_unknown(m: RemoteMap, min_weight: float = 0.2, max_unknown: float = 0.5) -> np.ndarray:
    """(H, W) bool: cells seen with summed confidence ≥ min_weight whose views were mostly
    (share > max_unknown) rejected as unknown terrain."""
    return (m.weight >= min_weight) & (unknown_share(m) > max_unknown)


def distribution(m: RemoteMap) -> np.ndarray:
    """(H, W, C) class distribution per cell (uniform where unseen)."""
    C = m.mass.shape[-1]
    return np.where(m.weight[..., None] > 0, m.mass / np.maximum(m.weight, 1e-12)[..., None], 1.0 / C)


def map_classes(m: RemoteMap, min_weight: float = 0.2, max_unknown: float = 0.5) -> np.ndarray:
    """(H, W) int: the most probable class of cells seen with summed confidence ≥ min_weight, else
    UNKNOWN; UNKNOWN too where the cell is seen unknown (`seen_unknown`)."""
    cls = np.argmax(m.mass, -1)
    return np.where((m.weight >= min_weight) & ~seen_unknown(m, min_weight, max_unknown), cls, UNKNOWN)
