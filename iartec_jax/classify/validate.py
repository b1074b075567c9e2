"""Validation of terrain classifiers: run-grouped stratified folds (CrossValidationSplitter), the
PerformanceSink metrics (thesis Eq 8.2), and the hyper-parameter grid search by inner CV.

Windows cut from one recording are strongly correlated, so every split here keeps all windows of a
run on one side: folds are built from whole runs, balanced per class, seeded.
"""
from __future__ import annotations

import itertools
from typing import Callable

import numpy as np


def grouped_folds(y, groups, n_folds: int = 5, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Stratified folds of whole groups (runs): [(train indices, test indices)] × n_folds.

    y (n,) labels and groups (n,) run ids of the windows. Per class, the runs are shuffled by
    `seed` and dealt, largest first, to the fold holding the fewest windows of that class, so each
    fold's class mix follows the data's. A run never sits in both train and test. Folds left
    without test windows (fewer runs than folds) are dropped."""
    y, groups = np.asarray(y), np.asarray(groups)
    if n_folds < 2:
        raise ValueError(f"n_folds must be ≥ 2, got {n_folds}")
    rng = np.random.default_rng(seed)
    gid, ginv = np.unique(groups, return_inverse=True)
    gsize = np.bincount(ginv)
    glabel = np.zeros(len(gid), y.dtype)
    for g in range(len(gid)):
        labels = np.unique(y[ginv == g])
        if len(labels) > 1:
            raise ValueError(f"run {gid[g]!r} has windows of several classes {list(labels)}")
        glabel[g] = labels[0]
    fold_of = np.full(len(gid), -1)
    load = np.zeros(n_folds)
    for c in np.unique(glabel):
        runs = np.where(glabel == c)[0]
        runs = runs[rng.permutation(len(runs))]
        runs = runs[np.argsort(-gsize[runs], kind="stable")]
        per = np.zeros(n_folds)
        for g in runs:
            f = int(np.lexsort((rng.random(n_folds), load, per))[0])   # fewest of class, then overall
            fold_of[g] = f
            per[f] += gsize[g]
            load[f] += gsize[g]
    out = []
    wf = fold_of[ginv]
    for f in range(n_folds):
        te = np.where(wf == f)[0]
        if len(te):
            out.append((np.where(wf != f)[0], te))
    return out


def metrics(y_true, y_pred, n_classes: int, class_names=None) -> dict:
    """PerformanceSink: confusion matrix (rows true, columns predicted), accuracy, balanced accuracy
    (mean per-class TPR), weighted accuracy (Eq 8.2: Σ_c (n_c/n)·(TPR_c + TNR_c)/2), and per class
    TPR (recall), TNR and precision. Classes without test windows have recall NaN and are left out
    of the balanced mean."""
    y_true, y_pred = np.asarray(y_true, int), np.asarray(y_pred, int)
    cm = np.zeros((n_classes, n_classes), int)
    np.add.at(cm, (y_true, y_pred), 1)
    n = cm.sum()
    tp = np.diag(cm).astype(float)
    pos = cm.sum(1).astype(float)
    pred = cm.sum(0).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        tpr = np.where(pos > 0, tp / pos, np.nan)
        neg = n - pos
        tnr = np.where(neg > 0, (neg - (pred - tp)) / neg, np.nan)
        prec = np.where(pred > 0, tp / pred, np.nan)
    present = pos > 0
    names = list(class_names) if class_names is not None else [str(i) for i in range(n_classes)]
    w = pos / max(n, 1)
    return dict(
        accuracy=float(tp.sum() / max(n, 1)),
        balanced_accuracy=float(np.mean(tpr[present])) if present.any() else float("nan"),
        weighted_accuracy=float(np.nansum(w * 0.5 * (tpr + np.nan_to_num(tnr, nan=1.0)))),
        recall={c: _f(v) for c, v in zip(names, tpr)},
        tnr={c: _f(v) for c, v in zip(names, tnr)},
        precision={c: _f(v) for c, v in zip(names, prec)},
        confusion=cm.tolist(), classes=names, n_windows=int(n))


def _f(v) -> float | None:
    return None if not np.isfinite(v) else float(v)


def grid(param_grid: dict) -> list[dict]:
    """All combinations of a {name: [values]} grid, in a fixed order."""
    keys = sorted(param_grid)
    for k in keys:
        if not isinstance(param_grid[k], (list, tuple)) or not param_grid[k]:
            raise ValueError(f"grid entry {k!r} must be a non-empty list, got {param_grid[k]!r}")
    return [dict(zip(keys, vals)) for vals in itertools.product(*(param_grid[k] for k in keys))]


def grid_search(fit_score: Callable, y, groups, param_grid: dict, n_folds: int = 5, seed: int = 0):
    """Best parameters by grouped inner cross-validation.

    fit_score(params, train_idx, test_idx) -> accuracy on test_idx of a model fitted on train_idx
    (normalisation included, fitted on train_idx only). Returns (best params, table) with table a
    list of {params, mean, std}; ties go to the earlier grid entry (smaller C first)."""
    combos = grid(param_grid)
    if len(combos) == 1:
        return combos[0], [dict(params=combos[0], mean=float("nan"), std=float("nan"))]
    folds = grouped_folds(y, groups, n_folds, seed)
    if len(folds) < 2:
        raise ValueError("grid search needs at least 2 runs per class in the training data")
    table = []
    for p in combos:
        s = np.array([fit_score(p, tr, te) for tr, te in folds])
        table.append(dict(params=p, mean=float(s.mean()), std=float(s.std())))
    best = max(range(len(table)), key=lambda i: (table[i]["mean"], -i))
    return combos[best], table
