"""The association store (thesis §3.2.3): remote and local knowledge per navigation cell, kept in
SQLite (stdlib `sqlite3`: embedded, durable, queryable with any SQLite client) and reused across
runs and missions.

Schema (format `iartec-mission-store/2`, in table `meta`; a /1 store is migrated when opened, its
rows keeping NULL in the columns /2 added):
- `runs`(id, started, finished, status 'running' | 'complete' | 'aborted', pid, world, scenario,
  iartec 0/1, seed, nav_cell [m], origin_x, origin_y [m], path_length_m, reached_goal, wall_s);
- `cells`(id, world, ix, iy, x, y [m] cell centre, true_class) — one row per cell of a world's
  navigation grid that was seen or walked (unique on world, ix, iy);
- `remote_obs`(id, run_id, cell_id, t [s], class, confidence, distribution JSON {class: p},
  unknown 0/1: the visual reject option called the view a new material) — one per camera view of a cell;
- `local_obs`(id, run_id, cell_id, t0, t1 [s], n_contacts, class (NULL: not classified),
  confidence, sinkage [m], slip [m/s], vibration [m/s²] (body), foot_vibration [m/s²] (feet in the cell),
  energy_per_m [J/m], time_in_cell [s], unknown 0/1: felt unknown terrain);
- `associations`(id, run_id, cell_id, local_obs_id, remote_class (NULL: not seen enough, or seen
  unknown), remote_confidence, local_class, agree 0/1/NULL, remote_unknown 0/1: the cell was seen
  unknown) — remote ↔ local per traversed cell (what the feet found where the camera saw a new
  material is the near-to-far knowledge of it).
Every batch of writes is one transaction (WAL journal): a run killed at any point leaves the store
consistent, its run row still 'running' (marked 'aborted' when the store is next opened and the
process is gone); learning reads complete runs and the current one.
"""
from __future__ import annotations

import json
import os
import sqlite3
import time
from pathlib import Path

FORMAT = "iartec-mission-store/2"
#: the experience label of felt cells the camera saw as unknown terrain (a material the visual
#: model was not trained on): what the feet felt there is learned as that material's cost
SEEN_UNKNOWN = "<seen unknown>"
OLD_FORMAT = "iartec-mission-store/1"
#: columns format /2 added to /1's tables (a /1 store gains them, NULL, when opened)
ADDED = (("remote_obs", "unknown"), ("local_obs", "unknown"), ("associations", "remote_unknown"))
SCHEMA = """
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs(
  id INTEGER PRIMARY KEY, started REAL NOT NULL, finished REAL,
  status TEXT NOT NULL CHECK(status IN ('running', 'complete', 'aborted')), pid INTEGER,
  world TEXT NOT NULL, scenario TEXT, iartec INTEGER NOT NULL, seed INTEGER, nav_cell REAL NOT NULL,
  origin_x REAL NOT NULL, origin_y REAL NOT NULL, path_length_m REAL, reached_goal INTEGER, wall_s REAL);
CREATE TABLE IF NOT EXISTS cells(
  id INTEGER PRIMARY KEY, world TEXT NOT NULL, ix INTEGER NOT NULL, iy INTEGER NOT NULL,
  x REAL NOT NULL, y REAL NOT NULL, true_class TEXT, UNIQUE(world, ix, iy));
CREATE TABLE IF NOT EXISTS remote_obs(
  id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id), cell_id INTEGER NOT NULL REFERENCES cells(id),
  t REAL NOT NULL, class TEXT NOT NULL, confidence REAL NOT NULL, distribution TEXT NOT NULL, unknown INTEGER);
CREATE TABLE IF NOT EXISTS local_obs(
  id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id), cell_id INTEGER NOT NULL REFERENCES cells(id),
  t0 REAL NOT NULL, t1 REAL NOT NULL, n_contacts INTEGER NOT NULL, class TEXT, confidence REAL,
  sinkage REAL, slip REAL, vibration REAL, foot_vibration REAL, energy_per_m REAL, time_in_cell REAL, unknown INTEGER);
CREATE TABLE IF NOT EXISTS associations(
  id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL REFERENCES runs(id), cell_id INTEGER NOT NULL REFERENCES cells(id),
  local_obs_id INTEGER NOT NULL REFERENCES local_obs(id), remote_class TEXT, remote_confidence REAL,
  local_class TEXT, agree INTEGER, remote_unknown INTEGER);
CREATE INDEX IF NOT EXISTS remote_by_cell ON remote_obs(cell_id);
CREATE INDEX IF NOT EXISTS local_by_cell ON local_obs(cell_id);
"""
METRIC_COLUMNS = ("sinkage", "slip", "vibration", "foot_vibration", "energy_per_m", "time_in_cell")


