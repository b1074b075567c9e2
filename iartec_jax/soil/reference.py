"""Independent reference soil for "measured" force logs (plain numpy; never the PTP model).

A per-ground-point plastic/elastic Bekker–Wong bed, in the spirit of SCM-type terramechanics:
* the bed is a 1 mm heightfield of ground points, each remembering its plastic sinkage z_p and the
  pressure it yielded at;
* a point under the foot whose depth exceeds z_p yields at Bekker's p = (k_c/b + k_phi) z^n,
  with b the equivalent diameter of the *current* contact patch; a point above its z_p unloads
  elastically, p = max(0, p_yield − k_e (z_p − z));
* each loaded point shears with Janosi–Hanamoto against its own slip (translation and twist)
  accumulated while it is in contact;
* the submerged front of a horizontally moving foot meets Rankine passive earth pressure
  (bulldozing), 0.5 γ K_p d² + 2 c √K_p d per unit width, K_p = tan²(45° + φ/2);
* the force sensor has a first-order lag and Gaussian noise.

Units: m, s, N, Pa, rad. Forces are those of the soil on the foot (fz > 0 supports it).
"""
from __future__ import annotations

import math

import numpy as np

from iartec_jax.soil.bekker import BekkerSoil
from iartec_jax.soil.objects import Shape, underside


def _f(x) -> float:
    return float(np.asarray(x))


class ReferenceBed:
    """Stateful reference soil bed over [x0, x1] × [y0, y1] with ground points every `h` [m]."""

    def __init__(self, soil: BekkerSoil, shape: Shape, x_range, y_range, dt: float, *, h: float = 1e-3,
                 v0: float = 1e-3):
        self.shape, self.dt, self.h, self.v0 = shape, dt, h, v0
        self.k_c, self.k_phi, self.n = _f(soil.k_c), _f(soil.k_phi), _f(soil.n)
        self.c, phi, self.K = _f(soil.c), _f(soil.phi), _f(soil.K)
        self.gamma, self.k_e = _f(soil.gamma), _f(soil.k_e)
        self.tan_phi = math.tan(phi)
        self.Kp = math.tan(math.pi / 4 + phi / 2) ** 2
        R = shape.half_extent_xy + 2 * h
        self.x0, self.y0 = x_range[0] - R, y_range[0] - R
        self.gx = np.arange(self.x0, x_range[1] + R + h, h)
        self.gy = np.arange(self.y0, y_range[1] + R + h, h)
        self.zp = np.zeros((self.gx.size, self.gy.size))   # plastic sinkage [m]
        self.py = np.zeros_like(self.zp)                   # yield pressure reached [Pa]
        self.jx = np.zeros_like(self.zp)
        self.jy = np.zeros_like(self.zp)
        self.wr = int(math.ceil(R / h)) + 1
        self.prev = None
        self.b_prev = shape.width

    def step(self, pose) -> np.ndarray:
        """Move the foot to pose (x, y, z, yaw); returns (fx, fy, fz, tx, ty, tz, area)."""
        px, py_, pz, yaw = (float(v) for v in pose)
        prev = np.array(pose, float) if self.prev is None else self.prev
        h, dA, shape = self.h, self.h * self.h, self.shape
        i0 = max(0, int((px - self.x0) / h) - self.wr)
        i1 = min(self.gx.size, int((px - self.x0) / h) + self.wr + 1)
        j0 = max(0, int((py_ - self.y0) / h) - self.wr)
        j1 = min(self.gy.size, int((py_ - self.y0) / h) + self.wr + 1)
        X, Y = np.meshgrid(self.gx[i0:i1], self.gy[j0:j1], indexing="ij")
        dx, dy = X - px, Y - py_
        cy_, sy_ = math.cos(yaw), math.sin(yaw)
        u = underside(shape, cy_ * dx + sy_ * dy, -sy_ * dx + cy_ * dy)
        zf = -(pz + u)                                           # depth of the underside [m]
        inside = np.isfinite(u) & (zf > 0)
        Zp, Py = self.zp[i0:i1, j0:j1], self.py[i0:i1, j0:j1]
        k = self.k_c / max(self.b_prev, 1e-3) + self.k_phi
        yielding = inside & (zf >= Zp)
        p = np.zeros_like(zf)
        p_y = k * np.maximum(np.where(inside, zf, 0.0), 0.0) ** self.n
        p[yielding] = p_y[yielding]
        el = inside & ~yielding
        p[el] = np.maximum(0.0, Py[el] - self.k_e * (Zp[el] - zf[el]))
        Py[yielding] = p_y[yielding]
        Zp[yielding] = zf[yielding]
        loaded = p > 0
        area = loaded.sum() * dA
        self.b_prev = min(shape.width, 2.0 * math.sqrt(area / math.pi)) if area > 0 else shape.width
        # shear (per-point slip, translation + twist)
        ddx, ddy, dyaw = px - prev[0], py_ - prev[1], yaw - prev[3]
        Jx, Jy = self.jx[i0:i1, j0:j1], self.jy[i0:i1, j0:j1]
        Jx[:] = np.where(loaded, Jx + ddx - dyaw * dy, 0.0)
        Jy[:] = np.where(loaded, Jy + ddy + dyaw * dx, 0.0)
        jm = np.sqrt(Jx**2 + Jy**2) + 1e-12
        tau = np.where(loaded, (self.c + p * self.tan_phi) * (1 - np.exp(-jm / self.K)), 0.0)
        sx, sy = -tau * Jx / jm * dA, -tau * Jy / jm * dA
        fz_pts = p * dA
        fx, fy, fz = sx.sum(), sy.sum(), fz_pts.sum()
        tx, ty, tz = (dy * fz_pts).sum(), -(dx * fz_pts).sum(), (dx * sy - dy * sx).sum()
        # bulldozing: passive earth pressure on the submerged front, per unit lateral width
        vh = math.hypot(ddx, ddy) / self.dt
        if vh > 1e-9 and np.isfinite(u).any():
            ux, uy = ddx / self.dt / vh, ddy / self.dt / vh
            lat = (-uy * dx + ux * dy)[np.isfinite(u)]
            bins = np.round(lat / h).astype(int)
            bins -= bins.min()
            lowest = np.full(bins.max() + 1, np.inf)
            np.minimum.at(lowest, bins, u[np.isfinite(u)])
            d = np.maximum(-(pz + lowest[np.isfinite(lowest)]), 0.0)
            Kp, c = self.Kp, self.c
            fb = h * np.sum(0.5 * self.gamma * Kp * d**2 + 2 * c * math.sqrt(Kp) * d) * math.tanh(vh / self.v0)
            fx -= fb * ux
            fy -= fb * uy
        self.prev = np.array(pose, float)
        return np.array([fx, fy, fz, tx, ty, tz, area])


