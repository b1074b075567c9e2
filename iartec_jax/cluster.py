"""Scale-out past one machine with `jax.distributed`: several processes (on one host or many) run
one program together, each on its own devices, and a batch sharded over all their devices is
computed once.

Launch: start the same command once per process, each with the coordinator's address (process
0's host and a free port), the process count and its own id — as `iartec … --coordinator
HOST:PORT --processes N --process-id I`, or through the environment variables
`JAX_COORDINATOR_ADDRESS`, `JAX_NUM_PROCESSES` and `JAX_PROCESS_ID` (the flags win). On CPUs the
processes exchange results with Gloo collectives (jaxlib's own). `join` must run before the
process does any JAX computation. Only process 0 writes files (`Cluster.writer`); every process
gets the whole batch's results (`gather`). Work that is not one sharded program (cross-validation
folds) is dealt out by `mine` and its results exchanged with `gather_rows` / `gather_json`.
"""
from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass

import jax
import numpy as np


class ClusterError(ValueError):
    """A launch setting that cannot work (named in the message)."""


@dataclass(frozen=True)
class Cluster:
    """Where this process stands: its id (0 … processes − 1) and the process count."""

    process_id: int = 0
    processes: int = 1

    @property
    def writer(self) -> bool:
        """Whether this process writes the shared outputs (process 0)."""
        return self.process_id == 0


def settings(coordinator: str | None = None, processes: int | None = None, process_id: int | None = None,
             environ=None) -> tuple[str | None, int, int]:
    """(coordinator, processes, process id) from the arguments, else from the environment variables
    JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES / JAX_PROCESS_ID; checked (ClusterError naming the
    setting): HOST:PORT with a port in 1–65535, processes ≥ 1, 0 ≤ id < processes, and a coordinator
    whenever processes > 1. No settings at all: (None, 1, 0), one process."""
    env = os.environ if environ is None else environ

    def num(value, flag, var):
        if value is None:
            value = env.get(var)
            if value is None or value == "":
                return None
            flag = var
        try:
            return int(value)
        except (TypeError, ValueError):
            raise ClusterError(f"{flag}: not a whole number ({value!r})") from None

    coord = coordinator if coordinator is not None else (env.get("JAX_COORDINATOR_ADDRESS") or None)
    n = num(processes, "--processes", "JAX_NUM_PROCESSES")
    pid = num(process_id, "--process-id", "JAX_PROCESS_ID")
    if coord is None and n in (None, 1) and pid in (None, 0):
        return None, 1, 0
    n = 1 if n is None else n
    if n < 1:
        raise ClusterError(f"--processes must be at least 1, got {n}")
    if pid is None:
        raise ClusterError("--process-id is needed with --processes/--coordinator (0 … processes − 1)")
    if not 0 <= pid < n:
        raise ClusterError(f"--process-id must be in 0 … {n - 1}, got {pid}")
    if coord is None:
        raise ClusterError(f"--coordinator HOST:PORT is needed for {n} processes (process 0's address)")
    m = re.fullmatch(r"(\[[0-9a-fA-F:.]+\]|[^:\s]+):(\d+)", coord)
    if not m or not 1 <= int(m.group(2)) <= 65535:
        raise ClusterError(f"--coordinator must be HOST:PORT with a port in 1–65535, got {coord!r}")
    return coord, n, pid


def join(coordinator: str | None = None, processes: int | None = None, process_id: int | None = None,
         timeout_s: int = 300) -> Cluster:
    """Join the run's processes (see `settings` for where the values come from); one process
    alone joins nothing. Waits up to `timeout_s` [s] for the others."""
    coord, n, pid = settings(coordinator, processes, process_id)
    if n == 1:
        return Cluster()
    if jax.distributed.is_initialized():
        if (jax.process_count(), jax.process_index()) != (n, pid):
            raise ClusterError(f"already joined as process {jax.process_index()} of {jax.process_count()}")
        return Cluster(pid, n)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(coordinator_address=coord, num_processes=n, process_id=pid,
                                   initialization_timeout=int(timeout_s), heartbeat_timeout_seconds=30,
                                   shutdown_timeout_seconds=30)
    except RuntimeError as e:
        raise ClusterError(f"could not join {n} processes at {coord} as process {pid}: "
                           f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    return Cluster(pid, n)


def gather(tree):
    """The whole of a (possibly sharded over several processes) pytree of arrays, as numpy on every
    process."""
    if jax.process_count() == 1:
        return jax.tree_util.tree_map(np.asarray, tree)
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


def current() -> Cluster:
    """This process's place in the run it has joined (one process if none)."""
    return Cluster(jax.process_index(), jax.process_count())


def mine(n: int, node: Cluster | None = None) -> list[int]:
    """The items 0 … n−1 this process takes: those ≡ its id modulo the process count."""
    node = current() if node is None else node
    return [k for k in range(n) if k % node.processes == node.process_id]


def gather_rows(x) -> np.ndarray:
    """Every process's array x (the same shape and dtype on each), stacked: (processes, …) numpy,
    bit for bit (sent as bytes, so float64 and int64 stay so without JAX's 64-bit mode)."""
    x = np.ascontiguousarray(x)
    if jax.process_count() == 1:
        return x[None]
    from jax.experimental import multihost_utils

    raw = np.asarray(multihost_utils.process_allgather(x.reshape(-1).view(np.uint8), tiled=False))
    return np.ascontiguousarray(raw).view(x.dtype).reshape((raw.shape[0],) + x.shape)


def gather_json(obj) -> list:
    """Every process's JSON-able value (numpy scalars become numbers), in process order."""
    if jax.process_count() == 1:
        return [obj]
    raw = np.frombuffer(json.dumps(obj, default=lambda o: o.item() if hasattr(o, "item") else str(o)).encode(), np.uint8)
    size = int(gather_rows(np.asarray([raw.size], np.int64)).max())
    rows = gather_rows(np.pad(raw, (0, size - raw.size)))
    return [json.loads(bytes(r).rstrip(b"\0").decode()) for r in rows]


def check_same(settings_: dict, what: str = "settings") -> None:
    """Raise ClusterError on every process unless all processes were given the same `settings_`
    (a JSON-able dict: the command's arguments), naming the first that differs."""
    rows = gather_json(settings_)
    for i, r in enumerate(rows):
        if r != rows[0]:
            k = next(k for k in sorted(set(r) | set(rows[0])) if r.get(k) != rows[0].get(k))
            raise ClusterError(f"process {i} was started with other {what} than process 0: "
                               f"{k} = {r.get(k)!r} there, {rows[0].get(k)!r} on process 0")
