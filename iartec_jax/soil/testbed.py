"""Virtual testbed: motion profiles of the reference experiments (thesis §8.1–8.2, Table 8.2).

A profile is a sequence of moves of the object's lowest point (depth A1, drag A2, twist A3) at
given speeds, sampled at the control period and logged at the logging period. The named profiles
reproduce the structure of Table 8.2 and §8.2.2/§8.2.4; their amplitudes are this project's
reconstruction (documented in the README), not values copied from the thesis.
Units: m, s, rad.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iartec_jax.soil.bekker import BekkerSoil
from iartec_jax.soil.objects import get_object
from iartec_jax.soil.reference import ReferenceBed, Sensor, reference_forces

Z_START = 0.005  # the object starts 5 mm above the surface [m]


@dataclass(frozen=True)
class Profile:
    """A reference experiment. moves: tuples (kind, amount, speed) with kind in
    {"z": go to depth −amount [m], "x": drag by amount [m], "yaw": twist by amount [rad],
    "up": retract to Z_START, "hold": wait amount [s]}; speed in m/s or rad/s.
    force_target: if set, "x" moves are force-controlled in z to that fz [N]."""

    name: str
    object: str
    moves: tuple
    control_dt: float = 0.005
    log_dt: float = 0.01
    force_target: float | None = None
    description: str = ""
    tags: tuple = field(default_factory=tuple)


def _pen(depth, v=0.0075):
    return (("z", depth, v), ("hold", 0.5, 0.0), ("up", 0.0, v))


PROFILES: dict[str, Profile] = {
    "RE44": Profile("RE44", "S60", _pen(0.030), description="S60 penetration to 30 mm"),
    "RE24": Profile("RE24", "S60", (("z", 0.020, 0.0075), ("x", 0.100, 0.0125), ("up", 0, 0.0075)),
                    description="S60 20 mm deep, 100 mm drag"),
    "RE09": Profile("RE09", "C60", _pen(0.010), description="C60 penetration to 10 mm"),
    "RE30": Profile("RE30", "D70", _pen(0.030), description="D70 penetration to 30 mm"),
    "RE54": Profile("RE54", "B10", _pen(0.015), description="B10 penetration to 15 mm"),
    "RE20": Profile("RE20", "S60F", _pen(0.020), description="S60F penetration to 20 mm"),
    "RE37": Profile("RE37", "S60F", (("z", 0.030, 0.0075), ("x", 0.150, 0.0125), ("up", 0, 0.0075)),
                    description="S60F 30 mm deep, 150 mm drag"),
    "RE45": Profile("RE45", "S60F", (("z", 0.020, 0.0075), ("yaw", np.pi / 4, 0.2), ("up", 0, 0.0075)),
                    description="S60F 20 mm deep, 45 deg twist"),
    "RE41": Profile("RE41", "plate50", _pen(0.040), description="flat 50 mm plate to 40 mm (Fig 8.23)"),
    "RE12": Profile("RE12", "cuboid235", (("z", 0.020, 0.0075), ("x", 0.100, 0.0125), ("up", 0, 0.0075)),
                    description="2x3x5 cm cuboid 20 mm deep, 100 mm drag (Fig 8.24)"),
    # the three S60 sets of §8.2.2
    "S60_cycles": Profile("S60_cycles", "S60", _pen(0.030) * 3, description="3 x 30 mm at 7.5 mm/s"),
    "S60_steps": Profile("S60_steps", "S60", _pen(0.010) + _pen(0.020) + _pen(0.030),
                         description="10/20/30 mm steps"),
    "S60_drag": Profile("S60_drag", "S60", (("z", 0.020, 0.0075), ("hold", 0.5, 0.0), ("x", 0.150, 0.0125),
                                            ("hold", 0.5, 0.0), ("up", 0, 0.0075)),
                        description="20 mm deep, 150 mm drag at 12.5 mm/s"),
    # §8.2.4
    "S60_force_drag": Profile("S60_force_drag", "S60", (("z", 0.05, 0.005), ("x", 0.150, 0.005), ("up", 0, 0.0075)),
                              force_target=50.0, description="50 N force-controlled drag, 5 mm/s, 150 mm"),
}


class ProfileError(ValueError):
    """Unknown profile or malformed motion."""


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise ProfileError(f"unknown experiment '{name}' (built-in: {', '.join(PROFILES)})")
    return PROFILES[name]


def trajectory(profile: Profile) -> np.ndarray:
    """Position-controlled trajectory (T, 4): x, y, z, yaw at the control period (no force control)."""
    dt = profile.control_dt
    pose = np.array([0.0, 0.0, Z_START, 0.0])
    rows = [pose.copy()]
    for kind, amount, speed in profile.moves:
        target = pose.copy()
        if kind == "z":
            target[2] = -amount
        elif kind == "up":
            target[2] = Z_START
        elif kind == "x":
            target[0] += amount
        elif kind == "yaw":
            target[3] += amount
        elif kind == "hold":
            n = max(1, int(round(amount / dt)))
            rows.extend([pose.copy()] * n)
            continue
        else:
            raise ProfileError(f"profile {profile.name}: unknown move kind {kind!r}")
        dist = np.abs(target - pose).max()
        n = max(1, int(np.ceil(dist / (speed * dt))))
        for a in np.linspace(0, 1, n + 1)[1:]:
            rows.append(pose + a * (target - pose))
        pose = target
    return np.asarray(rows)


def _force_controlled(profile: Profile, soil: BekkerSoil, noise: float, seed: int):
    """Closed-loop experiment: descend until the measured fz reaches the target, drag while a P law
    on the z velocity holds it, then retract. Returns (traj (T, 4), measured wrench (T, 6))."""
    shape = get_object(profile.object)
    dt = profile.control_dt
    target = profile.force_target
    (_, max_depth, vz), (_, drag, vx), _ = profile.moves
    bed = ReferenceBed(soil, shape, (0.0, drag), (0.0, 0.0), dt)
    sensor = Sensor(dt, noise=noise, seed=seed)
    pose = np.array([0.0, 0.0, Z_START, 0.0])
    gain = vz / (0.25 * target)
    phase, rows, meas = "down", [], []
    for _ in range(1_000_000):
        w = sensor(bed.step(pose))
        rows.append(pose.copy())
        meas.append(w)
        fz = w[2]
        if phase == "down":
            pose[2] -= vz * dt
            if fz >= target or -pose[2] >= max_depth:
                phase = "drag"
        elif phase == "drag":
            pose[0] = min(pose[0] + vx * dt, drag)
            pose[2] = max(pose[2] + np.clip(gain * (fz - target), -vz, vz) * dt, -max_depth)
            if pose[0] >= drag:
                phase = "up"
        else:
            pose[2] += vz * dt
            if pose[2] >= Z_START:
                break
    return np.asarray(rows), np.asarray(meas)


def run_experiment(profile: Profile, soil: BekkerSoil, *, noise: float = 0.2, seed: int = 0):
    """Run a profile against the reference soil.

    Returns a dict of logged columns (t, x, y, z, yaw, fx, fy, fz, tx, ty, tz), each (T_log,),
    sampled at the logging period.
    """
    shape = get_object(profile.object)
    if profile.force_target is not None:
        traj, w = _force_controlled(profile, soil, noise, seed)
        f = {k: w[:, i] for i, k in enumerate(("fx", "fy", "fz", "tx", "ty", "tz"))}
    else:
        traj = trajectory(profile)
        f = reference_forces(soil, shape, traj, profile.control_dt, noise=noise, seed=seed)
    step = max(1, int(round(profile.log_dt / profile.control_dt)))
    idx = np.arange(0, traj.shape[0], step)
    cols = {"t": idx * profile.control_dt, "x": traj[idx, 0], "y": traj[idx, 1], "z": traj[idx, 2],
            "yaw": traj[idx, 3]}
    for k in ("fx", "fy", "fz", "tx", "ty", "tz"):
        cols[k] = f[k][idx]
    return cols
