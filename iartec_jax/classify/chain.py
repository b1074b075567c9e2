"""The proprioceptive node chain (thesis §8.3.2): dataset runs → time-series nodes → windows →
statistical features (or log spectrograms) → normalisation → SVM (or the CNN node, `classify.cnn`),
with run-grouped cross-validation and grid search.

`extract(spec, runs)` turns runs into a feature matrix; `fit(spec, data)` trains a `Model`
(channel list, rate, normalisation and SVM, all arrays); `predict(model, F)`; `cross_validate`
runs the outer run-grouped CV with the grid search nested inside each training part. Times [s],
rates [Hz], feature units those of the recording.
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax import cluster
from iartec_jax.batching import in_chunks
from iartec_jax.classify import datasets, features, nodes, svm, validate


@dataclass
class Data:
    """Features F (n, F) of n windows, labels y (n,) (index into classes), run index groups (n,),
    window index within its run (n,), the runs, the channel names and the rate [Hz] they were cut at."""

    F: np.ndarray
    y: np.ndarray
    groups: np.ndarray
    order: np.ndarray
    runs: list
    classes: list
    channels: list
    rate: float
    feature_names: list = field(default_factory=list)
    feature_shape: tuple = ()


def nominal_rate(runs) -> float:
    """The common sample rate [Hz]: the median of the runs' rates, to 4 significant digits."""
    r = float(np.median([run.rate for run in runs]))
    return float(f"{r:.4g}")


def _uniform(run, rate):
    """The run's stream on a uniform time base at `rate` [Hz] (linear interpolation)."""
    n = int(np.floor(run.duration * rate + 1e-9)) + 1
    tu = run.t[0] + np.arange(n) / rate
    if n == len(run.t) and np.allclose(tu, run.t, atol=0.01 / rate):
        return run.X
    X = run.X
    return np.stack([np.interp(tu, run.t, X[:, j]) for j in range(X.shape[1])], 1) if X.shape[1] else X[:n]


def choose_channels(spec, runs) -> list:
    """The channel names the chain keeps: ChannelNameSelector, then (per source.constant_channels)
    channels that are constant or all-NaN over every training run dropped."""
    names = runs[0].names
    sel = spec["nodes"].get("ChannelNameSelector")
    idx = nodes.select_channels(names, sel["include"], sel["exclude"]) if sel else list(range(len(names)))
    mode = spec["source"]["constant_channels"]
    if mode == "keep":
        return [names[i] for i in idx]
    keep = []
    for i in idx:
        col = np.concatenate([r.X[:, i] for r in runs])
        fin = col[np.isfinite(col)]
        if fin.size and np.ptp(fin) > 0:
            keep.append(names[i])
        elif mode == "error":
            raise datasets.DatasetError(f"{runs[0].files[0]}: channel '{names[i]}' is "
                                        f"{'all NaN' if not fin.size else 'constant'} in every run")
    if not keep:
        raise datasets.DatasetError(f"{runs[0].files[0]}: every selected channel is constant or NaN")
    return keep


def prepare(spec, run, channels, rate):
    """Time-series nodes on one run: (X (T', C) float32 at the output rate, output rate [Hz])."""
    missing = [c for c in channels if c not in run.names]
    if missing:
        raise datasets.DatasetError(f"{run.files[0]}: channel(s) {', '.join(missing[:5])} (used by the model) missing")
    X = _uniform(run, rate)[:, [run.names.index(c) for c in channels]]
    nn = spec["nodes"]
    if "NaN2Number" in nn:
        X = nodes.nan_to_number(X, nn["NaN2Number"]["value"])
    X = nodes.int_to_float(X)
    dec = nn.get("Decimation")
    if dec and dec["target_rate"] and dec["target_rate"] < rate:
        st = nodes.design_decimation(rate, dec["target_rate"], dec["passband"], dec["attenuation_db"])
        return nodes.decimate(X, st), float(dec["target_rate"])
    return X, rate


@functools.lru_cache(maxsize=16)
def _feature_fn(rate, order, bands, f_lo, stats):
    return jax.jit(lambda w: features.statistical_features(w, rate, order, bands, stats, f_lo))


@functools.lru_cache(maxsize=16)
def _spectrogram_fn(rate, segment, hop, f_max):
    return jax.jit(lambda w: features.log_spectrogram(w, rate, segment, hop, f_max).reshape(w.shape[0], -1))


