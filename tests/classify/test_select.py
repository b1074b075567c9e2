"""Sensor selection: groups by name, backward elimination keeps the informative sensor, both rules,
and the window-length curve."""
import pytest

from iartec_jax.classify import chain, datasets, select, spec as S
from tests.classify.helpers import write_dataset


def test_sensor_groups():
    ch = ["imu_wx", "imu_ax", "pro_curL", "lf_foot_acc_x", "lf_foot_acc_y", "body"]
    assert select.sensor_groups(ch) == {"imu": ["imu_wx", "imu_ax"], "pro": ["pro_curL"],
                                        "lf_foot_acc": ["lf_foot_acc_x", "lf_foot_acc_y"], "body": ["body"]}
    assert list(select.sensor_groups(ch, "channel")) == ch
    assert list(select.sensor_groups(ch, r"^([a-z]+)_")) == ["imu", "pro", "lf", "body"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = write_dataset(tmp_path_factory.mktemp("sel"), n_runs=3, seconds=6.0, seed=2)
    sp = S.load_spec()
    sp["nodes"]["SVM"]["C"] = [1.0]
    sp["nodes"]["Statistical_Features"].update(order=2, bands=4)
    runs, classes = datasets.load_dataset(root, min_seconds=2)
    return sp, runs, classes, chain.extract(sp, runs, classes)


@pytest.mark.parametrize("method", ["wrapper", "rfe"])
def test_backward_elimination_keeps_an_informative_channel(data, method):
    sp, _, _, d = data
    groups = select.sensor_groups(d.channels, "channel")
    res = select.backward_elimination(sp, d, groups, method)
    curve = res["curve"]
    assert [c["n_channels"] for c in curve] == [3, 2, 1]
    assert curve[-1]["kept"][0] in ("vib", "cur")                      # the noise channel goes first or second
    assert "noise" not in res["selected"]["channels"] or res["selected"]["n_channels"] == 3
    assert res["selected"]["accuracy"] >= res["best"] - 0.01
    assert all(0 <= c["accuracy"] <= 1 for c in curve)


def test_window_curve(data):
    sp, runs, classes, _ = data
    wc = select.window_curve(sp, runs, classes, [1.0, 2.0])
    assert [w["window_s"] for w in wc] == [1.0, 2.0]
    assert wc[0]["n_windows"] > wc[1]["n_windows"] and all(w["accuracy"] > 0.6 for w in wc)
