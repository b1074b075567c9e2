"""Dataset folders: multi-rate runs merged onto one time base, channel sets, clear errors; windows."""
from pathlib import Path

import numpy as np
import pytest

from iartec_jax.classify import datasets

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "borealtc_sample"


def test_borealtc_sample_loads_as_merged_runs():
    runs, classes = datasets.load_dataset(SAMPLE)
    assert classes == ["ASPHALT", "FLOORING", "ICE", "SANDY_LOAM", "SNOW"] and len(runs) == 10
    r = runs[0]
    assert r.names == ["imu_wx", "imu_wy", "imu_wz", "imu_ax", "imu_ay", "imu_az",
                       "pro_curL", "pro_curR", "pro_velL", "pro_velR"]
    assert r.rate == pytest.approx(100.0, rel=1e-3)
    # the slow stream is interpolated at the fast stream's times (independent check with numpy)
    tp, Xp, names = datasets.read_stream(SAMPLE / "ASPHALT" / "pro_01.csv")
    np.testing.assert_allclose(r.X[:, 6], np.interp(r.t, tp, Xp[:, names.index("curL")]), rtol=1e-12)
    assert r.t[0] >= tp[0] and r.t[-1] <= tp[-1]              # the common interval only
    ti, Xi, _ = datasets.read_stream(SAMPLE / "ASPHALT" / "imu_01.csv")
    np.testing.assert_array_equal(r.X[:, 0], Xi[np.searchsorted(ti, r.t), 0])


def test_single_file_runs_and_metadata_columns(tmp_path):
    for c, k in (("tile", 0), ("sand", 1)):
        (tmp_path / c).mkdir()
        for i in range(2):
            t = np.arange(0, 3, 0.01)
            rows = ["t,a,b,terrain,cell_x,cell_y"] + [f"{v:.2f},{np.sin(v + k)},{i},{c},1,2" for v in t]
            (tmp_path / c / f"walk_{i:04d}.csv").write_text("\n".join(rows) + "\n")
    runs, classes = datasets.load_dataset(tmp_path)
    assert classes == ["sand", "tile"] and [r.run_id for r in runs] == ["0000", "0001"] * 2
    assert runs[0].names == ["a", "b"]
    w = datasets.windows(runs[0], 1.0, 0.5)
    assert w.shape == (5, 100, 2)
    np.testing.assert_array_equal(w[1], runs[0].X[50:150])


def test_channel_sets_and_short_runs(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "r_1.csv").write_text("t,x,y\n0,1,2\n1,2,3\n2,3,4\n")
    (tmp_path / "b" / "r_1.csv").write_text("t,x,z\n0,1,2\n1,2,3\n2,3,4\n")
    (tmp_path / "b" / "r_2.csv").write_text("t,x,z\n0,1,2\n0.25,2,3\n")      # 2 samples at 4 Hz: 0.5 s
    runs, _ = datasets.load_dataset(tmp_path)
    assert [r.names for r in runs] == [["x"]] * 3                  # the common channels
    with pytest.raises(datasets.DatasetError, match="channel set differs"):
        datasets.load_dataset(tmp_path, channels="strict")
    assert len(datasets.load_dataset(tmp_path, min_seconds=1.0)[0]) == 2
    with pytest.raises(datasets.DatasetError, match=r"r_2.csv: run '2' lasts 0.5 s"):
        datasets.load_dataset(tmp_path, min_seconds=1.0, too_short="error")


def test_a_walk_of_n_samples_lasts_n_periods(tmp_path):
    """A `sim batch --seconds 2` log (200 samples at 100 Hz, t = 0.01 … 2.00 s) is a 2 s run (issue 17,
    item 10); a dataset too short says what it needs and what it has."""
    (tmp_path / "sand").mkdir()
    t = np.arange(1, 201) / 100.0
    (tmp_path / "sand" / "walk_0000.csv").write_text("t,a\n" + "".join(f"{v:.2f},{np.sin(v)}\n" for v in t))
    runs, _ = datasets.load_dataset(tmp_path, min_seconds=2.0)
    assert len(runs) == 1 and datasets.windows(runs[0], 2.0, 1.0).shape == (1, 200, 1)
    with pytest.raises(datasets.DatasetError, match=r"no run lasts the 2.5 s needed \(the longest lasts 2 s\)"):
        datasets.load_dataset(tmp_path, min_seconds=2.5)


@pytest.mark.parametrize("text,needle", [
    ("", "empty file"),
    ("x,y\n1,2\n2,3\n", "line 1: no time column"),
    ("t,x\n0,1\n", "fewer than 2 data rows"),
    ("t,x\n0,1\n1,2,3\n", "line 3: 3 fields"),
    ("t,x\n0,1\n0,2\n", "line 3: time does not increase"),
    ("t,x\n0,1\nabc,2\n", "line 3: time 'abc'"),
])
def test_bad_files_name_file_and_line(tmp_path, text, needle):
    (tmp_path / "c").mkdir()
    p = tmp_path / "c" / "run_1.csv"
    p.write_text(text)
    with pytest.raises(datasets.DatasetError, match=needle) as e:
        datasets.load_dataset(tmp_path)
    assert str(p) in str(e.value)
    with pytest.raises(datasets.DatasetError, match="not a folder"):
        datasets.load_dataset(tmp_path / "nope")
