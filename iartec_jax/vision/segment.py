"""Mixed-terrain images (thesis §6.7, Alg 3, Eq 8.3, Table 8.5): sliding-window classification with
per-pixel voting, mosaics of several terrains with exact masks, and per-class scores.

`segment` places classification points on a grid (step `stride` [px]); around each it takes the
window the model was trained on (its view size; the image is reflect-padded at the border so every
window is whole), classifies it, and adds the window's decision values (softmax-normalised) to
every pixel within `radius` of the point. Each pixel's label is the class with the largest summed
vote; then pixels near label boundaries are re-labelled by the image's own colour and texture
(`vision.refine`, beyond the thesis: window votes blur boundaries by half a window). Masks are class indices in
the model's class order, 255 = unlabelled.
"""
from __future__ import annotations

import numpy as np

from iartec_jax.classify import validate
from iartec_jax.vision import terrain, views

UNLABELLED = 255


def windows_at(image, points, size: int) -> np.ndarray:
    """Windows (n, size, size, 3) centred on points (n, 2) = (x, y) [px] of an RGB image."""
    import cv2

    h = size // 2
    pad = cv2.copyMakeBorder(image, h, h, h, h, cv2.BORDER_REFLECT)
    out = [pad[int(y): int(y) + size, int(x): int(x) + size] for x, y in np.round(points).astype(int)]
    return np.stack(out).astype(np.float32)


def segment(model: terrain.VisualModel, image, stride: int | None = None, radius: float | None = None,
            refine: bool = True):
    """(labels (H, W) uint8 class indices, votes (H, W, n_classes)) of an RGB image (H, W, 3).
    stride defaults to a quarter of the model's window, radius to 1.35 strides (a window votes
    near its centre only: sharper boundaries than voting over the whole window, measured). With
    `refine` (default) the pixels near label boundaries are re-labelled by the image's local colour
    and texture statistics (`vision.refine`); without it the labels are the plain vote maxima."""
    H, W = image.shape[:2]
    size = model.spec.size
    stride = max(1, size // 4) if stride is None else int(stride)
    radius = 1.35 * stride if radius is None else float(radius)
    xs = np.arange(stride / 2, W, stride)
    ys = np.arange(stride / 2, H, stride)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    F = terrain.features(model.spec, model.vocabs, windows_at(image, pts, size))
    from iartec_jax.classify import nodes

    d = np.asarray(model.estimator.decision_function(np.asarray(nodes.normalize(model.norm, F))))
    if d.ndim == 1:
        d = np.stack([-d, d], 1)
    p = np.exp(d - d.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    votes = np.zeros((H, W, p.shape[1]), np.float32)
    yy, xx = np.mgrid[0:H, 0:W]
    r2 = radius ** 2
    for (x, y), pi in zip(pts, p):
        x0, x1 = int(max(0, np.floor(x - radius))), int(min(W, np.ceil(x + radius) + 1))
        y0, y1 = int(max(0, np.floor(y - radius))), int(min(H, np.ceil(y + radius) + 1))
        m = (xx[y0:y1, x0:x1] - x) ** 2 + (yy[y0:y1, x0:x1] - y) ** 2 <= r2
        votes[y0:y1, x0:x1][m] += pi
    if refine:
        from iartec_jax.vision import refine as _refine

        return _refine.refine(image, votes, size), votes
    return np.argmax(votes, 2).astype(np.uint8), votes


def mosaic(photos, classes, shape=(1792, 1792), n_regions: int = 5, seed: int = 0, view_size: int = 448):
    """(image (H, W, 3), mask (H, W) uint8) of Voronoi regions, each filled with an augmented view of
    a random photograph at the pixel scale of training views of `view_size` px (so textures look
    as they did in training); the mask holds each pixel's class index exactly. Keep regions larger
    than the classifier's window (the defaults give regions of about 1.8 windows across)."""
    rng = np.random.default_rng(seed)
    H, W = shape
    seeds = rng.uniform([0, 0], [W, H], (n_regions, 2))
    yy, xx = np.mgrid[0:H, 0:W]
    region = np.argmin((xx[..., None] - seeds[:, 0]) ** 2 + (yy[..., None] - seeds[:, 1]) ** 2, 2)
    img = np.zeros((H, W, 3), np.float32)
    mask = np.zeros((H, W), np.uint8)
    side = max(H, W)
    for r in range(n_regions):
        ph = photos[int(rng.integers(len(photos)))]
        f = side / view_size
        v = views.random_view(ph.image, side, rng, perspective=0.0, zoom=(0.7 * f, 1.5 * f))[:H, :W]
        m = region == r
        img[m] = v[m]
        mask[m] = classes.index(ph.label)
    return img, mask


def scores(pred, mask, n_classes: int, class_names=None) -> dict:
    """Per-class precision (Eq 8.3: of the pixels labelled c, the share that are c), recall, the
    pixel confusion matrix and accuracy over labelled pixels (mask ≠ 255)."""
    pred, mask = np.asarray(pred).ravel(), np.asarray(mask).ravel()
    ok = mask != UNLABELLED
    if np.any(mask[ok] >= n_classes):
        raise ValueError(f"mask has class index {int(mask[ok].max())} ≥ the model's {n_classes} classes")
    m = validate.metrics(mask[ok], pred[ok], n_classes, class_names)
    return dict(precision=m["precision"], recall=m["recall"], confusion=m["confusion"], accuracy=m["accuracy"],
                n_pixels=int(ok.sum()), classes=m["classes"])


#: overlay colours (RGB in [0, 1]) of class indices 0, 1, … (cycled past 8)
PALETTE = np.array([[60, 180, 75], [230, 25, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180],
                    [70, 240, 240], [240, 50, 230]]) / 255.0


def overlay(image, labels, classes) -> np.ndarray:
    """The image (H, W, 3) RGB in [0, 1] blended half and half with the class colours of `labels`
    (H, W), with a key strip (one colour swatch and name per class) below it: (H + k, W, 3) uint8
    BGR, ready for cv2.imwrite."""
    import cv2

    img = np.asarray(image, float)
    lab = np.asarray(labels, int)
    blend = np.clip(0.5 * img + 0.5 * PALETTE[lab % len(PALETTE)], 0, 1)
    out = (blend[..., ::-1] * 255).astype(np.uint8)
    W = out.shape[1]
    scale = max(0.4, min(1.2, W / 900))
    row_h = int(28 * scale) + 6
    per_row = max(1, W // int(220 * scale))
    rows = -(-len(classes) // per_row)
    key = np.full((rows * row_h + 6, W, 3), 255, np.uint8)
    for i, name in enumerate(classes):
        x, y = (i % per_row) * (W // per_row) + 6, (i // per_row) * row_h + 6
        bgr = tuple(int(v) for v in (PALETTE[i % len(PALETTE)][::-1] * 255))
        cv2.rectangle(key, (x, y), (x + row_h - 8, y + row_h - 8), bgr, -1)
        cv2.putText(key, str(name), (x + row_h, y + row_h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (0, 0, 0),
                    max(1, int(round(scale))), cv2.LINE_AA)
    return np.concatenate([out, key], 0)
