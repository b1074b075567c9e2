"""The shipped fits (soil → simulation contract) load, carry provenance, and predict a penetration."""
from pathlib import Path

import numpy as np
import pytest

from iartec_jax.soil import fit, soilfit, soils, testbed

FITS = sorted((Path(__file__).resolve().parents[2] / "fits").glob("*.json"))


def test_a_fit_per_builtin_soil():
    assert {p.stem for p in FITS} >= {f"S60F_{s}" for s in soils.SOILS}


@pytest.mark.parametrize("path", FITS, ids=lambda p: p.stem)
def test_fit_file_is_valid(path):
    sf = soilfit.read_fit(path)
    assert sf.law is not None and len(sf.provenance["logs"]) == 2
    assert all(len(e["sha256"]) == 64 for e in sf.provenance["logs"])


def test_shipped_dry_sand_fit_predicts_an_unseen_penetration():
    sf = soilfit.read_fit(next(p for p in FITS if p.stem == "S60F_dry_sand"))
    log = testbed.run_experiment(testbed.get_profile("RE20"), soils.get_soil("dry_sand"), noise=0.0, seed=5)
    f, info = fit.predict(sf, log)
    assert fit.nrmse(f[:, 2], log["fz"]) < 0.05 and np.isfinite(f).all()
