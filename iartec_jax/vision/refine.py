"""Boundary refinement of a sliding-window segmentation (an addition to thesis §6.7, Alg 3).

A window that straddles a terrain boundary sees both terrains, so window votes blur boundaries by
up to half a window, and a textured class (gravel) tends to claim its neighbours' edges. The
refinement re-labels only the pixels near a boundary of the coarse label map, by the image's own
evidence:

1. per pixel, local statistics over a `box`-px square: CIE Lab means, the spread of L, and the
   mean absolute horizontal and vertical L gradients (6 values);
2. per class, a full-covariance Gaussian of those statistics fitted to the class's *interior*
   pixels in this image (no other label within `band` px);
3. a pixel within `reach` px of another label takes, among the labels present within `reach`, the
   one maximising  log N(f; μ_c, Σ_c) + w · log(vote share of c);
4. repeated `iterations` times from the refined map.

Measured on 1792² mosaics (README): pixel accuracy 80 % → 96–98 %. All arrays are pixels; the
work is one jitted JAX function per image size (static sizes), colour conversion by OpenCV.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

MIN_PIXELS = 500          # a class needs this many interior pixels for a colour model


def _box_sum(a, r: int):
    """Sum of a (H, W, ...) over the (2r+1)² square around each pixel, edges mirrored; separable
    running sums (each spans one row or column only, so float32 stays precise; exact for ints)."""
    H, W = a.shape[:2]
    k = 2 * r + 1
    c = jnp.cumsum(jnp.pad(a, ((r, r), (r, r)) + ((0, 0),) * (a.ndim - 2), mode="reflect"), 0)
    c = jnp.concatenate([c[k - 1: k], c[k:] - c[:-k]], 0)[:H]
    c = jnp.cumsum(c, 1)
    return jnp.concatenate([c[:, k - 1: k], c[:, k:] - c[:, :-k]], 1)[:, :W]


def box_mean(a, r: int):
    """Mean of a (H, W, ...) over the (2r+1)² square around each pixel, edges mirrored."""
    return a if r <= 0 else _box_sum(a, r) / (2 * r + 1) ** 2


def box_count(labels, n_classes: int, r: int):
    """Per pixel and class, how many pixels of that label lie in the (2r+1)² square around it
    (int32, exact; edges mirrored). labels (H, W) int."""
    return _box_sum((labels[..., None] == jnp.arange(n_classes)).astype(jnp.int32), r)


def local_statistics(lab, box: int):
    """(H, W, 6) local statistics of a CIE Lab image (H, W, 3) (L in [0, 100]) over box-px squares:
    mean L, a, b; spread of L; mean |∂L/∂x|, |∂L/∂y| (central differences)."""
    lab = jnp.asarray(lab, jnp.float32)
    L = lab[..., 0]
    off = jnp.mean(lab, (0, 1))
    gx = jnp.abs(jnp.pad(L[:, 2:] - L[:, :-2], ((0, 0), (1, 1)), mode="edge")) / 2
    gy = jnp.abs(jnp.pad(L[2:] - L[:-2], ((1, 1), (0, 0)), mode="edge")) / 2
    Lc = L - off[0]
    ch = jnp.concatenate([lab - off, (Lc * Lc)[..., None], gx[..., None], gy[..., None]], -1)
    m = box_mean(ch, box // 2)
    spread = jnp.sqrt(jnp.maximum(m[..., 3] - m[..., 0] ** 2, 0.0))
    return jnp.concatenate([m[..., :3] + off, spread[..., None], m[..., 4:]], -1)


def _class_scores(F, sel, logv, ridge: float):
    """Log-likelihood (H, W) of F under the Gaussian of the pixels `sel`, plus the vote term;
    −inf when sel has fewer than MIN_PIXELS pixels."""
    w = sel.astype(jnp.float32).reshape(-1)
    X = F.reshape(-1, F.shape[-1])
    n = jnp.sum(w)
    mu = (w @ X) / jnp.maximum(n, 1.0)
    Z = X - mu
    S = (Z * w[:, None]).T @ Z / jnp.maximum(n - 1.0, 1.0)
    S = S + ridge * (1.0 + jnp.trace(S) / S.shape[0]) * jnp.eye(S.shape[0])
    Lc = jnp.linalg.cholesky(S)
    z = jax.scipy.linalg.solve_triangular(Lc, Z.T, lower=True)
    ll = -0.5 * jnp.sum(z * z, 0) - jnp.sum(jnp.log(jnp.diag(Lc)))
    ll = ll.reshape(F.shape[:2]) + logv
    return jnp.where(n >= MIN_PIXELS, ll, -jnp.inf)


@functools.partial(jax.jit, static_argnames=("band", "reach", "box", "iterations"))
def refine_labels(lab, votes, band: int, reach: int, box: int = 31, iterations: int = 2,
                  vote_weight: float = 1.0, ridge: float = 1e-4):
    """Refined labels (H, W) int32 from a CIE Lab image (H, W, 3) and window votes (H, W, C) ≥ 0.
    band, reach, box [px] as in the module docstring."""
    C = votes.shape[-1]
    F = local_statistics(lab, box)
    share = votes / jnp.maximum(jnp.sum(votes, -1, keepdims=True), 1e-12)
    logv = vote_weight * jnp.log(share + 1e-6)
    labels = jnp.argmax(votes, -1).astype(jnp.int32)
    for _ in range(iterations):
        interior = jnp.max(box_count(labels, C, band), -1) == (2 * band + 1) ** 2
        near = box_count(labels, C, reach)
        fixed = jnp.max(near, -1) == (2 * reach + 1) ** 2
        score = jnp.stack([_class_scores(F, interior & (labels == c), logv[..., c], ridge) for c in range(C)], -1)
        score = jnp.where(near > 0, score, -jnp.inf)
        best = jnp.argmax(score, -1).astype(jnp.int32)
        ok = jnp.isfinite(jnp.max(score, -1))
        labels = jnp.where(fixed | ~ok, labels, best)
    return labels


def refine(image, votes, window: int, box: int = 31, iterations: int = 2) -> np.ndarray:
    """Refined labels (H, W) uint8 of an RGB image (H, W, 3) in [0, 1] from its window votes
    (H, W, C): interior band = window/4, reach = window/2 [px] (window = the classifier's view size)."""
    import cv2

    lab = cv2.cvtColor(np.ascontiguousarray(image, np.float32), cv2.COLOR_RGB2Lab)
    H, W = lab.shape[:2]
    band = max(1, min(window // 4, (min(H, W) - 1) // 2))
    reach = max(band, min(window // 2, (min(H, W) - 1) // 2))
    out = refine_labels(jnp.asarray(lab), jnp.asarray(votes, jnp.float32), band, reach,
                        min(box, (min(H, W) - 1) | 1), iterations)
    return np.asarray(out).astype(np.uint8)
