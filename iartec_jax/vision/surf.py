"""U-SURF descriptors in JAX (thesis §6.2): integral images, Haar wavelet responses and the 64-D
upright SURF descriptor at given keypoints, batched over images and keypoints.

Coordinates are pixels: x = column, y = row, (0, 0) the centre of the top-left pixel; a keypoint
is (x, y, s) with s the scale (the thesis's grid features use one chosen s). Around a keypoint, a
20s × 20s window is split into 4 × 4 sub-regions of 5 × 5 sample points spaced s apart; at each
sample the Haar wavelet responses d_x, d_y of side 2s are weighted by a Gaussian (σ = 3.3 s)
centred on the keypoint; each sub-region contributes (Σd_x, Σd_y, Σ|d_x|, Σ|d_y|); the 64 values
are scaled to unit length. Upright: no orientation assignment (robust to small rotations only).

Boxes are rounded to whole pixels and clipped to the image (a box half outside sees only its
inside part). Everything is jnp, jit-able and vmap-able; `descriptors` is differentiable in the
image.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

N_SUB, N_SAMPLES = 4, 5                               # 4 × 4 sub-regions, 5 × 5 samples each
SIGMA_FACTOR = 3.3


def integral_image(img):
    """Zero-padded integral image (H + 1, W + 1) of img (H, W): II[r, c] = Σ img[:r, :c]."""
    img = jnp.asarray(img, jnp.float32)
    ii = jnp.cumsum(jnp.cumsum(img, 0), 1)
    return jnp.pad(ii, ((1, 0), (1, 0)))


def box_sum(ii, r0, c0, r1, c1):
    """Sum of the image over rows [r0, r1) and columns [c0, c1) (integer arrays, any shape),
    clipped to the image; empty boxes sum to 0."""
    H, W = ii.shape[0] - 1, ii.shape[1] - 1
    r0, r1 = jnp.clip(r0, 0, H), jnp.clip(r1, 0, H)
    c0, c1 = jnp.clip(c0, 0, W), jnp.clip(c1, 0, W)
    r1, c1 = jnp.maximum(r1, r0), jnp.maximum(c1, c0)
    return ii[r1, c1] - ii[r0, c1] - ii[r1, c0] + ii[r0, c0]


def haar(ii, x, y, size):
    """Haar wavelet responses (d_x, d_y) of side `size` [px] (even, ≥ 2) centred at pixel (x, y):
    d_x = right half − left half, d_y = lower half − upper half. x, y integer arrays."""
    h = size // 2
    r0, r1, c0, c1 = y - h, y + h, x - h, x + h
    dx = box_sum(ii, r0, x, r1, c1) - box_sum(ii, r0, c0, r1, x)
    dy = box_sum(ii, y, c0, r1, c1) - box_sum(ii, r0, c0, y, c1)
    return dx, dy


def sample_offsets() -> np.ndarray:
    """Sample positions in units of s relative to the keypoint, (20,): −9.5 … 9.5 (the window's
    20 sample rows/columns, 5 per sub-region)."""
    return np.arange(N_SUB * N_SAMPLES) - (N_SUB * N_SAMPLES - 1) / 2


def describe(ii, kp, scale: float):
    """U-SURF descriptors (K, 64) at keypoints kp (K, 2) = (x, y) [px] with one scale s [px]
    (static), on the integral image ii of one image. Layout: sub-region row-major (4 × 4), then
    (Σd_x, Σd_y, Σ|d_x|, Σ|d_y|)."""
    off = jnp.asarray(sample_offsets(), jnp.float32) * scale
    xs = kp[:, 0:1] + off[None, :]                                    # (K, 20)
    ys = kp[:, 1:2] + off[None, :]
    X = jnp.round(xs).astype(jnp.int32)[:, None, :]                   # (K, 1, 20) columns
    Y = jnp.round(ys).astype(jnp.int32)[:, :, None]                   # (K, 20, 1) rows
    size = max(2, 2 * int(round(scale)))
    dx, dy = haar(ii, jnp.broadcast_to(X, (kp.shape[0], 20, 20)), jnp.broadcast_to(Y, (kp.shape[0], 20, 20)), size)
    sig = SIGMA_FACTOR * scale
    g1 = jnp.exp(-(off ** 2) / (2 * sig ** 2))
    w = g1[:, None] * g1[None, :]                                      # (20 rows, 20 cols)
    dx, dy = dx * w, dy * w
    K = kp.shape[0]
    blk = lambda v: v.reshape(K, N_SUB, N_SAMPLES, N_SUB, N_SAMPLES).sum((2, 4))   # noqa: E731  (K, 4, 4)
    d = jnp.stack([blk(dx), blk(dy), blk(jnp.abs(dx)), blk(jnp.abs(dy))], -1).reshape(K, 64)
    n = jnp.sqrt(jnp.sum(d * d, -1, keepdims=True))
    return d / jnp.maximum(n, 1e-12)


def grid_keypoints(shape, n: int, scale: float, margin: float | None = None) -> np.ndarray:
    """n keypoints (x, y) on a regular grid over an image of shape (H, W), keeping the descriptor
    window and its Haar boxes (half-width 10.5·s + 1 unless `margin` [px] is given) inside the
    image: the smallest rows × cols grid (matching the aspect ratio) with at least n points,
    thinned evenly to n. Returns (n, 2) float32."""
    H, W = shape
    m = 9.5 * scale + max(1, round(scale)) + 1 if margin is None else margin
    if H - 2 * m < 1 or W - 2 * m < 1:
        raise ValueError(f"image {W}×{H} px is too small for scale {scale} (needs > {2 * m:.0f} px per side)")
    if n < 1:
        raise ValueError(f"need at least 1 keypoint, got {n}")
    rows = max(1, int(round(np.sqrt(n * (H - 2 * m) / (W - 2 * m)))))
    cols = max(1, int(np.ceil(n / rows)))
    ys = np.linspace(m, H - 1 - m, rows) if rows > 1 else np.array([(H - 1) / 2])
    xs = np.linspace(m, W - 1 - m, cols) if cols > 1 else np.array([(W - 1) / 2])
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    keep = np.round(np.linspace(0, len(pts) - 1, n)).astype(int)
    return pts[keep].astype(np.float32)


def descriptors(images, kp, scale: float):
    """U-SURF descriptors (B, K, 64) of a batch of grey images (B, H, W) at shared keypoints (K, 2).
    Each image's mean is removed first (the descriptor does not depend on it away from the border;
    it keeps the float32 integral image small, so box differences keep their precision)."""
    images = jnp.asarray(images, jnp.float32)
    images = images - jnp.mean(images, (1, 2), keepdims=True)
    return jax.vmap(lambda im: describe(integral_image(im), jnp.asarray(kp, jnp.float32), scale))(images)


def to_grey(img) -> np.ndarray:
    """Grey image (H, W) float32 in [0, 1] from grey (H, W) or colour (H, W, 3|4) RGB(A), uint8 or
    float (ITU-R BT.601 luma weights)."""
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = a[..., :3].astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    elif a.ndim != 2:
        raise ValueError(f"expected a grey (H, W) or colour (H, W, 3) image, got shape {a.shape}")
    a = a.astype(np.float32)
    if np.asarray(img).dtype == np.uint8:
        a = a / 255.0
    return a
