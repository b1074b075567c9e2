"""The hexapod stands on soil forces alone: upright, finite, deeper in dry sand than on stiff ground."""
import jax
import numpy as np
import pytest

from tests.sim.helpers import standing_mjx
from iartec_jax.sim import blocks, crex
from iartec_jax.soil import soils

# one worker runs this module, so its module fixture (a batched walk and its compile) runs once


@pytest.fixture(scope="module")
def stand_runs():
    m, mx, dx = standing_mjx(0.005)
    ctrl = crex.stand_ctrl(m)
    run = jax.jit(lambda dx, soil: blocks.penalty_rollout(mx, dx, soil, ctrl, 1000, feet=tuple(crex.foot_body_ids(m))))
    sand = soils.get_soil("dry_sand")
    stiff = sand.replace(k_phi=sand.k_phi * 200.0)           # tile-like: very stiff soil
    return {name: run(dx, s) for name, s in (("sand", sand), ("stiff", stiff))}


def test_stands_upright_without_nan(stand_runs):
    for name, (d, log) in stand_runs.items():
        assert np.all(np.isfinite(np.asarray(log.body_z))), name
        assert float(np.min(log.up_z[-100:])) > 0.99, name          # within ~8 deg of upright
        total = np.asarray(log.foot_force[-200:, :, 2]).sum(axis=1).mean()
        assert total == pytest.approx(27.0 * 9.81, rel=0.1), name   # feet carry the weight at rest


def test_sinks_deeper_in_sand_than_on_stiff_ground(stand_runs):
    sand = float(np.mean(stand_runs["sand"][1].sinkage[-200:]))
    stiff = float(np.mean(stand_runs["stiff"][1].sinkage[-200:]))
    assert sand > 2.0 * stiff and 0.002 < sand < 0.05


def test_step_remat_policy_keeps_only_small_unbatched_products():
    from jax.core import ShapedArray

    from iartec_jax.sim import rollout

    pol, dot = rollout.STEP_REMAT_POLICY, jax.lax.dot_general_p
    mm = dict(dimension_numbers=(((1,), (0,)), ((), ())), precision=None, preferred_element_type=None)
    a = lambda *s: ShapedArray(s, np.float32)   # noqa: E731
    assert pol(dot, a(33, 38), a(38, 6), **mm)                      # one walk's tree-mask product
    assert not pol(dot, a(64 * 33, 38), a(38, 6), **mm)             # the same, a batch of 64 larger
    assert not pol(dot, a(64, 33, 38), a(64, 38, 6), dimension_numbers=(((2,), (1,)), ((0,), (0,))),
                   precision=None, preferred_element_type=None)     # batch dimensions
    assert not pol(jax.lax.sin_p, a(33, 6))                         # elementwise work is recomputed
    x = np.linspace(0.1, 1.0, 38, dtype=np.float32)
    A = np.cos(np.arange(33 * 38, dtype=np.float32)).reshape(33, 38)
    f = lambda x: jax.numpy.sum(jax.numpy.sin(A @ jax.numpy.sin(x)) ** 2)   # noqa: E731
    np.testing.assert_allclose(jax.grad(jax.checkpoint(f, policy=pol))(x), jax.grad(f)(x), rtol=1e-6)
