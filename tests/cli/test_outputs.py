"""Output files are checked before any work (issue 17, items 1 and 4): an --out / --plot / --path-out
naming a folder, or a file in a folder that does not exist, is a one-line error naming the flag,
exit 2, and nothing is written; `plan solve --path-from` from an unreachable start writes no T."""
import numpy as np
import pytest

from iartec_jax.cli.main import main


@pytest.fixture
def ws(tmp_path):
    np.save(tmp_path / "J.npy", np.ones((8, 8), np.float32))
    (tmp_path / "p.csv").write_text("x,y\n0,0\n1,0\n")
    (tmp_path / "folder").mkdir()
    return tmp_path


CASES = [
    (["soil", "experiment", "RE44", "--soil", "dry_sand", "--out", "{o}"], "out"),
    (["soil", "experiment", "RE44", "--soil", "dry_sand", "--out", "{w}/log.csv", "--plot", "{o}"], "plot"),
    (["soil", "fit", "{w}/missing.csv", "--object", "S60", "--out", "{o}"], "out"),
    (["soil", "predict", "{w}/missing.json", "--log", "{w}/missing.csv", "--out", "{o}"], "out"),
    (["plan", "solve", "{w}/J.npy", "--goal", "0.5,0.5", "--cell", "0.25", "--out", "{o}"], "out"),
    (["plan", "solve", "{w}/J.npy", "--goal", "0.5,0.5", "--cell", "0.25", "--out", "{w}/T.npy",
      "--path-from", "1,1", "--path-out", "{o}"], "path-out"),
    (["plan", "follow", "{w}/p.csv", "--start", "0,0,0", "--plot", "{o}"], "plot"),
    (["sim", "walk", "--terrain", "sand", "--seconds", "0.2", "--out", "{o}"], "out"),
    (["sim", "walk", "--terrain", "sand", "--seconds", "0.2", "--out", "{w}/run.csv", "--plot", "{o}"], "plot"),
    (["tune", "soil", "{w}/missing.csv", "--out", "{o}"], "out"),
]


@pytest.mark.parametrize("argv,flag", CASES)
@pytest.mark.parametrize("where", ["folder", "no_such_folder/x.out"])
def test_bad_outputs_fail_before_the_work(ws, capsys, argv, flag, where):
    before = sorted(p.name for p in ws.rglob("*"))
    args = [a.format(w=ws, o=ws / where) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]      # (mjx's import notes may come first)
    assert err.startswith(f"iartec: error: --{flag} "), err
    assert ("is a folder" if where == "folder" else "does not exist") in err
    assert sorted(p.name for p in ws.rglob("*")) == before          # nothing written


def test_unreachable_path_start_writes_nothing(ws, capsys):
    J = np.ones((8, 8), np.float32)
    J[:, 3] = np.inf                                                 # a wall between start and goal
    np.save(ws / "wall.npy", J)
    before = sorted(p.name for p in ws.rglob("*"))
    assert main(["plan", "solve", str(ws / "wall.npy"), "--goal", "0.3,0.3", "--cell", "0.25", "--out",
                 str(ws / "T.npy"), "--path-from", "1.8,1.8", "--path-out", str(ws / "P.csv")]) == 2
    err = capsys.readouterr().err
    assert "iartec: error:" in err and "reach" in err, err
    assert sorted(p.name for p in ws.rglob("*")) == before


def test_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"iartec {version('iartec-jax')}"


def test_error_texts_speak_of_the_users_input(ws, capsys, tmp_path):
    """No library internals in the one-line errors (issue 17, item 6)."""
    (ws / "text.npy").write_text("not an array\n")
    assert main(["plan", "solve", str(ws / "text.npy"), "--goal", "0.5,0.5", "--out", str(ws / "T.npy")]) == 2
    err = capsys.readouterr().err
    assert "not a NumPy .npy array file" in err and "pickle" not in err
    from iartec_jax.soil import logs

    (ws / "log.csv").write_text("t,x,y,z,fx,fy,fz\n0.1,0,0,0,0,0,0\n0.2,0,0,0,0,0,0\n0.18,0,0,0,0,0,0\n")
    with pytest.raises(logs.LogError, match=r"line 4: field 't' not strictly increasing \(0.18 after 0.2\)$"):
        logs.read_log(ws / "log.csv")
    assert main(["classify", "visual", "train", str(ws), "--out", str(tmp_path / "vm"), "--views", "-3"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == "iartec: error: --views must be ≥ 1 (got -3)"


def test_progress_keeps_counting_through_a_long_step_and_stops_on_close(capsys):
    import time

    from iartec_jax.cli.common import Progress, plural

    p = Progress("fit", 3, quiet_s=0.2)
    p.update(1, "compiling")
    time.sleep(0.7)
    p.close()
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "fit: 1/3 compiling" and any(e.startswith("fit: 1/3 compiling … ") for e in err[1:])
    time.sleep(0.5)
    assert capsys.readouterr().err == ""                      # closed: the ticker is gone
    q = Progress("walks", 2, quiet_s=0.1)
    Progress.close_all()                                      # what the CLI's exit path does
    assert q._stop.is_set() and not q._thread.is_alive()
    assert (plural(1, "group"), plural(3, "group"), plural(0, "mosaic")) == ("1 group", "3 groups", "0 mosaics")


def test_figures_carry_their_keys(monkeypatch, tmp_path):
    """sim walk --plot names its six foot curves (the overlay key is tested in tests/vision)."""
    import types

    import numpy as np

    import iartec_jax.io
    from iartec_jax.sim import runs

    seen = {}
    monkeypatch.setattr(iartec_jax.io, "atomic_savefig", lambda fig, path, **kw: seen.update(fig=fig))
    t = np.linspace(0.01, 1.0, 100)
    log = types.SimpleNamespace(t=t, body_pos=np.c_[0.1 * t, 0 * t, 0.1 + 0 * t], sinkage=np.abs(np.random.rand(100, 6)) * 1e-3)
    res = runs.WalkResult("tile", (0.1, 0, 0), "tripod", 0, {"mean_sinkage_m": 1e-3}, log, ("tile",), {})
    runs.plot_walk(tmp_path / "w.png", res)
    legend = seen["fig"].axes[2].get_legend()
    assert legend is not None and [t.get_text() for t in legend.get_texts()] == ["lf", "lm", "lr", "rf", "rm", "rr"]


@pytest.mark.parametrize("argv", [["classify", "proprio", "cv", "DATA", "--out", "FILE"],
                                  ["classify", "proprio", "select", "DATA", "--out", "FILE"],
                                  ["classify", "visual", "mosaic", "DATA", "--out", "FILE"]])
def test_output_folder_named_as_a_file(tmp_path, capsys, argv):
    (tmp_path / "d" / "a").mkdir(parents=True)
    f = tmp_path / "taken.csv"
    f.write_text("x\n")
    argv = [str(tmp_path / "d") if a == "DATA" else str(f) if a == "FILE" else a for a in argv]
    assert main(argv) == 2
    assert "is a file (it names a folder)" in capsys.readouterr().err
    assert f.read_text() == "x\n"
