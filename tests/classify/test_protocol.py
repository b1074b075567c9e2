"""Evaluation protocols: the BorealTC protocol's partitions hold only windows inside one 5 s
partition of one run, its folds are scikit-learn's StratifiedKFold over the partitions (every
partition wholly in one test fold, each exactly once), and partitions of one run fall on both sides
of a split; the run-grouped protocol never splits a run. Through the CLI, `--protocol borealtc`
writes its metrics with the protocol named."""
import json

import numpy as np
import pytest

from iartec_jax.classify import chain, datasets, protocol, spec
from iartec_jax.cli.main import main
from tests.classify.helpers import write_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = write_dataset(tmp_path_factory.mktemp("synth"), n_runs=3, seconds=16.0)
    sp = spec.load_spec(None)
    sp["nodes"]["SVM"]["C"] = [0.1]
    runs, classes = datasets.load_dataset(root, min_seconds=sp["source"]["min_seconds"])
    return root, sp, chain.extract(sp, runs, classes)


def test_partitions_and_folds(data):
    _, sp, d = data
    dp = protocol.partitions(sp, d, 5.0)
    window, stride = sp["source"]["window"], sp["source"]["stride"]
    start = d.order * stride
    inside = (np.floor(start / 5.0 + 1e-9) + 1) * 5.0 >= start + window - 1e-6
    assert len(dp.y) == int(inside.sum()) < len(d.y)               # windows across a partition edge dropped
    assert len(np.unique(dp.groups)) == 9 * 3                      # 16 s runs: 3 whole 5 s partitions each
    for g in np.unique(dp.groups):                                  # one class per partition, orders 0…n−1
        m = dp.groups == g
        assert len(np.unique(dp.y[m])) == 1 and sorted(dp.order[m]) == list(range(m.sum()))
    folds = protocol.partition_folds(dp, 5, 21)
    seen = np.zeros(len(dp.y), int)
    from sklearn.model_selection import StratifiedKFold

    gid, first = np.unique(dp.groups, return_index=True)
    ref = list(StratifiedKFold(5, shuffle=True, random_state=21).split(gid, dp.y[first]))
    run_of = np.asarray(d.groups)[np.where(inside)[0]]
    split_runs = 0
    for (tr, te), (_, te_ref) in zip(folds, ref):
        assert set(np.unique(dp.groups[te])) == set(gid[te_ref])
        assert not set(dp.groups[tr]) & set(dp.groups[te])        # a partition on one side only
        split_runs += len(set(run_of[tr]) & set(run_of[te]))
        seen[te] += 1
    assert np.all(seen == 1) and split_runs > 0                     # runs do cross the split
    for tr, te in chain.validate.grouped_folds(d.y, d.groups, 3, 0):
        assert not set(d.groups[tr]) & set(d.groups[te])            # the honest protocol never does


def test_cli_protocol_borealtc(data, tmp_path, capsys):
    root, _, _ = data
    capsys.readouterr()
    assert main(["classify", "proprio", "cv", str(root), "--protocol", "borealtc", "--out", str(tmp_path / "cv"),
                 "--json"]) == 0
    out = capsys.readouterr().out
    s = json.loads(out.strip().splitlines()[-1])
    assert s["protocol"] == "borealtc" and s["accuracy"] > 0.8
    m = json.loads((tmp_path / "cv" / "metrics.json").read_text())
    assert m["protocol"] == "borealtc" and m["n_partitions"] == 27
    with pytest.raises(SystemExit) as e:                            # argparse: one usage line, exit 2
        main(["classify", "proprio", "cv", str(root), "--protocol", "nope", "--out", str(tmp_path / "x")])
    assert e.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
