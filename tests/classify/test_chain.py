"""The node chain end to end on synthetic datasets and the shipped BorealTC sample: windows and
features, constant-channel handling, decimation inside the chain, decision smoothing against a
plain loop, run-grouped CV, model files (npz + JSON) round trip, clear errors on new data."""
import copy
import json
from pathlib import Path

import numpy as np
import pytest

from iartec_jax.classify import chain, datasets, model, spec as S
from tests.classify.helpers import write_dataset

SAMPLE = Path(__file__).parent.parent / "data" / "borealtc_sample"


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = write_dataset(tmp_path_factory.mktemp("synth"), n_runs=4, seconds=8.0)
    sp = S.load_spec()
    sp["nodes"]["SVM"]["C"] = [0.1, 1.0]
    runs, classes = datasets.load_dataset(root, min_seconds=sp["source"]["min_seconds"])
    return root, sp, runs, classes, chain.extract(sp, runs, classes)


def test_extract_windows_channels_and_features(synth):
    _, sp, runs, classes, d = synth
    assert d.channels == ["vib", "cur", "noise"]                         # the constant channel is dropped
    L, S_ = 170, 85
    assert len(d.y) == sum((len(r.t) - L) // S_ + 1 for r in runs)
    assert d.F.shape == (len(d.y), len(d.feature_names)) and np.all(np.isfinite(d.F))
    assert d.rate == 100.0 and classes == ["grass", "gravel", "tile"]
    assert np.all(np.bincount(d.y) == np.bincount(d.y)[0])
    sp2 = copy.deepcopy(sp)
    sp2["source"]["constant_channels"] = "error"
    with pytest.raises(datasets.DatasetError, match="'const' is constant"):
        chain.extract(sp2, runs, classes)


def test_decimation_inside_the_chain(synth):
    _, sp, runs, classes, d = synth
    sp2 = copy.deepcopy(sp)
    sp2["nodes"]["Decimation"]["target_rate"] = 50.0
    d2 = chain.extract(sp2, runs, classes)
    assert d2.rate == 100.0                                              # input rate (models store it)
    assert len(d2.y) == sum((-(-len(r.t) // 2) - 85) // 42 + 1 for r in runs)   # windows at 50 Hz
    sp2["nodes"]["Decimation"]["target_rate"] = 30.0
    with pytest.raises(ValueError, match="not an integer"):
        chain.extract(sp2, runs, classes)


def test_smoothing_matches_a_plain_loop():
    rng = np.random.default_rng(1)
    dec = rng.standard_normal((40, 3))
    groups = np.repeat([3, 1, 2], [15, 5, 20])
    order = np.concatenate([rng.permutation(15), np.arange(5), np.arange(20)])
    k = 4
    out = chain.smooth(dec, groups, order, k)
    for i in range(40):
        same = np.where((groups == groups[i]) & (order <= order[i]) & (order > order[i] - k))[0]
        np.testing.assert_allclose(out[i], dec[same].mean(0), atol=1e-12)
    np.testing.assert_array_equal(chain.smooth(dec, groups, order, 1), dec)


def test_cross_validation_is_run_grouped_and_accurate(synth):
    _, sp, _, _, d = synth
    r = chain.cross_validate(sp, d)
    assert r["accuracy"] >= 0.95 and r["window_accuracy"] >= 0.9
    assert r["n_runs"] == 12 and r["n_windows"] == len(d.y) and np.all(r["prediction"] >= 0)
    assert all(p["C"] in (0.1, 1.0) for p in r["params"])
    assert sum(sum(row) for row in r["confusion"]) == len(d.y)


@pytest.mark.parametrize("kernel", ["linear", "rbf"])
def test_model_files_round_trip(synth, tmp_path, kernel):
    _, sp, runs, classes, d = synth
    sp = copy.deepcopy(sp)
    sp["nodes"]["SVM"].update(kernel=kernel, C=[1.0], gamma=["scale"])
    sp["nodes"]["MultiClassLayer"]["strategy"] = "ovo" if kernel == "rbf" else "ovr"
    m = chain.fit(sp, d)
    npz, js = model.save(m, tmp_path / "m")
    assert npz.name == "m.npz" and js.name == "m.json"
    meta = json.loads(js.read_text())
    assert meta["classes"] == classes and meta["channels"] == d.channels
    with np.load(npz, allow_pickle=False) as z:                          # plain arrays, no pickle
        assert "norm_mean" in z.files
    m2 = model.load(tmp_path / "m.json")
    np.testing.assert_array_equal(chain.predict(m2, d.F, d.groups, d.order), chain.predict(m, d.F, d.groups, d.order))
    np.testing.assert_allclose(chain.decision(m2, d.F), chain.decision(m, d.F), atol=1e-5)


def test_model_file_errors(synth, tmp_path):
    _, sp, _, _, d = synth
    m = chain.fit(sp, d)
    _, js = model.save(m, tmp_path / "m")
    js.write_text("{bad json")
    with pytest.raises(model.ModelError, match=r"m\.json: line 1"):
        model.load(js)
    js.write_text(json.dumps({"format": "other"}))
    with pytest.raises(model.ModelError, match="not a proprioceptive model"):
        model.load(js)
    with pytest.raises(model.ModelError, match="cannot read"):
        model.load(tmp_path / "none")


def test_new_data_with_a_missing_channel_names_the_file(synth, tmp_path):
    _, sp, _, classes, d = synth
    m = chain.fit(sp, d)
    root = write_dataset(tmp_path / "new", n_runs=1, seconds=4.0, seed=5)
    for f in (root / "tile").glob("*.csv"):
        lines = f.read_text().splitlines()
        f.write_text("\n".join(",".join(l.split(",")[:2] + l.split(",")[3:]) for l in lines) + "\n")   # drop 'cur'
    runs, _ = datasets.load_dataset(root, min_seconds=2.0, channels="common")
    with pytest.raises(datasets.DatasetError, match=r"cur.*missing"):
        chain.extract(sp, runs, classes, channels=m.channels, rate=m.rate)


def test_borealtc_sample_multi_rate_runs():
    sp = S.load_spec()
    runs, classes = datasets.load_dataset(SAMPLE, min_seconds=sp["source"]["min_seconds"])
    d = chain.extract(sp, runs, classes)
    assert classes == ["ASPHALT", "FLOORING", "ICE", "SANDY_LOAM", "SNOW"]
    assert {c.split("_")[0] for c in d.channels} == {"imu", "pro"} and d.rate == 100.0
    assert len(d.y) > 100 and np.all(np.isfinite(d.F))
