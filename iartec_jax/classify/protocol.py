"""Evaluation protocols of the proprioceptive chain: run-grouped CV (the chain's own, the honest
one: a run is never on both sides of a split, as a robot meets a new place) and the BorealTC
publication's protocol, for a side-by-side comparison with its table.

BorealTC protocol: every run is cut into consecutive partitions of `seconds` (5 s), the partitions
of all runs are pooled, and scikit-learn's StratifiedKFold(5, shuffle=True, random_state=21) deals
them to folds by class; windows (the chain's source window and stride, 1.7 s) are cut inside each
partition, so a window never spans two partitions. Partitions of one run sit on both sides of a
split, so the protocol rewards recognising a run already seen. Times [s].
"""
from __future__ import annotations

import dataclasses

import numpy as np

from iartec_jax.classify import chain, datasets

PROTOCOLS = ("runs", "borealtc")
BOREALTC = dict(seconds=5.0, splits=5, seed=21)


def partitions(spec, data: chain.Data, seconds: float = 5.0) -> chain.Data:
    """The windows of `data` regrouped by partition: groups = partition id (run, ⌊start/seconds⌋),
    order = window index within its partition; windows that cross a partition's end are dropped.
    Window starts are order × stride [s] from the run's start (the chain's source settings)."""
    if not seconds > 0:
        raise ValueError(f"partition length must be > 0 s, got {seconds}")
    src = spec["source"]
    window, stride = float(src["window"]), float(src["stride"])
    if window > seconds:
        raise ValueError(f"the chain's {window:g} s window is longer than a {seconds:g} s partition")
    start = data.order * stride
    part = np.floor(start / seconds + 1e-9).astype(int)
    keep = start + window <= (part + 1) * seconds + 1e-6
    if not keep.any():
        raise datasets.DatasetError(f"no run is long enough for one {seconds:g} s partition")
    idx = np.where(keep)[0]
    key = data.groups[idx].astype(np.int64) * (int(part.max()) + 1) + part[idx]
    _, groups = np.unique(key, return_inverse=True)
    order = np.zeros(len(idx), int)
    for g in np.unique(groups):
        m = groups == g
        order[m] = np.argsort(np.argsort(data.order[idx][m]))
    return dataclasses.replace(data, F=data.F[idx], y=data.y[idx], groups=groups, order=order)


def partition_folds(data_p: chain.Data, splits: int = 5, seed: int = 21) -> list:
    """[(train window indices, test window indices)] of scikit-learn's StratifiedKFold(splits,
    shuffle=True, random_state=seed) over the partitions (groups) of `data_p`, by class."""
    from sklearn.model_selection import StratifiedKFold

    gid, first = np.unique(data_p.groups, return_index=True)
    label = data_p.y[first]
    counts = np.bincount(label)
    if counts[counts > 0].min() < splits:
        c = int(np.where((counts > 0) & (counts < splits))[0][0])
        raise datasets.DatasetError(f"class '{data_p.classes[c]}' has {counts[c]} partitions, fewer than the "
                                    f"{splits} folds")
    folds = []
    for _, te_p in StratifiedKFold(splits, shuffle=True, random_state=seed).split(gid, label):
        te = np.isin(data_p.groups, gid[te_p])
        folds.append((np.where(~te)[0], np.where(te)[0]))
    return folds


def cross_validate(spec, data: chain.Data, protocol: str = "runs", progress=None) -> dict:
    """Metrics of the chain under `protocol` ("runs": the chain's run-grouped CV; "borealtc": the
    publication's, above). Adds `protocol` (and for borealtc `n_partitions`) to chain.cross_validate's
    result."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    if protocol == "runs":
        return chain.cross_validate(spec, data, progress=progress) | dict(protocol="runs")
    dp = partitions(spec, data, BOREALTC["seconds"])
    folds = partition_folds(dp, BOREALTC["splits"], BOREALTC["seed"])
    out = chain.cross_validate(spec, dp, progress=progress, folds=folds)
    return out | dict(protocol="borealtc", n_partitions=int(len(np.unique(dp.groups))))
