import json

import pytest

from iartec_jax.cli.main import main


def last_json(capsys):
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1])


PLATE_FROM_FOOT_FZ = 0.05     # a plate's log predicted from a fit of the S60F foot (measured 0.007)


def test_experiment_fit_predict_round_trip(tmp_path, capsys):
    pen, drag, other = tmp_path / "pen.csv", tmp_path / "drag.csv", tmp_path / "other.csv"
    assert main(["soil", "experiment", "RE20", "--soil", "lete_sand", "--out", str(pen), "--json"]) == 0
    s = last_json(capsys)
    assert s["object"] == "S60F" and s["fz_max_n"] > 1
    assert main(["soil", "experiment", "RE37", "--soil", "lete_sand", "--out", str(drag), "--seed", "1"]) == 0
    assert main(["soil", "experiment", "RE45", "--soil", "lete_sand", "--out", str(other), "--seed", "2"]) == 0
    capsys.readouterr()
    fitp = tmp_path / "fit.json"
    fig = tmp_path / "fit.png"
    assert main(["soil", "fit", str(pen), str(drag), "--object", "S60F", "--out", str(fitp), "--cell", "0.005",
                 "--iters", "15", "--plot", str(fig), "--json"]) == 0
    out, err = capsys.readouterr()
    s = json.loads(out.strip().splitlines()[-1])
    doc = json.loads(fitp.read_text())
    assert doc["provenance"]["logs"][0]["sha256"] and doc["object"]["kind"] == "capsule"
    assert s["fit_s"] > 0 and fig.read_bytes()[:4] == b"\x89PNG"
    last = [ln for ln in err.splitlines() if ln.startswith("fit: ")][-1]     # the progress says how it ended
    # RE37 drags at one depth: the fit says so, and what to record instead
    assert s["drag_depths_m"] == [pytest.approx(0.03, abs=1e-3)] and "drag at a second depth" in err
    assert ("converged" in last) == (s["iterations"] < 15) and ("iteration limit" in last) == (s["iterations"] == 15)
    # one row of panels per fitted log (the figure's height: 4 in per row at 100 dpi)
    import matplotlib.image

    assert matplotlib.image.imread(str(fig)).shape[0] == 800
    pred, png = tmp_path / "pred.csv", tmp_path / "pred.png"
    assert main(["soil", "predict", str(fitp), "--log", str(other), "--out", str(pred), "--plot", str(png), "--json"]) == 0
    s = last_json(capsys)
    assert s["nrmse_fz"] < 0.10
    assert pred.read_text().splitlines()[0].startswith("t,x,y,z,fx,fy,fz")
    assert png.read_bytes()[:4] == b"\x89PNG"
    # the soil carries over to another foot: the flat 50 mm plate's 40 mm penetration (RE41)
    plate = tmp_path / "plate.csv"
    assert main(["soil", "experiment", "RE41", "--soil", "lete_sand", "--out", str(plate), "--seed", "3"]) == 0
    capsys.readouterr()
    assert main(["soil", "predict", str(fitp), "--log", str(plate), "--object", "plate50", "--out",
                 str(tmp_path / "pp.csv"), "--json"]) == 0
    s = last_json(capsys)
    assert s["object"]["kind"] == "cylinder" and s["nrmse_fz"] < PLATE_FROM_FOOT_FZ, s


@pytest.mark.parametrize("argv,needle", [
    (["soil", "experiment", "RE99", "--soil", "dry_sand"], "unknown experiment"),
    (["soil", "experiment", "RE44", "--soil", "mud"], "unknown soil"),
    (["soil", "fit", "{log}", "--object", "Q7"], "unknown object"),
    (["soil", "fit", "{bad}", "--object", "S60"], "missing column"),
    (["soil", "predict", "{bad}", "--log", "{log}"], "invalid JSON"),
    (["soil", "predict", "{bad}", "--log", "{log}", "--object", "Q7"], "unknown object"),
    (["soil", "fit", "{log}", "--object", "S60", "--transport", "1.5"], "--transport must be within [0, 1]"),
    (["soil", "fit", "{log}", "--object", "S60", "--transport", "nan"], "--transport must be within [0, 1]"),
    (["soil", "fit", "{log}", "--object", "S60", "--transport", "1", "--method", "table"], "table fit"),
])
def test_bad_input_one_line_error_no_output(tmp_path, capsys, argv, needle):
    log = tmp_path / "log.csv"
    log.write_text("t,x,y,z,fx,fy,fz\n0,0,0,0,0,0,0\n0.01,0,0,-0.001,0,0,1\n")
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,0\n")
    out = tmp_path / "out.any"
    argv = [a.replace("{log}", str(log)).replace("{bad}", str(bad)) for a in argv] + ["--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not out.exists()


def test_help_for_every_command(capsys):
    for argv in (["--help"], ["soil", "--help"], ["soil", "experiment", "--help"], ["soil", "fit", "--help"],
                 ["soil", "predict", "--help"], ["demo", "--help"], ["soil", "demo", "--help"],
                 ["mission", "--help"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_table_fit_then_predict_with_stored_tables(tmp_path, capsys):
    log = tmp_path / "re09.csv"
    assert main(["soil", "experiment", "RE09", "--soil", "clayey_soil", "--out", str(log)]) == 0
    fitp = tmp_path / "tab.json"
    assert main(["soil", "fit", str(log), "--object", "C60", "--out", str(fitp), "--method", "table",
                 "--iters", "3", "--cell", "0.005", "--plot", str(tmp_path / "fit.png")]) == 0
    doc = json.loads(fitp.read_text())
    assert doc["law"] is None and doc["provenance"]["method"] == "table"
    tab = doc["table_pa"]
    assert tab[0] == tab[1] == 0.0 and all(b >= a for a, b in zip(tab, tab[1:]))
    capsys.readouterr()
    assert main(["soil", "predict", str(fitp), "--log", str(log), "--out", str(tmp_path / "p.csv"), "--json"]) == 0
    s = last_json(capsys)
    assert s["cell_m"] == 0.005 and s["nrmse_fz"] < 0.10
    assert (tmp_path / "fit.png").read_bytes()[:4] == b"\x89PNG"
    out = tmp_path / "q.csv"        # a table's λ(N) is its object's: another object is a clear error
    assert main(["soil", "predict", str(fitp), "--log", str(log), "--object", "S60", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "belongs to the object" in err[0] and not out.exists()
