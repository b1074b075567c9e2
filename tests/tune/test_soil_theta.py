"""Soil identification's coordinates θ (tune.soil_id): every published deformable soil — stiff
clay to snow, where a foot would sink 0.27 m — lies inside the search bounds and within a factor
of the coarse grid's static sinkages; θ ↔ soil round trips; z_s is where the independent Bekker
sphere force (soil.penalty) equals the stance force. The bounds once excluded snow (F_ref ≥ 1 N
at 10 mm, snow's 0.14 N), so its identification could not succeed."""
import math

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from iartec_jax.soil import soils
from iartec_jax.soil.penalty import sphere_normal_force
from iartec_jax.tune import soil_id

R, F = 0.03, 27.0 * 9.81 / 3
DEFORMABLE = ("dry_sand", "sandy_loam", "clayey_soil", "snow", "lete_sand", "lunar_nominal")


def _check(soil):
    th = soil_id.soil_to_theta(soil, R, F)
    assert np.all(th >= soil_id.LO) and np.all(th <= soil_id.HI), (soil, th)
    z = math.exp(th[1])
    s = soils.soil_from_dict({f: soil[f] for f in soils.FIELDS})
    assert float(sphere_normal_force(jnp.asarray(z, jnp.float32), R, s)) == pytest.approx(F, rel=1e-3)
    back = soil_id.theta_to_soil(jnp.asarray(th, jnp.float32), R, F)
    for f in ("k_c", "k_phi", "n", "c", "phi", "K"):
        assert float(back[f]) == pytest.approx(soil[f], rel=2e-3, abs=1e-3 if f in ("k_c", "c") else 0.0), f
    return z


@pytest.mark.parametrize("name", DEFORMABLE)
def test_published_soils_inside_the_bounds_and_near_the_grid(name):
    z = _check(dict(soils.SOILS[name]))
    nearest = min(abs(math.log(z / g)) for g in soil_id.Z_GRID)
    assert nearest <= math.log(math.sqrt(10 / 3)) + 1e-9, (name, z)


@settings(max_examples=25, deadline=None)
@given(k_c=st.floats(0, 2e4), log_kphi=st.floats(math.log(1e5), math.log(8e6)), n=st.floats(0.4, 1.7),
       c=st.floats(0, 5e3), phi_deg=st.floats(10, 45), K=st.floats(0.004, 0.08))
def test_random_soils_round_trip(k_c, log_kphi, n, c, phi_deg, K):
    _check(dict(k_c=k_c, k_phi=math.exp(log_kphi), n=n, c=c, phi=math.radians(phi_deg), K=K, gamma=15e3, k_e=2e8))
