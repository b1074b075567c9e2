"""Symmetric positive definite solves with the sparsity of a kinematic tree (the walks' damped
mass-matrix solve, `blocks.spd_solve`).

A joint-space inertia matrix couples two dofs only when one is an ancestor of the other. For a
legged robot the dofs split into a trunk (the floating base: every dof with more than one branch
below it, and their ancestors) and branches hanging from it (a head, six legs) that do not couple
to each other: M = [[A, Bᵀ], [B, D]] with D block-diagonal. The solve eliminates the branches
first (Schur complement, no fill-in): per branch D_k = L_k L_kᵀ and W_k = L_k⁻¹ B_k, then
S = A − Σ W_kᵀ W_k = L_S L_Sᵀ; M x = r is then two substitutions per block. The blocks are small,
so the factorisations and substitutions are written out entry by entry (elementwise array
operations, vectorised over branches of one size and any batch; a group of branches that
follow each other is read by strided slices) instead of a dense LAPACK call on the whole
matrix: on a batch of CREX walks (nv = 38: a 6-dof base, a 2-dof head, six 5-dof legs) the
dense factorisation and its layout copies were a third of the step on a 2-core CPU.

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
    """The factor of M for `tree_solve`, as entries: per branch group L[i][j] (j ≤ i; each (…, g),
    one value per branch, leading batch axes allowed) and the rows of W (n rows (…, g, nt)), and
    the trunk's Schur-complement factor L_S[i][j] (each (…))."""

    L: tuple
    W: tuple
    LS: tuple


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


def _chol(A, n):
    """Lower Cholesky factor, entry by entry, of the n × n matrices whose entry (i, j), j ≤ i, is
    A(i, j) (arrays of one shape: any batch and branch axes). Returns L[i][j], j ≤ i."""
    L = [[None] * (i + 1) for i in range(n)]
    for j in range(n):
        d = A(j, j)
        for k in range(j):
            d = d - L[j][k] * L[j][k]
        L[j][j] = jnp.sqrt(d)
        inv = 1.0 / L[j][j]
        for i in range(j + 1, n):
            v = A(i, j)
            for k in range(j):
                v = v - L[i][k] * L[j][k]
            L[i][j] = v * inv
    return tuple(tuple(row) for row in L)


def _forward(L, rows, tail=0):
    """Rows of Y with L Y = B, B given by its rows (arrays with `tail` trailing axes beyond the
    entries' shape)."""
    out = []
    for i, v in enumerate(rows):
        for k in range(i):
            v = v - _bc(L[i][k], tail) * out[k]
        out.append(v / _bc(L[i][i], tail))
    return out


def _backward(L, rows, tail=0):
    """Rows of X with Lᵀ X = Y, Y given by its rows."""
    n = len(rows)
    out = [None] * n
    for i in range(n - 1, -1, -1):
        v = rows[i]
        for k in range(i + 1, n):
            v = v - _bc(L[k][i], tail) * out[k]
        out[i] = v / _bc(L[i][i], tail)
    return out


def _bc(x, tail):
    return x.reshape(x.shape + (1,) * tail)


def _take(x, idx, axis):
    """x at the static indices idx along axis: a slice where they are consecutive, else a gather."""
    idx = np.asarray(idx)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return jax.lax.slice_in_dim(x, int(idx[0]), int(idx[0]) + len(idx), axis=axis)
    return jnp.take(x, idx, axis=axis)


def _consecutive(n, starts) -> bool:
    """Whether a group's branches of n dofs follow each other (the legs): then strided slices read them."""
    return starts == tuple(range(starts[0], starts[0] + len(starts) * n, n))


def _row(x, i, n, starts, axis):
    """Row i of each branch of a group along `axis` (negative), the branches on that axis: a
    strided slice where the branches follow each other, else a gather."""
    if _consecutive(n, starts):
        return jax.lax.slice_in_dim(x, starts[0] + i, starts[-1] + i + 1, stride=n, axis=axis)
    return _take(x, [s + i for s in starts], axis)


def _entry(M, i, j, n, starts):
    """Entry (i, j) of each diagonal block of a group, (…, g): for branches that follow each other
    one strided slice of the flattened matrix (the diagonal blocks sit n(nv + 1) apart)."""
    nv, g = M.shape[-1], len(starts)
    if _consecutive(n, starts):
        flat = M.reshape(M.shape[:-2] + (nv * nv,))
        a = (starts[0] + i) * nv + starts[0] + j
        return jax.lax.slice_in_dim(flat, a, a + (g - 1) * n * (nv + 1) + 1, stride=n * (nv + 1), axis=-1)
    return jnp.stack([M[..., s + i, s + j] for s in starts], -1)


def tree_factor(M, lay: TreeLayout) -> TreeFactor:
    """Factor M (…, nv, nv) (SPD with the sparsity of `lay`'s tree; entries outside it are not read)."""
    Mt = _take(M, lay.trunk, -1)                                       # (…, nv, nt)
    S = _take(Mt, lay.trunk, -2)
    Ls, Ws = [], []
    for n, starts in lay.groups:
        L = _chol(lambda i, j, n=n, starts=starts: _entry(M, i, j, n, starts), n)
        W = _forward(L, [_row(Mt, i, n, starts, -2) for i in range(n)], tail=1)    # rows (…, g, nt)
        for w in W:
            S = S - jnp.sum(w[..., :, :, None] * w[..., :, None, :], axis=-3)
        Ls.append(L)
        Ws.append(tuple(W))
    return TreeFactor(tuple(Ls), tuple(Ws), _chol(lambda i, j: S[..., i, j], len(lay.trunk)))


def tree_solve(fac: TreeFactor, b, lay: TreeLayout):
    """x with M x = b (b (…, nv)) from `tree_factor`'s factor."""
    z = _take(b, lay.trunk, -1)
    ys = []
    for (n, starts), L, W in zip(lay.groups, fac.L, fac.W):
        y = _forward(L, [_row(b, i, n, starts, -1) for i in range(n)])             # rows (…, g)
        for w, yi in zip(W, y):
            z = z - jnp.sum(w * yi[..., None], axis=-2)
        ys.append(y)
    nt = len(lay.trunk)
    xt = jnp.stack(_backward(fac.LS, _forward(fac.LS, [z[..., i] for i in range(nt)])), -1)
    pieces, order = [xt], list(lay.trunk)
    for (n, starts), L, W, y in zip(lay.groups, fac.L, fac.W, ys):
        xb = _backward(L, [yi - jnp.sum(w * xt[..., None, :], -1) for w, yi in zip(W, y)])
        pieces.append(jnp.stack(xb, -1).reshape(xb[0].shape[:-1] + (-1,)))    # (…, g, n) → (…, g·n)
        order += [s + i for s in starts for i in range(n)]
    # back to dof order (the trunk first, then the branches by size: already dof order for a
    # floating base whose branches are listed by size)
    return _take(jnp.concatenate(pieces, -1), np.argsort(order), -1)
