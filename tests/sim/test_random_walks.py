"""100 random walks (commands and built-in soils drawn at random), vmapped: no NaN, no fall."""
import jax
import jax.numpy as jnp
import numpy as np

from tests.sim.helpers import standing_mjx
from iartec_jax.sim import crex, gait, rollout
from iartec_jax.soil import soils


def test_hundred_random_walks_stay_upright():
    m, mx, dx = standing_mjx(0.005)
    p, idx, feet = gait.gait_params(), gait.actuator_index(m), tuple(crex.foot_body_ids(m))
    table = [soils.get_soil(n) for n in soils.SOILS]
    stacked = jax.tree_util.tree_map(lambda *v: jnp.stack(v), *table)
    rng = np.random.default_rng(7)
    B = 100
    cmds = jnp.asarray(np.c_[rng.uniform(-0.1, 0.1, B), rng.uniform(-0.05, 0.05, B), rng.uniform(-0.3, 0.3, B)],
                       jnp.float32)
    which = jnp.asarray(rng.integers(0, len(table), B))

    def one(cmd, k):
        soil = jax.tree_util.tree_map(lambda v: v[k], stacked)

        ctrl = gait.command_ctrl(p, cmd, idx)

        _, log = rollout.penalty_rollout(mx, dx, soil, ctrl, 1000, feet=feet)
        return jnp.min(log.up_z), jnp.min(log.body_z), jnp.all(jnp.isfinite(log.body_z))

    up, z, finite = jax.jit(jax.vmap(one))(cmds, which)
    assert bool(jnp.all(finite))
    assert float(jnp.min(up)) > 0.97          # never tilted by more than ~14°
    # the body keeps its clearance except in snow, where 60 mm feet under 27 kg sink to the belly
    firm = np.asarray(which) != list(soils.SOILS).index("snow")
    assert firm.sum() > 50 and float(np.min(np.asarray(z)[firm])) > 0.08
