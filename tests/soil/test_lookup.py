
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from iartec_jax.soil import lookup, objects, penalty, soils


def test_footprint_force_matches_closed_form_sphere(x64):
    """Numeric footprint integral vs the closed-form Bekker cap force (k_c = 0: no b dependence)."""
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), soils.get_soil("sandy_loam"))
    soil = soil.replace(k_c=jnp.asarray(0.0))
    n = float(soil.n)
    p_ref = float(soil.k_phi) * lookup.Z_REF**n
    depth = np.array([0.005, 0.012, 0.025])
    num = lookup.footprint_force(objects.OBJECTS["S60"], depth, p_ref, n, h=2.5e-4)
    ref = np.array([float(penalty.sphere_normal_force(z, 0.03, soil)) for z in depth])
    np.testing.assert_allclose(num, ref, rtol=3e-3)


def test_fit_curve_recovers_law_from_a_loading_branch():
    shape = objects.OBJECTS["S60"]
    z = -np.concatenate([np.linspace(0, 0.03, 200), np.linspace(0.03, 0.0, 50)])
    f = lookup.footprint_force(shape, -z, 1.8e4, 1.2)
    got = lookup.fit_curve(shape, z, f)
    assert got["p_ref"] == pytest.approx(1.8e4, rel=1e-3) and got["n"] == pytest.approx(1.2, rel=1e-3)
