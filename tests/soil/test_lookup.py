import json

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


def _save(path, **kw):
    args = dict(shape=objects.OBJECTS["S60"], h=(0.004,) * 3, table=np.arange(8.0), table_c=np.zeros(8),
                params=dict(c=1.0, tan_phi=0.5, K=0.01, B=1e5, k_e=1e8), soil=None,
                logs=[dict(path="a.csv", sha256="f" * 64, t=np.zeros(3))], errors={"a.csv": {"fz": 0.01}},
                method="lm", smooth=True, law=dict(kphi_ref=2e4, kc_ref=0.0, n=1.0))
    args.update(kw)
    return lookup.save_fit(path, **args)


def test_fit_file_round_trip_and_provenance(tmp_path):
    p = tmp_path / "f.json"
    _save(p)
    doc = lookup.load_fit(p)
    assert doc["shape"] == objects.OBJECTS["S60"] and doc["h"] == (0.004,) * 3
    assert doc["provenance"]["logs"][0]["sha256"] == "f" * 64 and doc["law"]["n"] == 1.0
    assert doc["provenance"]["code_version"] and doc["density"]["particles_per_m3"] == pytest.approx(1 / 0.004**3)


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d.pop("table_pa"), "missing field 'table_pa'"),
    (lambda d: d.update(format="x"), "field 'format'"),
    (lambda d: d["params"].update(K=-1), "field 'params.K'"),
    (lambda d: d.update(table_c_pa_m=[1.0]), "field 'table_c_pa_m'"),
    (lambda d: d["law"].update(n="a"), "field 'law.n'"),
    (lambda d: d["object"].update(kind="torus"), "field 'kind'"),
])
def test_bad_fit_files_name_the_field(tmp_path, mutate, needle):
    p = tmp_path / "f.json"
    _save(p)
    d = json.loads(p.read_text())
    mutate(d)
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError) as e:
        lookup.load_fit(p)
    assert str(p) in str(e.value) and needle in str(e.value)
