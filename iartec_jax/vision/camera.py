"""Pinhole camera (thesis §7.10, §8.6): intrinsics K with skew, extrinsics R, T; world → image,
image → ground under the flat-ground assumption, and rendering of a textured ground plane into a
camera image (training views now, the robot's head camera later).

Frames: world x, y on the ground, z up [m]; camera x right, y down, z forward (optical axis)
[m]; image u = column, v = row [px], (0, 0) the centre of the top-left pixel. A world point X maps
to the camera as X_c = R X + T and to the image as [u, v, 1]ᵀ ∝ K X_c with
K = [[f_x, s, c_x], [0, f_y, c_y], [0, 0, 1]]. Pure jnp, jit/vmap-able, differentiable.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Camera(NamedTuple):
    """K (3, 3) intrinsics [px], R (3, 3) world→camera rotation, T (3,) translation [m]."""

    K: jax.Array
    R: jax.Array
    T: jax.Array


def intrinsics(fx, fy, cx, cy, skew=0.0):
    """K (3, 3) from focal lengths f_x, f_y [px], principal point (c_x, c_y) [px] and skew [px]."""
    return jnp.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], jnp.float32)


def rotation(roll, pitch, yaw):
    """World→camera rotation of a camera looking along the world +x axis when all angles are 0,
    then turned by yaw (about world z), pitched down by `pitch` and rolled by `roll` [rad]."""
    base = jnp.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]], jnp.float32)   # x_c = −y, y_c = −z, z_c = x
    cz, sz = jnp.cos(yaw), jnp.sin(yaw)
    Rz = jnp.array([[cz, sz, 0.0], [-sz, cz, 0.0], [0.0, 0.0, 1.0]])                     # world → yawed
    cp, sp = jnp.cos(pitch), jnp.sin(pitch)
    Rp = jnp.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])                      # pitch down about x_c
    cr, sr = jnp.cos(roll), jnp.sin(roll)
    Rr = jnp.array([[cr, sr, 0.0], [-sr, cr, 0.0], [0.0, 0.0, 1.0]])                      # roll about z_c
    return (Rr @ Rp @ base @ Rz).astype(jnp.float32)


def look_from(K, position, roll=0.0, pitch=0.0, yaw=0.0) -> Camera:
    """Camera at world `position` (3,) [m] with the given attitude (see `rotation`)."""
    R = rotation(roll, pitch, yaw)
    return Camera(jnp.asarray(K, jnp.float32), R, -R @ jnp.asarray(position, jnp.float32))


def centre(cam: Camera):
    """Optical centre in the world (3,) [m]: −Rᵀ T."""
    return -cam.R.T @ cam.T


def project(cam: Camera, X):
    """World points X (n, 3) [m] → pixels (n, 2) and depths z_c (n,) [m] (> 0: in front)."""
    Xc = jnp.asarray(X, jnp.float32) @ cam.R.T + cam.T
    z = Xc[:, 2]
    uvw = Xc @ cam.K.T
    return uvw[:, :2] / jnp.where(jnp.abs(z) > 1e-12, z, 1e-12)[:, None], z


def rays(cam: Camera, uv):
    """World-frame ray directions (n, 3) (unnormalised) through pixels uv (n, 2)."""
    uv1 = jnp.concatenate([jnp.asarray(uv, jnp.float32), jnp.ones((uv.shape[0], 1), jnp.float32)], 1)
    return jnp.linalg.solve(cam.K, uv1.T).T @ cam.R                   # Rᵀ K⁻¹ [u v 1]ᵀ


def to_ground(cam: Camera, uv, ground_z: float = 0.0):
    """Image → ground under the flat-ground assumption: the points (n, 3) [m] where the rays through
    pixels uv (n, 2) meet the plane z = ground_z, and a mask (n,) of pixels that see the ground
    (ray going down, in front of the camera). Points of pixels above the horizon are set to the
    camera centre (never NaN); use the mask."""
    c = centre(cam)
    d = rays(cam, uv)
    ok = d[:, 2] < -1e-9
    t = jnp.where(ok, (ground_z - c[2]) / jnp.where(ok, d[:, 2], -1.0), 0.0)
    ok = ok & (t > 0)
    return c[None, :] + jnp.where(ok, t, 0.0)[:, None] * d, ok


def pixel_grid(shape):
    """Pixel centres (H·W, 2) = (u, v) of an image of shape (H, W), row-major."""
    H, W = shape
    v, u = np.mgrid[0:H, 0:W]
    return np.stack([u.ravel(), v.ravel()], 1).astype(np.float32)


def render_ground(cam: Camera, texture, extent, shape, *, supersample: int = 1, background: float = 0.0):
    """Camera image (H, W[, C]) of a textured flat ground z = 0.

    texture (Ht, Wt[, C]): the ground seen from above, row = y, column = x; extent
    (x0, y0, x1, y1) [m]: the ground rectangle it covers (pixel centres at the cell centres);
    outside it, and above the horizon, pixels take `background`. Bilinear texture lookup;
    supersample s > 1 averages s × s rays per pixel (anti-aliasing)."""
    H, W = shape
    tex = jnp.asarray(texture, jnp.float32)
    if tex.ndim == 2:
        tex = tex[..., None]
    Ht, Wt = tex.shape[:2]
    s = int(supersample)
    sub = (np.arange(s) + 0.5) / s - 0.5
    du, dv = np.meshgrid(sub, sub)
    uv = pixel_grid(shape)[:, None, :] + np.stack([du.ravel(), dv.ravel()], 1)[None]    # (HW, s², 2)
    P, ok = to_ground(cam, jnp.asarray(uv.reshape(-1, 2)))
    x0, y0, x1, y1 = extent
    col = (P[:, 0] - x0) / (x1 - x0) * Wt - 0.5
    row = (P[:, 1] - y0) / (y1 - y0) * Ht - 0.5
    inside = ok & (col >= -0.5) & (col <= Wt - 0.5) & (row >= -0.5) & (row <= Ht - 0.5)
    coords = jnp.stack([jnp.clip(row, 0, Ht - 1), jnp.clip(col, 0, Wt - 1)])
    vals = jnp.stack([jax.scipy.ndimage.map_coordinates(tex[..., c], coords, order=1) for c in range(tex.shape[2])], -1)
    vals = jnp.where(inside[:, None], vals, background)
    img = vals.reshape(H * W, s * s, -1).mean(1).reshape(H, W, -1)
    return img[..., 0] if jnp.asarray(texture).ndim == 2 else img
