"""Gradient-free baselines, run on the same objective as the gradient method, counting rollouts the
same way: CMA-ES (the `cma` package, Hansen's reference implementation) and random search. Each
returns the history [(rollouts so far, best cost so far)] and the best point. In a run of several
processes (`iartec_jax.cluster.join`) each generation's points are dealt out over the processes
(point k to process k mod N) and every process gets every cost, so all follow the same search.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from iartec_jax import cluster


def evaluate(f, X, batch=None) -> list[float]:
    """Costs of the points X (n, d): batch(X) in one call, or f(x) per point — this process's share
    of them when several processes run the search (the others' costs gathered). Non-finite costs
    become 1e30."""
    X = np.asarray(X)
    node = cluster.current()
    if node.processes == 1:
        fs = list(batch(X)) if batch is not None else [f(x) for x in X]
    else:
        mine = cluster.mine(len(X), node)
        part = np.asarray(batch(X[mine]) if batch is not None else [f(X[k]) for k in mine], np.float64)
        own = np.full(len(X), np.nan)
        own[mine] = part
        rows = cluster.gather_rows(own)                       # (processes, n): each point's cost in one row
        fs = list(np.max(np.where(np.isnan(rows), -np.inf, rows), 0))
    return [float(v) if np.isfinite(v) else 1e30 for v in fs]


class SearchResult(NamedTuple):
    """best x, its cost, and history [(rollouts, best cost so far)] after each evaluation."""

    x: np.ndarray
    cost: float
    history: list


def cma_es(f, x0, sigma0: float, budget: int, rollouts_per_eval: int = 1, lo=None, hi=None, seed: int = 0,
           batch=None) -> SearchResult:
    """CMA-ES minimising f(x) (x (d,) → float) from x0 with step sigma0 within [lo, hi], until
    `budget` rollouts are spent. `batch`: optional X (n, d) → costs (n,), one call per generation."""
    import cma

    opts = {"seed": seed + 1, "verbose": -9, "maxfevals": max(budget // rollouts_per_eval, 2)}
    if lo is not None:
        opts["bounds"] = [list(np.broadcast_to(lo, np.shape(x0))), list(np.broadcast_to(hi, np.shape(x0)))]
    es = cma.CMAEvolutionStrategy(np.asarray(x0, np.float64), sigma0, opts)
    hist, best, used = [], (np.inf, np.asarray(x0, np.float64)), 0
    while not es.stop() and used + rollouts_per_eval <= budget:
        X = es.ask()
        X = X[: max(1, (budget - used) // rollouts_per_eval)]
        fs = evaluate(f, X, batch)
        for x, v in zip(X, fs):
            used += rollouts_per_eval
            if v < best[0]:
                best = (v, np.asarray(x))
            hist.append((used, best[0]))
        if len(X) < es.popsize:                 # the budget ran out inside a generation
            break
        es.tell(X, fs)
    return SearchResult(best[1], best[0], hist)


def random_search(f, lo, hi, budget: int, rollouts_per_eval: int = 1, seed: int = 0, batch=None,
                  chunk: int = 16) -> SearchResult:
    """Uniform random samples in [lo, hi] until `budget` rollouts are spent."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    hist, best, used = [], (np.inf, (lo + hi) / 2), 0
    while used + rollouts_per_eval <= budget:
        n = min(chunk, (budget - used) // rollouts_per_eval)
        X = rng.uniform(lo, hi, (n, len(lo)))
        fs = evaluate(f, X, batch)
        for x, v in zip(X, fs):
            used += rollouts_per_eval
            if v < best[0]:
                best = (v, x)
            hist.append((used, best[0]))
    return SearchResult(best[1], best[0], hist)


def rollouts_to_reach(history, target: float):
    """Rollouts a history needed to reach cost ≤ target (None if it never did)."""
    for n, c in history:
        if c <= target:
            return n
    return None