def window_features(spec, W, rate, chunk: int = 256) -> np.ndarray:
    """The feature node's features of windows W (n, L, C) (Statistical_Features, or the flattened
    Spectrogram_Features), in fixed-size chunks (one compile)."""
    if "Spectrogram_Features" in spec["nodes"]:
        p = spec["nodes"]["Spectrogram_Features"]
        return in_chunks(_spectrogram_fn(float(rate), p["segment"], p["hop"], p["f_max"]), W, chunk)
    p = spec["nodes"]["Statistical_Features"]
    return in_chunks(_feature_fn(float(rate), p["order"], p["bands"], p["f_lo"], tuple(p["stats"])), W, chunk)


def feature_layout(spec, channels, L: int, rate: float) -> tuple[list, tuple]:
    """(column names, shape) of the feature node's output for windows of L samples at `rate` [Hz]:
    shape (C, F, T) for spectrograms, (D,) for statistical features."""
    if "Spectrogram_Features" in spec["nodes"]:
        p = spec["nodes"]["Spectrogram_Features"]
        names = features.spectrogram_names(channels, L, rate, p["segment"], p["hop"], p["f_max"])
        _, _, n_f, n_t = features.spectrogram_layout(L, rate, p["segment"], p["hop"], p["f_max"])
        return names, (len(channels), n_f, n_t)
    p = spec["nodes"]["Statistical_Features"]
    names = features.feature_names(channels, p["order"], p["bands"], tuple(p["stats"]))
    return names, (len(names),)


def extract(spec, runs, classes, channels=None, rate=None, progress=None) -> Data:
    """Feature matrix of all windows of `runs` (a training set fixes channels and rate; pass the
    model's to process new data the same way)."""
    rate = spec["source"]["rate"] or nominal_rate(runs) if rate is None else rate
    channels = choose_channels(spec, runs) if channels is None else list(channels)
    src = spec["source"]
    Ws, ys, gs, ks, out_rate = [], [], [], [], rate
    for gi, run in enumerate(runs):
        if run.label not in classes:
            raise datasets.DatasetError(f"{run.files[0]}: class '{run.label}' is not one of the model's "
                                        f"({', '.join(classes)})")
        X, out_rate = prepare(spec, run, channels, rate)
        w = datasets.windows(datasets.Run(run.label, run.run_id, run.files, np.arange(len(X)) / out_rate,
                                          np.asarray(X)), src["window"], src["stride"], out_rate)
        Ws.append(w)
        ys += [classes.index(run.label)] * len(w)
        gs += [gi] * len(w)
        ks += list(range(len(w)))
        if progress:
            progress(gi + 1, len(runs))
    W = np.concatenate(Ws) if Ws else np.zeros((0, 2, len(channels)), np.float32)
    if not len(W):
        raise datasets.DatasetError(f"no run is long enough for one {src['window']} s window")
    try:
        names, shape = feature_layout(spec, channels, W.shape[1], out_rate)
    except ValueError as e:
        raise datasets.DatasetError(f"Spectrogram_Features: {e}") from None
    return Data(window_features(spec, W, out_rate), np.asarray(ys), np.asarray(gs), np.asarray(ks), list(runs),
                list(classes), channels, float(rate), names, shape)


def _estimator(spec, params, shape=()):
    if "CNN" in spec["nodes"]:
        from iartec_jax.classify import cnn

        if len(shape) != 3:
            raise ValueError("the CNN node needs spectrogram features of a known (C, F, T) shape")
        return cnn.CNN(shape=tuple(shape), val_splits=spec["nodes"]["CrossValidationSplitter"]["inner_splits"],
                       **spec["nodes"]["CNN"])
    p = spec["nodes"]["SVM"]
    mc = spec["nodes"]["MultiClassLayer"]["strategy"]
    common = dict(C=params["C"], multi_class=mc, class_weight=p["class_weight"], tol=p["tol"], max_epochs=p["max_epochs"])
    if p["kernel"] == "linear":
        return svm.LinearSVM(solver="pg", **common)
    return svm.KernelSVM(kernel=p["kernel"], gamma=params["gamma"], degree=p["degree"], coef0=p["coef0"], **common)


@dataclass
class Model:
    """A trained chain: spec, classes, channels, input rate [Hz], normalisation, fitted estimator,
    chosen hyper-parameters and the grid-search table."""

    spec: dict
    classes: list
    channels: list
    rate: float
    norm: nodes.Normalization | None
    estimator: object
    params: dict
    search: list = field(default_factory=list)
    feature_names: list = field(default_factory=list)
    novelty: object = None                  # the reject option (classify.novelty.Novelty) or None


