"""experiments/expargs.py: the experiment scripts' shared arguments and output folder."""
import json
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import expargs  # noqa: E402


def test_parser_and_output_folder(tmp_path, capsys):
    ap = expargs.parser("First paragraph,\n  on two lines.\n\nDetails.")
    assert ap.description == "First paragraph, on two lines."
    ap.add_argument("--n", type=int, default=3)
    a, out = expargs.parse(ap, ["--out", str(tmp_path / "o" / "p"), "--n", "5"], "x_out")
    assert out.is_dir() and a.n == 5 and a.json is False
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit):
        expargs.parse(expargs.parser("d"), ["--out", str(tmp_path / "f")], "x_out")
    assert "is a file" in capsys.readouterr().err


def test_felt_unknown_checks_its_inputs_before_the_output_folder(tmp_path, capsys):
    import felt_unknown

    shipped = Path(__file__).resolve().parents[1] / "iartec_jax" / "data" / "models" / "feet"
    plain = tmp_path / "plain"                       # the shipped legs without their reject option
    plain.mkdir()
    for f in shipped.iterdir():
        if f.suffix == ".json":
            meta = json.loads(f.read_text())
            meta.pop("reject", None)
            (plain / f.name).write_text(json.dumps(meta))
        else:
            shutil.copy(f, plain / f.name)
    for argv, msg in ((["--feet", str(tmp_path / "nosuch")], "no per-leg model files"),
                      (["--feet", str(tmp_path), "--new", "snow,mud"], "unknown terrain(s) mud"),
                      (["--feet", str(plain)], "carry no reject option"),
                      (["--feet", str(shipped), "--turn", "-1"], "--turn must be within")):
        with pytest.raises(SystemExit) as e:
            felt_unknown.main([*argv, "--out", str(tmp_path / "out")])
        assert e.value.code == 2 and msg in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