class StoreError(ValueError):
    """A file that is not a mission store, or one that cannot be opened (names the file)."""


def _alive(pid) -> bool:
    if not pid:
        return False
    try:
        os.kill(int(pid), 0)
        return True
    except (OSError, ValueError):
        return False


class Store:
    """An open association store (use `open_store`)."""

    def __init__(self, conn: sqlite3.Connection, path: str):
        self.conn, self.path = conn, path

    def close(self) -> None:
        self.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- writing ---------------------------------------------------------------------------------
    def begin_run(self, world: str, scenario: str, iartec: bool, seed: int, nav_cell: float, origin) -> int:
        with self.conn:
            cur = self.conn.execute(
                "INSERT INTO runs(started, status, pid, world, scenario, iartec, seed, nav_cell, origin_x, origin_y)"
                " VALUES (?, 'running', ?, ?, ?, ?, ?, ?, ?, ?)",
                (time.time(), os.getpid(), world, scenario, int(iartec), int(seed), float(nav_cell), float(origin[0]),
                 float(origin[1])))
        return int(cur.lastrowid)

    def _cell(self, world: str, cell, xy, true_class) -> int:
        ix, iy = (int(v) for v in cell)
        self.conn.execute("INSERT OR IGNORE INTO cells(world, ix, iy, x, y, true_class) VALUES (?, ?, ?, ?, ?, ?)",
                          (world, ix, iy, float(xy[0]), float(xy[1]), true_class))
        return int(self.conn.execute("SELECT id FROM cells WHERE world = ? AND ix = ? AND iy = ?",
                                     (world, ix, iy)).fetchone()[0])

    def record(self, run_id: int, world: str, remote=(), local=()) -> None:
        """One transaction: remote views [dict(cell, xy, true_class, t, class, confidence, distribution,
        unknown (optional, default False))] and closed cells [dict(cell, xy, true_class, obs:
        local.CellObs, local_class, remote_class, remote_confidence, remote_unknown (optional))]
        with their associations."""
        with self.conn:
            for r in remote:
                cid = self._cell(world, r["cell"], r["xy"], r["true_class"])
                self.conn.execute("INSERT INTO remote_obs(run_id, cell_id, t, class, confidence, distribution, unknown)"
                                  " VALUES (?, ?, ?, ?, ?, ?, ?)", (run_id, cid, float(r["t"]), r["class"],
                                                                    float(r["confidence"]), json.dumps(r["distribution"]),
                                                                    int(bool(r.get("unknown", False)))))
            for c in local:
                cid = self._cell(world, c["cell"], c["xy"], c["true_class"])
                o = c["obs"]
                vals = [None if v != v else float(v) for v in (o.metrics[k] for k in METRIC_COLUMNS)]  # NaN → NULL
                cur = self.conn.execute(
                    "INSERT INTO local_obs(run_id, cell_id, t0, t1, n_contacts, class, confidence, sinkage, slip, vibration,"
                    " foot_vibration, energy_per_m, time_in_cell, unknown) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (run_id, cid, o.t0, o.t1, o.n_contacts, c["local_class"], o.local_confidence, *vals, int(bool(o.unknown))))
                known = c["remote_class"] is not None and c["local_class"] is not None
                agree = int(c["remote_class"] == c["local_class"]) if known else None
                self.conn.execute("INSERT INTO associations(run_id, cell_id, local_obs_id, remote_class, remote_confidence,"
                                  " local_class, agree, remote_unknown) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                                  (run_id, cid, cur.lastrowid, c["remote_class"], c["remote_confidence"], c["local_class"],
                                   agree, int(bool(c.get("remote_unknown", False)))))

    def finish_run(self, run_id: int, path_length_m: float, reached_goal: bool, wall_s: float) -> None:
        with self.conn:
            self.conn.execute("UPDATE runs SET status = 'complete', finished = ?, path_length_m = ?, reached_goal = ?,"
                              " wall_s = ? WHERE id = ?", (time.time(), float(path_length_m), int(reached_goal),
                                                          float(wall_s), run_id))

    # -- reading ---------------------------------------------------------------------------------
    def experience(self, run_ids=(), min_confidence: float = 0.0, min_time: float = 1.0, world: str | None = None):
        """[(class label, {metric: value})] of the associated cells of complete runs and of `run_ids`
        that the feet were in for at least `min_time` [s] (a gait cycle: a cell grazed by one
        swing says little): the label is the cell's remote (visual) class where it was seen, else
        its local class; `SEEN_UNKNOWN` where the camera saw it as unknown terrain, for the cells of
        `world` only (the new material of one world is not another's; without `world`, none)."""
        ids = ",".join(str(int(i)) for i in run_ids) or "-1"
        rows = self.conn.execute(
            "SELECT COALESCE(a.remote_class, a.local_class), l.sinkage, l.slip, l.vibration, l.foot_vibration,"
            " l.energy_per_m, l.time_in_cell, COALESCE(a.remote_unknown, 0), r.world"
            " FROM associations a JOIN local_obs l ON l.id = a.local_obs_id JOIN runs r ON r.id = a.run_id"
            f" WHERE (r.status = 'complete' OR r.id IN ({ids}))"
            " AND (COALESCE(a.remote_class, a.local_class) IS NOT NULL OR a.remote_unknown = 1)"
            " AND COALESCE(a.remote_confidence, l.confidence, 0) >= ? AND l.time_in_cell >= ?",
            (float(min_confidence), float(min_time))).fetchall()
        out = []
        for r in rows:
            label = (SEEN_UNKNOWN if r[-1] == world else None) if r[-2] else r[0]
            if label is not None:
                out.append((label, dict(zip(METRIC_COLUMNS, r[1:-2]))))
        return out

    def complete_runs(self, world: str, iartec: bool) -> int:
        """Number of complete runs in `world` with iARTEC on (or off)."""
        return int(self.conn.execute("SELECT COUNT(*) FROM runs WHERE world = ? AND iartec = ? AND status = 'complete'",
                                     (world, int(iartec))).fetchone()[0])

    def counts(self) -> dict:
        return {t: int(self.conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0])
                for t in ("runs", "cells", "remote_obs", "local_obs", "associations")}


