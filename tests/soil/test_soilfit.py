"""The fitted-soil contract (soil.soilfit): one object, one file format, its conversions to Bekker
and to PTP tables at any cell height, checked against the closed forms."""
import json
import math

import numpy as np
import pytest

from iartec_jax.soil import lookup, objects, soilfit


def _fit(**kw):
    args = dict(shape=objects.OBJECTS["S60"], h=(0.004,) * 3, params=dict(c=1.0, tan_phi=0.5, K=0.01, B=1e5, k_e=1e8),
                law=soilfit.Law(2e4, 300.0, 1.2), table=np.arange(8.0), table_c=np.zeros(8),
                provenance=dict(logs=[dict(path="a.csv", sha256="f" * 64, rows=3)], method="lm",
                                code_version=lookup.code_version()))
    args.update(kw)
    return soilfit.SoilFit(**args)


def test_fit_file_round_trip_and_provenance(tmp_path):
    p = tmp_path / "f.json"
    doc = soilfit.write_fit(p, _fit())
    sf = soilfit.read_fit(p)
    assert sf.shape == objects.OBJECTS["S60"] and sf.h == (0.004,) * 3 and sf.law == soilfit.Law(2e4, 300.0, 1.2)
    assert sf.provenance["logs"][0]["sha256"] == "f" * 64 and sf.provenance["code_version"]
    assert doc["density"]["particles_per_m3"] == pytest.approx(1 / 0.004**3) and doc["format"] == soilfit.FORMAT
    np.testing.assert_array_equal(sf.table, np.arange(8.0))
    assert doc["soil"]["k_phi"] == pytest.approx(2e4 / 0.02**1.2) and doc["soil"]["phi"] == pytest.approx(math.atan(0.5))


def test_bekker_and_law_convert_both_ways():
    law = soilfit.law_of_bekker(k_c=1.5e3, k_phi=8e5, n=1.1)
    assert law.kphi_ref == pytest.approx(8e5 * 0.02**1.1) and law.kc_ref == pytest.approx(1.5e3 * 0.02**1.1)
    back = soilfit.bekker_of_law(law)
    assert back["k_phi"] == pytest.approx(8e5) and back["k_c"] == pytest.approx(1.5e3) and back["n"] == 1.1
    b = _fit(law=law).bekker(gamma=15e3)
    assert b["k_phi"] == pytest.approx(8e5) and b["gamma"] == 15e3 and _fit(law=None).bekker() is None
    # Rankine passive pressure coefficient: φ = 30° gives tan²(60°) = 3; cohesive part 2c√K_p
    assert float(soilfit.rankine_B(1e4, math.radians(30))) == pytest.approx(3e4, rel=1e-5)
    assert float(soilfit.rankine_Bc(1e3, math.tan(math.radians(30)))) == pytest.approx(2e3 * math.sqrt(3), rel=1e-5)


def test_version_1_files_read_without_cohesive_bulldozing(tmp_path):
    """A fit written before the cohesive bulldozing term (format /1) predicts what it was fitted
    with (B_c = 0); a /2 file carries its B_c, by default 2c√K_p of its c and φ."""
    p = tmp_path / "f.json"
    doc = soilfit.write_fit(p, _fit(params=dict(c=1e3, tan_phi=0.5, K=0.01, B=1e5, k_e=1e8)))
    want = float(soilfit.rankine_Bc(1e3, 0.5))
    assert doc["params"]["B_c"] == pytest.approx(want, rel=1e-6)
    assert float(soilfit.read_fit(p).ptp_params().B_c) == pytest.approx(want, rel=1e-6)
    doc["format"] = "iartec-ptp-fit/1"
    del doc["params"]["B_c"]
    p.write_text(json.dumps(doc))
    sf = soilfit.read_fit(p)
    assert sf.params["B_c"] == 0.0 and float(sf.ptp_params().B_c) == 0.0


def test_transport_share_round_trips_and_older_files_have_none(tmp_path):
    """Format /3 carries params.transport (the pile share of a fit with particle transport, or
    null); a /2 file (no such field) reads as the model without transport; a share outside [0, 1]
    is an error naming the field."""
    p = tmp_path / "f.json"
    doc = soilfit.write_fit(p, _fit(params=dict(c=1e3, tan_phi=0.5, K=0.01, B=1e5, k_e=1e8, transport=0.75)))
    assert doc["format"] == "iartec-ptp-fit/3" and doc["params"]["transport"] == 0.75
    sf = soilfit.read_fit(p)
    assert sf.params["transport"] == 0.75 and float(sf.ptp_params().transport) == 0.75
    soilfit.write_fit(tmp_path / "n.json", _fit())
    assert soilfit.read_fit(tmp_path / "n.json").ptp_params().transport is None
    doc["format"] = "iartec-ptp-fit/2"
    assert soilfit.read_fit(_write(p, doc)).ptp_params().transport is None
    doc["format"] = "iartec-ptp-fit/3"
    doc["params"]["transport"] = 1.5
    with pytest.raises(soilfit.FitFileError, match="params.transport"):
        soilfit.read_fit(_write(p, doc))


def _write(path, doc):
    path.write_text(json.dumps(doc))
    return path


def test_ptp_tables_quantise_the_law_at_any_cell_height():
    sf = _fit()
    for hz in (0.004, 0.002):
        p = sf.ptp_params(hz, 12)
        N = np.arange(12)
        z = np.maximum(N - 1, 0) * hz
        want = 2e4 * (z / 0.02) ** 1.2
        np.testing.assert_allclose(np.asarray(p.table), want, rtol=1e-5)
        np.testing.assert_allclose(np.asarray(p.table_c), want * 300.0 / 2e4, rtol=1e-5)
    # the default length covers the fit's depth at the new height (twice the levels at half the cell)
    assert sf.ptp_params(0.002).table.shape[0] == 2 * (8 - soilfit.TABLE_MARGIN) + soilfit.TABLE_MARGIN
    tab = _fit(law=None)
    np.testing.assert_array_equal(np.asarray(tab.ptp_params().table), np.arange(8.0))
    with pytest.raises(ValueError, match="own cell height"):
        tab.ptp_params(0.002)
    assert soilfit.n_levels_for(0.03, 0.004) == 8 + soilfit.TABLE_MARGIN


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d.pop("table_pa"), "missing field 'table_pa'"),
    (lambda d: d.update(format="x"), "field 'format'"),
    (lambda d: d["params"].update(K=-1), "field 'params.K'"),
    (lambda d: d["params"].pop("B_c"), "field 'params.B_c'"),
    (lambda d: d["params"].update(k_e=0), "field 'params.k_e'"),
    (lambda d: d.update(table_c_pa_m=[1.0]), "field 'table_c_pa_m'"),
    (lambda d: d["law"].update(n="a"), "field 'law.n'"),
    (lambda d: d.update(form="wavy"), "field 'form'"),
    (lambda d: d["object"].update(kind="torus"), "field 'kind'"),
])
def test_bad_fit_files_name_the_field(tmp_path, mutate, needle):
    p = tmp_path / "f.json"
    soilfit.write_fit(p, _fit())
    d = json.loads(p.read_text())
    mutate(d)
    p.write_text(json.dumps(d))
    with pytest.raises(ValueError) as e:
        soilfit.read_fit(p)
    assert str(p) in str(e.value) and needle in str(e.value)
