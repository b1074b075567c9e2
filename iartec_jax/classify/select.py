"""Sensor selection (thesis §8.3.3, Fig 8.31): backward elimination of channels or sensor groups,
and the accuracy-versus-window-length curve.

Features are computed once; removing a channel removes its feature columns. Each candidate set is
scored by run-grouped cross-validation of the spec's chain with the hyper-parameters fixed
(chosen once by grid search on all channels). Two elimination rules:

- "wrapper": at each step try removing every remaining unit and drop the one whose removal costs
  least (|units|² scores; exact backward elimination);
- "rfe": drop the unit whose features carry the least weight Σw² in a linear SVM on all the data
  (SVM-RFE; one score per step), for many units.

The result is the curve (units kept → accuracy) and the smallest set within `tolerance` of the best.
"""
from __future__ import annotations

import copy
import re

import numpy as np

from iartec_jax.classify import chain, nodes, svm, validate


def sensor_groups(channels, mode: str = "prefix") -> dict:
    """{group: [channel, …]} in first-seen order. mode "channel": one group per channel; "prefix":
    the name without its last `_` part (imu_wx → imu, lf_foot_acc_x → lf_foot_acc); any other
    string is a regular expression whose first group names the sensor (unmatched: own group)."""
    out: dict = {}
    for c in channels:
        if mode == "channel":
            g = c
        elif mode == "prefix":
            g = c.rsplit("_", 1)[0] if "_" in c else c
        else:
            m = re.search(mode, c)
            g = m.group(1) if m and m.groups() else c
        out.setdefault(g, []).append(c)
    return out


def _columns(data: chain.Data, channels) -> np.ndarray:
    keep = set(channels)
    return np.array([i for i, f in enumerate(data.feature_names) if f.split(":")[0] in keep], int)


def cv_accuracy(spec, data: chain.Data, cols, params, folds) -> tuple[float, float]:
    """(smoothed accuracy, per-window accuracy) of the chain on feature columns `cols`, pooled over
    the run-grouped folds, hyper-parameters fixed."""
    pred = np.full(len(data.y), -1)
    raw = np.full(len(data.y), -1)
    k = spec["nodes"]["DecisionSmoothing"]["windows"]
    for tr, te in folds:
        norm, est = chain.fit_on(spec, data.F[tr][:, cols], data.y[tr], params)
        m = chain.Model(spec, data.classes, data.channels, data.rate, norm, est, params)
        d = chain.decision(m, data.F[te][:, cols])
        raw[te] = chain.vote_decisions(m, d)
        pred[te] = chain.vote_decisions(m, chain.smooth(d, data.groups[te], data.order[te], k))
    return float(np.mean(pred == data.y)), float(np.mean(raw == data.y))


def _weights(spec, data, cols, params):
    """Per-column weight Σ_m w_m² of a linear SVM on all data (normalised features)."""
    norm = nodes.fit_normalization(data.F[:, cols])
    p = spec["nodes"]["SVM"]
    est = svm.LinearSVM(C=params["C"], class_weight=p["class_weight"]).fit(
        np.asarray(nodes.normalize(norm, data.F[:, cols])), data.y)
    return (np.asarray(est.coef_) ** 2).sum(0)


def check_spec(spec) -> None:
    """ValueError unless the chain can be run on subsets of the channels: sensor selection ranks
    and refits SVMs on feature columns (a CNN's input planes are fixed by its channels)."""
    if "SVM" not in spec["nodes"]:
        raise ValueError("sensor selection needs a chain with the SVM node (this one has the CNN node)")


def backward_elimination(spec, data: chain.Data, groups: dict, method: str = "auto", tolerance: float = 0.01,
                         progress=None) -> dict:
    """Eliminate sensor groups one at a time down to one.

    Returns {curve: [{n_groups, n_channels, accuracy, window_accuracy, removed, kept}], best,
    selected (the smallest kept set within `tolerance` of the best accuracy), params}."""
    check_spec(spec)
    if method == "auto":
        method = "wrapper" if len(groups) <= 12 else "rfe"
    if method not in ("wrapper", "rfe"):
        raise ValueError(f"method must be wrapper, rfe or auto, got {method!r}")
    cv = spec["nodes"]["CrossValidationSplitter"]
    folds = validate.grouped_folds(data.y, data.groups, cv["splits"], cv["seed"])
    params = chain.fit(spec, data).params
    units = list(groups)
    chans = lambda us: [c for u in us for c in groups[u]]          # noqa: E731
    acc, wacc = cv_accuracy(spec, data, _columns(data, chans(units)), params, folds)
    curve = [dict(n_groups=len(units), n_channels=len(chans(units)), accuracy=acc, window_accuracy=wacc,
                  removed=None, kept=list(units))]
    step = 0
    total = len(units) - 1
    while len(units) > 1:
        if method == "wrapper":
            trials = []
            for u in units:
                rest = [v for v in units if v != u]
                trials.append((cv_accuracy(spec, data, _columns(data, chans(rest)), params, folds), u))
            (acc, wacc), drop = max(trials, key=lambda t: t[0][0])
        else:
            cols = _columns(data, chans(units))
            w = _weights(spec, data, cols, params)
            names = [data.feature_names[i].split(":")[0] for i in cols]
            score = {u: sum(wi for wi, n in zip(w, names) if n in set(groups[u])) for u in units}
            drop = min(units, key=lambda u: score[u])
            rest = [v for v in units if v != drop]
            acc, wacc = cv_accuracy(spec, data, _columns(data, chans(rest)), params, folds)
        units = [v for v in units if v != drop]
        curve.append(dict(n_groups=len(units), n_channels=len(chans(units)), accuracy=acc, window_accuracy=wacc,
                          removed=drop, kept=list(units)))
        step += 1
        if progress:
            progress(step, total)
    best = max(c["accuracy"] for c in curve)
    ok = [c for c in curve if c["accuracy"] >= best - tolerance]
    sel = min(ok, key=lambda c: (c["n_channels"], -c["accuracy"]))
    return dict(curve=curve, best=best, selected=dict(sel, channels=chans(sel["kept"])), params=params,
                method=method)


def window_curve(spec, runs, classes, lengths, progress=None) -> list[dict]:
    """CV accuracy versus window length [s] (stride kept at the spec's stride/window ratio, the
    same smoothing count): [{window_s, stride_s, accuracy, window_accuracy, n_windows}]."""
    out = []
    ratio = spec["source"]["stride"] / spec["source"]["window"]
    for i, L in enumerate(lengths):
        sp = copy.deepcopy(spec)
        sp["source"].update(window=float(L), stride=float(L) * ratio, min_seconds=max(sp["source"]["min_seconds"], L))
        usable = [r for r in runs if r.duration >= L]
        data = chain.extract(sp, usable, classes)
        cv = sp["nodes"]["CrossValidationSplitter"]
        folds = validate.grouped_folds(data.y, data.groups, cv["splits"], cv["seed"])
        params = chain.fit(sp, data).params
        acc, wacc = cv_accuracy(sp, data, np.arange(data.F.shape[1]), params, folds)
        out.append(dict(window_s=float(L), stride_s=float(L) * ratio, accuracy=acc, window_accuracy=wacc,
                        n_windows=int(len(data.y)), n_runs=len(usable)))
        if progress:
            progress(i + 1, len(lengths))
    return out
