"""The anti-diagonal (sheared) layout of the planner's sweeps: S[d, i] = A[i, d − i] for a grid A
(H, W) [row, col] (fill outside the grid), so that each row of S is one anti-diagonal. In a
(+row, +col) Gauss–Seidel sweep the cells of one anti-diagonal depend only on the previous one, so a
sweep is one vector update per row of S. The four sweep orientations are the grid flipped; opposite
orientations share one shear (reversed along both axes).
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def shear(A, fill):
    """(H+W−1, H) array S[d, i] = A[i, d−i] (fill outside the grid). Done by copies, not a gather
    (1.6× faster solves): each row padded by H fill values, the flat array re-read with rows one
    shorter, so row i of that (H, W+H−1) view is A[i, k−i], then transposed."""
    H, W = A.shape
    B = jnp.concatenate([A, jnp.full((H, H), fill, A.dtype)], axis=1).reshape(-1)[:H * (W + H - 1)]
    return B.reshape(H, W + H - 1).T


def unshear(S, H, W):
    """Inverse of `shear`: A[i, j] = S[i + j, i]."""
    B = S.T.reshape(-1)
    B = jnp.concatenate([B, jnp.zeros((H,), S.dtype)]).reshape(H, W + H)
    return B[:, :W]


ORIENTATIONS = ((False, False), (True, False), (True, True), (False, True))   # (+,+) (−,+) (−,−) (+,−)


def flip(a, fr, fc):
    """a (H, W) with its rows reversed when fr, its columns when fc (a sweep orientation)."""
    rows = slice(None, None, -1) if fr else slice(None)
    cols = slice(None, None, -1) if fc else slice(None)
    return a[rows, cols]


def oriented_shear(A, fill, orientations=ORIENTATIONS):
    """(H+W−1, K, H): `shear` of A flipped into each orientation's sweep order. Opposite
    orientations are one shear reversed along both axes (flipping A both ways reverses its
    diagonals and their order), so four orientations cost two shears."""
    done, out = {}, []
    for fr, fc in orientations:
        opp = (not fr, not fc)
        if opp in done:
            out.append(done[opp][::-1, ::-1])
        else:
            done[(fr, fc)] = shear(flip(A, fr, fc), fill)
            out.append(done[(fr, fc)])
    return jnp.stack(out, axis=1)


def oriented_unshear_min(S, orientations, H, W):
    """Inverse of `oriented_shear` for the swept diagonals S (D, K, H) of each orientation, back
    in the grid's order, and their cell-wise min (opposite orientations min'ed while sheared)."""
    Ts, used = [], set()
    for k, o in enumerate(orientations):
        if k in used:
            continue
        Sk = S[:, k]
        opp = (not o[0], not o[1])
        if opp in orientations[k + 1:]:
            k2 = orientations.index(opp, k + 1)
            Sk = jnp.minimum(Sk, S[::-1, k2, ::-1])
            used.add(k2)
        Ts.append(flip(unshear(Sk, H, W), *o))
    return functools.reduce(jnp.minimum, Ts)


def diagonal(S, d, fill):
    """Diagonal d (K, H) of sheared arrays S (D, K, H), `fill` where d lies beyond [0, D): the
    sweeps read their neighbours' diagonals by index instead of from shifted copies."""
    D = S.shape[0]
    row = jax.lax.dynamic_index_in_dim(S, jnp.clip(d, 0, D - 1), axis=0, keepdims=False)
    return jnp.where((d >= 0) & (d < D), row, fill)
