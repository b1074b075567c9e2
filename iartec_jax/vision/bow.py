"""Bag of visual words (thesis §6.5–6.6): k-means (Alg 1) with k-means++ seeding (Alg 2) in JAX,
word assignment and normalised word histograms.

Pure functions on arrays: descriptors X (n, D), centres (k, D). Randomness only through explicit
`jax.random` keys. Distances are squared Euclidean, computed as ‖x‖² − 2x·c + ‖c‖² (one matrix
product per iteration).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class KMeans(NamedTuple):
    """Fitted vocabulary: centres (k, D), inertia (Σ squared distance to the nearest centre),
    iterations run."""

    centres: jax.Array
    inertia: jax.Array
    n_iter: jax.Array


def sq_distances(X, C):
    """Squared distances (n, k) between rows of X (n, D) and C (k, D), clipped at 0."""
    d = jnp.sum(X * X, 1)[:, None] - 2 * X @ C.T + jnp.sum(C * C, 1)[None, :]
    return jnp.maximum(d, 0.0)


def assign(centres, X):
    """Nearest-centre index (n,) of each row of X: the visual word of each descriptor."""
    return jnp.argmin(sq_distances(jnp.asarray(X, jnp.float32), centres), 1)


@functools.partial(jax.jit, static_argnames=("k", "n_trials"))
def kmeans_pp(key, X, k: int, n_trials: int | None = None):
    """k-means++ seeding (Alg 2): the first centre uniformly at random, every next one drawn with
    probability proportional to the squared distance D² to the nearest centre chosen so far.
    n_trials > 1 draws that many candidates per step and keeps the one that lowers Σ D² most
    ("greedy" k-means++; default 2 + ⌊ln k⌋, as scikit-learn does); n_trials = 1 is Alg 2 as
    written. Returns centres (k, D), rows of X."""
    X = jnp.asarray(X, jnp.float32)
    n = X.shape[0]
    L = int(2 + np.log(k)) if n_trials is None else int(n_trials)
    keys = jax.random.split(key, k)
    i0 = jax.random.randint(keys[0], (), 0, n)
    C = jnp.zeros((k, X.shape[1]), X.dtype).at[0].set(X[i0])
    d2 = jnp.sum((X - X[i0]) ** 2, 1)

    def body(j, c):
        C, d2 = c
        tot = jnp.sum(d2)
        p = jnp.where(tot > 0, d2 / jnp.maximum(tot, 1e-30), 1.0 / n)
        cand = jax.random.choice(keys[j], n, (L,), p=p)                 # (L,) candidate rows
        dc = jnp.minimum(d2[None, :], sq_distances(X[cand], X))          # (L, n) D² with each candidate
        best = jnp.argmin(dc.sum(1))
        return C.at[j].set(X[cand[best]]), dc[best]

    C, _ = jax.lax.fori_loop(1, k, body, (C, d2))
    return C


@functools.partial(jax.jit, static_argnames=("k", "max_iter"))
def kmeans(key, X, k: int, max_iter: int = 100) -> KMeans:
    """Lloyd's k-means (Alg 1) from k-means++ seeds: assign every row of X (n, D) to its nearest
    centre, move each centre to the mean of its rows, until no assignment changes (a fixed point)
    or max_iter. An empty cluster keeps its centre."""
    X = jnp.asarray(X, jnp.float32)
    C0 = kmeans_pp(key, X, k)

    def step(c):
        C, lab_prev, _, it = c
        lab = jnp.argmin(sq_distances(X, C), 1)
        oh = jax.nn.one_hot(lab, k, dtype=X.dtype)                      # (n, k)
        cnt = oh.sum(0)
        Cn = jnp.where(cnt[:, None] > 0, (oh.T @ X) / jnp.maximum(cnt, 1)[:, None], C)
        return Cn, lab, jnp.any(lab != lab_prev), it + 1

    def cond(c):
        return (c[3] < max_iter) & c[2]

    init = (C0, jnp.full(X.shape[0], -1, jnp.int32), jnp.asarray(True), 0)
    C, _, _, it = jax.lax.while_loop(cond, step, init)
    inertia = jnp.sum(jnp.min(sq_distances(X, C), 1))
    return KMeans(C, inertia, it)


def histograms(words, k: int, normalize: bool = True):
    """Word histograms (B, k) of word indices (B, K) per image; L1-normalised by default (§6.6)."""
    h = jax.nn.one_hot(words, k, dtype=jnp.float32).sum(-2)
    return h / jnp.maximum(h.sum(-1, keepdims=True), 1e-12) if normalize else h
