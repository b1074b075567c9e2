"""Image datasets and training views (thesis §8.4 protocol, with augmentation): a folder
`<class>/<image files>` read with OpenCV, and many square views cut from each photograph:
crop position, zoom, rotation, illumination (gain, offset, gamma, colour cast), motion blur,
noise, and perspective views of the photograph laid on flat ground seen by a pitched camera
(`camera` module; rendered through the exact ground-plane homography).

Images are float32 RGB in [0, 1], (H, W, 3); seeds make every view reproducible.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from iartec_jax.vision import camera

EXTS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
MIN_SIDE = 32


class ImageError(ValueError):
    """An unreadable or unusable image or dataset folder (the message names the file)."""


def _decode(p: Path, flag: int) -> np.ndarray:
    """The OpenCV decode of file p with `flag`; ImageError naming the file if it is not an image."""
    import cv2

    data = np.fromfile(p, np.uint8) if p.is_file() else None
    img = cv2.imdecode(data, flag) if data is not None and data.size else None
    if img is None:
        raise ImageError(f"{p}: not a readable image")
    return img


def read_image(path) -> np.ndarray:
    """RGB float32 (H, W, 3) in [0, 1] of an image file (grey images are repeated to 3 channels,
    alpha dropped, 16-bit scaled)."""
    import cv2

    p = Path(path)
    img = _decode(p, cv2.IMREAD_UNCHANGED)
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, 2)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2RGB)
    img = img.astype(np.float32) / scale
    if min(img.shape[:2]) < MIN_SIDE:
        raise ImageError(f"{p}: {img.shape[1]}×{img.shape[0]} px is too small (need ≥ {MIN_SIDE} px per side)")
    return img


class Photo:
    """A labelled photograph. `image` (RGB float32 (H, W, 3) in [0, 1]) is the array given, or —
    for a photo of a folder — read from `path` each time it is asked for, so a dataset of any size
    holds no pixels until a view is cut (read it once per use)."""

    __slots__ = ("label", "path", "_image")

    def __init__(self, label: str, path: str, image: np.ndarray | None = None):
        self.label, self.path, self._image = label, path, image

    @property
    def image(self) -> np.ndarray:
        return self._image if self._image is not None else read_image(self.path)

    def __repr__(self):
        return f"Photo({self.label!r}, {self.path!r})"


def check_image(path) -> tuple:
    """(H, W) of a readable image file (to 8 px: decoded at 1/8 scale, which is fast for JPEG;
    exact near MIN_SIDE); ImageError naming the file otherwise."""
    import cv2

    p = Path(path)
    img = _decode(p, cv2.IMREAD_REDUCED_GRAYSCALE_8)
    H, W = img.shape[0] * 8, img.shape[1] * 8                      # within 8 px of the true size
    if min(H, W) < MIN_SIDE + 8:                                      # near the limit: the exact size
        H, W = read_image(p).shape[:2]
    if min(H, W) < MIN_SIDE:
        raise ImageError(f"{p}: {W}×{H} px is too small (need ≥ {MIN_SIDE} px per side)")
    return H, W


def load_folder(root) -> tuple[list[Photo], list[str]]:
    """Photos of a dataset folder `<class>/<image files>` (classes = sorted folder names). Every
    file is checked readable here, before any work; pixels are read when a view is cut."""
    root = Path(root)
    if not root.is_dir():
        raise ImageError(f"{root}: not a folder (expected <class>/<image files>)")
    classes = sorted(p.name for p in root.iterdir() if p.is_dir() and any(f.suffix.lower() in EXTS for f in p.iterdir()))
    if not classes:
        raise ImageError(f"{root}: no class sub-folders with images ({', '.join(EXTS)})")
    files = [(c, f) for c in classes for f in sorted((root / c).iterdir()) if f.suffix.lower() in EXTS]
    for _, f in files:
        check_image(f)
    return [Photo(c, str(f)) for c, f in files], classes


def ground_homography(cam: camera.Camera, extent, tex_shape) -> np.ndarray:
    """3 × 3 homography from texture pixels (col, row) of a texture covering `extent`
    (x0, y0, x1, y1) [m] of the ground z = 0 to image pixels (u, v) of `cam`."""
    x0, y0, x1, y1 = extent
    Ht, Wt = tex_shape
    A = np.array([[(x1 - x0) / Wt, 0, x0 + 0.5 * (x1 - x0) / Wt],
                  [0, (y1 - y0) / Ht, y0 + 0.5 * (y1 - y0) / Ht],
                  [0, 0, 1]])                                      # texture px → ground (x, y, 1)
    K, R, T = (np.asarray(a, np.float64) for a in cam)
    G = K @ np.stack([R[:, 0], R[:, 1], T], 1)                      # ground (x, y, 1) → image
    return G @ A


def random_view(img, size: int, rng, *, zoom=(0.7, 1.5), rotate=True, perspective: float = 0.3,
                photometric: bool = True) -> np.ndarray:
    """One augmented square view (size, size, 3) of a photograph."""
    import cv2

    H, W = img.shape[:2]
    if rng.random() < perspective:
        # the photo as a ground patch 1 m across; a camera 0.25–0.5 m up, pitched 35–75° down
        side = 1.0
        ext = (-side / 2, -side / 2 * H / W, side / 2, side / 2 * H / W)
        h = rng.uniform(0.25, 0.5)
        pitch = np.radians(rng.uniform(35, 75))
        f = size / (2 * np.tan(np.radians(rng.uniform(20, 30))))
        K = camera.intrinsics(f, f, (size - 1) / 2, (size - 1) / 2)
        yaw = rng.uniform(-np.pi, np.pi)
        d = h / np.tan(pitch)                                         # ground distance to the image centre
        pos = np.array([-d * np.cos(yaw), -d * np.sin(yaw), h]) + rng.uniform(-0.1, 0.1, 3) * [1, 1, 0]
        cam = camera.look_from(K, pos, pitch=pitch, yaw=yaw)
        Hm = ground_homography(cam, ext, (H, W))
        view = cv2.warpPerspective(img, Hm, (size, size), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REFLECT)
    else:
        z = rng.uniform(*zoom) * min(H, W) / (1.6 * size)                # source px per view px
        ang = rng.uniform(-180, 180) if rotate else 0.0
        half = 0.5 * size * z * 1.42
        cx = rng.uniform(min(half, W / 2), max(W - half, W / 2))
        cy = rng.uniform(min(half, H / 2), max(H - half, H / 2))
        M = cv2.getRotationMatrix2D((cx, cy), ang, 1.0 / z)
        M[:, 2] += np.array([size / 2, size / 2]) - np.array([cx, cy])
        view = cv2.warpAffine(img, M, (size, size), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REFLECT)
    if photometric:
        view = view * rng.uniform(0.75, 1.25) * rng.uniform(0.95, 1.05, 3) + rng.uniform(-0.08, 0.08)
        view = np.clip(view, 0, 1) ** rng.uniform(0.8, 1.25)
        if rng.random() < 0.3:                                         # motion blur
            n = int(rng.integers(3, 8))
            k = np.zeros((n, n), np.float32)
            k[n // 2] = 1.0 / n
            k = cv2.warpAffine(k, cv2.getRotationMatrix2D(((n - 1) / 2, (n - 1) / 2), rng.uniform(0, 180), 1.0), (n, n))
            view = cv2.filter2D(view, -1, k / max(k.sum(), 1e-6))
        view = view + rng.normal(0, rng.uniform(0, 0.02), view.shape)
    return np.clip(view, 0, 1).astype(np.float32)


def make_views(photos, n_per_photo: int, size: int, seed: int = 0, **kw):
    """(views (N, size, size, 3), labels (N,) class names, photo index (N,)) for every photo."""
    rng = np.random.default_rng(seed)
    out, labels, src = [], [], []
    for i, ph in enumerate(photos):
        img = ph.image
        for _ in range(n_per_photo):
            out.append(random_view(img, size, rng, **kw))
            labels.append(ph.label)
            src.append(i)
    return np.stack(out), np.array(labels), np.array(src)


def straddle(a, b, rng) -> np.ndarray:
    """View a (size, size, 3) with the part beyond a random straight line replaced by view b: the
    line keeps a's centre on a's side, 8–40 % of the side away from it (a view across a terrain
    boundary that answers for its centre)."""
    size = a.shape[0]
    yy, xx = np.mgrid[0:size, 0:size] - (size - 1) / 2
    th, d = rng.uniform(0, 2 * np.pi), rng.uniform(0.08, 0.4) * size
    keep = (np.cos(th) * xx + np.sin(th) * yy) < d
    return np.where(keep[..., None], a, b).astype(np.float32)


def boundary_views(photos, n_per_photo: int, size: int, seed: int = 0, **kw):
    """Views that straddle a terrain boundary, for training windows to answer for their centre:
    (views (N, size, size, 3), labels (N,), photo index (N,)). Each is a view of photo i cut by a
    random straight line (straddle); the other side is a view of a photo of another class.
    Labelled by photo i's class. Holds every photo's pixels at once: for small sets (a folder of
    any size trains through `vision.train`, which keeps a bounded pool of other-class views)."""
    rng = np.random.default_rng(seed)
    imgs = [ph.image for ph in photos]
    out, labels, src = [], [], []
    for i, ph in enumerate(photos):
        others = [k for k, p in enumerate(photos) if p.label != ph.label]
        if not others:
            continue
        for _ in range(n_per_photo):
            a = random_view(imgs[i], size, rng, **kw)
            b = random_view(imgs[int(rng.choice(others))], size, rng, **kw)
            out.append(straddle(a, b, rng))
            labels.append(ph.label)
            src.append(i)
    if not out:
        return np.zeros((0, size, size, 3), np.float32), np.array([], str), np.array([], int)
    return np.stack(out).astype(np.float32), np.array(labels), np.array(src)


def tiles(img, size: int) -> np.ndarray:
    """Non-overlapping size × size patches (n, size, size, 3) covering an image, centred; an image
    smaller than `size` on a side is first scaled up to it (area-preserving aspect)."""
    import cv2

    H, W = img.shape[:2]
    if min(H, W) < size:
        f = size / min(H, W)
        img = cv2.resize(img, (max(size, int(round(W * f))), max(size, int(round(H * f)))), interpolation=cv2.INTER_CUBIC)
        H, W = img.shape[:2]
    ny, nx = H // size, W // size
    y0, x0 = (H - ny * size) // 2, (W - nx * size) // 2
    out = [img[y0 + i * size: y0 + (i + 1) * size, x0 + j * size: x0 + (j + 1) * size] for i in range(ny) for j in range(nx)]
    return np.stack(out).astype(np.float32)
