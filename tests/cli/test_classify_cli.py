"""`iartec classify proprio …` end to end on a small synthetic dataset (with the simulator's
metadata columns) and the shipped BorealTC sample; bad input exits 2 with one clear line."""
import json

import pytest

from iartec_jax.cli.main import main
from tests.classify.helpers import small_chain_dataset, write_dataset

KEYS = {"accuracy", "balanced_accuracy", "recall", "n_windows", "n_runs"}


def last_json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    data, spec = small_chain_dataset(root)
    return root, data, spec


def test_cv_train_eval(ds, capsys, tmp_path):
    root, data, spec = ds
    assert main(["classify", "proprio", "cv", str(data), "--spec", str(spec), "--out", str(tmp_path / "cv"),
                 "--json"]) == 0
    s = last_json(capsys)
    assert KEYS <= set(s) and s["n_runs"] == 9 and s["accuracy"] >= 0.9
    assert set(s["recall"]) == {"grass", "gravel", "tile"}
    assert (tmp_path / "cv" / "confusion.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "cv" / "metrics.json").read_text())["n_windows"] == s["n_windows"]
    model = tmp_path / "m"
    assert main(["classify", "proprio", "train", str(data), "--spec", str(spec), "--out", str(model), "--json"]) == 0
    t = last_json(capsys)
    assert t["params"]["C"] in (0.1, 1.0) and (tmp_path / "m.npz").exists() and (tmp_path / "m.json").exists()
    meta = json.loads((tmp_path / "m.json").read_text())
    assert "noise" not in meta["channels"]
    new = write_dataset(tmp_path / "new", n_runs=2, seconds=5.0, seed=9, classes=("grass", "tile"))
    assert main(["classify", "proprio", "eval", str(tmp_path / "m.npz"), str(new), "--confusion",
                 str(tmp_path / "e.png"), "--json"]) == 0
    e = last_json(capsys)
    assert KEYS <= set(e) and e["n_runs"] == 4 and e["accuracy"] >= 0.9
    assert e["recall"]["gravel"] is None                                 # no gravel runs in the new data
    assert (tmp_path / "e.png").exists()


def test_select_writes_curves(ds, capsys, tmp_path):
    _, data, spec = ds
    out = tmp_path / "sel"
    assert main(["classify", "proprio", "select", str(data), "--spec", str(spec), "--group", "channel",
                 "--windows", "0.5,1.0", "--out", str(out), "--json"]) == 0
    s = last_json(capsys)
    assert s["n_channels"] == 2 and len(s["curve"]) == 2 and len(s["window_curve"]) == 2
    for f in ("channels.csv", "channels.png", "windows.csv", "windows.png"):
        assert (out / f).exists()
    assert (out / "channels.csv").read_text().splitlines()[0].startswith("n_groups,n_channels,accuracy")
    # the summary names the channel count of the best row of its own channels.csv (issue 17, item 3)
    import csv
    rows = list(csv.DictReader(open(out / "channels.csv")))
    best = max(float(r["accuracy"]) for r in rows)
    assert s["best_n_channels"] == min(int(r["n_channels"]) for r in rows if float(r["accuracy"]) == best)


def test_spec_prints_a_valid_default(capsys, tmp_path):
    assert main(["classify", "proprio", "spec"]) == 0
    p = tmp_path / "d.yaml"
    p.write_text(capsys.readouterr().out)
    from iartec_jax.classify.spec import load_spec
    assert load_spec(p) == load_spec()


def test_cnn_spec_train_and_eval(ds, capsys, tmp_path):
    """The built-in "cnn" chain prints and reads back; a (small) CNN chain trains to model files
    that `eval` applies to new runs."""
    root, data, _ = ds
    assert main(["classify", "proprio", "spec", "cnn"]) == 0
    p = tmp_path / "cnn.yaml"
    p.write_text(capsys.readouterr().out)
    from iartec_jax.classify.spec import load_spec
    assert load_spec(p) == load_spec("cnn") and "CNN" in load_spec(p)["nodes"]
    p.write_text("source: {window: 1.0, stride: 0.5}\nnode_chain:\n  - NaN2Number: {}\n"
                 "  - ChannelNameSelector: {include: ['*'], exclude: [noise]}\n  - Decimation: {target_rate: 50}\n"
                 "  - Spectrogram_Features: {segment: 0.32, hop: 0.08}\n  - GaussianFeatureNormalization: {}\n"
                 "  - CNN: {c1: 4, c2: 8, hidden: 16, epochs: 25, batch: 32}\n  - DecisionSmoothing: {windows: 3}\n")
    assert main(["classify", "proprio", "train", str(data), "--spec", str(p), "--out", str(tmp_path / "m"),
                 "--json"]) == 0
    assert json.loads((tmp_path / "m.json").read_text())["estimator"] == "cnn"
    capsys.readouterr()
    new = write_dataset(tmp_path / "new", n_runs=2, seconds=5.0, seed=9, classes=("grass", "tile"))
    assert main(["classify", "proprio", "eval", str(tmp_path / "m"), str(new), "--json"]) == 0
    assert last_json(capsys)["accuracy"] >= 0.9


@pytest.mark.parametrize("argv,needle", [
    (["cv", "NOPE"], "not a folder"),
    (["select", "{data}", "--spec", "cnn"], "needs a chain with the SVM node"),
    (["train", "{data}", "--out", "{root}"], "is a folder (it names a file)"),
    (["cv", "{data}", "--spec", "{root}/missing.yaml"], "cannot read"),
    (["eval", "{root}/nomodel", "{data}"], "cannot read model metadata"),
    (["select", "{data}", "--windows", "a,b"], "--windows"),
])
def test_bad_input_exits_2(ds, capsys, tmp_path, argv, needle):
    root, data, _ = ds
    argv = [a.format(data=data, root=root) for a in argv]
    assert main(["classify", "proprio", *argv]) == 2
    assert needle in capsys.readouterr().err


def test_eval_rejects_unknown_classes(ds, capsys, tmp_path):
    """Without a reject option, class folders the model does not know are an error; with it (the
    default), their windows are scored as new terrain beside the known classes' metrics."""
    _, data, spec = ds
    assert main(["classify", "proprio", "train", str(data), "--spec", str(spec), "--out", str(tmp_path / "m"),
                 "--reject", "0"]) == 0
    # mud: a fourth class of the generator (26 Hz, above the chain's 25 Hz band; motor current 1.6
    # where the known classes have 1.0–1.4)
    other = write_dataset(tmp_path / "o", n_runs=2, seconds=6.0, seed=4, classes=("grass", "gravel", "tile", "mud"))
    capsys.readouterr()
    assert main(["classify", "proprio", "eval", str(tmp_path / "m"), str(other)]) == 2
    assert "mud" in capsys.readouterr().err
    assert main(["classify", "proprio", "train", str(data), "--spec", str(spec), "--out", str(tmp_path / "r"),
                 "--json"]) == 0
    t = last_json(capsys)
    assert t["reject"]["quantile"] == 0.95 and t["reject"]["threshold"] > 0
    assert main(["classify", "proprio", "eval", str(tmp_path / "r"), str(other), "--json"]) == 0
    e = last_json(capsys)
    assert e["new_classes"] == ["mud"] and e["new_unknown_share"] >= 0.8, e      # a terrain it never felt
    assert e["unknown_share_per_class"]["grass"] <= 0.2 and e["recall"]["grass"] >= 0.9
    from iartec_jax.classify import model as M
    assert M.load(tmp_path / "r").novelty.threshold == pytest.approx(t["reject"]["threshold"])
    assert main(["classify", "proprio", "train", str(data), "--out", str(tmp_path / "x"), "--reject", "1"]) == 2
    assert "--reject must be 0 (none) or within (0, 1)" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_help():
    for sub in ("cv", "train", "eval", "select", "spec"):
        with pytest.raises(SystemExit) as e:
            main(["classify", "proprio", sub, "--help"])
        assert e.value.code == 0




def test_novelty_leaves_each_class_out(ds, capsys, tmp_path):
    _, data, spec = ds
    assert main(["classify", "proprio", "novelty", str(data), "--spec", str(spec), "--json"]) == 0
    s = last_json(capsys)
    assert set(s["per_class"]) == {"grass", "gravel", "tile"} and s["n_runs"] == 9 and s["quantile"] == 0.95
    for v in s["per_class"].values():
        assert 0.0 <= v["true_unknown"] <= 1.0 and 0.0 <= v["false_unknown"] <= 1.0 and 0.0 <= v["auroc"] <= 1.0
    for bad in ("1.5", "0", "nan"):
        assert main(["classify", "proprio", "novelty", str(data), "--quantile", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--quantile must be within (0, 1)" in err[0]
    two = write_dataset(tmp_path / "two", n_runs=2, seconds=5.0, classes=("grass", "tile"))
    assert main(["classify", "proprio", "novelty", str(two), "--spec", str(spec)]) == 2
    assert "at least 3 classes" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two"]            # nothing written
