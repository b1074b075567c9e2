"""MONSTER-like behaviour layer (thesis §3.3): walking patterns as a pure function of time and command.

A command is (v_x, v_y, ω): forward and lateral speed [m/s] and turn rate [rad/s] of the body. Each
leg cycles with period `cycle` [s]; during its stance fraction `duty` the foot moves against the
body's motion (v + ω × p); its swing has three parts (HOBBIT's walking-pattern times): lift off
during the first `lift_time` of the swing, shift forward at height `lift` [m], touch down during the
last `touchdown_time`, so the foot never moves horizontally while it is low.
Per-leg phase offsets make the gait: tripod (two groups of three, duty 1/2), ripple (duty 2/3) and
wave (one leg at a time, duty 5/6). Foot targets go through the leg's inverse kinematics to servo
targets. All functions are jnp, jit/vmap/grad-able. Units: m, s, rad.
"""
from __future__ import annotations

import chex
import jax.numpy as jnp
import numpy as np

from iartec_jax.sim.crex import JOINTS, LEG_NAMES, CrexGeometry

GAITS = {  # phase offsets per leg (LEG_NAMES order: lf, lm, lr, rf, rm, rr) and stance fraction
    "tripod": ((0.0, 0.5, 0.0, 0.5, 0.0, 0.5), 0.5),
    "ripple": ((0.0, 1 / 3, 2 / 3, 0.5, 5 / 6, 1 / 6), 2 / 3),
    "wave": ((0.0, 1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6), 5 / 6),
}


@chex.dataclass(frozen=True)
class GaitParams:
    """Walking-pattern parameters: cycle [s]; lift [m]; duty (stance fraction); body_height: hip
    height above the feet [m]; reach: horizontal hip-to-foot distance [m]; body_shift: fore–aft shift
    of the feet relative to the body [m]; offsets (6,) phase offsets; lift_time, touchdown_time:
    fractions of the swing spent lifting and lowering the foot."""

    cycle: chex.Array
    lift: chex.Array
    duty: chex.Array
    body_height: chex.Array
    reach: chex.Array
    body_shift: chex.Array
    offsets: chex.Array
    lift_time: chex.Array
    touchdown_time: chex.Array


def gait_params(name: str = "tripod", cycle=1.0, lift=0.09, body_height=0.23, reach=0.30, body_shift=0.0,
                lift_time=0.25, touchdown_time=0.25, duty=None):
    """GaitParams of a named gait (tripod, ripple, wave); `duty` overrides the gait's stance fraction.

    The default reach (0.30 m from the hip, a 0.81 m wide stance) is narrower than CREX's 1 m normal
    posture: with 28 N·m servos a 27 kg robot on three legs saturates the femur at the wider stance.
    """
    if name not in GAITS:
        raise ValueError(f"unknown gait '{name}' (known: {', '.join(GAITS)})")
    off, duty0 = GAITS[name]
    duty = duty0 if duty is None else duty
    f = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    return GaitParams(cycle=f(cycle), lift=f(lift), duty=f(duty), body_height=f(body_height), reach=f(reach),
                      body_shift=f(body_shift), offsets=jnp.asarray(off, jnp.float32), lift_time=f(lift_time),
                      touchdown_time=f(touchdown_time))


def _hips(g: CrexGeometry):
    """Hip positions (6, 3) in the body frame and outward sign per leg (6,)."""
    side = np.array([1.0 if n[0] == "l" else -1.0 for n in LEG_NAMES])
    x = np.array([g.leg_x["fmr".index(n[1])] for n in LEG_NAMES])
    return np.stack([x, side * g.body_size[1] / 2, np.zeros(6)], 1), side


