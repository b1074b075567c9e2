"""The fast-Hessian detector (thesis §6.2): box-filter approximations of the Hessian's second
derivatives on the integral image, the determinant response det(H) ≈ D_xx D_yy − (w D_xy)² over a
scale space of filter sizes, 3 × 3 × 3 non-maximum suppression, and thresholds that reach a target
keypoint count (the adjuster of Eq 6.5 and an exact one).

Filter of side L (9, 15, 21, 27, … [px]) has lobes l = L/3: D_yy is three stacked l × (2l − 1)
boxes weighted +1, −2, +1 (D_xx the same turned), D_xy four l × l boxes (+, −, −, +) around the
centre with a one-pixel cross between them. Responses are divided by L² (scale-normalised); the
scale of a keypoint is s = 1.2 L / 9 [px]. Pure jnp on one grey image; jit/vmap-able.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.vision.surf import box_sum, integral_image

W_XY = 0.9
SIZES = (9, 15, 21, 27, 39, 51)


def responses(ii, L: int):
    """(D_xx, D_yy, D_xy) (H, W) with filter side L at every pixel of the image behind ii."""
    H, W = ii.shape[0] - 1, ii.shape[1] - 1
    y, x = jnp.mgrid[0:H, 0:W]
    lobe = L // 3
    b = (L - 1) // 2
    w = 2 * lobe - 1
    hw = (w - 1) // 2

    def yy(x, y):           # three stacked lobes along y, width w
        whole = box_sum(ii, y - b, x - hw, y + b + 1, x + hw + 1)
        mid = box_sum(ii, y - lobe // 2, x - hw, y - lobe // 2 + lobe, x + hw + 1)
        return whole - 3 * mid

    dyy = yy(x, y)
    whole = box_sum(ii, y - hw, x - b, y + hw + 1, x + b + 1)
    mid = box_sum(ii, y - hw, x - lobe // 2, y + hw + 1, x - lobe // 2 + lobe)
    dxx = whole - 3 * mid
    q = lambda r0, c0: box_sum(ii, r0, c0, r0 + lobe, c0 + lobe)      # noqa: E731
    dxy = q(y - lobe, x - lobe) + q(y + 1, x + 1) - q(y - lobe, x + 1) - q(y + 1, x - lobe)
    n = float(L * L)
    return dxx / n, dyy / n, dxy / n


def det_hessian(img, sizes=SIZES):
    """Scale-normalised det(H) responses (S, H, W) of a grey image for each filter side."""
    ii = integral_image(jnp.asarray(img, jnp.float32) - jnp.mean(img))
    out = []
    for L in sizes:
        dxx, dyy, dxy = responses(ii, int(L))
        out.append(dxx * dyy - (W_XY * dxy) ** 2)
    return jnp.stack(out)


@functools.partial(jax.jit, static_argnames=("sizes", "max_points"))
def candidates(img, sizes=SIZES, max_points: int = 4096):
    """Local maxima of det(H) over space and scale (3 × 3 × 3, interior scales only, away from the
    border of the largest filter): (x, y, s, response) arrays of max_points entries, strongest
    first; unused entries have response −inf."""
    R = det_hessian(img, sizes)
    S, H, W = R.shape
    pad = jnp.pad(R, 1, constant_values=-jnp.inf)
    nb = jnp.stack([pad[1 + ds:1 + ds + S, 1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
                    for ds in (-1, 0, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (ds, dy, dx) != (0, 0, 0)])
    is_max = (R > nb.max(0)) & (R > 0)
    m = (max(sizes) - 1) // 2 + 1
    yy, xx = jnp.mgrid[0:H, 0:W]
    inner = (yy >= m) & (yy < H - m) & (xx >= m) & (xx < W - m)
    sidx = jnp.arange(S)[:, None, None]
    ok = is_max & inner[None] & (sidx > 0) & (sidx < S - 1)
    score = jnp.where(ok, R, -jnp.inf).ravel()
    val, idx = jax.lax.top_k(score, max_points)
    s_i, rem = idx // (H * W), idx % (H * W)
    L = jnp.asarray(sizes, jnp.float32)[s_i]
    return (rem % W).astype(jnp.float32), (rem // W).astype(jnp.float32), 1.2 * L / 9.0, val


def detect(img, threshold: float, sizes=SIZES, max_points: int = 4096):
    """Keypoints (n, 3) = (x, y, s) [px] whose det(H) response exceeds `threshold`, strongest first."""
    x, y, s, v = (np.asarray(a) for a in candidates(img, tuple(sizes), max_points))
    keep = v > threshold
    return np.stack([x[keep], y[keep], s[keep]], 1)


def threshold_for_count(img, n: int, sizes=SIZES, max_points: int = 4096) -> float:
    """The threshold that keeps exactly the n strongest candidates (between the n-th and n+1-th
    response; all of them when there are fewer)."""
    v = np.asarray(candidates(img, tuple(sizes), max_points)[3])
    v = v[np.isfinite(v)]
    if len(v) <= n:
        return 0.0
    return float(0.5 * (v[n - 1] + v[n]))


def adjust_threshold(threshold: float, n_found: int, n_target: int, gain: float = 1.0,
                     lo: float = 0.5, hi: float = 2.0) -> float:
    """Threshold update of Eq 6.5 for the next image/frame: t ← t · (n_found / n_target)^gain, the
    factor bounded to [lo, hi] so one odd frame cannot throw it far (n_found = 0 halves t)."""
    f = (max(n_found, 0) / max(n_target, 1)) ** gain if n_found > 0 else lo
    return float(threshold * min(max(f, lo), hi))


def detect_count(img, n_target: int, threshold: float = 1e-3, tolerance: float = 0.05, max_iter: int = 20,
                 sizes=SIZES, max_points: int = 4096):
    """Iterate `adjust_threshold` (Eq 6.5) on one image until the keypoint count is within
    ±tolerance of n_target or max_iter. Returns (keypoints (n, 3), threshold, iterations)."""
    x, y, s, v = (np.asarray(a) for a in candidates(img, tuple(sizes), max_points))
    t, gain = float(threshold), 1.0
    prev = None
    for it in range(1, max_iter + 1):
        n = int(np.sum(v > t))
        if abs(n - n_target) <= tolerance * n_target:
            break
        if prev is not None and (prev - n_target) * (n - n_target) < 0:
            gain *= 0.5                                               # overshoot: damp the update
        prev = n
        t = adjust_threshold(t, n, n_target, gain)
    keep = v > t
    return np.stack([x[keep], y[keep], s[keep]], 1), t, it
