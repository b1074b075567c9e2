"""Packaging: every room is installed, and the shipped fits resolve by name (as from a wheel)."""
import tomllib
from pathlib import Path

from iartec_jax.sim import world
from iartec_jax.soil import soilfit

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_installed():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {"iartec_jax"} | {"iartec_jax." + p.parent.name for p in (ROOT / "iartec_jax").glob("*/__init__.py")}
    assert found <= listed, sorted(found - listed)
    assert cfg["package-dir"]["iartec_jax.fits"] == "fits" and "iartec_jax.fits" in listed


def test_shipped_fits_resolve_by_name():
    names = soilfit.shipped_fits()
    assert names == sorted(p.stem for p in (ROOT / "fits").glob("*.json")) and "S60F_lete_sand" in names
    sf = soilfit.read_fit("S60F_lete_sand")                        # a name, no path
    assert sf.law is not None and sf.shape.to_dict()["kind"]
    assert soilfit.fit_path("fits/S60F_lete_sand.json").is_file()   # the repository spelling, from any folder
    w, names = world.make_world([{"name": "sand", "soil": "S60F_lete_sand"}], [[0]], 0.5)
    assert float(w.soil.k_phi[0]) == world.soil_from_fit("S60F_lete_sand").k_phi
    assert not soilfit.fit_path("S60F_nothing").exists()
