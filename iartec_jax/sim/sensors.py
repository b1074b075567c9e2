"""Proprioceptive sensors of the hexapod (after thesis Table 3.1) and the per-walk CSV log.

Channels (215), in this order:
- per actuated joint (6 legs × coxa, femur, tibia, foot): position [rad], velocity [rad/s], torque
  [N·m], motor current [A] (I = I_idle + |τ|/k_t) and winding temperature [°C] (first-order
  thermal model C dT/dt = R_w I² − (T − T_amb)/R_th);
- per foot: 3-axis acceleration in the foot frame (specific force, as an accelerometer reads it)
  [m/s²]; spring-cylinder immersion [m] (compression of the passive lower-leg slide); 6-axis
  leg-mount force/torque in the body frame [N, N·m] (quasi-static: foot force and leg weight carried
  to the hip); 4 sole pressure sensors [N] (front, left, rear, right: the normal force shared
  according to the tangential force's direction);
- body: orientation roll, pitch, yaw [rad], gyro (body-frame angular velocity) [rad/s],
  accelerometer (body-frame specific force) [m/s²], supply voltage [V] (battery with internal
  resistance) and total current [A].
Gaussian noise per channel group, scaled by `noise` (0: noiseless), drawn from a JAX key.
"""
from __future__ import annotations

import csv
import io

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.io import atomic_write_text
from iartec_jax.sim.crex import JOINTS, LEG_NAMES

K_T = 2.5          # output torque per motor ampere [N·m/A] (28 N·m at ≈11 A)
I_IDLE = 0.12      # per servo module [A]
I_ELEC = 1.5       # computers and sensors [A]
R_W = 0.6          # winding resistance [Ω]
R_TH = 2.0         # winding-to-ambient thermal resistance [K/W]
C_TH = 60.0        # winding heat capacity [J/K]
T_AMB = 20.0       # ambient [°C]
V_BAT = 25.2       # open-circuit battery voltage [V]
R_BAT = 0.08       # battery internal resistance [Ω]
PRESSURE_GAIN = 0.5

JOINT_FIELDS = ("pos", "vel", "torque", "current", "temp")
FOOT_FIELDS = ("acc_x", "acc_y", "acc_z", "spring", "fx", "fy", "fz", "tx", "ty", "tz",
               "p_front", "p_left", "p_rear", "p_right")
BODY_FIELDS = ("roll", "pitch", "yaw", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z",
               "voltage", "current")

# noise standard deviations per field at noise = 1 (SI units)
META_TAG = "# iartec-walk/1"   # first line of a walk log: the walk's settings as JSON

_SIGMA = dict(pos=1e-3, vel=0.02, torque=0.05, current=0.03, temp=0.05, acc=0.3, spring=1e-4,
              f=0.5, t=0.05, p=0.3, rpy=2e-3, gyro=5e-3, body_acc=0.05, voltage=0.02, body_current=0.05)


def channel_names() -> list[str]:
    """The 215 channel names, in log column order (after `t`)."""
    out = [f"{leg}_{j}_{f}" for f in JOINT_FIELDS for leg in LEG_NAMES for j in JOINTS]
    out += [f"{leg}_foot_{f}" for f in FOOT_FIELDS for leg in LEG_NAMES]
    out += [f"body_{f}" for f in BODY_FIELDS]
    return out


def _sigmas() -> np.ndarray:
    s = [_SIGMA[f] for f in JOINT_FIELDS for _ in range(24)]
    foot = dict(acc_x="acc", acc_y="acc", acc_z="acc", spring="spring", fx="f", fy="f", fz="f", tx="t", ty="t",
                tz="t", p_front="p", p_left="p", p_rear="p", p_right="p")
    s += [_SIGMA[foot[f]] for f in FOOT_FIELDS for _ in range(6)]
    body = dict(roll="rpy", pitch="rpy", yaw="rpy", gyro_x="gyro", gyro_y="gyro", gyro_z="gyro", acc_x="body_acc",
                acc_y="body_acc", acc_z="body_acc", voltage="voltage", current="body_current")
    s += [_SIGMA[body[f]] for f in BODY_FIELDS]
    return np.asarray(s, np.float32)


SIGMAS = _sigmas()
N_CHANNELS = len(SIGMAS)


def rpy(R):
    """Roll, pitch, yaw [rad] (z-y-x convention) of a rotation matrix (3, 3)."""
    return jnp.stack([jnp.arctan2(R[2, 1], R[2, 2]), jnp.arcsin(jnp.clip(-R[2, 0], -1.0, 1.0)),
                      jnp.arctan2(R[1, 0], R[0, 0])])


