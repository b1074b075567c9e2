"""50 random walks, vmapped: random commands on random maps of every built-in terrain (so most walks
cross class boundaries), plus the penalty-soil building block on each soil: no NaN, no fall."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.sim.helpers import ALL, all_terrain_world, sim
from iartec_jax.sim import rollout


@pytest.mark.slow
def test_fifty_random_walks_stay_upright():
    s = sim()
    rng = np.random.default_rng(7)
    B = 50
    # each walk: a random map of 1–3 random terrains in 0.5 m cells, every terrain alone once
    maps = [rng.choice(rng.choice(len(ALL), rng.integers(1, 4), replace=False), (8, 16)) for _ in range(B)]
    for i in range(len(ALL)):
        maps[i] = np.full((8, 16), i)
    worlds = rollout.stack([all_terrain_world(m, seed=i) for i, m in enumerate(maps)])
    cmds = jnp.asarray(np.c_[rng.uniform(-0.12, 0.12, B), rng.uniform(-0.06, 0.06, B), rng.uniform(-0.3, 0.3, B)],
                       jnp.float32)
    gaits = [("tripod", "ripple", "wave")[k] for k in rng.integers(0, 3, B)]
    params = rollout.stack([rollout.sim_params(g) for g in gaits])
    keys = jax.random.split(jax.random.PRNGKey(3), B)
    starts = jnp.asarray(np.c_[rng.uniform(-0.5, 0.5, B), rng.uniform(-0.5, 0.5, B), rng.uniform(-np.pi, np.pi, B)],
                         jnp.float32)
    _, log = rollout.rollout_batch(s, params, worlds, cmds, keys, 1000, starts)
    up, z = np.asarray(log.up_z), np.asarray(log.body_pos[..., 2])
    assert np.all(np.isfinite(np.asarray(log.channels)))
    snow = ALL.index("snow")
    clear = np.array([not np.any(np.asarray(m) == snow) for m in maps])
    # no fall anywhere: where 60 mm feet sink 10–25 cm into snow the body tilts onto its belly
    # contacts (≤ ~30°); elsewhere it stays level
    assert up.min() > 0.85 and up[clear].min() > 0.97
    assert clear.sum() >= 20 and z[clear].min() > 0.09
    moved = np.linalg.norm(np.asarray(log.body_pos[:, -1, :2]) - np.asarray(starts[:, :2]), axis=1)
    assert np.median(moved[clear]) > 0.05
