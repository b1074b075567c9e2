"""Soil-coupled MJX rollouts (building block of the rollout API): the feet meet the ground only
through soil forces applied to the foot bodies, with the soil state carried through the scan.

Contact here is the spherical-foot penalty model (soil.penalty, Eq 4.15–4.20); the PTP coupling
follows with the terrain world. Units: m, s, N, rad.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from mujoco import mjx

from iartec_jax.sim.crex import foot_wrench
from iartec_jax.soil.bekker import BekkerSoil
from iartec_jax.soil.penalty import PenaltyState, penalty_step


class StandLog(NamedTuple):
    """Per-step log: body height [m] (T,), body position x, y [m] (T, 2), body up-axis z component
    (T,), foot sinkage [m] (T, 6),
    foot forces [N] (T, 6, 3)."""

    body_z: jax.Array
    body_xy: jax.Array
    up_z: jax.Array
    sinkage: jax.Array
    foot_force: jax.Array


def penalty_rollout(mx: mjx.Model, dx: mjx.Data, soil: BekkerSoil, ctrl, n_steps: int, *, feet,
                    radius: float = 0.03, damping: float = 80.0):
    """Run `n_steps` MJX steps, foot forces from the penalty soil model.

    Args: mx, dx: MJX model and data; soil: BekkerSoil; ctrl: servo targets (nu,), or a function of
    the simulation time t [s] returning them (a gait, see sim.gait); feet: (6,) foot body ids
    (static); radius: foot sphere radius [m]; damping: normal contact damping [N·s/m] (applied forces
    are explicit: keep damping·dt/m_foot well below 1).
    Returns (final mjx.Data, StandLog).
    """
    feet = jnp.asarray(feet)
    dt = mx.opt.timestep
    ctrl_at = ctrl if callable(ctrl) else (lambda t, c=jnp.asarray(ctrl, dx.qpos.dtype): c)
    low0 = dx.xpos[feet] - jnp.array([0.0, 0.0, radius])
    s0 = PenaltyState(slip=jnp.zeros((6, 2), dx.qpos.dtype), pos=low0)
    step_feet = jax.vmap(lambda st, p: penalty_step(soil, st, p, dt, R=radius, damping=damping))

    def body(carry, _):
        d, s = carry
        com = d.xipos[feet]
        low = d.xpos[feet] - jnp.array([0.0, 0.0, radius])   # the spheres' lowest points
        s, f = step_feet(s, low)
        w = foot_wrench(f, low, com, xp=jnp)
        d = d.replace(xfrc_applied=d.xfrc_applied.at[feet].set(w), ctrl=ctrl_at(d.time).astype(d.qpos.dtype))
        d = mjx.step(mx, d)
        up = d.xmat[1, 2, 2]
        return (d, s), StandLog(d.qpos[2], d.qpos[:2], up, jnp.maximum(-low[:, 2], 0.0), f)

    (d, _), log = jax.lax.scan(body, (dx, s0), None, length=n_steps)
    return d, log
