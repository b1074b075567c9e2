"""Scale-out with jax.distributed: the launch settings are checked before any work; `iartec sim
batch` over two local processes (two CPU devices each, Gloo collectives) writes what one process
with one device writes: the same walks, index and logs, written once by process 0; `iartec
classify proprio cv` over two processes (the folds dealt out) gives one process's metrics."""
import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from iartec_jax import cluster
from iartec_jax.cli.main import main
from iartec_jax.sim import sensors


def test_settings_from_flags_or_environment():
    assert cluster.settings(environ={}) == (None, 1, 0)
    assert cluster.settings("h:1234", 3, 2, environ={}) == ("h:1234", 3, 2)
    env = dict(JAX_COORDINATOR_ADDRESS="10.0.0.1:999", JAX_NUM_PROCESSES="4", JAX_PROCESS_ID="3")
    assert cluster.settings(environ=env) == ("10.0.0.1:999", 4, 3)
    assert cluster.settings(None, None, 1, environ=env) == ("10.0.0.1:999", 4, 1)      # a flag wins
    assert cluster.settings("[::1]:80", 2, 0, environ={}) == ("[::1]:80", 2, 0)


@pytest.mark.parametrize("args,env,needle", [
    ((None, 2, 0), {}, "--coordinator HOST:PORT is needed"),
    (("h:1", 2, None), {}, "--process-id is needed"),
    (("h:1", 2, 2), {}, "--process-id must be in 0 … 1"),
    (("h:1", 0, 0), {}, "--processes must be at least 1"),
    (("nohost", 2, 0), {}, "HOST:PORT"),
    (("h:70000", 2, 0), {}, "port in 1–65535"),
    ((None, None, None), dict(JAX_COORDINATOR_ADDRESS="h:1", JAX_NUM_PROCESSES="two", JAX_PROCESS_ID="0"),
     "JAX_NUM_PROCESSES: not a whole number"),
])
def test_bad_settings_name_the_setting(args, env, needle):
    with pytest.raises(cluster.ClusterError, match=needle):
        cluster.settings(*args, environ=env)


def test_bad_launch_is_a_clear_cli_error_before_any_work(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["sim", "batch", "--n", "2", "--terrains", "tile", "--seconds", "0.5", "--out", str(out),
                 "--processes", "2", "--process-id", "0"]) == 2
    assert "--coordinator HOST:PORT is needed" in capsys.readouterr().err
    assert not out.exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _log(path):
    rows = [r for r in csv.reader(line for line in open(path) if not line.startswith("#"))]
    return np.asarray([[float(v) for v in r[1:-3]] for r in rows[1:]]), [r[-3:] for r in rows[1:]]


@pytest.mark.slow
def test_sim_batch_over_two_processes_equals_one_process(tmp_path, capsys):
    # the one-process reference has test_sim_cli's arguments, so one of the two compiles is shared
    # through the suite's persistent cache; the two processes shard each chunk over their 4 devices
    args = ["sim", "batch", "--n", "4", "--terrains", "tile,sand", "--seconds", "0.5", "--chunk", "2", "--json"]
    port = _free_port()
    root = Path(__file__).resolve().parents[1]
    # two CPU devices per process: the chunk of 2 is padded to the 4 devices and the padding dropped
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip())
    two = tmp_path / "two"
    procs = _launch([*args, "--out", str(two)], 2, port, root, env)
    one = tmp_path / "one"
    assert main([*args, "--out", str(one)]) == 0
    ref = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (so, se) in zip(procs, outs):
        assert p.returncode == 0, se[-3000:]
    lines = [json.loads(so.strip().splitlines()[-1]) for so, _ in outs]
    assert [(s["process_id"], s["processes"], s["n_walks"], s["devices"]) for s in lines] == [(0, 2, 4, 4), (1, 2, 4, 4)]
    assert lines[0]["speed_m_s"] == lines[1]["speed_m_s"]            # every process has every walk
    for t in ("tile", "sand"):
        assert lines[0]["speed_m_s"][t] == pytest.approx(ref["speed_m_s"][t], rel=1e-4)
    idx = [list(csv.DictReader((d / "index.csv").open())) for d in (one, two)]
    assert [r["file"] for r in idx[0]] == [r["file"] for r in idx[1]]
    for a, b in zip(*idx):
        for k in ("distance_m", "mean_sinkage_m", "cost_of_transport"):
            assert float(b[k]) == pytest.approx(float(a[k]), rel=1e-3, abs=1e-6), (a["file"], k)
    files = sorted(p.relative_to(two) for p in two.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(one) for p in one.rglob("*") if p.is_file())      # written once, no extras
    for r in idx[0]:
        (ca, la), (cb, lb) = _log(one / r["file"]), _log(two / r["file"])
        assert la == lb and ca.shape == cb.shape
        # float32 rounding differs between the sharded and the one-device programs; stiff tile
        # contact amplifies it in the forces: channel by channel to 1 % or one noise sigma
        assert (np.abs(cb - ca) / (sensors.SIGMAS + 0.01 * np.abs(ca))).max() < 1.0, r["file"]


