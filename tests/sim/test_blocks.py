"""The six feet on one shared PTP bed (sim.blocks.ptp_feet_step): a moving bed that follows the feet
gives the forces of a bed covering the whole walk, with a fraction of its memory."""
import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.sim import blocks, rollout, world
from iartec_jax.soil import objects, ptp


def _feet_tracks(T=900, seed=0):
    """Six feet of a body walking 1.8 m in +x (0.2 m/s at 500 Hz): tripod-like phases, 2 cm
    presses, feet ±0.3 m apart in x and ±0.5 m in y (the CREX stance)."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.002
    body = 2.0 * t / (T * 0.002) * 0.9
    x0 = np.array([0.3, 0.0, -0.3, 0.3, 0.0, -0.3])
    y0 = np.array([0.5, 0.5, 0.5, -0.5, -0.5, -0.5]) + rng.uniform(-0.01, 0.01, 6)
    ph = np.array([0, 0.5, 0, 0.5, 0, 0.5]) * 2 * np.pi
    z = -0.012 + 0.016 * np.maximum(np.sin(2 * np.pi * t[:, None] + ph), 0.0)
    return np.stack([body[:, None] + x0, np.broadcast_to(y0, (T, 6)), z], -1).astype(np.float32)   # (T, 6, 3)


def test_moving_bed_under_six_feet_equals_a_world_bed():
    soil = world.make_world(["sand"], np.zeros((1, 1), int), 1.0)[0].soil
    params = jax.tree_util.tree_map(lambda v: v[0], rollout.ptp_class_params(soil, 0.01, 16))
    shape = objects.OBJECTS["S60F"]
    tracks = _feet_tracks()
    big = ptp.make_grid((-0.5, 2.5), (-0.7, 0.7), 0.08, 0.01)
    small = ptp.moving_grid(1.2, 1.2, 0.08, 0.01, origin_xy=big.origin[:2])

    def run(grid):
        def body(state, low):
            state, f = blocks.ptp_feet_step(params, state, low, jnp.zeros(6), 0.002, grid=grid, shape=shape,
                                            smooth=False)
            return state, f
        return jax.jit(lambda tr: jax.lax.scan(body, blocks.feet_on_bed(grid, tr[0]), tr))(tracks)

    (sb, fb), (sm, fm) = run(big), run(small)
    fb, fm = np.asarray(fb), np.asarray(fm)
    assert np.abs(fb[..., 2]).max() > 10.0                                # the feet bear load
    np.testing.assert_allclose(fm, fb, rtol=1e-5, atol=1e-4)
    assert sm.bed.N.size * 2 < sb.bed.N.size and sm.bed.tag is not None and sb.bed.tag is None
    # the last footprints are in the moving bed, as deep as in the world bed
    assert float(sm.bed.zs.min()) == float(sb.bed.zs.min()) < -0.005
