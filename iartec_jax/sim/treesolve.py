"""Symmetric positive definite solves with the sparsity of a kinematic tree (the walks' damped
mass-matrix solve, `blocks.spd_solve`).

A joint-space inertia matrix couples two dofs only when one is an ancestor of the other. For a
legged robot the dofs split into a trunk (the floating base: every dof with more than one branch
below it, and their ancestors) and branches hanging from it (a head, six legs) that do not couple
to each other: M = [[A, Bᵀ], [B, D]] with D block-diagonal. The solve eliminates the branches
first (Schur complement, no fill-in): per branch D_k = L_k L_kᵀ and W_k = L_k⁻¹ B_k, then
S = A − Σ W_kᵀ W_k = L_S L_Sᵀ; M x = r is then two substitutions per block. The blocks are small,
so the factorisations and substitutions are written out entry by entry (elementwise array
operations, vectorised over branches of one size and any batch) instead of a dense LAPACK call
on the whole matrix: on a batch of CREX walks (nv = 38: a 6-dof base, a 2-dof head, six 5-dof
legs) the dense factorisation and its layout copies were a third of the step on a 2-core CPU.

`tree_layout` returns None where the tree gives no such split (a chain, blocks over
`MAX_BLOCK` dofs); callers then solve densely. Pure functions; no units of their own.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

# the largest block (trunk or branch) written out entry by entry (its code grows as n² operations,
# and so does its compilation); trees with larger blocks are solved densely
MAX_BLOCK = 8


class TreeLayout(NamedTuple):
    """Static split of the dofs (hashable): the trunk's dof indices and, per branch size n, the
    first dofs of the branches of that size (each branch is dofs s … s + n − 1)."""

    nv: int
    trunk: tuple
    groups: tuple                # ((n, (s1, s2, …)), …)


class TreeFactor(NamedTuple):
    """The factor of M for `tree_solve`: per branch group L (g, n, n) and W (g, n, nt) (leading
    batch axes allowed), and the trunk's Schur-complement factor L_S (nt, nt)."""

    L: tuple
    W: tuple
    LS: jax.Array


def tree_layout(dof_parentid) -> TreeLayout | None:
    """The trunk/branch split of a dof tree given each dof's parent dof (−1: none), or None where
    it does not pay: no branching, or a block larger than MAX_BLOCK. Requires MuJoCo's depth-first
    dof order (a subtree's dofs are contiguous)."""
    parent = np.asarray(dof_parentid, int)
    nv = len(parent)
    children = [[] for _ in range(nv)]
    for i, p in enumerate(parent):
        if p >= 0:
            children[p].append(i)
    fork = [len(c) > 1 for c in children]
    # trunk: dofs at or above a fork (a dof whose subtree holds a fork)
    trunk = np.zeros(nv, bool)
    for i in range(nv - 1, -1, -1):
        trunk[i] = fork[i] or any(trunk[c] for c in children[i])
    if not trunk.any():
        return None
    heads = [i for i in range(nv) if not trunk[i] and (parent[i] < 0 or trunk[parent[i]])]
    branches = []
    for h in heads:                                  # each a chain (no fork below a non-trunk dof)
        sub = sorted(_subtree(children, h))
        if sub != list(range(h, h + len(sub))):      # not in depth-first order
            return None
        branches.append((h, len(sub)))
    nt = int(trunk.sum())
    if nt > MAX_BLOCK or any(n > MAX_BLOCK for _, n in branches) or not branches:
        return None
    sizes = sorted({n for _, n in branches})
    groups = tuple((n, tuple(h for h, m in branches if m == n)) for n in sizes)
    return TreeLayout(nv, tuple(int(i) for i in np.flatnonzero(trunk)), groups)


def _subtree(children, h):
    out, stack = [], [h]
    while stack:
        i = stack.pop()
        out.append(i)
        stack += children[i]
    return out


def _chol(A):
    """Lower Cholesky factor of A (…, n, n), entry by entry (n small)."""
    n = A.shape[-1]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        d = A[..., j, j]
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        ljj = jnp.sqrt(d)
        inv = 1.0 / ljj
        L[j][j] = ljj
        for i in range(j + 1, n):
            v = A[..., i, j]
            for k in range(j):
                v = v - L[i][k] * L[j][k]
            L[i][j] = v * inv
    zero = jnp.zeros_like(L[0][0])
    return jnp.stack([jnp.stack([L[i][j] if j <= i else zero for j in range(n)], -1) for i in range(n)], -2)


