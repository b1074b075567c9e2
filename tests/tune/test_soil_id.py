"""Soil identification from a walk log: `iartec sim walk` on a soil the identification was not
tuned on (sandy loam; the search starts from a generic soil), then `iartec tune soil` on
that log alone; k_phi, n and φ within 10 %; the soil JSON reads back; bad logs give one-line errors."""
import json
import math

import pytest

from iartec_jax.cli.main import main
from iartec_jax.soil import soils

pytestmark = pytest.mark.slow


def _last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def walk_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("walk")
    assert main(["sim", "walk", "--terrain", "sand", "--soil", "sandy_loam", "--seconds", "1.5",
                 "--out", str(d / "run.csv")]) == 0
    return d / "run.csv"


def test_tune_soil_recovers_an_unseen_soil(walk_log, tmp_path, capsys):
    # the first second of the 1.5 s log is replayed (measured: k_phi, n, φ within 1.1 %; replaying
    # all of it costs half as much again per replay: a replay costs in proportion to its length)
    capsys.readouterr()
    out = tmp_path / "soil.json"
    assert main(["tune", "soil", str(walk_log), "--out", str(out), "--seconds", "1.0", "--iters", "8", "--json"]) == 0
    s = _last_json(capsys)
    true = soils.SOILS["sandy_loam"]
    assert abs(s["k_phi"] - true["k_phi"]) / true["k_phi"] < 0.10, s
    assert abs(s["n"] - true["n"]) / true["n"] < 0.10, s
    assert abs(s["phi_deg"] - math.degrees(true["phi"])) / math.degrees(true["phi"]) < 0.10, s
    assert s["final_cost"] < s["initial_cost"] and s["rollouts"] > 0 and s["wall_s"] > 0
    got = soils.get_soil(str(out))                              # the file `--soil` accepts
    assert abs(float(got.k_phi) - s["k_phi"]) / s["k_phi"] < 1e-5


def test_tune_soil_bad_inputs(walk_log, tmp_path, capsys):
    assert main(["tune", "soil", str(walk_log), "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(walk_log.read_text().splitlines()[1:]) + "\n")      # no settings line
    assert main(["tune", "soil", str(plain), "--out", str(tmp_path / "s.json")]) == 2
    assert "no walk settings line" in capsys.readouterr().err
    lines = walk_log.read_text().splitlines()
    ptp = tmp_path / "ptp.csv"
    ptp.write_text("\n".join([lines[0].replace('"contact":"penalty"', '"contact":"ptp"')] + lines[1:]) + "\n")
    assert main(["tune", "soil", str(ptp), "--out", str(tmp_path / "s.json")]) == 2
    assert "penalty-contact" in capsys.readouterr().err
    two = tmp_path / "two.csv"
    body = lines[2:]
    body[-1] = body[-1].replace(",sand,", ",grass,")
    two.write_text("\n".join(lines[:2] + body) + "\n")
    assert main(["tune", "soil", str(two), "--out", str(tmp_path / "s.json")]) == 2
    assert "crosses 2 terrain classes" in capsys.readouterr().err
    broken = tmp_path / "broken.csv"
    broken.write_text("# iartec-walk/1 {not json\n" + "\n".join(lines[1:]) + "\n")
    assert main(["tune", "soil", str(broken), "--out", str(tmp_path / "s.json")]) == 2
    assert "line 1" in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()
