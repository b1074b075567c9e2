"""Shared CLI helpers: errors, progress, JSON summary line, figures."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


class CLIError(Exception):
    """A user-facing error: printed as one line, exit status 2, nothing written."""


def check_outputs(**flags) -> None:
    """Check output files before any work (flag name → path, None skipped): a path that is an
    existing folder, or whose folder does not exist, is a CLIError naming the flag."""
    for flag, path in flags.items():
        if path is None:
            continue
        p, name = Path(path), "--" + flag.replace("_", "-")
        if p.is_dir():
            raise CLIError(f"{name} {p}: is a folder (it names a file)")
        if not p.parent.exists():
            raise CLIError(f"{name} {p}: output folder {p.parent} does not exist")


def check_output_folders(**flags) -> None:
    """Check output folders before any work (flag name → path, None skipped): an existing path
    that is not a folder is a CLIError naming the flag."""
    for flag, path in flags.items():
        if path is not None and Path(path).exists() and not Path(path).is_dir():
            raise CLIError(f"--{flag.replace('_', '-')} {path}: is a file (it names a folder)")


def add_cluster_args(p) -> None:
    """--coordinator / --processes / --process-id: run one command over several processes
    (`iartec_jax.cluster`; the environment variables JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES,
    JAX_PROCESS_ID when the flags are left out)."""
    g = p.add_argument_group("several processes (jax.distributed; start the same command once per process)")
    g.add_argument("--coordinator", metavar="HOST:PORT", help="process 0's host and a free port, the same for all")
    g.add_argument("--processes", type=int, metavar="N", help="number of processes (default 1)")
    g.add_argument("--process-id", type=int, metavar="I", help="this process's id, 0 … N−1 (process 0 writes)")


def join_cluster(args):
    """Join the processes of args' --coordinator/--processes/--process-id (a Cluster; one process
    alone when none are given). Call before any JAX computation."""
    import sys

    from iartec_jax import cluster

    try:
        coord, n, pid = cluster.settings(args.coordinator, args.processes, args.process_id)
        if n == 1:
            return cluster.Cluster()
        print(f"process {pid} of {n}: joining at {coord} (waiting up to 300 s for the others)…", file=sys.stderr)
        node = cluster.join(coord, n, pid)
        same = {k: v for k, v in vars(args).items() if k not in ("coordinator", "processes", "process_id", "func")}
        cluster.check_same({"--" + k.replace("_", "-") if k not in ("cmd",) and not k.endswith("_cmd") else k:
                            v if isinstance(v, (int, float, str, bool, type(None))) else str(v) for k, v in same.items()},
                           "arguments")
        return node
    except cluster.ClusterError as e:
        raise CLIError(str(e)) from None


def plural(n: int, word: str, many: str | None = None) -> str:
    """'1 group', '3 groups' (or `many` for an irregular plural)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


class Progress:
    """A one-line progress indicator on stderr: redrawn in place on a terminal, sparse lines
    otherwise. While one step takes long (a compile, a fit), the line keeps counting the seconds
    since the last update (every second on a terminal, every `quiet_s` seconds otherwise), so no
    long stretch is silent."""

    _open: set = set()                 # indicators not yet closed (close_all ends their tickers)

    def __init__(self, label: str, total: int, quiet_s: float = 30.0):
        import threading
        import time

        self.label, self.total = label, max(total, 1)
        self.tty = sys.stderr.isatty()
        self._time, self._lock, self._stop = time, threading.Lock(), threading.Event()
        self._msg, self._since = f"{label}: 0/{self.total}", time.perf_counter()
        self._quiet = quiet_s
        self._thread = threading.Thread(target=self._tick, daemon=True)
        self._thread.start()
        Progress._open.add(self)

    def _write(self, msg: str) -> None:
        if self.tty:
            sys.stderr.write("\r" + msg[:110].ljust(110))
        else:
            sys.stderr.write(msg + "\n")
        sys.stderr.flush()

    def _tick(self) -> None:
        while not self._stop.wait(1.0 if self.tty else self._quiet):
            with self._lock:
                waited = self._time.perf_counter() - self._since
                if waited >= (1.0 if self.tty else self._quiet):
                    self._write(f"{self._msg} … {waited:.0f} s")

    def update(self, i: int, extra: str = "") -> None:
        with self._lock:
            self._msg = f"{self.label}: {i}/{self.total} {extra}".rstrip()
            self._since = self._time.perf_counter()
            self._write(self._msg)

    def close(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join()
        Progress._open.discard(self)
        if self.tty:
            sys.stderr.write("\n")

    @classmethod
    def close_all(cls) -> None:
        """Close every open indicator (the CLI's exit path, whatever the command left open)."""
        for p in list(cls._open):
            p.close()


def _default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def emit_json(summary: dict) -> None:
    """Print the one-line machine-readable summary (always the last line of stdout)."""
    print(json.dumps(summary, default=_default, separators=(",", ":")))


def plot_force_log(path, log, pred, title: str = "", names=None) -> None:
    """Force vs depth (Fig 8.15/8.23 style) and force vs time (Fig 8.25 style) as a PNG: one row per
    log when `log` and `pred` are lists (pred entries may be None), titled by `names`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from iartec_jax.io import atomic_savefig

    logs_, preds = (log, pred) if isinstance(log, list) else ([log], [pred])
    fig, axes = plt.subplots(len(logs_), 2, figsize=(11, 4 * len(logs_)), squeeze=False)
    for k, (lg, pr) in enumerate(zip(logs_, preds)):
        a, b = axes[k]
        depth = -np.asarray(lg["z"]) * 1e3
        a.plot(depth, lg["fz"], "k", lw=0.8, label="fz log")
        b.plot(lg["t"], lg["fz"], "k", lw=0.8, label="fz log")
        b.plot(lg["t"], lg["fx"], "tab:red", lw=0.8, label="fx log")
        if pr is not None:
            a.plot(depth, pr["fz"], "tab:blue", lw=1.2, label="fz predicted")
            b.plot(pr["t"], pr["fz"], "tab:blue", lw=1.2, label="fz predicted")
            b.plot(pr["t"], pr["fx"], "tab:orange", lw=1.2, label="fx predicted")
        a.set_xlabel("depth of lowest point [mm]")
        a.set_ylabel("force [N]")
        b.set_xlabel("time [s]")
        b.set_ylabel("force [N]")
        if names:
            a.set_title(names[k], fontsize=9)
            b.set_title(names[k], fontsize=9)
        for ax in (a, b):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=100)
    plt.close(fig)


def write_png(path, arr) -> None:
    """Write an image array (grey, or BGR as OpenCV holds it) to `path` as PNG, atomically."""
    import cv2

    from iartec_jax.io import atomic_write_bytes

    ok, buf = cv2.imencode(".png", arr)
    if not ok:
        raise CLIError(f"{path}: cannot encode PNG")
    atomic_write_bytes(path, buf.tobytes())
