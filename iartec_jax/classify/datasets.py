"""Proprioceptive datasets: a folder with one sub-folder per class, a run per CSV or per group of
CSVs sharing a suffix (`imu_03.csv` + `pro_03.csv`) recorded at different rates.

Each CSV has a header; its time column is `t` or `time` [s], strictly increasing; other numeric
columns are channels. The simulator's metadata columns (`terrain`, `cell_x`, `cell_y`) and any
non-numeric column are not channels. The streams of a multi-file run are merged onto the time
base of the fastest stream (linear interpolation of the slower ones over the common interval);
their channels are named `<prefix>_<column>` (e.g. `imu_wx`, `pro_curL`). Errors name the file and
line. Units are the recording's (SI for the simulator's logs).
"""
from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

META = ("terrain", "cell_x", "cell_y")
_RUN = re.compile(r"^(?P<prefix>.*?)[_-]?(?P<run>\d+)$")


class DatasetError(ValueError):
    """A malformed dataset (the message names the file, and the line where it applies)."""


@dataclass
class Run:
    """One recording: label, run id, source files, time (T,) [s], channels X (T, C), names (C,)."""

    label: str
    run_id: str
    files: list
    t: np.ndarray
    X: np.ndarray
    names: list = field(default_factory=list)

    @property
    def rate(self) -> float:
        """Sample rate [Hz] (from the median time step)."""
        return 1.0 / float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def read_stream(path) -> tuple[np.ndarray, np.ndarray, list]:
    """(t (T,), X (T, C), names) of one CSV; non-numeric and metadata columns dropped."""
    path = Path(path)
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except OSError as e:
        raise DatasetError(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise DatasetError(f"{path}: not a text CSV file") from None
    skip = 0                                           # leading `#` lines (a walk log's settings)
    while skip < len(rows) and rows[skip] and rows[skip][0].lstrip().startswith("#"):
        skip += 1
    rows = rows[skip:]
    if not rows or not rows[0]:
        raise DatasetError(f"{path}: empty file (need a header line)")
    header = [h.strip() for h in rows[0]]
    tcol = next((i for i, h in enumerate(header) if h in ("t", "time")), None)
    if tcol is None:
        raise DatasetError(f"{path}: line {skip + 1}: no time column ('t' or 'time') in the header")
    body = [r for r in rows[1:] if r and any(c.strip() for c in r)]
    if len(body) < 2:
        raise DatasetError(f"{path}: fewer than 2 data rows")
    for k, r in enumerate(body):
        if len(r) != len(header):
            raise DatasetError(f"{path}: line {k + skip + 2}: {len(r)} fields, header has {len(header)}")

    def num(v):
        try:
            return float(v)
        except ValueError:
            return math.nan if v.strip().lower() in ("", "nan", "na", "null") else None

    cols = {}
    for j, h in enumerate(header):
        if j == tcol or h in META:
            continue
        vals = [num(r[j]) for r in body]
        if any(v is None for v in vals):
            continue                                   # a text column: not a channel
        cols[h] = np.asarray(vals, np.float64)
    t = []
    for k, r in enumerate(body):
        v = num(r[tcol])
        if v is None or not math.isfinite(v):
            raise DatasetError(f"{path}: line {k + skip + 2}: time {r[tcol]!r} is not a number")
        t.append(v)
    t = np.asarray(t)
    bad = np.where(np.diff(t) <= 0)[0]
    if bad.size:
        raise DatasetError(f"{path}: line {bad[0] + skip + 3}: time does not increase ({t[bad[0]]} → {t[bad[0] + 1]})")
    names = list(cols)
    X = np.stack([cols[n] for n in names], 1) if names else np.zeros((len(t), 0))
    return t, X, names


def merge_streams(streams: dict) -> tuple[np.ndarray, np.ndarray, list]:
    """Merge {prefix: (t, X, names)} onto the fastest stream's time base over the common interval."""
    if len(streams) == 1:
        (t, X, names), = streams.values()
        return t, X, list(names)
    fastest = min(streams, key=lambda k: np.median(np.diff(streams[k][0])))
    t0 = max(s[0][0] for s in streams.values())
    t1 = min(s[0][-1] for s in streams.values())
    tb = streams[fastest][0]
    tb = tb[(tb >= t0) & (tb <= t1)]
    cols, names = [], []
    for prefix in sorted(streams):
        t, X, nm = streams[prefix]
        for j, n in enumerate(nm):
            cols.append(np.interp(tb, t, X[:, j]) if len(tb) else np.zeros(0))
            names.append(f"{prefix}_{n}" if prefix else n)
    return tb, (np.stack(cols, 1) if cols else np.zeros((len(tb), 0))), names


def _group(files):
    """{run id: {prefix: path}} of the CSV files of one class folder."""
    runs: dict = {}
    for p in files:
        m = _RUN.match(p.stem)
        prefix, rid = (m.group("prefix"), m.group("run")) if m else (p.stem, p.stem)
        if m and not prefix:
            prefix = ""
        runs.setdefault(rid, {})
        if prefix in runs[rid]:
            raise DatasetError(f"{p}: two files of run '{rid}' with the same prefix '{prefix}'")
        runs[rid][prefix] = p
    return runs


def load_dataset(root, *, min_seconds: float = 0.0, too_short: str = "skip", channels: str = "common"):
    """All runs of a dataset folder, sorted by class and run id.

    min_seconds: shortest accepted run [s]; too_short: "skip" or "error" for shorter runs;
    channels: "common" keeps the channels every run has (in the first run's order), "strict" raises
    if the channel sets differ. Returns (runs, classes).
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder (expected <class>/<run>.csv)")
    classes = sorted(p.name for p in root.iterdir() if p.is_dir() and any(p.glob("*.csv")))
    if len(classes) < 1:
        raise DatasetError(f"{root}: no class sub-folders with CSV files")
    runs, longest = [], 0.0
    for c in classes:
        for rid, group in sorted(_group(sorted((root / c).glob("*.csv"))).items()):
            streams = {}
            for prefix, p in group.items():
                streams[prefix] = read_stream(p)
            multi = len(streams) > 1
            t, X, names = merge_streams(streams if multi else {"": next(iter(streams.values()))})
            files = [str(p) for p in group.values()]
            # a run of N samples at rate r lasts N / r (each sample stands for one period): the N
            # samples of a `sim batch --seconds s` walk make an s-second run
            span = float(t[-1] - t[0] + np.median(np.diff(t))) if len(t) >= 2 else 0.0
            longest = max(longest, span)
            if len(t) < 2 or span < min_seconds - 1e-6:
                if too_short == "error":
                    raise DatasetError(f"{files[0]}: run '{rid}' lasts {span:.3g} s < {min_seconds} s")
                continue
            runs.append(Run(c, rid, files, t, X, names))
    if not runs:
        raise DatasetError(f"{root}: no run lasts the {min_seconds} s needed (the longest lasts {longest:.3g} s)")
    first = runs[0].names
    if channels == "strict":
        for r in runs:
            if r.names != first:
                missing = sorted(set(first) ^ set(r.names))
                raise DatasetError(f"{r.files[0]}: channel set differs from {runs[0].files[0]} ({', '.join(missing[:5])})")
    common = [n for n in first if all(n in r.names for r in runs)]
    if not common:
        raise DatasetError(f"{root}: the runs share no channel")
    for r in runs:
        idx = [r.names.index(n) for n in common]
        r.X, r.names = r.X[:, idx], list(common)
    return runs, classes


def windows(run: Run, length_s: float, stride_s: float, rate: float | None = None):
    """Windows (n, L, C) of a run, L = round(length_s · rate) samples every round(stride_s · rate)."""
    rate = run.rate if rate is None else rate
    L, S = int(round(length_s * rate)), max(int(round(stride_s * rate)), 1)
    if L < 2:
        raise ValueError(f"window of {length_s} s at {rate:.3g} Hz has fewer than 2 samples")
    n = (len(run.t) - L) // S + 1
    if n <= 0:
        return np.zeros((0, L, run.X.shape[1]), run.X.dtype)
    idx = np.arange(L)[None, :] + S * np.arange(n)[:, None]
    return run.X[idx]