def foot_targets(p: GaitParams, t, command, g: CrexGeometry = CrexGeometry()):
    """Targets (6, 3) of the feet's lowest points in the body frame at time t [s] for command (3,)."""
    hips, side = _hips(g)
    hips = jnp.asarray(hips)
    neutral = hips + jnp.stack([jnp.full(6, p.body_shift), jnp.asarray(side) * p.reach,
                                jnp.full(6, -p.body_height)], 1)
    v = jnp.array([command[0], command[1], 0.0])
    w = command[2]
    # velocity of the ground under each neutral foot, seen from the body: −(v + ω × p)
    rel = -(v + w * jnp.stack([-neutral[:, 1], neutral[:, 0], jnp.zeros(6)], 1))
    phase = jnp.mod(t / p.cycle + p.offsets, 1.0)
    stance = phase < p.duty
    t_st = p.duty * p.cycle
    s = jnp.where(stance, phase / p.duty, (phase - p.duty) / (1.0 - p.duty))   # progress in the phase
    shift = jnp.clip((s - p.lift_time) / (1.0 - p.lift_time - p.touchdown_time), 0.0, 1.0)
    along = jnp.where(stance, s - 0.5, 0.5 - shift)                            # −½ … ½ of a stride
    # stance: the foot goes from +½ to −½ of the stride; swing: lift, back to +½, touch down
    offset = along[:, None] * rel * t_st
    up = jnp.minimum(jnp.minimum(s / p.lift_time, (1.0 - s) / p.touchdown_time), 1.0)
    lift = jnp.where(stance, 0.0, p.lift * jnp.sin(0.5 * jnp.pi * up))
    return neutral + offset + jnp.stack([jnp.zeros(6), jnp.zeros(6), lift], 1)


def leg_ik(targets, g: CrexGeometry = CrexGeometry()):
    """Servo targets (6, 4) (coxa, femur, tibia, foot) [rad] placing each foot's lowest point at
    `targets` (6, 3) (body frame), lower leg vertical, knee above the foot."""
    hips, side = _hips(g)
    d = targets - jnp.asarray(hips)
    side = jnp.asarray(side)
    out = side * d[:, 1]                                    # outward horizontal distance
    coxa = jnp.arctan2(-side * d[:, 0], out)
    r = jnp.sqrt(d[:, 0] ** 2 + out**2) - g.coxa
    h = d[:, 2] + g.lower + g.foot_radius                   # tibia end below the hip (negative)
    L1, L2 = g.femur, g.tibia
    c = jnp.clip((r**2 + h**2 - L1**2 - L2**2) / (2 * L1 * L2), -1.0, 1.0)
    knee = -jnp.arccos(c)
    femur = jnp.arctan2(h, r) - jnp.arctan2(L2 * jnp.sin(knee), L1 + L2 * jnp.cos(knee))
    return jnp.stack([coxa, femur, knee, -(femur + knee)], 1)


def ctrl_vector(angles, actuator_index):
    """Scatter (6, 4) leg servo targets into a (nu,) control vector; actuator_index (6, 4) ints."""
    nu = int(np.max(actuator_index)) + 3                    # + the 2 head servos
    return jnp.zeros(nu, angles.dtype).at[jnp.asarray(actuator_index)].set(angles)


def actuator_index(model) -> np.ndarray:
    """(6, 4) actuator ids of the leg servos in LEG_NAMES × JOINTS order."""
    return np.array([[model.actuator(f"{leg}_{j}").id for j in JOINTS] for leg in LEG_NAMES])


def command_ctrl(p: GaitParams, command, act_index, ramp_time: float = 1.0, g: CrexGeometry = CrexGeometry()):
    """Control function t → (nu,) servo targets walking with `command` (3,) (v_x, v_y, ω), the
    command ramped up over `ramp_time` [s] from standing."""
    command = jnp.asarray(command, jnp.float32)

    def ctrl(t):
        scale = jnp.clip(t / ramp_time, 0.0, 1.0) if ramp_time > 0 else 1.0
        return ctrl_vector(leg_ik(foot_targets(p, t, command * scale, g), g), act_index)

    return ctrl
