"""Per-foot terrain classification of the cells the feet touch (thesis §3.2.2: the local class of a
cell is what the feet meet there).

A classifier of the whole body's channels hears every foot at once: where the robot walks along a
class edge (the left feet on grass, the right ones on tile) it hears a mixture and labels neither
cell. Here each leg has its own node chain (`classify.chain`) on that leg's channels alone (its
four joints, foot accelerometer, spring, leg-mount force/torque and sole pressures; the
`practice.HISTORY_CHANNELS` excluded), cut in windows of one gait cycle. A cell is labelled from the
legs that touched it: for each stance of a foot in the cell, the window of its leg centred on that
stance; the cell's class distribution is the mean of those windows' class shares (softmax of
one-vs-rest decision values; a one-vs-one vote counts as a share of 1).

The models are ordinary node-chain model files (`classify.model`), one per leg, `<folder>/<leg>.npz`
and `.json` (legs `sim.crex.LEG_NAMES`), trained on practice walks (`practice.practice_runs`).
Units: s.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from iartec_jax.classify import chain, datasets, model as cmodel
from iartec_jax.mission import local, practice
from iartec_jax.sim import sensors
from iartec_jax.sim.crex import LEG_NAMES

WINDOW = 1.0          # [s] one cycle of the default tripod gait (`loop.GAIT_CYCLE`)


class FeetModel(NamedTuple):
    """One trained node chain per leg (in LEG_NAMES order), all on the same classes."""

    legs: tuple

    @property
    def classes(self) -> list:
        return list(self.legs[0].classes)


def leg_spec(spec: dict, leg: str, window: float = WINDOW) -> dict:
    """A node-chain spec for one leg's classifier: `spec` restricted to the channels `<leg>_*`,
    HISTORY_CHANNELS excluded, windows of `window` [s] every quarter window (training windows at
    four phases of the gait cycle: the cells' windows are centred on stances, at any phase)."""
    s = practice.practice_spec(spec)              # a copy
    s["nodes"]["ChannelNameSelector"]["include"] = [f"{leg}_*"]
    s["source"]["window"] = float(window)
    s["source"]["stride"] = float(window) / 4
    return s


def fit(spec: dict, walks, classes, window: float = WINDOW, cross_validate: bool = True, progress=None,
        reject: float | None = None):
    """(FeetModel, {leg: cross-validation summary or None}): one chain per leg, trained on the
    stretches of the practice walks (`practice.PracticeWalk`) in which that leg's foot stays on one
    class (`practice.leg_runs`); with cross_validate, walk-grouped CV first (the stretches of one
    walk never on both sides; the inner grid search groups by stretch). reject (a quantile in
    (0, 1)): each leg's model gets the reject option of `chain.with_reject`, its threshold
    calibrated on walks it has not seen (walk-grouped folds), so that about 1 − reject of a known
    terrain's windows are called unknown."""
    legs, cvs = [], {}
    for i, leg in enumerate(LEG_NAMES):
        sp = leg_spec(spec, leg, window)
        runs = practice.leg_runs(walks, i, window)
        data = chain.extract(sp, runs, list(classes))
        cv = sp["nodes"]["CrossValidationSplitter"]
        folds = practice.window_folds(data, practice.walk_folds(runs, cv["splits"], cv["seed"]))
        cvs[leg] = chain.cross_validate(sp, data, folds=folds) if cross_validate else None
        m = chain.fit(sp, data)
        legs.append(m if reject is None else chain.with_reject(m, data, reject, folds))
        if progress:
            progress(i + 1, len(LEG_NAMES), leg, cvs[leg])
    return FeetModel(tuple(legs)), cvs


def save(fm: FeetModel, folder, extra: dict | None = None) -> list[Path]:
    """Write the legs' model files into `folder` (created); `extra` goes into every JSON."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for leg, m in zip(LEG_NAMES, fm.legs):
        out += list(cmodel.save(m, folder / leg, dict(extra or {}, leg=leg)))
    return out


def load(folder) -> FeetModel:
    """Read `<folder>/<leg>.{npz,json}` for every leg; ModelError naming the file when one is
    missing, malformed, or on other classes than the first leg's."""
    folder = Path(folder)
    legs = []
    for leg in LEG_NAMES:
        m = cmodel.load(folder / leg)
        if legs and list(m.classes) != list(legs[0].classes):
            raise cmodel.ModelError(f"{cmodel.paths(folder / leg)[1]}: classes {m.classes} differ from "
                                    f"{LEG_NAMES[0]}'s {legs[0].classes}")
        if any(not c.startswith(f"{leg}_") for c in m.channels):
            raise cmodel.ModelError(f"{cmodel.paths(folder / leg)[1]}: not the {leg} leg's model (channels of other legs)")
        legs.append(m)
    return FeetModel(tuple(legs))


def stance_windows(touches, n_samples: int, length: int) -> list[tuple[int, int]]:
    """(foot, first sample) of the windows of `length` samples centred on each stance of a foot in
    a cell (touches [(sample, foot)]: a stance is a run of consecutive samples), shifted to lie in
    the log's n_samples; none when the log is shorter than a window."""
    if n_samples < length:
        return []
    out = []
    by_foot: dict = {}
    for s, f in touches:
        by_foot.setdefault(int(f), []).append(int(s))
    for f, ss in sorted(by_foot.items()):
        ss = np.unique(ss)
        cuts = np.nonzero(np.diff(ss) > 1)[0] + 1
        for st in np.split(ss, cuts):
            mid = int(st[len(st) // 2])
            out.append((f, int(np.clip(mid - length // 2, 0, n_samples - length))))
    return out


def classify_cells(fm: FeetModel, log: dict, touch_lists, with_unknown: bool = False) -> list[tuple]:
    """[(class index, confidence)] per cell from its contact samples (touch_lists[i] = [(sample,
    foot)] in the run's log: t (S,) [s], channels (S, 215)); (−1, 0) where no window fits.
    with_unknown: (class, confidence, unknown) triples, unknown where the legs' reject options
    (`chain.Model.novelty`) flag more than half of the cell's stance windows (False for a leg
    model without one)."""
    from iartec_jax.classify import novelty

    t = np.asarray(log["t"])
    X = np.asarray(log["channels"])
    none = (-1, 0.0, False) if with_unknown else (-1, 0.0)
    out = [none] * len(touch_lists)
    if len(t) < 2:
        return out
    rate = float(f"{1.0 / float(np.median(np.diff(t))):.4g}")     # nominal log rate [Hz]
    names = sensors.channel_names()
    per_leg: dict = {}
    for i, touches in enumerate(touch_lists):
        for f, lo in stance_windows(touches, len(t), _length(fm.legs[0], rate)):
            per_leg.setdefault(f, []).append((i, lo))
    shares = [[] for _ in touch_lists]
    flags = [[] for _ in touch_lists]
    for f, items in per_leg.items():
        m = fm.legs[f]
        L = _length(m, rate)
        tw = np.arange(L) / rate        # a uniform time base at the nominal rate (float32 times would drop a sample)
        runs = [datasets.Run(m.classes[0], f"window{k}", ["mission walk"], tw, X[lo:lo + L], names)
                for k, (_, lo) in enumerate(items)]
        try:
            data = chain.extract(m.spec, runs, m.classes, channels=m.channels, rate=m.rate)
        except datasets.DatasetError:
            continue
        dec = np.asarray(chain.decision(m, data.F), np.float64)
        unk = (np.asarray(novelty.is_unknown(m.novelty, data.F)) if with_unknown and m.novelty is not None
               else np.zeros(len(dec), bool))
        for row, g in enumerate(data.groups):
            shares[items[int(g)][0]].append(local.class_share(m, dec[row]))
            flags[items[int(g)][0]].append(bool(unk[row]))
    for i, sh in enumerate(shares):
        if sh:
            p = np.mean(sh, axis=0)
            k = int(np.argmax(p))
            out[i] = (k, float(p[k]), local.mostly_unknown(flags[i])) if with_unknown else (k, float(p[k]))
    return out


def _length(m, rate: float) -> int:
    """Samples at `rate` [Hz] that hold one of the model's windows after resampling to its rate."""
    return int(np.ceil(m.spec["source"]["window"] * rate - 1e-9)) + 1