def _launch(argv, n, port, root, env):
    return [subprocess.Popen([sys.executable, "-m", "iartec_jax.cli.main", *argv, "--coordinator", f"127.0.0.1:{port}",
                              "--processes", str(n), "--process-id", str(i)],
                             env=env, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for i in range(n)]


def test_cv_folds_over_two_processes_equal_one_process(tmp_path, capsys):
    from tests.classify.helpers import small_chain_dataset

    data, spec = small_chain_dataset(tmp_path)
    argv = ["classify", "proprio", "cv", str(data), "--spec", str(spec), "--json"]
    root = Path(__file__).resolve().parents[1]
    procs = _launch([*argv, "--out", str(tmp_path / "two")], 2, _free_port(), root, dict(os.environ, JAX_PLATFORMS="cpu"))
    assert main([*argv, "--out", str(tmp_path / "one")]) == 0
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_, se) in zip(procs, outs):
        assert p.returncode == 0, se[-3000:]
    lines = [json.loads(so.strip().splitlines()[-1]) for so, _ in outs]
    one = json.loads((tmp_path / "one" / "metrics.json").read_text())
    two = json.loads((tmp_path / "two" / "metrics.json").read_text())
    for k in ("accuracy", "window_accuracy", "confusion", "fold_accuracy", "params", "n_windows"):
        assert two[k] == one[k], k
        assert lines[1][k] == lines[0][k] if k in lines[0] else True
    assert [s["process_id"] for s in lines] == [0, 1] and len(one["fold_accuracy"]) >= 2
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == ["confusion.png", "metrics.json"]


SEARCH = r"""
import json, sys
import numpy as np
from iartec_jax import cluster
node = cluster.join(sys.argv[1], 2, int(sys.argv[2])) if len(sys.argv) > 1 else cluster.Cluster()
from iartec_jax.tune import search
calls = []
def f(x):
    calls.append(1)
    return float(np.sum((x - np.array([0.3, -0.2, 0.5])) ** 2) + 0.1 * np.sin(7 * x[0]))
cm = search.cma_es(f, np.zeros(3), 0.5, 60, lo=-1.0, hi=1.0, seed=3)
rs = search.random_search(f, -np.ones(3), np.ones(3), 40, seed=3)
print(json.dumps(dict(cm=[cm.cost, list(cm.x), cm.history], rs=[rs.cost, list(rs.x), rs.history], calls=len(calls))))
"""


def test_searches_over_two_processes_follow_one_process():
    """CMA-ES and random search with their points dealt over 2 processes: every process gets every
    cost, so both follow the one-process search exactly, each evaluating about half the points."""
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    run = lambda *a: subprocess.Popen([sys.executable, "-c", SEARCH, *a], env=env, cwd=root,  # noqa: E731
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    port = _free_port()
    procs = [run(f"127.0.0.1:{port}", str(i)) for i in (0, 1)] + [run()]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, se) in zip(procs, outs):
        assert p.returncode == 0, se[-3000:]
    two0, two1, one = (json.loads(so.strip().splitlines()[-1]) for so, _ in outs)
    assert two0["cm"] == one["cm"] and two1["cm"] == one["cm"]
    assert two0["rs"] == one["rs"] and two1["rs"] == one["rs"]
    assert two0["calls"] + two1["calls"] == one["calls"] and min(two0["calls"], two1["calls"]) >= 0.4 * one["calls"]


def test_processes_started_with_other_arguments_stop_with_a_clear_error(tmp_path):
    """Two processes of one run given different --n: both exit 2 naming the argument, nothing written."""
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "ds"
    port = _free_port()
    procs = [subprocess.Popen([sys.executable, "-m", "iartec_jax.cli.main", "sim", "batch", "--n", n, "--terrains", "tile",
                               "--seconds", "0.4", "--out", str(out), "--coordinator", f"127.0.0.1:{port}",
                               "--processes", "2", "--process-id", str(i)],
                              env=dict(os.environ, JAX_PLATFORMS="cpu"), cwd=root, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i, n in ((0, "4"), (1, "3"))]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 2, err[-2000:]
        last = [ln for ln in err.strip().splitlines() if ln.strip()][-1]
        assert last == "iartec: error: process 1 was started with other arguments than process 0: --n = 3 there, 4 on process 0"
    assert not out.exists()
