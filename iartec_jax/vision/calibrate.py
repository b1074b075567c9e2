"""Camera calibration from checkerboard views (thesis §8.6): OpenCV `findChessboardCorners`,
`cornerSubPix` and `calibrateCamera` on grey images, and the rendered views with known parameters
that test it.

A board of `squares` = (columns, rows) squares of side `square` [m] has (columns − 1) × (rows − 1)
inner corners; its object points lie on z = 0 with the board centred on the origin.
"""
from __future__ import annotations

import numpy as np

from iartec_jax.vision import camera


class CalibrationError(ValueError):
    """Too few usable views, or an image without a detectable board (the message names it)."""


def board_points(squares=(9, 6), square: float = 0.035) -> np.ndarray:
    """Inner-corner positions (N, 3) [m] in OpenCV's order (row-major over (rows − 1, columns − 1))."""
    nx, ny = squares[0] - 1, squares[1] - 1
    gx, gy = np.meshgrid(np.arange(nx), np.arange(ny))
    pts = np.stack([(gx.ravel() - (nx - 1) / 2) * square, (gy.ravel() - (ny - 1) / 2) * square,
                    np.zeros(nx * ny)], 1)
    return pts.astype(np.float32)


def board_texture(squares=(9, 6), square: float = 0.035, px: int = 32, margin: int = 1):
    """(texture (Ht, Wt) in [0, 1], extent (x0, y0, x1, y1) [m]) of a board with a white margin of
    `margin` squares; `px` texture pixels per square."""
    nx, ny = squares[0] + 2 * margin, squares[1] + 2 * margin
    jj, ii = np.meshgrid(np.arange(nx * px) // px, np.arange(ny * px) // px)
    inside = (ii >= margin) & (ii < ny - margin) & (jj >= margin) & (jj < nx - margin)
    tex = np.where(inside & ((ii + jj) % 2 == 0), 0.1, 0.9).astype(np.float32)
    w, h = nx * square, ny * square
    return tex, (-w / 2, -h / 2, w / 2, h / 2)


def render_views(K, shape=(480, 640), n_views: int = 10, squares=(9, 6), square: float = 0.035, seed: int = 0,
                 supersample: int = 4, noise: float = 0.0):
    """Grey images (n, H, W) of the board from n random poses that keep it in view, and their
    cameras. Poses: 0.35–0.6 m above the board, tilted up to 25°, turned at random."""
    rng = np.random.default_rng(seed)
    tex, ext = board_texture(squares, square)
    pts = board_points(squares, square)
    H, W = shape
    imgs, cams = [], []
    while len(imgs) < n_views:
        yaw = rng.uniform(-np.pi, np.pi)
        tilt = rng.uniform(0, np.radians(25))
        dist = rng.uniform(0.35, 0.6)
        az = rng.uniform(-np.pi, np.pi)
        target = np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.0])
        pos = target + dist * np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        fwd = (target - pos) / np.linalg.norm(target - pos)
        up = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        right = np.cross(fwd, up)
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        R = np.stack([right, down, fwd]).astype(np.float32)
        cam = camera.Camera(np.asarray(K, np.float32), R, (-R @ pos).astype(np.float32))
        uv, z = camera.project(cam, pts)
        uv = np.asarray(uv)
        if np.any(np.asarray(z) <= 0) or uv.min() < 30 or uv[:, 0].max() > W - 30 or uv[:, 1].max() > H - 30:
            continue
        img = np.asarray(camera.render_ground(cam, tex, ext, shape, supersample=supersample, background=0.9))
        if noise:
            img = np.clip(img + noise * rng.standard_normal(img.shape), 0, 1)
        imgs.append(img.astype(np.float32))
        cams.append(cam)
    return np.stack(imgs), cams


