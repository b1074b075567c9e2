import csv
import json

import pytest

from iartec_jax.cli.main import main
from iartec_jax.sim import sensors


def last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.slow
def test_walk_writes_log_metrics_and_figure(tmp_path, capsys):
    out, png, wf = tmp_path / "run.csv", tmp_path / "run.png", tmp_path / "gravel_field.json"
    # a world file with its own start (the 12 × 12 square of a 1.5 s terrain walk: the same compiled walk)
    wf.write_text(json.dumps(dict(terrains=["gravel"], map=[[0] * 12] * 12, cell=0.5, origin=[-3, -3],
                                  start=[0.4, -0.3, 0.5])))
    assert main(["sim", "walk", "--world", str(wf), "--seconds", "1.5", "--out", str(out), "--plot", str(png),
                 "--json"]) == 0
    s = last_json(capsys)
    assert set(s) >= {"distance_m", "speed_m_s", "mean_sinkage_m", "cost_of_transport"}
    assert s["samples"] == 150 and s["channels"] >= 150 and 0 < s["mean_sinkage_m"] < 0.02
    meta = sensors.read_meta(out)                     # the settings line: enough to replay the walk
    assert meta["gait"] == "tripod" and meta["n_steps"] == 750 and meta["world"]["terrains"][0]["name"] == "gravel"
    assert "soil" not in meta["world"]["terrains"][0] and meta["start"] == [0.4, -0.3, 0.5]
    rows = list(csv.reader(out.open()))[1:]
    assert rows[0][0] == "t" and rows[0][-3:] == ["terrain", "cell_x", "cell_y"] and len(rows) == 151
    assert {r[-3] for r in rows[1:]} == {"gravel"}
    yaw, cx, cy = rows[0].index("body_yaw"), rows[0].index("cell_x"), rows[0].index("cell_y")
    assert abs(float(rows[1][yaw]) - 0.5) < 0.05                           # from the world's start heading
    assert (int(rows[1][cx]), int(rows[1][cy])) == (6, 5)                   # and its cell: (0.4, -0.3) m
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_batch_writes_a_dataset_folder_and_index(tmp_path, capsys):
    out = tmp_path / "ds"
    # two chunks of the same size: one compile
    assert main(["sim", "batch", "--n", "4", "--terrains", "tile,sand", "--seconds", "0.5", "--chunk", "2",
                 "--out", str(out), "--json"]) == 0
    s = last_json(capsys)
    assert s["n_walks"] == 4
    index = list(csv.DictReader((out / "index.csv").open()))
    assert [r["terrain"] for r in index] == ["tile", "sand", "tile", "sand"]
    for r in index:
        assert (out / r["file"]).exists() and r["file"].startswith(r["terrain"] + "/")
        assert float(r["mean_sinkage_m"]) > 0
    assert float(index[1]["mean_sinkage_m"]) > 3 * float(index[0]["mean_sinkage_m"])


@pytest.mark.parametrize("argv,needle", [
    (["sim", "walk", "--terrain", "lava", "--seconds", "1"], "unknown terrain 'lava'"),
    (["sim", "walk", "--terrain", "tile", "--seconds", "0"], "--seconds must be a positive"),
    (["sim", "walk", "--terrain", "tile", "--seconds", "nan"], "--seconds must be a positive"),
    (["sim", "walk", "--world", "{bad}", "--seconds", "1"], "line 1: invalid JSON"),
    (["sim", "walk", "--terrain", "tile", "--seconds", "1", "--rate", "333"], "divide the physics rate"),
    (["sim", "batch", "--n", "0", "--terrains", "tile", "--seconds", "1"], "--n must be at least 1"),
    (["sim", "batch", "--n", "2", "--terrains", "tile,mud", "--seconds", "1"], "unknown terrain 'mud'"),
    (["sim", "batch", "--n", "2", "--terrains", "tile", "--gaits", "gallop", "--seconds", "1"], "unknown gait"),
])
def test_bad_input_is_a_clear_error_and_writes_nothing(tmp_path, capsys, argv, needle):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    out = tmp_path / "out"
    argv = [a.replace("{bad}", str(bad)) for a in argv] + ["--out", str(out)]
    assert main(argv) == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()
