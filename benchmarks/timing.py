"""Timing shared by the benchmark scripts: the functions being compared run in turn within each
round, the best of each kept, so that a slow spell of a shared machine (this one's speed doubles
and halves for seconds to minutes at a time) hits every side of a ratio, not one."""
from __future__ import annotations

import time


def best_of_each(fns, reps: int, warm: bool = True, first: list | None = None) -> list:
    """Best seconds of each no-argument callable over `reps` rounds, run in turn within a round.
    Each callable must wait for its own result (e.g. end in jax.block_until_ready). With `warm`,
    each is called once untimed before the rounds (compilation); the seconds of those first calls
    are appended to `first` when it is a list."""
    if warm:
        for fn in fns:
            t = time.perf_counter()
            fn()
            if first is not None:
                first.append(time.perf_counter() - t)
    ts = [[] for _ in fns]
    for _ in range(reps):
        for k, fn in enumerate(fns):
            t = time.perf_counter()
            fn()
            ts[k].append(time.perf_counter() - t)
    return [min(t) for t in ts]
