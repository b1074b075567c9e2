import dataclasses
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from iartec_jax.mission import local, store


def _rows(n, t=0.0):
    remote = [dict(cell=(i, 0), xy=(i + 0.5, 0.5), true_class="tile", t=t, confidence=0.5, distribution={"tile": 1.0},
                   **{"class": "tile"}) for i in range(n)]
    obs = [dict(cell=(i, 0), xy=(i + 0.5, 0.5), true_class="tile", local_class="tile", remote_class="tile" if i % 2 else None,
                remote_confidence=0.5 if i % 2 else None,
                obs=local.CellObs(cell=(i, 0), t0=t, t1=t + 2, n_contacts=10, local_confidence=0.9,
                                  metrics=dict(sinkage=0.01, slip=0.0, vibration=5.0 + i, foot_vibration=20.0,
                                               energy_per_m=float("nan"), time_in_cell=2.0))) for i in range(n)]
    return remote, obs


def test_schema_records_and_experience(tmp_path):
    p = tmp_path / "s.sqlite"
    with store.open_store(p) as st:
        rid = st.begin_run("w", "test", True, 0, 0.25, (0.0, 0.0))
        remote, obs = _rows(4)
        st.record(rid, "w", remote=remote, local=obs)
        assert st.counts() == dict(runs=1, cells=4, remote_obs=4, local_obs=4, associations=4)
        exp = st.experience([rid])
        assert len(exp) == 4 and {c for c, _ in exp} == {"tile"}
        assert exp[0][1]["energy_per_m"] is None                 # NaN stored as NULL
        assert st.complete_runs("w", True) == 0
        st.finish_run(rid, 5.0, True, 1.0)
        assert st.complete_runs("w", True) == 1 and st.complete_runs("w", False) == 0
    with store.open_store(p) as st:                               # reused across runs
        assert st.conn.execute("SELECT status FROM runs").fetchone()[0] == "complete"
        assert len(st.experience()) == 4
        agree = st.conn.execute("SELECT agree FROM associations ORDER BY id").fetchall()
        assert [a[0] for a in agree] == [None, 1, None, 1]


def test_not_a_store(tmp_path):
    bad = tmp_path / "x.sqlite"
    bad.write_text("hello")
    with pytest.raises(store.StoreError, match="x.sqlite"):
        store.open_store(bad)
    other = tmp_path / "o.sqlite"
    c = sqlite3.connect(other)
    c.execute("CREATE TABLE t(x)")
    c.close()
    with pytest.raises(store.StoreError, match="not an iartec mission store"):
        store.open_store(other)
    with pytest.raises(store.StoreError, match="folder"):
        store.open_store(tmp_path)


WRITER = """
import sys, time
sys.path.insert(0, {root!r})
from tests.mission.test_store import _rows
from iartec_jax.mission import store
st = store.open_store({path!r})
rid = st.begin_run("w", "kill", True, 0, 0.25, (0.0, 0.0))
print("started", flush=True)
for k in range(100000):
    remote, obs = _rows(20, t=float(k))
    st.record(rid, "w", remote=remote, local=obs)
"""