def open_store(path) -> Store:
    """Open (creating if absent) the store at `path`; runs left 'running' by a process that is gone
    are marked 'aborted'. StoreError for a file that is not a mission store."""
    p = Path(path)
    if p.exists() and p.is_dir():
        raise StoreError(f"{p}: is a folder, not a store file")
    if not p.parent.exists():
        raise StoreError(f"{p.parent}: folder does not exist")
    try:
        conn = sqlite3.connect(str(p), timeout=30.0)
        conn.execute("PRAGMA foreign_keys = ON")
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if tables and "meta" not in tables:
            conn.close()
            raise StoreError(f"{p}: an SQLite file that is not an iartec mission store")
        old = False
        if "meta" in tables:
            fmt = conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()
            old = bool(fmt) and fmt[0] == OLD_FORMAT
            if not fmt or fmt[0] not in (FORMAT, OLD_FORMAT):
                conn.close()
                raise StoreError(f"{p}: store format {fmt[0] if fmt else 'unknown'!r}, expected {FORMAT!r}")
        conn.execute("PRAGMA journal_mode = WAL")
        with conn:
            if old:
                for table, col in ADDED:
                    conn.execute(f"ALTER TABLE {table} ADD COLUMN {col} INTEGER")
                conn.execute("UPDATE meta SET value = ? WHERE key = 'format'", (FORMAT,))
            conn.executescript(SCHEMA)
            conn.execute("INSERT OR IGNORE INTO meta(key, value) VALUES ('format', ?)", (FORMAT,))
        stale = [r for r in conn.execute("SELECT id, pid FROM runs WHERE status = 'running'") if not _alive(r[1])]
        with conn:
            conn.executemany("UPDATE runs SET status = 'aborted' WHERE id = ?", [(r[0],) for r in stale])
    except sqlite3.DatabaseError as e:
        raise StoreError(f"{p}: not a usable SQLite store ({e})") from None
    return Store(conn, str(p))
