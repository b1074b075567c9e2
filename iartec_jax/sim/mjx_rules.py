"""Derivative rules for four of MJX's small-vector helpers: the same values, a reverse-mode
gradient of the walk about 1.8× faster on CPU.

MJX writes `quat_to_mat`, `matmul_unroll`, `quat_mul` and `rotate` (`mujoco.mjx._src.math`)
entry by entry on unbatched arrays that `vmap` then batches: `quat_to_mat` reads the 16 entries
of the outer product q qᵀ one by one, `matmul_unroll` every a[i, k] and b[k, j], `quat_mul` and
`rotate` every component. Each read is a `slice`, and the transpose of a slice is a `pad` of its
cotangent back to the full array, so reverse mode through the walk's physics step sums hundreds
of padded copies per step (every body's and geom's rotation, every 3×3 product of the inertias).
Profiled on a 2-core x86_64 CPU (each kernel's time mapped to its source line), those pads were
the largest part of the backward pass; with the rules the walk's gradient at batch 64 went from
60 to 33 µs per env-step, the forward unchanged (`benchmarks/sim.py`, `grad_over_forward`).

`derivative_rules()` swaps the functions, while MJX's Python is traced, for `jax.custom_jvp`
wrappers: the primal is MJX's own function (so every value, and every walk, is bitwise that of
plain MJX), the tangent the linearisation of a twin that computes the same thing with
transposes that are not pads: contractions (`einsum` with a constant tensor, `@`) for the
rotation matrix and the products, one `split` per vector (transposed: one concatenate) for the
quaternion product and rotation. Forward mode (`jax.jvp`, `jax.jacfwd`) goes through the same
rules and pays a little for them: about 15 % slower on the walk with 2 tangents. Derivatives
agree with MJX's own to float rounding (tests/sim/test_mjx_rules.py).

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


def quat_mul(u, v):
    """Hamilton product u·v of (4,) quaternions (w, x, y, z), its components from one `split`
    each (whose transpose is one concatenate, not four pads)."""
    u0, u1, u2, u3 = jnp.split(u, 4)
    v0, v1, v2, v3 = jnp.split(v, 4)
    return jnp.concatenate([u0 * v0 - u1 * v1 - u2 * v2 - u3 * v3,
                            u0 * v1 + u1 * v0 + u2 * v3 - u3 * v2,
                            u0 * v2 - u1 * v3 + u2 * v0 + u3 * v1,
                            u0 * v3 + u1 * v2 - u2 * v1 + u3 * v0])


def _cross(a, b):
    a0, a1, a2 = jnp.split(a, 3)
    b0, b1, b2 = jnp.split(b, 3)
    return jnp.concatenate([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def rotate(vec, quat):
    """A (3,) vector rotated by a (4,) unit quaternion (MJX's formula, components by `split`)."""
    s, u = jnp.split(quat, [1])
    r = 2 * (jnp.dot(u, vec) * u) + (s * s - jnp.dot(u, u)) * vec
    return r + 2 * s * _cross(u, vec)


def _shapes(*want):
    return lambda *args: tuple(tuple(jnp.shape(a)) for a in args) == want


#: name in MJX's math module → (twin, whether the twin is written for the arguments). Those that
#: pay, measured on a 2-core CPU: on the walk's gradient at batch 64, quat_to_mat's rule alone
#: took it from 60 to 43 µs per env-step, matmul_unroll's alone to 40, both to 34, quat_mul's and
#: rotate's then to 33; on the mission cost's gradient (one walk) the last two took 156–160 to
#: 144–145 ms. Twins of motion_cross, quat_mul_axis, axis_angle_to_quat and inert_mul changed
#: nothing in reverse mode and slowed forward mode; they are left out.
TWINS = {
    "quat_to_mat": (quat_to_mat, _shapes((4,))),
    "matmul_unroll": (matmul_unroll, lambda a, b: jnp.ndim(a) == 2 and jnp.ndim(b) == 2 and a.shape[1] == b.shape[0]),
    "quat_mul": (quat_mul, _shapes((4,), (4,))),
    "rotate": (rotate, _shapes((3,), (4,))),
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

    f = functools.wraps(orig)(f)
    f.mjx_rule = True
    return f


@contextlib.contextmanager
def derivative_rules():
    """Within the block, MJX's math functions named in TWINS carry their twins' derivatives
    (nothing is changed where MJX's math module or a function is not found; re-entrant: a block
    inside another, as a nested jit traced from a ruled one, leaves the outer block's rules)."""
    if _mjx_math is None:                       # pragma: no cover
        yield
        return
    saved = {name: getattr(_mjx_math, name) for name in TWINS
             if hasattr(_mjx_math, name) and not getattr(getattr(_mjx_math, name), "mjx_rule", False)}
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