def with_reject(model: Model, data: Data, quantile: float = 0.95, folds=None) -> Model:
    """The model with a reject option ("unknown terrain", `classify.novelty`) fitted on the
    windows of `data` (the model's training data): a density of its classes' features and the
    threshold that rejects 1 − quantile of the known windows of runs it has not seen (calibrated
    on the spec's run-grouped folds, or on `folds` [(train, test) window indices], e.g. folds by
    the walk several runs were cut from). ValueError where the runs cannot calibrate it."""
    from iartec_jax.classify import novelty

    cv = model.spec["nodes"]["CrossValidationSplitter"]
    nov = novelty.fit(data.F, data.y, data.groups, quantile, cv["splits"], cv["seed"], fold_list=folds)
    return replace(model, novelty=nov)


def _grid(spec):
    if "CNN" in spec["nodes"]:
        return {}                     # one network; its early stopping has its own inner split
    p = spec["nodes"]["SVM"]
    g = {"C": p["C"]}
    if p["kernel"] != "linear":
        g["gamma"] = p["gamma"]
    return g


def fit_on(spec, F, y, params, groups=None, shape=(), progress=None):
    """(normalisation or None, fitted estimator) of the chain's normaliser and estimator (SVM or
    CNN) on features F (N, D), labels y (N,), with the estimator parameters `params` (C, γ …).
    The CNN also takes the windows' run ids `groups` (its early-stopping split) and the features'
    (C, F, T) `shape`; `progress(epoch, epochs)` follows its training."""
    norm = nodes.fit_normalization(F) if spec["nodes"].get("GaussianFeatureNormalization", 1) is not None else None
    Fn = np.asarray(nodes.normalize(norm, F)) if norm else F
    est = _estimator(spec, params, shape)
    return norm, (est.fit(Fn, y, groups=groups, progress=progress) if "CNN" in spec["nodes"] else est.fit(Fn, y))


def fit(spec, data: Data, idx=None, progress=None) -> Model:
    """Train on the windows `idx` (all by default): grid search by inner run-grouped CV when the spec
    lists several C (γ) values, then a fit on all of them (a CNN's epochs reported to
    `progress(epoch, epochs)`)."""
    idx = np.arange(len(data.y)) if idx is None else np.asarray(idx)
    F, y, g = data.F[idx], data.y[idx], data.groups[idx]
    cv = spec["nodes"]["CrossValidationSplitter"]

    def score(params, tr, te):
        norm, est = fit_on(spec, F[tr], y[tr], params, g[tr], data.feature_shape)
        Ft = np.asarray(nodes.normalize(norm, F[te])) if norm else F[te]
        return float(np.mean(est.predict(Ft) == y[te]))

    best, table = validate.grid_search(score, y, g, _grid(spec), cv["inner_splits"], cv["seed"])
    norm, est = fit_on(spec, F, y, best, g, data.feature_shape, progress)
    if hasattr(est, "summary"):                       # the CNN: what its early stopping chose
        best = {**best, **est.summary()}
    return Model(spec, list(data.classes), list(data.channels), data.rate, norm, est, best, table, data.feature_names)


def decision(model: Model, F) -> np.ndarray:
    """Decision values (n, M) of the model's machines for features F (n, F)."""
    Fn = np.asarray(nodes.normalize(model.norm, F)) if model.norm else np.asarray(F, np.float32)
    d = model.estimator.decision_function(Fn)
    return d[:, None] if d.ndim == 1 else d


def smooth(dec, groups, order, k: int) -> np.ndarray:
    """DecisionSmoothing: the causal running mean of decision values dec (n, M) over the last k
    windows of each run (windows ordered by `order` within their run `groups`); k = 1 is identity.
    The first windows of a run average what there is so far."""
    dec = np.asarray(dec, np.float64)
    if k <= 1:
        return dec
    out = np.empty_like(dec)
    for g in np.unique(groups):
        idx = np.where(groups == g)[0]
        idx = idx[np.argsort(order[idx], kind="stable")]
        c = np.cumsum(dec[idx], 0)
        lag = np.concatenate([np.zeros((min(k, len(idx)), dec.shape[1])), c[:-k]]) if len(idx) > k else 0.0
        n = np.minimum(np.arange(1, len(idx) + 1), k)[:, None]
        out[idx] = (c - lag) / n
    return out


def predict(model: Model, F, groups=None, order=None) -> np.ndarray:
    """Class indices (n,) for features F (n, F); with the windows' runs and order given, the
    decisions are first smoothed per run (DecisionSmoothing)."""
    d = decision(model, F)
    k = model.spec["nodes"]["DecisionSmoothing"]["windows"]
    if groups is not None and k > 1:
        d = smooth(d, np.asarray(groups), np.asarray(order), k)
    return vote_decisions(model, d)


