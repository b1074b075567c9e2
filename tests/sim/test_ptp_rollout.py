"""The hexapod stands on the PTP soil (shipped fits): weight carried, upright, deeper in dry sand than
in LETE sand, particles conserved, the footprints stay in the bed."""
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.sim.helpers import standing_mjx
from iartec_jax.sim import blocks, crex
from iartec_jax.soil import objects, ptp, soilfit

# one worker runs this module, so its module fixture (a batched walk and its compile) runs once
pytestmark = pytest.mark.slow

FITS = Path(__file__).resolve().parents[2] / "fits"
GRID = ptp.make_grid((-0.6, 0.6), (-0.7, 0.7), 0.08, 0.01)


@pytest.fixture(scope="module")
def runs():
    m, mx, dx = standing_mjx(0.003)
    run = jax.jit(lambda params: blocks.ptp_rollout(mx, dx, params, GRID, crex.stand_ctrl(m), 1000,
                                                     feet=tuple(crex.foot_body_ids(m)),
                                                     shape=objects.OBJECTS["S60F"]))
    out = {}
    for soil in ("dry_sand", "lete_sand"):
        out[soil] = run(soilfit.read_fit(FITS / f"S60F_{soil}.json").ptp_params(GRID.h[2], 16))
    return out


def test_stands_on_ptp_soil(runs):
    for soil, (d, bed, log) in runs.items():
        assert np.all(np.isfinite(np.asarray(log.body_pos))), soil
        assert float(np.min(log.up_z)) > 0.99, soil
        weight = 27.0 * 9.81
        assert np.asarray(log.foot_force[-200:, :, 2]).sum(axis=1).mean() == pytest.approx(weight, rel=0.05), soil
        assert float(jnp.sum(bed[0])) == pytest.approx(float(jnp.sum(ptp.init_state(GRID).N)), rel=1e-6), soil


def test_deeper_in_sand_and_footprints_persist(runs):
    sand = float(np.mean(runs["dry_sand"][2].sinkage[-100:]))
    lete = float(np.mean(runs["lete_sand"][2].sinkage[-100:]))
    assert sand > 2.0 * lete > 0.0
    zs = np.asarray(runs["dry_sand"][1][2])        # plastic surface: six footprints pressed in
    assert (zs < -0.02).sum() >= 6 and zs.max() == 0.0


def test_walks_on_ptp_soil_with_the_default_gait():
    from iartec_jax.sim import gait

    m, mx, dx = standing_mjx(0.003)
    grid = ptp.make_grid((-0.6, 1.0), (-0.7, 0.7), 0.08, 0.01)
    p, idx, cmd = gait.gait_params(), gait.actuator_index(m), jnp.array([0.1, 0.0, 0.0])

    ctrl = gait.command_ctrl(p, cmd, idx)

    run = jax.jit(lambda params: blocks.ptp_rollout(mx, dx, params, grid, ctrl, 2500, feet=tuple(crex.foot_body_ids(m)),
                                                     shape=objects.OBJECTS["S60F"]))
    res = {}
    for soil in ("lete_sand", "dry_sand"):
        prm = soilfit.read_fit(FITS / f"S60F_{soil}.json").ptp_params(grid.h[2], 16)
        _, _, log = run(prm)
        x = np.asarray(log.body_pos)
        res[soil] = ((x[-1, 0] - x[-1500, 0]) / 3.0, float(np.mean(log.sinkage[-500:])), float(np.min(log.up_z)))
    assert res["lete_sand"][0] >= 0.05 and res["dry_sand"][0] > 0.03
    assert res["dry_sand"][1] > 2.0 * res["lete_sand"][1]
    assert min(r[2] for r in res.values()) > 0.98
