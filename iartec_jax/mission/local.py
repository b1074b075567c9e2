"""Local acquisition (thesis §3.2.2): what the feet meet, per navigation cell.

While walking, every sample in which a foot is in contact with the ground adds that sample to the
buffer of the cell under the foot. A cell's buffer is closed when no foot has touched it for
`close_after` [s] (a gait cycle: a swing foot comes back); then the short-range classifier
(`classify.chain`) labels the proprioceptive channels over the time span the feet were in the
cell (or, with per-foot models, `feet.classify_cells`: each leg's chain over its own stances in
the cell), and the cell's interaction metrics are recorded:
- sinkage [m]: mean sinkage of the feet in contact in the cell;
- slip [m/s]: mean horizontal speed of those contact points (0 for a foot that grips);
- vibration [m/s²]: RMS of the body accelerometers (mean removed) over the span;
- foot_vibration [m/s²]: RMS of the foot accelerometers of the feet in contact in the cell, at
  those contacts (mean removed): what this cell's ground does to the feet, touchdown impacts on
  rigid ground included (the body's vibration mixes every foot's ground);
- energy_per_m [J/m]: positive joint work over the span / distance the body moved in it;
- time_in_cell [s]: the span (first to last touch).
Logs are numpy arrays of one run (the concatenated walk segments). Units: SI.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from iartec_jax.mission.grid import NavGrid, cell_index
from iartec_jax.sim import sensors

METRICS = ("sinkage", "slip", "vibration", "foot_vibration", "energy_per_m", "time_in_cell")
_ACC = [sensors.channel_names().index(f"body_acc_{a}") for a in "xyz"]
_FOOT_ACC = np.array([[sensors.channel_names().index(f"{leg}_foot_acc_{a}") for a in "xyz"]
                      for leg in ("lf", "lm", "lr", "rf", "rm", "rr")])


@dataclass
class CellObs:
    """A closed cell: (ix, iy), time span [s], contact samples, metrics, local class index (−1:
    span too short to classify) and its confidence (softmax of the mean decision), and whether the
    classifier's reject option flagged most of the span's windows as unknown terrain."""

    cell: tuple
    t0: float
    t1: float
    n_contacts: int
    metrics: dict
    local_class: int = -1
    local_confidence: float = 0.0
    unknown: bool = False                  # the classifier's reject option called the terrain new


@dataclass
class Tracker:
    """Open cell buffers of one run: for each touched cell, the indices of its contact samples."""

    touches: dict = field(default_factory=dict)     # (ix, iy) -> list of (sample index, foot index)
    closed: set = field(default_factory=set)
    seen_samples: int = 0


def contacts(grid: NavGrid, foot_pos, contact):
    """(sample, foot, ix, iy) rows of the feet in contact (contact (S, 6) > 0) inside the grid."""
    s, f = np.nonzero(np.asarray(contact) > 0)
    c = cell_index(grid, np.asarray(foot_pos)[s, f, :2])
    ok = c[:, 0] >= 0
    return s[ok], f[ok], c[ok, 0], c[ok, 1]


def update(tracker: Tracker, grid: NavGrid, log: dict, close_after: float, final: bool = False):
    """Add the samples of `log` (the run's whole log so far) not yet seen; return the cells to close
    now as [(cell, [(sample, foot), ...])], and mark them closed. `final` closes every open cell."""
    n = len(log["t"])
    lo = tracker.seen_samples
    s, f, ix, iy = contacts(grid, log["foot_pos"][lo:n], log["contact"][lo:n])
    for a, b, x, y in zip(s + lo, f, ix, iy):
        key = (int(x), int(y))
        if key in tracker.closed:
            continue
        tracker.touches.setdefault(key, []).append((int(a), int(b)))
    tracker.seen_samples = n
    t_now = float(log["t"][n - 1]) if n else 0.0
    out = []
    for key in list(tracker.touches):
        last = tracker.touches[key][-1][0]
        if final or t_now - float(log["t"][last]) >= close_after:
            out.append((key, tracker.touches.pop(key)))
            tracker.closed.add(key)
    return out


def cell_metrics(log: dict, touches) -> tuple[dict, float, float]:
    """(metrics, t0, t1) of a cell from its contact samples [(sample, foot)] in the run's log."""
    s = np.asarray([a for a, _ in touches])
    f = np.asarray([b for _, b in touches])
    i0, i1 = int(s.min()), int(s.max())
    t = np.asarray(log["t"])
    t0, t1 = float(t[i0]), float(t[i1])
    sink = float(np.mean(np.asarray(log["sinkage"])[s, f]))
    fp = np.asarray(log["foot_pos"])
    prev = np.maximum(s - 1, 0)
    dt = np.maximum(t[s] - t[prev], 1e-9)
    was = np.asarray(log["contact"])[prev, f] > 0
    v = np.hypot(*(fp[s, f, :2] - fp[prev, f, :2]).T) / dt
    slip = float(np.mean(v[was])) if np.any(was & (s > 0)) else 0.0
    span = slice(i0, i1 + 1)
    acc = np.asarray(log["channels"])[span][:, _ACC]
    vib = float(np.sqrt(np.mean(np.sum((acc - acc.mean(0)) ** 2, 1)))) if len(acc) > 1 else 0.0
    fa = np.asarray(log["channels"])[s[:, None], _FOOT_ACC[f]]                  # (n, 3)
    fvib = float(np.sqrt(np.mean(np.sum((fa - fa.mean(0)) ** 2, 1)))) if len(fa) > 1 else 0.0
    bp = np.asarray(log["body_pos"])[span, :2]
    dist = float(np.sum(np.hypot(*np.diff(bp, axis=0).T))) if len(bp) > 1 else 0.0
    energy = float(np.sum(np.asarray(log["energy"])[i0 + 1: i1 + 1]))
    epm = energy / dist if dist > 1e-3 else float("nan")
    return dict(sinkage=sink, slip=slip, vibration=vib, foot_vibration=fvib, energy_per_m=epm, time_in_cell=t1 - t0), t0, t1


def classify_spans(model, log: dict, spans, with_unknown: bool = False) -> list[tuple]:
    """[(class index, confidence)] of the proprioceptive classifier over each time span (t0, t1) [s]
    of the log (all spans' windows in one feature pass); (−1, 0) for a span shorter than the
    classifier's window. Confidence: softmax share of the class in the span's mean decision values
    (one-vs-rest), or 1 for one-vs-one votes. with_unknown: (class, confidence, unknown) triples,
    unknown where the model's reject option (`chain.Model.novelty`) flags more than half of the
    span's windows (False without one)."""
    from iartec_jax.classify import chain, datasets, novelty

    t = np.asarray(log["t"])
    X = np.asarray(log["channels"])
    out = [(-1, 0.0, False) if with_unknown else (-1, 0.0)] * len(spans)
    runs, which = [], []
    for i, (t0, t1) in enumerate(spans):
        m = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        if t1 - t0 >= model.spec["source"]["window"] and m.sum() >= 4:
            runs.append(datasets.Run(model.classes[0], f"cell{i}", ["mission walk"], t[m] - t[m][0], X[m],
                                     sensors.channel_names()))
            which.append(i)
    if not runs:
        return out
    try:
        data = chain.extract(model.spec, runs, model.classes, channels=model.channels, rate=model.rate)
    except (datasets.DatasetError, ValueError):
        return out
    dec = np.asarray(chain.decision(model, data.F))
    nov = getattr(model, "novelty", None)
    unk = np.asarray(novelty.is_unknown(nov, data.F)) if with_unknown and nov is not None else np.zeros(len(dec), bool)
    for g, i in enumerate(which):
        sel = data.groups == g
        if not sel.any():
            continue
        p = class_share(model, dec[sel].mean(0))
        k = int(np.argmax(p))
        out[i] = (k, float(p[k]), mostly_unknown(unk[sel])) if with_unknown else (k, float(p[k]))
    return out


def mostly_unknown(flags) -> bool:
    """A cell's terrain is unknown when the reject option flagged more than half of its windows."""
    return bool(np.mean(flags) > 0.5)


def class_share(model, d) -> np.ndarray:
    """Class shares (M,) of a proprioceptive chain's decision values d (D,) (one window's, or a
    span's mean): the softmax of one-vs-rest decisions, or all on the class one-vs-one votes elect."""
    from iartec_jax.classify import chain

    d = np.asarray(d, np.float64)
    n = len(model.classes)
    if model.estimator.multi_class == "ovr" and d.shape[0] == n:     # the vote is the argmax
        e = np.exp(d - d.max())
        return e / e.sum()
    p = np.zeros(n)
    p[int(chain.vote_decisions(model, d[None])[0])] = 1.0
    return p


def observe(model, log: dict, closing, feet=None) -> list[CellObs]:
    """CellObs of the cells being closed (output of `update`): labelled by the per-foot models
    `feet` (`feet.FeetModel`) when given, else by the whole-body chain `model` over the cell's span
    (None: unlabelled); their reject options (where they have them) mark cells of unknown terrain."""
    from iartec_jax.mission import feet as feet_mod

    mets = [cell_metrics(log, touches) for _, touches in closing]
    if feet is not None:
        labels = feet_mod.classify_cells(feet, log, [touches for _, touches in closing], with_unknown=True)
    elif model is not None:
        labels = classify_spans(model, log, [(t0, t1) for _, t0, t1 in mets], with_unknown=True)
    else:
        labels = [(-1, 0.0, False)] * len(mets)
    return [CellObs(cell=key, t0=t0, t1=t1, n_contacts=len(touches), metrics=met, local_class=cls, local_confidence=conf,
                    unknown=unk) for (key, touches), (met, t0, t1), (cls, conf, unk) in zip(closing, mets, labels)]