def _forward(L, B):
    """Y with L Y = B for lower L (…, n, n) and B (…, n, m)."""
    n = L.shape[-1]
    rows = []
    for i in range(n):
        v = B[..., i, :]
        for k in range(i):
            v = v - L[..., i, k, None] * rows[k]
        rows.append(v / L[..., i, i, None])
    return jnp.stack(rows, -2)


def _backward(L, Y):
    """X with Lᵀ X = Y for lower L (…, n, n) and Y (…, n, m)."""
    n = L.shape[-1]
    rows = [None] * n
    for i in range(n - 1, -1, -1):
        v = Y[..., i, :]
        for k in range(i + 1, n):
            v = v - L[..., k, i, None] * rows[k]
        rows[i] = v / L[..., i, i, None]
    return jnp.stack(rows, -2)


def _take(x, idx, axis):
    """x at the static indices idx along axis: a slice where they are consecutive, else a gather."""
    idx = np.asarray(idx)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return jax.lax.slice_in_dim(x, int(idx[0]), int(idx[0]) + len(idx), axis=axis)
    return jnp.take(x, idx, axis=axis)


def _rows(x, n, starts, axis):
    """The rows s … s + n − 1 of each branch of a group along `axis` (a negative axis), stacked
    before it: one slice and a reshape where the branches follow each other (the legs), else a
    slice per branch."""
    g = len(starts)
    if starts == tuple(range(starts[0], starts[0] + g * n, n)):
        y = jax.lax.slice_in_dim(x, starts[0], starts[0] + g * n, axis=axis)
        return y.reshape(y.shape[:y.ndim + axis] + (g, n) + y.shape[y.ndim + axis + 1:])
    return jnp.stack([jax.lax.slice_in_dim(x, s, s + n, axis=axis) for s in starts], axis - 1)


def _blocks(M, lay: TreeLayout, n, starts):
    """A group's diagonal blocks D (…, g, n, n) and trunk couplings B (…, g, n, nt) of M (…, nv, nv)."""
    D = jnp.stack([M[..., s:s + n, s:s + n] for s in starts], -3)
    B = _rows(_take(M, lay.trunk, -1), n, starts, -2)
    return D, B


def tree_factor(M, lay: TreeLayout) -> TreeFactor:
    """Factor M (…, nv, nv) (SPD with the sparsity of `lay`'s tree; entries outside it are not read)."""
    S = _take(_take(M, lay.trunk, -2), lay.trunk, -1)
    Ls, Ws = [], []
    for n, starts in lay.groups:
        D, B = _blocks(M, lay, n, starts)
        L = _chol(D)
        W = _forward(L, B)
        S = S - jnp.sum(jnp.swapaxes(W, -1, -2)[..., :, :, None] * W[..., None, :, :], axis=(-4, -2))
        Ls.append(L)
        Ws.append(W)
    return TreeFactor(tuple(Ls), tuple(Ws), _chol(S))


def tree_solve(fac: TreeFactor, b, lay: TreeLayout):
    """x with M x = b (b (…, nv)) from `tree_factor`'s factor."""
    z = _take(b, lay.trunk, -1)
    ys = []
    for (n, starts), L, W in zip(lay.groups, fac.L, fac.W):
        r = _rows(b, n, starts, -1)                                    # (…, g, n)
        y = _forward(L, r[..., None])[..., 0]
        z = z - jnp.sum(W * y[..., None], axis=(-3, -2))
        ys.append(y)
    xt = _backward(fac.LS, _forward(fac.LS, z[..., None]))[..., 0]
    pieces, order = [xt], list(lay.trunk)
    for (n, starts), L, W, y in zip(lay.groups, fac.L, fac.W, ys):
        xb = _backward(L, (y - jnp.sum(W * xt[..., None, None, :], -1))[..., None])[..., 0]
        pieces.append(xb.reshape(xb.shape[:-2] + (-1,)))
        order += [i for s in starts for i in range(s, s + n)]
    # back to dof order (the trunk first, then the branches by size: already dof order for a
    # floating base whose branches are listed by size)
    return _take(jnp.concatenate(pieces, -1), np.argsort(order), -1)
