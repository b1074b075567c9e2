import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
from hypothesis import given
from hypothesis import strategies as st
from jax.test_util import check_grads

from iartec_jax.soil import bekker, penalty, soils


def np_wheel(z, r, b, s, slip, c1=0.43, c2=0.32):
    """Independent scipy-quad reference of the Wong–Reece wheel integrals."""
    k = s["k_c"] / b + s["k_phi"]
    n = s["n"]
    t1 = math.acos(1 - z / r)
    tm = (c1 + c2 * slip) * t1

    def sigma(t):
        if t >= tm:
            return k * r**n * max(math.cos(t) - math.cos(t1), 0) ** n
        te = t1 - t / tm * (t1 - tm)
        return k * r**n * max(math.cos(te) - math.cos(t1), 0) ** n

    def tau(t):
        j = r * ((t1 - t) - (1 - slip) * (math.sin(t1) - math.sin(t)))
        return (s["c"] + sigma(t) * math.tan(s["phi"])) * (1 - math.exp(-abs(j) / s["K"])) * np.sign(j)

    q = lambda f: scipy.integrate.quad(f, 0, tm, limit=200)[0] + scipy.integrate.quad(f, tm, t1, limit=200)[0]  # noqa: E731
    fz = r * b * q(lambda t: sigma(t) * math.cos(t) + tau(t) * math.sin(t))
    dp = r * b * q(lambda t: tau(t) * math.cos(t) - sigma(t) * math.sin(t))
    T = r * r * b * q(tau)
    return fz, dp, T


@pytest.mark.parametrize("name", list(soils.SOILS))
@pytest.mark.parametrize("slip", [0.0, 0.2, 0.5])
def test_wheel_integrals_vs_scipy_quad(name, slip, x64):
    s = soils.SOILS[name]
    soil = soils.soil_from_dict(s)
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), soil)
    z, r, b = 0.03, 0.25, 0.15
    got = bekker.wheel_forces(z, r, b, soil, slip)
    ref = np_wheel(z, r, b, s, slip)
    for g, e in zip(got, ref):
        assert abs(float(g) - e) <= 2e-3 * max(abs(e), 1.0), (name, slip, float(g), e)


def test_published_dry_sand_values():
    s = soils.get_soil("dry_sand")
    assert float(s.k_phi) == pytest.approx(1528.43e3)
    assert float(s.k_c) == pytest.approx(0.99e3)
    assert float(s.n) == pytest.approx(1.1)
    assert float(s.c) == pytest.approx(1.04e3)
    assert math.degrees(float(s.phi)) == pytest.approx(28.0)
    assert "K" in soils.SOILS["dry_sand"]["placeholders"]


def test_pressure_and_reece_and_plate_inverse(maybe_jit):
    z = jnp.linspace(0, 0.05, 11)
    p = maybe_jit(bekker.bekker_pressure)(z, 0.1, 0.99e3, 1528.43e3, 1.1)
    np.testing.assert_allclose(p, (0.99e3 / 0.1 + 1528.43e3) * np.asarray(z) ** 1.1, rtol=1e-5)
    # Reece with k_c' = k_c/(c b^(1-n))... consistency: n = 1, dimensionless form
    pr = bekker.reece_pressure(z, 0.1, 1e3, 15e3, 2.0, 50.0, 1.0)
    np.testing.assert_allclose(pr, (1e3 * 2.0 + 15e3 * 0.1 * 50.0) * np.asarray(z) / 0.1, rtol=1e-5)
    zs = bekker.plate_sinkage(500.0, 0.01, 0.1, 0.99e3, 1528.43e3, 1.1)
    assert float(bekker.bekker_pressure(zs, 0.1, 0.99e3, 1528.43e3, 1.1)) * 0.01 == pytest.approx(500.0, rel=1e-4)


def test_janosi_limits():
    tau = bekker.janosi_shear(jnp.array([0.0, 1.0]), 1e4, 1e3, math.radians(30), 0.01)
    assert float(tau[0]) == 0.0
    assert float(tau[1]) == pytest.approx(1e3 + 1e4 * math.tan(math.radians(30)), rel=1e-5)


