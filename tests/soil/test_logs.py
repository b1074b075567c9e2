import numpy as np
import pytest

from iartec_jax.soil import logs, objects, soils, testbed

GOOD = "t,x,y,z,fx,fy,fz,extra\n0,0,0,0.001,0,0,0,9\n0.01,0,0,-0.001,0,0,1.5,9\n0.02,0,0,-0.002,0,0,3,9\n"


def test_round_trip(tmp_path):
    cols = testbed.run_experiment(testbed.get_profile("RE09"), soils.get_soil("dry_sand"), noise=0.1)
    p = tmp_path / "a.csv"
    logs.write_log(p, cols)
    back = logs.read_log(p)
    for k in ("t", "z", "fz", "tz", "yaw"):
        np.testing.assert_allclose(back[k], cols[k], rtol=1e-6, atol=1e-9)
    assert len(back["sha256"]) == 64


@pytest.mark.parametrize("text,needle", [
    ("", "empty file"),
    ("t,x,y,z,fx,fz\n0,0,0,0,0,0\n", "missing column(s) fy"),
    ("t,x,y,z,fx,fy,fz\n0,0,0,0,0,0,0\n0.01,0,0,nan,0,0,0\n", "line 3: field 'z' is nan"),
    ("t,x,y,z,fx,fy,fz\n0,0,0,0,0,0,0\n0.01,0,0,0,0,0,0\n0.01,0,0,0,0,0,0\n", "line 4: field 't' not strictly increasing"),
    ("t,x,y,z,fx,fy,fz\n0,0,0,0,0,0,0\n0.01,0,0,abc,0,0,0\n", "line 3: field 'z' is not a number"),
    ("t,x,y,z,fx,fy,fz\n0,0,0,0,0,0,0\n", "1 data row"),
])
def test_bad_logs_name_file_and_line(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(logs.LogError) as e:
        logs.read_log(p)
    assert str(p) in str(e.value) and needle in str(e.value)


def test_extra_columns_ignored(tmp_path):
    p = tmp_path / "g.csv"
    p.write_text(GOOD)
    d = logs.read_log(p)
    assert "extra" not in d and d["fz"][-1] == 3.0


def test_unknown_names():
    with pytest.raises(objects.ObjectError, match="unknown object 'X1'"):
        objects.get_object("X1")
    with pytest.raises(soils.SoilError, match="unknown soil 'mud'"):
        soils.get_soil("mud")
    with pytest.raises(objects.ObjectError, match="field 'radius'"):
        objects.get_object('{"kind": "sphere", "radius": -1}')
    box = '{"kind": "box", "length_x": 0.02, "width_y": 0.03, "height_z": 0.05}'
    assert objects.get_object(box) == objects.OBJECTS["cuboid235"]
