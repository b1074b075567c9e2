"""`iartec plan solve|follow` end to end, and their errors."""
import json

import cv2
import numpy as np
import pytest

from iartec_jax.cli.main import main


def _last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_solve_then_follow(tmp_path, capsys):
    J = np.ones((40, 60))
    J[15:17, 5:50] = np.inf
    np.save(tmp_path / "c.npy", J)
    T, P, png = tmp_path / "T.npy", tmp_path / "p.csv", tmp_path / "plan.png"
    rc = main(["plan", "solve", str(tmp_path / "c.npy"), "--goal", "3,3.5", "--cell", "0.1", "--out", str(T),
               "--path-from", "0.5,0.5", "--path-out", str(P), "--plot", str(png), "--json"])
    assert rc == 0
    s = _last_json(capsys)
    assert s["reachable"] == 1.0 and s["path_length"] > 3.0 and png.stat().st_size > 1000
    T_arr = np.load(T)
    assert T_arr.shape == (40, 60) and np.isinf(T_arr[16, 10])
    assert open(P).readline().strip() == "x,y"
    rc = main(["plan", "follow", str(P), "--start", "0.5,0.6,1.2", "--k2", "16", "--k3", "8", "--json",
               "--plot", str(tmp_path / "f.png")])       # a 4-m path: gains for a 0.25-m decay length
    assert rc == 0
    f = _last_json(capsys)
    assert f["final_d"] < 0.02 and f["max_omega"] <= 1.5 + 1e-6
    for c in ("pure-pursuit", "stanley"):
        assert main(["plan", "follow", str(P), "--start", "0.5,0.6,1.2", "--controller", c, "--json"]) == 0
        assert _last_json(capsys)["final_d"] < 0.02


@pytest.mark.parametrize("order,rel", [(1, 0.025), (2, 0.01)])
def test_solve_from_classes_and_mtcn(tmp_path, capsys, order, rel):
    m = np.zeros((20, 30), np.uint8)
    m[:, 10:20] = 1
    m[5, 5] = 255
    cv2.imwrite(str(tmp_path / "map.png"), m)
    (tmp_path / "m.json").write_text(json.dumps({"classes": {"grass": 1.0, "tile": 0.25}, "unknown": "explore"}))
    rc = main(["plan", "solve", "--classes", str(tmp_path / "map.png"), "--mtcn", str(tmp_path / "m.json"),
               "--goal", "28,10", "--out", str(tmp_path / "T.npy"), "--path-from", "1,10", "--json",
               "--order", str(order)])
    assert rc == 0
    s = _last_json(capsys)
    assert s["order"] == order
    # 17 m of grass, 10 m of tile ×4 (order 1: −1.9 %, order 2: −0.5 %, both from factoring at the goal)
    assert s["T_start"] == pytest.approx(17 + 10 * 4, rel=rel)


@pytest.mark.parametrize("kind,msg", [
    ("nan", "NaN cost at row 2, column 3"), ("neg", "negative cost"), ("allobs", "every cell is an obstacle"),
    ("goalobs", "lies in an obstacle"), ("goalout", "outside the grid"), ("unreach", "cannot reach the goal"),
])
def test_solve_errors(tmp_path, capsys, kind, msg):
    J = np.ones((10, 10))
    goal, start = "1,1", "8,8"
    if kind == "nan":
        J[2, 3] = np.nan
    elif kind == "neg":
        J[4, 4] = -1
    elif kind == "allobs":
        J[:] = np.inf
    elif kind == "goalobs":
        J[1, 1] = np.inf
    elif kind == "goalout":
        goal = "20,1"
    elif kind == "unreach":
        J[:, 5] = np.inf
    np.save(tmp_path / "c.npy", J)
    out = tmp_path / "T.npy"
    rc = main(["plan", "solve", str(tmp_path / "c.npy"), "--goal", goal, "--out", str(out), "--path-from", start])
    assert rc == 2 and msg in capsys.readouterr().err
    if kind != "unreach":
        assert not out.exists()


def test_follow_errors(tmp_path, capsys):
    p = tmp_path / "p.csv"
    p.write_text("x,y\n0,0\n1,oops\n")
    assert main(["plan", "follow", str(p), "--start", "0,0,0"]) == 2
    assert "line 3" in capsys.readouterr().err
    p.write_text("a,b\n0,0\n")
    assert main(["plan", "follow", str(p), "--start", "0,0,0"]) == 2
    assert "header x,y" in capsys.readouterr().err
    p.write_text("x,y\n0,0\n1,0\n")
    assert main(["plan", "follow", str(p), "--start", "0,0"]) == 2
    assert "3 comma-separated" in capsys.readouterr().err
