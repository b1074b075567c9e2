"""Terrain world: heights and classes against a plain numpy reference, roughness statistics, errors."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.interpolate import RegularGridInterpolator

from iartec_jax.sim import world as W


@pytest.fixture(scope="module")
def mixed():
    rng = np.random.default_rng(3)
    cm = rng.integers(0, 4, (6, 9))
    return W.make_world(["tile", "grass", "gravel", "sand"], cm, 0.4, origin=(-1.0, -1.2), seed=5), cm


_GROUND = {"jit": jax.jit(W.ground), "nojit": W.ground}


@pytest.mark.parametrize("mode", list(_GROUND))
@given(x=st.floats(-1.5, 3.0), y=st.floats(-1.5, 1.5))
def test_ground_matches_numpy(mixed, mode, x, y):
    (w, _), cm = mixed
    h, c = _GROUND[mode](w, jnp.array([x, y], jnp.float32))
    hh = np.asarray(w.height)
    gy, gx = np.arange(hh.shape[0]) * 0.02 - 1.2, np.arange(hh.shape[1]) * 0.02 - 1.0
    q = [np.clip(y, gy[0], gy[-1] - 1e-3 * 0.02), np.clip(x, gx[0], gx[-1] - 1e-3 * 0.02)]
    ref = RegularGridInterpolator((gy, gx), hh)(q)[0]
    assert float(h) == pytest.approx(ref, abs=2e-6)
    u, v = (x + 1.0) / 0.4, (y + 1.2) / 0.4
    assume(min(abs(u - round(u)), abs(v - round(v))) > 1e-4)      # not on a cell edge (float32 rounding)
    ix = min(max(int(np.floor((x + 1.0) / 0.4)), 0), 8)
    iy = min(max(int(np.floor((y + 1.2) / 0.4)), 0), 5)
    assert int(c) == cm[iy, ix]


def test_ground_gradient_is_finite_and_matches_fd(mixed):
    (w, _), _ = mixed
    f = lambda p: W.ground(w, p)[0]  # noqa: E731
    p = jnp.array([0.313, 0.217])
    g = jax.grad(f)(p)
    e = 1e-3
    fd = [(f(p.at[i].add(e)) - f(p.at[i].add(-e))) / (2 * e) for i in range(2)]
    np.testing.assert_allclose(np.asarray(g), np.asarray(fd), rtol=0.05, atol=2e-3)


def test_roughness_follows_the_terrain_spec():
    cm = np.zeros((10, 10), int)
    cm[:, 5:] = 1
    w, names = W.make_world(["tile", "gravel"], cm, 0.5, seed=1)
    hh = np.asarray(w.height)
    n = hh.shape[1]
    tile, gravel = hh[:, : n // 2 - 10], hh[:, n // 2 + 10: -1]      # 20 cm from the class edge
    assert names == ("tile", "gravel")
    assert np.all(tile == 0.0)
    edge = hh[:, n // 2 - 3: n // 2 + 3]
    assert np.abs(np.diff(edge, axis=1)).max() < 0.01        # blended across the edge: no height step
    assert gravel.std() == pytest.approx(W.TERRAINS["gravel"]["roughness"], rel=0.25)
    lag = int(round(W.TERRAINS["gravel"]["correlation"] / 0.02))
    r = np.corrcoef(gravel[:, :-lag].ravel(), gravel[:, lag:].ravel())[0, 1]
    assert 0.3 < r < 0.9                    # correlated over its correlation length, not beyond
    w2, _ = W.make_world(["tile", "gravel"], cm, 0.5, seed=1)
    np.testing.assert_array_equal(np.asarray(w2.height), hh)   # seeded


def test_soils_are_stacked_per_class(mixed):
    (w, names), _ = mixed
    assert names == ("tile", "grass", "gravel", "sand")
    soil, damp = W.soil_at(w, jnp.array([3, 0]))
    assert float(soil.k_phi[0]) == pytest.approx(1528.43e3, rel=1e-6)       # sand = dry sand
    assert float(soil.k_phi[1]) == pytest.approx(W.TERRAINS["tile"]["soil"]["k_phi"], rel=1e-6)
    assert set(W.TERRAINS) >= {"tile", "grass", "gravel", "sand", "lete_sand", "clayey_soil"}


def test_world_file_round_trip_and_errors(tmp_path):
    good = dict(terrains=["tile", {"name": "wet", "like": "sand", "soil": "clayey_soil", "roughness": 0.01}],
                map=[[0, 1, 1], [1, 0, 0]], cell=0.5, origin=[-0.5, -0.5], seed=2)
    p = tmp_path / "w.json"
    p.write_text(json.dumps(good))
    w, names = W.load_world(p)
    assert names == ("tile", "wet") and w.classes.shape == (2, 3)
    assert W.read_world_file(p)["start"] == (0.0, 0.0, 0.0)                 # the default start
    p.write_text(json.dumps({**good, "start": [0.7, 0.2]}))
    assert W.read_world_file(p)["start"] == (0.7, 0.2, 0.0)
    cases = [
        ("{\n  \"terrains\": [}", "line 2"),
        (json.dumps({**good, "terrains": ["lava", "tile"]}), "unknown terrain 'lava'"),
        (json.dumps({**good, "map": [[0, 1], [1]]}), "field 'map'"),
        (json.dumps({**good, "map": [[0, 5]]}), "indices must lie"),
        (json.dumps({k: v for k, v in good.items() if k != "cell"}), "missing field 'cell'"),
        (json.dumps({**good, "cell": -1}), "cell must be a positive"),
        (json.dumps({**good, "terrains": [{"name": "x", "soil": {"k_c": 1}}, "tile"]}), "missing field 'k_phi'"),
        (json.dumps({**good, "terrains": [{"name": "x", "soil": "dry_sand", "roughness": "big"}, "tile"]}), "roughness"),
        (json.dumps({**good, "start": [2.0, 0.0, 0.0]}), r"field 'start' \(2, 0\) m lies off the map \[-0.5, 1\]"),
        (json.dumps({**good, "start": [0.0, "a"]}), "field 'start' must be"),
        (json.dumps({**good, "origin": [-2, -1]}), r"no field 'start' \[x, y, yaw\], and the default start \(0, 0\) m lies off"),
        (json.dumps({**good, "origin": [0, None]}), "field 'origin' must be"),
    ]
    for text, msg in cases:
        p.write_text(text)
        with pytest.raises(W.WorldError, match=msg) as e:
            W.load_world(p)
        assert str(p) in str(e.value)
    with pytest.raises(W.WorldError, match="cannot read"):
        W.load_world(tmp_path / "missing.json")


def test_a_terrain_can_take_its_soil_from_a_shipped_fit():
    from pathlib import Path

    fit = Path(__file__).resolve().parents[2] / "fits" / "S60F_lete_sand.json"
    doc = json.loads(fit.read_text())
    spec = W.terrain_spec({"name": "lete_fit", "soil": str(fit), "roughness": 0.002})
    assert float(spec["bekker"].k_phi) == pytest.approx(doc["soil"]["k_phi"], rel=1e-5)
    assert float(spec["bekker"].n) == pytest.approx(doc["soil"]["n"], rel=1e-5)
    w, names = W.make_world(["tile", {"name": "lete_fit", "soil": str(fit)}], np.array([[0, 1]]), 1.0)
    assert names == ("tile", "lete_fit") and float(w.soil.k_phi[1]) == pytest.approx(doc["soil"]["k_phi"], rel=1e-5)