class Sensor:
    """Force/torque sensor: first-order lag (time constant `lag` [s]) and Gaussian noise [N]."""

    def __init__(self, dt, lag=0.005, noise=0.0, seed=0):
        self.a = dt / (lag + dt) if lag > 0 else 1.0
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.state = None
        self.scale = np.array([1, 1, 1, 0.01, 0.01, 0.01]) * noise

    def __call__(self, w):
        w = np.asarray(w[:6], float)
        self.state = w.copy() if self.state is None else self.state + self.a * (w - self.state)
        return self.state + (self.rng.normal(size=6) * self.scale if self.noise > 0 else 0.0)


def reference_forces(soil: BekkerSoil, shape: Shape, traj: np.ndarray, dt: float, *, h: float = 1e-3,
                     lag: float = 0.005, noise: float = 0.0, seed: int = 0):
    """Forces of the reference soil along a foot trajectory.

    Args:
      soil: BekkerSoil; shape: foot/object; traj: (T, 4) rows x, y, z, yaw of the foot's lowest
      point [m, rad] every `dt` [s]; h: ground-point spacing [m]; lag: sensor time constant [s];
      noise: sensor noise standard deviation [N] (torques: noise × 0.01 m); seed: noise seed.
    Returns:
      dict with (T,) arrays fx, fy, fz [N], tx, ty, tz [N·m], area [m^2].
    """
    traj = np.asarray(traj, dtype=float)
    bed = ReferenceBed(soil, shape, (traj[:, 0].min(), traj[:, 0].max()),
                       (traj[:, 1].min(), traj[:, 1].max()), dt, h=h)
    sensor = Sensor(dt, lag, noise, seed)
    raw = np.array([bed.step(row) for row in traj])
    meas = np.array([sensor(w) for w in raw])
    res = {k: meas[:, i] for i, k in enumerate(("fx", "fy", "fz", "tx", "ty", "tz"))}
    res["area"] = raw[:, 6]
    return res
