"""Closed-loop walking along a planned path (thesis §7.6–7.8 on the simulated robot): at every
sensor sample the path-following controller (`plan.follow.command`) turns the body pose into a
unicycle command (v, ω), which the gait layer walks (`sim.rollout.walker`: the MJX hexapod on
soil). On the last APPROACH metres it steers to the goal point itself, slowing down, and stops within
`goal_tol` of it.

`segment_fn(sim, params, n_samples, gains, controller, goal_tol)` → a jitted function of batched
(world, state, z0, path, goal, key) → (state, z0, WalkLog rows, commands (S, 3)): vmap over runs
that share the shapes (the runs of one scenario), one compile per (Sim, n_samples, settings).
Paths have a fixed number of points (`fixed_path`) so batched runs share shapes. Units: m, s, rad.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.plan import follow
from iartec_jax.sim import rollout

PATH_POINTS = 256
APPROACH = 0.5            # [m] within it the robot heads for the goal point, slowing to 30 %


def fixed_path(points, n: int = PATH_POINTS, smooth: int = 3) -> follow.Path:
    """A follow.Path of exactly n points, evenly spaced along the polyline `points` (k, 2) [m]
    (lightly smoothed; a path shorter than 1 cm becomes a 1 cm stub so its heading is defined)."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    if len(p) < 2 or np.sum(np.hypot(*np.diff(p, axis=0).T)) < 1e-2:
        p = np.stack([p[0], p[0] + [1e-2, 0.0]])
    q = follow.resample(p, None, smooth, n=n)
    return follow.make_path(q, smooth=2)


def body_pose(d):
    """(x, y, yaw) of the body of MJX data d."""
    xm = d.xmat[1]
    return jnp.stack([d.qpos[0], d.qpos[1], jnp.arctan2(xm[1, 0], xm[0, 0])])


def loop_command(controller: str, gains: follow.Gains, path: follow.Path, goal, goal_tol: float, pose, z):
    """(command (3,) (v, 0, ω) [m/s, m/s, rad/s], ż0) of the closed loop at body pose (x, y, yaw):
    the path-following law, and on the last APPROACH metres the head-for-the-goal rule; zero within
    goal_tol [m] of the goal. jnp, differentiable in the gains, the path and the pose."""
    v, w, zdot, _ = follow.command(controller, gains, path, pose, z)
    dist = jnp.sqrt((goal[0] - pose[0]) ** 2 + (goal[1] - pose[1]) ** 2 + 1e-12)
    near = dist < goal_tol
    # the last APPROACH metres: head for the goal point itself, slowing down, turning on the spot
    # where it lies to the side (a legged robot can), so the goal is not circled
    e = follow.wrap(jnp.arctan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2])
    slow = jnp.clip(dist / APPROACH, 0.3, 1.0)
    va = gains.v * slow * jnp.maximum(jnp.cos(e), 0.0)
    wa = jnp.clip(2.0 * e, -gains.w_max, gains.w_max)
    final = dist < APPROACH
    cmd = jnp.stack([jnp.where(final, va, v), 0.0 * v, jnp.where(final, wa, w)])
    return jnp.where(near, 0.0, cmd), jnp.where(near, 0.0, zdot)


@functools.lru_cache(maxsize=8)
def segment_fn(sim: rollout.Sim, params, n_samples: int, gains: follow.Gains, controller: str, goal_tol: float,
               gait_arg: bool = False):
    """Jitted, vmapped closed-loop walk of n_samples sensor samples (see the module docstring).
    `params` must be hashable by identity (build it once per mission). gait_arg: the function
    takes a last argument, the GaitParams each run walks this segment (its phase continuous)."""
    dt_s = sim.dt * sim.substeps

    def run(world, state, z0, path, goal, key, gait=None):
        _, sample = rollout.walker(sim, params.value, world)

        def step(carry, k):
            st, z = carry
            cmd, zdot = loop_command(controller, gains, path, goal, goal_tol, body_pose(st.d), z)
            st, row = sample(st, cmd, k, gait)
            return (st, z + dt_s * zdot), (row, cmd)

        (state, z0), (rows, cmds) = jax.lax.scan(step, (state, z0), jax.random.split(key, n_samples))
        return state, z0, rows, cmds

    if gait_arg:
        return rollout.jit_walk(jax.vmap(run))
    return rollout.jit_walk(jax.vmap(lambda w, s, z, p, g, k: run(w, s, z, p, g, k)))


class Static:
    """Wraps a pytree so it can key a cache by identity (params of one mission)."""

    def __init__(self, value):
        self.value = value

    def __hash__(self):
        return id(self)

    def __eq__(self, other):
        return self is other


@functools.lru_cache(maxsize=8)
def init_fn(sim: rollout.Sim, params: Static):
    """Jitted, vmapped standing start: (world, start (x, y, yaw)) → SimState."""
    return rollout.jit_walk(jax.vmap(lambda w, s: rollout.walker(sim, params.value, w)[0](s)))