def measure(idx, d, temp, foot_force, contact_pt, foot_acc, body_acc, dt_sample, key, noise):
    """One sample of all channels.

    Args: idx: dict of static index arrays (qpos/qvel addresses of the 24 joints `jq`, `jv`, their
    actuators `act`, the 6 spring slides `sq`, foot bodies `feet`, coxa bodies `hips`, leg masses
    `leg_mass` (6,)); d: mjx.Data; temp (24,) winding temperatures [°C]; foot_force (6, 3) [N] soil
    on foot (world frame); contact_pt (6, 3) [m]; foot_acc (6, 3), body_acc (3,) world linear
    accelerations of the feet and the body over the sample period [m/s²]; dt_sample [s]; key;
    noise: noise scale.
    Returns (channels (N_CHANNELS,), new temp (24,), total current [A]).
    """
    g = jnp.array([0.0, 0.0, -9.81])
    Rb = d.xmat[1]
    tau = d.actuator_force[idx["act"]]
    cur = I_IDLE + jnp.abs(tau) / K_T
    temp = temp + dt_sample * (R_W * cur**2 - (temp - T_AMB) / R_TH) / C_TH
    joint = [d.qpos[idx["jq"]], d.qvel[idx["jv"]], tau, cur, temp]
    Rf = d.xmat[idx["feet"]]                                          # (6, 3, 3)
    acc_f = jnp.einsum("kji,kj->ki", Rf, foot_acc - g)                # foot-frame specific force
    spring = d.qpos[idx["sq"]]
    hip = d.xpos[idx["hips"]]
    leg_com = d.subtree_com[idx["hips"]]
    f_mount = foot_force + idx["leg_mass"][:, None] * g               # what the leg puts on the body
    t_mount = jnp.cross(contact_pt - hip, foot_force) + jnp.cross(leg_com - hip, idx["leg_mass"][:, None] * g)
    f_b, t_b = f_mount @ Rb, t_mount @ Rb                             # body frame (Rbᵀ v)
    ft_f = jnp.einsum("kji,kj->ki", Rf, foot_force)                   # foot frame
    fn = jnp.maximum(ft_f[:, 2], 0.0)
    dirs = jnp.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    press = jnp.maximum(fn[:, None] / 4 + PRESSURE_GAIN * ft_f[:, :2] @ dirs.T, 0.0) * (fn[:, None] > 0)
    foot = [acc_f[:, 0], acc_f[:, 1], acc_f[:, 2], spring, f_b[:, 0], f_b[:, 1], f_b[:, 2], t_b[:, 0], t_b[:, 1],
            t_b[:, 2], press[:, 0], press[:, 1], press[:, 2], press[:, 3]]
    i_tot = jnp.sum(cur) + I_ELEC
    body = [rpy(Rb), d.qvel[3:6], Rb.T @ (body_acc - g), jnp.array([V_BAT - R_BAT * i_tot, i_tot])]
    ch = jnp.concatenate([v.reshape(-1) for v in joint] + [jnp.stack(foot).reshape(-1)] + body)
    ch = ch + noise * jnp.asarray(SIGMAS) * jax.random.normal(key, ch.shape, ch.dtype)
    return ch, temp, i_tot


def write_csv(path, t, channels, labels, cells, names=None, meta: dict | None = None) -> None:
    """Write one walk as CSV (atomically): header `t`, the channels, `terrain`, `cell_x`, `cell_y`.

    Args: t (S,) [s]; channels (S, C); labels: S terrain names; cells (S, 2) ints (ix, iy); meta: what
    the walk was run with (see `read_meta`), written as a first line `# iartec-walk/1 {json}` so that
    the log alone can be replayed (dataset readers skip `#` lines)."""
    import json

    names = channel_names() if names is None else list(names)
    ch = np.asarray(channels)
    if ch.ndim != 2 or ch.shape[1] != len(names) or ch.shape[0] != len(t):
        raise ValueError(f"{path}: channels of shape {ch.shape} do not match {len(t)} samples × {len(names)} names")
    buf = io.StringIO()
    if meta is not None:
        buf.write(f"{META_TAG} {json.dumps(meta, separators=(',', ':'))}\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", *names, "terrain", "cell_x", "cell_y"])
    cells = np.asarray(cells)
    for k in range(len(t)):
        w.writerow([f"{float(t[k]):.4f}", *(f"{v:.6g}" for v in ch[k]), labels[k], int(cells[k, 0]), int(cells[k, 1])])
    atomic_write_text(path, buf.getvalue())


def read_meta(path) -> dict | None:
    """The settings line of a walk log written by `write_csv` (a dict), or None when the file has
    none. Raises ValueError naming the file when the line is there but is not a JSON object."""
    import json

    with open(path, encoding="utf-8", errors="replace") as f:
        first = f.readline().rstrip("\n")
    if not first.startswith(META_TAG):
        return None
    try:
        d = json.loads(first[len(META_TAG):])
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: line 1: the walk settings are not valid JSON ({e.msg})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: line 1: the walk settings must be a JSON object")
    return d

