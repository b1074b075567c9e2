"""Classifier benchmark: our JAX L1-SVMs against scikit-learn on the same data, one run.

- linear: `LinearSVM` (dual FISTA, one-vs-rest) vs `LinearSVC(loss="hinge")` (liblinear) on
  10,000 × 500 features, 5 classes (synthetic, seeded);
- kernel: `KernelSVM` (RBF, one-vs-one, working-set solver) vs `SVC` (libsvm) on 3,200 × 200, 5 classes;
- optionally (`--data DIR`) both on the node-chain features of a real dataset folder (e.g.
  ../shared/data/borealtc), one run-grouped train/test split (`kernel_time_ratio_vs_libsvm_real`,
  `linear_time_ratio_vs_liblinear_real` in `--json`), and beside them the CNN node (the built-in
  "cnn" chain: log spectrograms, early-stopped on an inner run-grouped split of the training runs)
  on the same split: its training time (compilation included) and per-window accuracy (`cnn_real`).

Times are train + predict, wall clock, after one warm-up fit of ours (compilation is reported
separately); ratios are ours / sklearn (< 1: ours faster). Accuracy gaps are ours − sklearn on the
held-out part. Usage: python benchmarks/classify.py [--json] [--quick] [--data DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings

import jax
import numpy as np
import sklearn
from sklearn.datasets import make_classification
from sklearn.exceptions import ConvergenceWarning
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC, LinearSVC

from iartec_jax.classify import svm


def _data(n, d, seed=0):
    X, y = make_classification(n, d, n_informative=min(40, d // 4), n_redundant=d // 10, n_classes=5,
                               n_clusters_per_class=2, class_sep=1.5, flip_y=0.01, random_state=seed)
    n_tr = int(0.8 * n)
    sc = StandardScaler().fit(X[:n_tr])
    X = sc.transform(X).astype(np.float32)
    return X[:n_tr], X[n_tr:], y[:n_tr], y[n_tr:]


def _time(make, Xtr, ytr, Xte, yte, warm=False):
    """(seconds for fit + predict, accuracy, cold seconds or None)."""
    cold = None
    if warm:
        t = time.perf_counter()
        make().fit(Xtr, ytr).predict(Xte)
        cold = time.perf_counter() - t
    t = time.perf_counter()
    m = make().fit(Xtr, ytr)
    acc = float(np.mean(m.predict(Xte) == yte))
    return time.perf_counter() - t, acc, cold


def compare(name, ours, peer, data):
    Xtr, Xte, ytr, yte = data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        tp, ap, _ = _time(peer, Xtr, ytr, Xte, yte)
    to, ao, cold = _time(ours, Xtr, ytr, Xte, yte, warm=True)
    print(f"{name:<34} ours {to:7.2f} s (first call {cold:6.2f} s) acc {100 * ao:5.1f} %   "
          f"sklearn {tp:7.2f} s acc {100 * ap:5.1f} %   ratio {to / tp:5.2f}   gap {100 * (ao - ap):+.1f} pt")
    return dict(ours_s=to, ours_first_s=cold, sklearn_s=tp, ours_acc=ao, sklearn_acc=ap, ratio=to / tp, gap=ao - ap)


def _fold0(root, name):
    """The dataset's chain data under the built-in chain `name` and the first run-grouped fold."""
    from iartec_jax.classify import chain, datasets, spec, validate

    sp = spec.load_spec(name)
    runs, classes = datasets.load_dataset(root, min_seconds=sp["source"]["min_seconds"])
    d = chain.extract(sp, runs, classes)
    tr, te = validate.grouped_folds(d.y, d.groups, 5, 0)[0]
    return sp, d, tr, te


def real_split(root):
    from iartec_jax.classify import nodes

    _, d, tr, te = _fold0(root, "default")
    norm = nodes.fit_normalization(d.F[tr])
    Z = np.asarray(nodes.normalize(norm, d.F))
    return Z[tr], Z[te], d.y[tr], d.y[te]


def cnn_split(root):
    """The built-in CNN chain on the same run-grouped split as `real_split`: training time [s]
    (first fit: compilation included), per-window accuracy, epochs run."""
    from iartec_jax.classify import chain

    sp, d, tr, te = _fold0(root, "cnn")
    t = time.perf_counter()
    m = chain.fit(sp, d, tr)
    t_fit = time.perf_counter() - t
    acc = float(np.mean(chain.predict(m, d.F[te]) == d.y[te]))
    print(f"{'CNN node on dataset spectrograms':<34} train {t_fit:7.2f} s ({len(m.estimator.history_)} epochs) "
          f"acc {100 * acc:5.1f} % per window, {d.F.shape[1]} inputs {d.feature_shape}")
    return dict(train_s=t_fit, acc=acc, epochs=len(m.estimator.history_), inputs=list(d.feature_shape))


def main(argv=None):
    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="smaller problems (a smoke run)")
    ap.add_argument("--data", help="also compare on the features of this dataset folder")
    a = ap.parse_args(argv)
    info = dict(machine=platform.machine(), cpu_count=os.cpu_count(), jax=jax.__version__, sklearn=sklearn.__version__,
                devices=[str(x) for x in jax.devices()])
    print(f"machine: {info['machine']}, {info['cpu_count']} cores, jax {info['jax']} on {info['devices']}, "
          f"scikit-learn {info['sklearn']}")
    n_lin, d_lin, n_k, d_k = (2500, 100, 800, 50) if a.quick else (12500, 500, 4000, 200)
    out = dict(info=info)
    out["linear"] = compare(f"linear {int(0.8 * n_lin)}x{d_lin}, C=0.01",
                            lambda: svm.LinearSVM(C=0.01), lambda: LinearSVC(C=0.01, loss="hinge", max_iter=10000),
                            _data(n_lin, d_lin))
    out["kernel"] = compare(f"rbf {int(0.8 * n_k)}x{d_k}, C=1", lambda: svm.KernelSVM(C=1.0), lambda: SVC(C=1.0),
                            _data(n_k, d_k, 1))
    if a.data:
        split = real_split(a.data)
        out["data_linear"] = compare("linear on dataset features", lambda: svm.LinearSVM(C=0.01, class_weight="balanced"),
                                     lambda: LinearSVC(C=0.01, loss="hinge", class_weight="balanced", max_iter=10000),
                                     split)
        out["data_kernel"] = compare("rbf on dataset features", lambda: svm.KernelSVM(C=1.0), lambda: SVC(C=1.0), split)
        out["cnn_real"] = cnn_split(a.data)
    summary = dict(linear_time_ratio_vs_sklearn=out["linear"]["ratio"], kernel_time_ratio_vs_sklearn=out["kernel"]["ratio"],
                   linear_accuracy_gap=out["linear"]["gap"], kernel_accuracy_gap=out["kernel"]["gap"],
                   **{k: v for k, v in out.items() if k not in ("linear", "kernel")},
                   linear=out["linear"], kernel=out["kernel"])
    if a.data:
        summary["kernel_time_ratio_vs_libsvm_real"] = out["data_kernel"]["ratio"]
        summary["linear_time_ratio_vs_liblinear_real"] = out["data_linear"]["ratio"]
    if a.json:
        print(json.dumps(summary, separators=(",", ":")))
    return summary


if __name__ == "__main__":
    main()
