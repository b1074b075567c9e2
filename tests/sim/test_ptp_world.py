"""The rollout API with the feet on one shared PTP particle bed (contact="ptp"): class soils as PTP
tables, walking, deeper in dry sand than in LETE sand, particles conserved, footprints kept."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from iartec_jax.sim import rollout, world
from iartec_jax.soil import ptp

# one worker runs this module, so its module fixture (a batched walk and its compile) runs once
pytestmark = pytest.mark.slow

GRID = ptp.make_grid((-0.7, 1.0), (-0.7, 0.7), 0.12, 0.01)
NAMES = ["sand", "lete_sand"]


@pytest.fixture(scope="module")
def ptp_walks():
    sim = rollout.make_sim(contact="ptp", ptp_grid=GRID)
    ws = rollout.stack([world.make_world(NAMES, np.full((8, 16), i), 0.5)[0] for i in range(2)])
    params = rollout.stack([rollout.sim_params()] * 2)
    cmds = jnp.tile(jnp.array([[0.1, 0.0, 0.0]]), (2, 1))
    state, log = rollout.rollout_batch(sim, params, ws, cmds, jax.random.split(jax.random.PRNGKey(0), 2), 2000)
    return sim, state, log


def test_walks_on_the_particle_bed(ptp_walks):
    sim, _, log = ptp_walks
    x = np.asarray(log.body_pos)
    speed = (x[:, -1, 0] - x[:, -200, 0]) / 2.0
    assert speed[1] >= 0.05 and speed[0] > 0.02          # LETE sand firm, dry sand soft
    assert float(jnp.min(log.up_z)) > 0.98 and np.all(np.isfinite(np.asarray(log.channels)))
    sink = [float(rollout.metrics(sim, jax.tree_util.tree_map(lambda v: v[i], log))["mean_sinkage_m"]) for i in range(2)]
    assert sink[0] > 2.5 * sink[1] > 0.0


def test_particles_conserved_and_footprints_kept(ptp_walks):
    _, state, _ = ptp_walks
    bed = state.contact.ptp.bed
    N, zs = bed.N, bed.zs
    total = float(jnp.sum(ptp.init_state(GRID).N))
    np.testing.assert_allclose(np.asarray(N.sum(axis=(1, 2, 3))), total, rtol=1e-6)
    zs = np.asarray(zs)
    assert (zs[0] < -0.02).sum() > 50 and zs.max() == 0.0      # a trail of footprints in the sand


def test_class_tables_follow_the_bekker_law():
    soil = world.make_world(["sand", "tile"], np.array([[0, 1]]), 1.0)[0].soil
    prm = rollout.ptp_class_params(soil, 0.01, 16)
    assert prm.table.shape == (2, 16)
    s = jax.tree_util.tree_map(lambda v: v[0], soil)
    z = 0.05                                                         # N = 6 → (N − 1) h = 5 cm
    assert float(prm.table[0, 6]) == pytest.approx(float(s.k_phi) * z ** float(s.n), rel=1e-4)
    g = jax.grad(lambda k: rollout.ptp_class_params(soil.replace(k_phi=soil.k_phi * k), 0.01, 16).table[0, 6])(1.0)
    assert float(g) == pytest.approx(float(prm.table[0, 6]), rel=1e-4)
