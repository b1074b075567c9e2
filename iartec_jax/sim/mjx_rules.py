"""Derivative rules for two of MJX's small-matrix helpers: the same values, a reverse-mode
gradient of the walk about 1.8× faster on CPU.

MJX writes `quat_to_mat` and `matmul_unroll` (`mujoco.mjx._src.math`) entry by entry on unbatched
arrays that `vmap` then batches: `quat_to_mat` reads the 16 entries of the outer product q qᵀ one
by one, `matmul_unroll` every a[i, k] and b[k, j]. Each read is a `slice`, and the transpose of
a slice is a `pad` of its cotangent back to the full array, so reverse mode through the walk's
physics step sums hundreds of padded copies per step (every body's and geom's rotation, every
3×3 product). Profiled on a 2-core x86_64 CPU, those pads were the largest part of the backward
pass; with the rules the walk's gradient at batch 64 went from 60 to 34 µs per env-step, the
forward unchanged (`benchmarks/sim.py`, `grad_over_forward`).

`derivative_rules()` swaps the two functions, while MJX's Python is traced, for `jax.custom_jvp`
wrappers: the primal is MJX's own function (so every value, and every walk, is bitwise that of
plain MJX), the tangent the linearisation of a twin that computes the same thing as contractions
(`einsum` with a constant tensor, `@`), whose transposes are contractions as well. Forward mode
(`jax.jvp`, `jax.jacfwd`) goes through the same rule and pays for it: about 12 % slower on the
walk with 2 tangents. Derivatives agree with MJX's own to float rounding
(tests/sim/test_mjx_rules.py).

The swap is scoped: `with derivative_rules():` sets the attributes of MJX's math module and
restores them on exit, so only code traced inside the block sees it (`rollout.mjx_blocks` traces
MJX's kinematics, pose and step inside it). Arguments of other shapes than the twins are
written for keep MJX's own derivative; where MJX's math module or a function is not found (another
mujoco-mjx layout), nothing is swapped and derivatives are MJX's own.
"""
from __future__ import annotations

import contextlib
import functools

import jax
import jax.numpy as jnp
import numpy as np

try:                                            # MJX's private math module (mujoco-mjx 3.17)
    from mujoco.mjx._src import math as _mjx_math
except ImportError:                             # pragma: no cover - another MJX layout: no rules
    _mjx_math = None


def _rotation_tensor() -> np.ndarray:
    """C (3, 3, 4, 4) with R(q)_ab = Σ_jk C_abjk q_j q_k: MJX's quat_to_mat read off its outer
    product q qᵀ (R_00 = q0² + q1² − q2² − q3², R_01 = 2(q1q2 − q0q3), …)."""
    terms = {(0, 0): [(0, 0, 1), (1, 1, 1), (2, 2, -1), (3, 3, -1)], (0, 1): [(1, 2, 2), (0, 3, -2)],
             (0, 2): [(1, 3, 2), (0, 2, 2)], (1, 0): [(1, 2, 2), (0, 3, 2)],
             (1, 1): [(0, 0, 1), (1, 1, -1), (2, 2, 1), (3, 3, -1)], (1, 2): [(2, 3, 2), (0, 1, -2)],
             (2, 0): [(1, 3, 2), (0, 2, -2)], (2, 1): [(2, 3, 2), (0, 1, 2)],
             (2, 2): [(0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, 1)]}
    C = np.zeros((3, 3, 4, 4))
    for (a, b), entries in terms.items():
        for j, k, c in entries:
            C[a, b, j, k] = c
    return C


ROTATION_TENSOR = _rotation_tensor()


def quat_to_mat(q):
    """The (3, 3) rotation matrix of a (4,) quaternion (not normalised, as MJX's), as one
    contraction with ROTATION_TENSOR (its linearisation and transpose are contractions too)."""
    return jnp.einsum("abjk,j,k->ab", jnp.asarray(ROTATION_TENSOR, q.dtype), q, q)


def matmul_unroll(a, b):
    """a @ b for small 2-D matrices (a dot product, whose transposes are dot products)."""
    return a @ b


def _shapes(*want):
    return lambda *args: tuple(tuple(jnp.shape(a)) for a in args) == want


#: name in MJX's math module → (twin, whether the twin is written for the arguments). Only the
#: two that pay: on the walk's gradient (batch 64, 2-core CPU) quat_to_mat's rule took it from
#: 60 to 43 µs per env-step and matmul_unroll's to 40, both 34; twins of quat_mul, rotate,
#: motion_cross and axis_angle_to_quat changed nothing in reverse mode and slowed forward mode.
TWINS = {
    "quat_to_mat": (quat_to_mat, _shapes((4,))),
    "matmul_unroll": (matmul_unroll, lambda a, b: jnp.ndim(a) == 2 and jnp.ndim(b) == 2 and a.shape[1] == b.shape[0]),
}


def with_rule(orig, twin, fits):
    """`orig` with its derivative taken from `twin` (the same function written otherwise): values
    those of `orig`, tangents the linearisation of `twin` where `fits(*args)`, else of `orig`."""
    @jax.custom_jvp
    def f(*args):
        return orig(*args)

    @f.defjvp
    def f_jvp(primals, tangents):
        lin = twin if fits(*primals) else orig
        return orig(*primals), jax.jvp(lin, primals, tangents)[1]

    return functools.wraps(orig)(f)


@contextlib.contextmanager
def derivative_rules():
    """Within the block, MJX's math functions named in TWINS carry their twins' derivatives
    (nothing is changed where MJX's math module or a function is not found)."""
    if _mjx_math is None:                       # pragma: no cover
        yield
        return
    saved = {name: getattr(_mjx_math, name) for name in TWINS if hasattr(_mjx_math, name)}
    try:
        for name, orig in saved.items():
            twin, fits = TWINS[name]
            setattr(_mjx_math, name, with_rule(orig, twin, fits))
        yield
    finally:
        for name, orig in saved.items():
            setattr(_mjx_math, name, orig)


def traced_with_rules(fn):
    """fn, tracing its body inside `derivative_rules()` (for jax.jit(traced_with_rules(fn)): the
    rules hold while JAX traces fn, and the compiled program keeps them)."""
    @functools.wraps(fn)
    def g(*args, **kw):
        with derivative_rules():
            return fn(*args, **kw)
    return g