def calibrate(images, squares=(9, 6), square: float = 0.035, names=None) -> dict:
    """Intrinsics and distortion from checkerboard images (n, H, W) grey in [0, 1] or uint8.

    Returns {K (3, 3), dist (5,), rms (OpenCV's RMS reprojection error [px]), mean_error (mean
    per-corner reprojection distance [px]), per_view (list), used (image indices), rvecs, tvecs}.
    Images without a detectable board are skipped and listed in `skipped`; fewer than 3 usable
    views raise CalibrationError."""
    import cv2

    pattern = (squares[0] - 1, squares[1] - 1)
    obj = board_points(squares, square)
    names = names or [f"image {i}" for i in range(len(images))]
    img_pts, used, skipped = [], [], []
    shape = None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    for i, im in enumerate(images):
        g = np.asarray(im)
        g = g if g.dtype == np.uint8 else np.clip(np.round(g * 255), 0, 255).astype(np.uint8)
        if shape is None:
            shape = g.shape
        elif g.shape != shape:
            raise CalibrationError(f"{names[i]}: size {g.shape[1]}×{g.shape[0]} differs from the first image's "
                                   f"{shape[1]}×{shape[0]}")
        ok, corners = cv2.findChessboardCorners(g, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok:
            skipped.append(names[i])
            continue
        corners = cv2.cornerSubPix(g, corners, (7, 7), (-1, -1), crit)
        img_pts.append(corners.astype(np.float32))
        used.append(i)
    if len(used) < 3:
        raise CalibrationError(f"only {len(used)} of {len(images)} images show a {squares[0]}×{squares[1]}-square board "
                               f"(need 3); not found in: {', '.join(skipped[:5])}")
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera([obj] * len(used), img_pts, (shape[1], shape[0]), None, None)
    per_view = []
    for pts, rv, tv in zip(img_pts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(obj, rv, tv, K, dist)
        per_view.append(float(np.mean(np.linalg.norm(proj.reshape(-1, 2) - pts.reshape(-1, 2), axis=1))))
    return dict(K=K, dist=dist.ravel(), rms=float(rms), mean_error=float(np.mean(per_view)), per_view=per_view,
                used=used, skipped=skipped, rvecs=rvecs, tvecs=tvecs)


FORMAT = "iartec-camera/1"


def save_calibration(path, res: dict, image_size, squares, square: float, names=None) -> None:
    """Write a `calibrate` result as JSON (format iartec-camera/1): K (3 × 3) [px], dist (k1, k2,
    p1, p2, k3) (OpenCV's model), image_size (width, height) [px], the board (squares, square [m]),
    the reprojection errors [px] and the images used / skipped. Atomic."""
    from iartec_jax.io import atomic_write_json

    names = names or [f"image {i}" for i in range(max(res["used"], default=-1) + 1)]
    atomic_write_json(path, dict(format=FORMAT, K=np.asarray(res["K"]).tolist(), dist=np.asarray(res["dist"]).tolist(),
                                 image_size=[int(v) for v in image_size], squares=[int(v) for v in squares],
                                 square_m=float(square), rms_px=float(res["rms"]), mean_error_px=float(res["mean_error"]),
                                 per_view_px=[float(v) for v in res["per_view"]], used=[names[i] for i in res["used"]],
                                 skipped=list(res["skipped"])))


def load_calibration(path) -> dict:
    """{K (3, 3), dist (5,), image_size (w, h), …} of a calibration JSON; CalibrationError naming
    the file and field otherwise."""
    from iartec_jax.io import read_json

    d = read_json(path, CalibrationError, "camera calibration")
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise CalibrationError(f"{path}: not a camera calibration (expected \"format\": \"{FORMAT}\")")
    try:
        K, dist = np.asarray(d["K"], float), np.asarray(d["dist"], float)
        size = tuple(int(v) for v in d["image_size"])
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationError(f"{path}: field {e} missing or not numbers") from None
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CalibrationError(f"{path}: field 'K' must be a 3 × 3 matrix of finite numbers with fx, fy > 0")
    if dist.ndim != 1 or not np.all(np.isfinite(dist)) or len(size) != 2:
        raise CalibrationError(f"{path}: fields 'dist' (finite numbers) and 'image_size' ([width, height]) expected")
    return dict(d, K=K, dist=dist, image_size=size)


def board_image(squares=(9, 6), px: int = 80, margin: int = 1) -> np.ndarray:
    """A printable board (uint8 grey, black and white squares of `px` pixels, a white margin of
    `margin` squares): print it flat, measure one square's side, pass that as the square size."""
    tex, _ = board_texture(squares, 1.0, px, margin)
    return np.where(tex < 0.5, 0, 255).astype(np.uint8)