def evaluate(model: Model, data: Data) -> dict:
    """Metrics (validate.metrics) of the model on the windows of `data` (extracted with the model's
    channels and rate), decisions smoothed per run as trained, plus window_accuracy (no
    smoothing), n_runs and predict_time_s (the smoothed prediction); with a reject option, the
    share of windows it rejects as unknown terrain (overall and per class)."""
    import time

    t0 = time.perf_counter()
    pred = predict(model, data.F, data.groups, data.order)
    t = time.perf_counter() - t0
    raw = predict(model, data.F)
    m = validate.metrics(data.y, pred, len(model.classes), model.classes)
    m.update(window_accuracy=float((raw == data.y).mean()), n_runs=len(data.runs), predict_time_s=t)
    if model.novelty is not None:             # the share of windows the reject option calls unknown
        m["unknown_share"], m["unknown_share_per_class"] = unknown_shares(model, data)
    return m


def unknown_shares(model: Model, data: Data) -> tuple[float, dict]:
    """(share of all windows, {class of data: share or None}) that the model's reject option flags
    as unknown terrain; `data` extracted with the model's channels and rate, its classes the
    model's or new ones (terrain the model was not trained on)."""
    from iartec_jax.classify import novelty

    if model.novelty is None:
        raise ValueError("the model has no reject option (train it with --reject)")
    unk = np.asarray(novelty.is_unknown(model.novelty, data.F))
    per = {c: (float(unk[data.y == k].mean()) if (data.y == k).any() else None) for k, c in enumerate(data.classes)}
    return float(unk.mean()), per


def vote_decisions(model: Model, d) -> np.ndarray:
    """Class indices (n,) from (possibly smoothed) decision values d (n, M) (MultiClassLayer vote)."""
    n_classes = len(model.classes)
    mc = "ovr" if n_classes == 2 and model.estimator.multi_class == "ovr" else model.estimator.multi_class
    return np.asarray(svm.vote(jnp.asarray(d, jnp.float32), n_classes, mc))


def cross_validate(spec, data: Data, progress=None, folds=None) -> dict:
    """Outer run-grouped CV (CrossValidationSplitter): per fold a grid search on the training runs,
    a fit, and predictions for the test runs. Returns the PerformanceSink metrics of the pooled
    test predictions, per-fold accuracies, chosen parameters, train and predict times [s] (summed
    over processes). In a run of several processes (`cluster.join`) each takes every P-th fold and
    all get the whole result.
    `folds` [(train, test) window indices] replaces the run-grouped folds (classify.protocol)."""
    cv = spec["nodes"]["CrossValidationSplitter"]
    if folds is None:
        folds = validate.grouped_folds(data.y, data.groups, cv["splits"], cv["seed"])
    if len(folds) < 2:
        raise datasets.DatasetError("cross-validation needs at least 2 runs (of each class)")
    pred = np.full(len(data.y), -1)
    raw = pred.copy()
    fold_acc, chosen, t_train, t_pred = [None] * len(folds), [None] * len(folds), 0.0, 0.0
    mine = cluster.mine(len(folds))               # all folds, or this process's share of them
    for i, k in enumerate(mine):
        tr, te = folds[k]
        t0 = time.perf_counter()
        m = fit(spec, data, tr)
        t1 = time.perf_counter()
        d = decision(m, data.F[te])
        raw[te] = vote_decisions(m, d)
        pred[te] = vote_decisions(m, smooth(d, data.groups[te], data.order[te],
                                            spec["nodes"]["DecisionSmoothing"]["windows"]))
        t_pred += time.perf_counter() - t1
        t_train += t1 - t0
        fold_acc[k] = float(np.mean(pred[te] == data.y[te]))
        chosen[k] = m.params
        if progress:
            progress(i + 1, len(mine))
    if len(mine) < len(folds):                    # several processes: every one gets every fold's result
        pred, raw = (cluster.gather_rows(v).max(0) for v in (pred, raw))     # test sets are disjoint; −1 elsewhere
        shares = cluster.gather_json(dict(acc=fold_acc, params=chosen, train=t_train, pred=t_pred))
        fold_acc = [next(s["acc"][k] for s in shares if s["acc"][k] is not None) for k in range(len(folds))]
        chosen = [next(s["params"][k] for s in shares if s["params"][k] is not None) for k in range(len(folds))]
        t_train, t_pred = sum(s["train"] for s in shares), sum(s["pred"] for s in shares)
    out = validate.metrics(data.y, pred, len(data.classes), data.classes)
    out["window_accuracy"] = float(np.mean(raw == data.y))
    out.update(fold_accuracy=fold_acc, params=chosen, train_time_s=t_train, predict_time_s=t_pred,
               n_runs=len(data.runs), n_windows=int(len(data.y)), n_features=int(data.F.shape[1]),
               n_channels=len(data.channels))
    return out | dict(prediction=pred)