def test_wheel_sinkage_inverts_load(x64):
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), soils.get_soil("sandy_loam"))
    z = bekker.wheel_sinkage(800.0, 0.25, 0.15, soil, 0.1)
    fz, _, _ = bekker.wheel_forces(z, 0.25, 0.15, soil, 0.1)
    assert float(fz) == pytest.approx(800.0, rel=1e-4)


def test_grads_match_finite_differences(x64):
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), soils.get_soil("dry_sand"))

    def f(z, kphi, n):
        s = soil.replace(k_phi=kphi, n=n)
        return jnp.stack(bekker.wheel_forces(z, 0.25, 0.15, s, 0.2))

    check_grads(f, (0.03, 1.5e6, 1.1), order=1, modes=["fwd", "rev"], rtol=1e-4)
    check_grads(lambda z: penalty.sphere_normal_force(z, 0.03, soil), (0.01,), order=1, rtol=1e-4)


@jax.jit
def _wheel_and_grads(z, slip, soil):
    f = lambda zz, s: jnp.stack(bekker.wheel_forces(zz, 0.25, 0.15, s, slip))  # noqa: E731
    out = f(z, soil)
    gz, gs = jax.jacfwd(f, argnums=(0, 1))(z, soil)
    return out, gz, gs


@given(z=st.floats(0.0, 0.05), slip=st.floats(-0.5, 0.9), name=st.sampled_from(list(soils.SOILS)),
       scale=st.floats(0.5, 2.0))
def test_no_nan_in_wheel_forces_or_grads(z, slip, name, scale):
    soil = soils.get_soil(name)
    soil = soil.replace(k_phi=soil.k_phi * scale, K=soil.K * scale)
    out, gz, gs = _wheel_and_grads(jnp.float32(z), jnp.float32(slip), soil)
    leaves = [out, gz] + jax.tree_util.tree_leaves(gs)
    assert all(bool(jnp.all(jnp.isfinite(v))) for v in leaves)


def test_vmap_over_soils():
    soil = soils.get_soil("dry_sand")
    batch = jax.tree_util.tree_map(lambda v: jnp.stack([v, v]), soil)
    batch = batch.replace(k_phi=batch.k_phi * jnp.array([1.0, 1.1]))
    fz = jax.vmap(lambda s: bekker.wheel_forces(0.02, 0.25, 0.15, s, 0.1)[0])(batch)
    assert fz.shape == (2,) and float(fz[1]) > float(fz[0])


def test_penalty_sphere_matches_numeric_cap_integral(x64):
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), soils.get_soil("clayey_soil"))
    R, z = 0.03, 0.012
    a = math.sqrt(2 * R * z - z * z)
    k = float(soil.k_c) / (2 * a) + float(soil.k_phi)
    ref = scipy.integrate.quad(lambda r: k * (z - (R - math.sqrt(R * R - r * r))) ** float(soil.n) * 2 * math.pi * r, 0, a)[0]
    assert float(penalty.sphere_normal_force(z, R, soil)) == pytest.approx(ref, rel=1e-6)
    st0 = penalty.PenaltyState(slip=jnp.zeros(2), pos=jnp.array([0.0, 0.0, -z]))
    st1, f = penalty.penalty_step(soil, st0, jnp.array([0.01, 0.0, -z]), 0.01, R=R)
    assert float(f[0]) < 0 and float(f[2]) == pytest.approx(ref, rel=1e-6)


def test_penalty_force_past_the_sphere_radius_vs_quad(x64):
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), soils.get_soil("dry_sand"))
    R = 0.03
    for z in (0.02, 0.03, 0.045):
        a = math.sqrt(2 * R * min(z, R) - min(z, R) ** 2)
        k = float(soil.k_c) / (2 * a) + float(soil.k_phi)
        ref = scipy.integrate.quad(lambda r: k * max(z - (R - math.sqrt(R * R - r * r)), 0) ** float(soil.n)
                                   * 2 * math.pi * r, 0, R, limit=200)[0]
        assert float(penalty.sphere_normal_force(z, R, soil)) == pytest.approx(ref, rel=1e-5), z
