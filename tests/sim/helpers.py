"""Shared set-up of the simulation tests (one Sim per test process, so compiled rollouts are shared)."""
import functools

import mujoco
import numpy as np
from mujoco import mjx

from iartec_jax.sim import crex, rollout, world


def standing_mjx(clearance: float = 0.005):
    """(MuJoCo model, mjx.Model, mjx.Data) with the hexapod in its normal posture, feet just above z = 0."""
    m = crex.load_model()
    d = mujoco.MjData(m)
    d.qpos[:] = crex.stand_qpos(m, clearance=clearance)
    mujoco.mj_forward(m, d)
    return m, mjx.put_model(m), mjx.put_data(m, d)


@functools.lru_cache(maxsize=None)
def sim():
    """The default Sim (100 Hz log), shared by the tests of one process."""
    return rollout.make_sim()


ALL = tuple(world.TERRAINS)


def all_terrain_world(class_map, seed=0, cell=0.5):
    """A world over every built-in terrain (class i = ALL[i]); worlds of one map shape stack."""
    return world.make_world(list(ALL), np.asarray(class_map, int), cell, seed=seed)[0]


def uniform(terrain, shape=(8, 16), seed=0):
    """An all-terrain world whose map holds only `terrain` (8 m × 4 m by default)."""
    return all_terrain_world(np.full(shape, ALL.index(terrain)), seed)