def test_killed_writer_leaves_a_consistent_store(tmp_path):
    import pathlib

    root = str(pathlib.Path(__file__).resolve().parents[2])
    p = tmp_path / "k.sqlite"
    proc = subprocess.Popen([sys.executable, "-c", WRITER.format(root=root, path=str(p))], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(1.5)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    with store.open_store(p) as st:
        assert st.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n = st.counts()
        assert n["local_obs"] > 0 and n["local_obs"] == n["associations"] == n["remote_obs"]   # whole transactions only
        assert n["local_obs"] % 20 == 0
        assert st.conn.execute("SELECT status FROM runs").fetchone()[0] == "aborted"
        assert st.experience() == []                              # an aborted run is not learned from


V1_SCHEMA = """
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs(id INTEGER PRIMARY KEY, started REAL NOT NULL, finished REAL, status TEXT NOT NULL, pid INTEGER,
  world TEXT NOT NULL, scenario TEXT, iartec INTEGER NOT NULL, seed INTEGER, nav_cell REAL NOT NULL,
  origin_x REAL NOT NULL, origin_y REAL NOT NULL, path_length_m REAL, reached_goal INTEGER, wall_s REAL);
CREATE TABLE cells(id INTEGER PRIMARY KEY, world TEXT NOT NULL, ix INTEGER NOT NULL, iy INTEGER NOT NULL,
  x REAL NOT NULL, y REAL NOT NULL, true_class TEXT, UNIQUE(world, ix, iy));
CREATE TABLE remote_obs(id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL, cell_id INTEGER NOT NULL,
  t REAL NOT NULL, class TEXT NOT NULL, confidence REAL NOT NULL, distribution TEXT NOT NULL);
CREATE TABLE local_obs(id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL, cell_id INTEGER NOT NULL,
  t0 REAL NOT NULL, t1 REAL NOT NULL, n_contacts INTEGER NOT NULL, class TEXT, confidence REAL,
  sinkage REAL, slip REAL, vibration REAL, foot_vibration REAL, energy_per_m REAL, time_in_cell REAL);
CREATE TABLE associations(id INTEGER PRIMARY KEY, run_id INTEGER NOT NULL, cell_id INTEGER NOT NULL,
  local_obs_id INTEGER NOT NULL, remote_class TEXT, remote_confidence REAL, local_class TEXT, agree INTEGER);
INSERT INTO meta VALUES ('format', 'iartec-mission-store/1');
INSERT INTO runs VALUES (1, 0, 1, 'complete', 1, 'w', 'old', 1, 0, 0.25, 0, 0, 3.0, 1, 1.0);
INSERT INTO cells VALUES (1, 'w', 0, 0, 0.5, 0.5, 'tile');
INSERT INTO remote_obs VALUES (1, 1, 1, 0.0, 'tile', 0.5, '{"tile": 1.0}');
INSERT INTO local_obs VALUES (1, 1, 1, 0.0, 2.0, 10, 'tile', 0.9, 0.01, 0.0, 5.0, 20.0, NULL, 2.0);
INSERT INTO associations VALUES (1, 1, 1, 1, 'tile', 0.5, 'tile', 1);
"""


def test_a_format_1_store_is_migrated_and_keeps_its_rows(tmp_path):
    p = tmp_path / "old.sqlite"
    c = sqlite3.connect(p)
    c.executescript(V1_SCHEMA)
    c.close()
    with store.open_store(p) as st:
        assert st.conn.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()[0] == store.FORMAT
        assert st.counts() == dict(runs=1, cells=1, remote_obs=1, local_obs=1, associations=1)
        assert st.conn.execute("SELECT unknown FROM remote_obs").fetchone()[0] is None       # not known then
        assert len(st.experience()) == 1
        rid = st.begin_run("w", "new", True, 1, 0.25, (0.0, 0.0))
        remote, obs = _rows(2)
        remote[1]["unknown"] = True
        obs[0]["remote_unknown"] = True
        obs[1]["obs"] = dataclasses.replace(obs[1]["obs"], unknown=True)
        st.record(rid, "w", remote=remote, local=obs)
    with store.open_store(p) as st:                                   # reopened: format /2, no second migration
        q = lambda sql: [r[0] for r in st.conn.execute(sql).fetchall()]  # noqa: E731
        assert q("SELECT unknown FROM remote_obs ORDER BY id") == [None, 0, 1]
        assert q("SELECT unknown FROM local_obs ORDER BY id") == [None, 0, 1]
        assert q("SELECT remote_unknown FROM associations ORDER BY id") == [None, 1, 0]
    c = sqlite3.connect(p)
    c.execute("UPDATE meta SET value = 'iartec-mission-store/9'")
    c.commit()
    c.close()
    with pytest.raises(store.StoreError, match="store/9"):
        store.open_store(p)


def test_felt_cells_seen_unknown_are_the_new_materials_experience_in_their_world_only(tmp_path):
    with store.open_store(tmp_path / "s.sqlite") as st:
        for world in ("w", "other"):
            rid = st.begin_run(world, "test", True, 0, 0.25, (0.0, 0.0))
            _, obs = _rows(4)
            for o in obs[2:]:
                o["remote_class"], o["remote_confidence"], o["remote_unknown"] = None, None, True
            st.record(rid, world, local=obs)
            st.finish_run(rid, 1.0, True, 1.0)
        labels = lambda **kw: sorted(c for c, _ in st.experience(**kw))  # noqa: E731
        # per world: its two cells seen unknown are the new material's; the other world's are left out
        assert labels(world="w") == [store.SEEN_UNKNOWN] * 2 + ["tile"] * 4
        assert labels() == ["tile"] * 4
