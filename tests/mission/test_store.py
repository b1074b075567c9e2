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
