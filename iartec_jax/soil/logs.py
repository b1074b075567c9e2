"""Force-log files: reading with validation, writing atomically.

Format (CSV with a header line): ``t`` [s, strictly increasing], ``x``, ``y``, ``z`` [m: the foot's
lowest point in the soil frame; surface z = 0, z < 0 below it, x the drag direction], ``fx``,
``fy``, ``fz`` [N: force of the soil on the foot]; optional ``tx``, ``ty``, ``tz`` [N·m], ``yaw``
[rad], ``q1`` … ``q7`` [rad]. Extra columns are ignored.
"""
from __future__ import annotations

import csv
import hashlib
import io
import math
from pathlib import Path

import numpy as np

from iartec_jax.io import atomic_write_text

REQUIRED = ("t", "x", "y", "z", "fx", "fy", "fz")
OPTIONAL = ("tx", "ty", "tz", "yaw") + tuple(f"q{i}" for i in range(1, 8))


class LogError(ValueError):
    """A malformed force log; the message names the file and the row or field."""


def read_log(path) -> dict:
    """Read and validate a force log.

    Returns a dict: the known columns as float64 arrays (T,), plus ``sha256`` (hex of the file
    bytes) and ``path``. Missing optional ``yaw`` is filled with zeros.
    Raises LogError naming the file and the line (1-based, header = line 1) or field.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise LogError(f"{path}: cannot read ({e.strerror})") from None
    if not raw.strip():
        raise LogError(f"{path}: empty file (expected a header line {','.join(REQUIRED)})")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise LogError(f"{path}: not a UTF-8 text file") from None
    reader = csv.reader(io.StringIO(text))
    header = [h.strip() for h in next(reader)]
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise LogError(f"{path}: line 1: missing column(s) {', '.join(missing)} (header: {','.join(header)})")
    if len(set(header)) != len(header):
        raise LogError(f"{path}: line 1: duplicate column names")
    keep = [c for c in REQUIRED + OPTIONAL if c in header]
    idx = [header.index(c) for c in keep]
    rows = []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not v.strip() for v in row):
            continue
        if len(row) < len(header):
            raise LogError(f"{path}: line {lineno}: {len(row)} fields, header has {len(header)}")
        vals = []
        for c, i in zip(keep, idx):
            try:
                v = float(row[i])
            except ValueError:
                raise LogError(f"{path}: line {lineno}: field '{c}' is not a number: {row[i]!r}") from None
            if not math.isfinite(v):
                raise LogError(f"{path}: line {lineno}: field '{c}' is {row[i].strip()} (NaN/inf not allowed)")
            vals.append(v)
        rows.append(vals)
    if len(rows) < 2:
        raise LogError(f"{path}: {len(rows)} data row(s); a log needs at least 2")
    arr = np.asarray(rows)
    out = {c: arr[:, k] for k, c in enumerate(keep)}
    dt = np.diff(out["t"])
    bad = np.nonzero(dt <= 0)[0]
    if bad.size:
        r = int(bad[0]) + 3
        raise LogError(f"{path}: line {r}: field 't' not strictly increasing "
                       f"({float(out['t'][bad[0] + 1]):g} after {float(out['t'][bad[0]]):g})")
    out.setdefault("yaw", np.zeros_like(out["t"]))
    out["sha256"] = hashlib.sha256(raw).hexdigest()
    out["path"] = str(path)
    return out


def format_log(cols: dict, precision: int = 7) -> str:
    """CSV text of a log: the required columns, then the optional ones present in `cols`."""
    names = [c for c in REQUIRED if c in cols] + [c for c in OPTIONAL if c in cols]
    missing = [c for c in REQUIRED if c not in cols]
    if missing:
        raise LogError(f"cannot write a log without column(s) {', '.join(missing)}")
    data = np.column_stack([np.asarray(cols[c], float) for c in names])
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt=f"%.{precision}g")
    return buf.getvalue()


def write_log(path, cols: dict) -> None:
    """Write a log atomically (see `format_log`)."""
    atomic_write_text(path, format_log(cols))


def trajectory_of(log: dict) -> tuple[np.ndarray, np.ndarray]:
    """(traj (T, 4) of x, y, z, yaw; dt (T,) time steps with dt[0] = dt[1]) of a log."""
    traj = np.column_stack([log["x"], log["y"], log["z"], log["yaw"]])
    dt = np.diff(log["t"])
    return traj, np.concatenate([dt[:1], dt])
