"""Derivative rules for four of MJX's small-vector helpers and one of its tree stages: the same
values, a reverse-mode gradient of the walk about 1.8× faster on CPU.

MJX writes `quat_to_mat`, `matmul_unroll`, `quat_mul` and `rotate` (`mujoco.mjx._src.math`)
entry by entry on unbatched arrays that `vmap` then batches: `quat_to_mat` reads the 16 entries
of the outer product q qᵀ one by one, `matmul_unroll` every a[i, k] and b[k, j], `quat_mul` and
`rotate` every component. Each read is a `slice`, and the transpose of a slice is a `pad` of its
cotangent back to the full array, so reverse mode through the walk's physics step sums hundreds
of padded copies per step (every body's and geom's rotation, every 3×3 product of the inertias).
Profiled on a 2-core x86_64 CPU (each kernel's time mapped to its source line), those pads were
the largest part of the backward pass; with the rules the walk's gradient at batch 64 went from
60 to 33 µs per env-step, the forward unchanged (`benchmarks/sim.py`, `grad_over_forward`).

`smooth.com_vel` (body velocities cvel and the dof derivatives cdof_dot) scans the kinematic tree
level by level, gathering each parent's velocity; its transpose scatters them back. Its rule
(`com_vel_rule`, `stage_rule`) takes the tangent from the same function written as two products
with static 0/1 matrices of the tree (`com_vel_masks`). On the mission cost's gradient (one
walk; programs traced with and without it in one process, timed in turn): −2.4 %, −4.9 % and
−5.3 % in three such A/Bs (two programs without it agreed to 0.5 %), +2.4 % in a fourth. Like
rules for `smooth.rne` (its twin computes the body forces again: +5 %) and
`forward.fwd_actuation` (+8 %) made it slower, so they are left out.

`derivative_rules()` swaps the functions, while MJX's Python is traced, for `jax.custom_jvp`
wrappers: the primal is MJX's own function (so every value, and every walk, is bitwise that of
plain MJX), the tangent the linearisation of a twin that computes the same thing with
transposes that are not pads or scatters: contractions (`einsum` with a constant tensor, `@`)
for the rotation matrix, the products and the tree's velocities, one `split` per vector
(transposed: one concatenate) for the quaternion product and rotation. Forward mode
(`jax.jvp`, `jax.jacfwd`) goes through the same rules and pays a little for them: about 15 %
slower on the walk with 2 tangents. Derivatives agree with MJX's own to float rounding
(tests/sim/test_mjx_rules.py).

The swap is scoped: `with derivative_rules():` sets the attributes of MJX's math and smooth
modules and restores them on exit, so only code traced inside the block sees it
(`rollout.mjx_blocks` traces MJX's kinematics, pose and step inside it). Arguments of other
shapes than the twins are written for keep MJX's own derivative; where MJX's modules or a
function are not found (another mujoco-mjx layout), nothing is swapped and derivatives are
MJX's own.
"""
from __future__ import annotations

import contextlib
import functools

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.sim.blocks import ancestor_dofs

try:                                            # MJX's private math and smooth modules (mujoco-mjx 3.17)
    from mujoco.mjx._src import math as _mjx_math
    from mujoco.mjx._src import smooth as _mjx_smooth
    from mujoco.mjx._src.types import JointType as _JointType
except ImportError:                             # pragma: no cover - another MJX layout: no rules
    _mjx_math = _mjx_smooth = _JointType = None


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


def com_vel_masks(m):
    """Static 0/1 matrices (A (nbody, nv), P (nv, nv)) of MJX's `smooth.com_vel` on model m: body
    b's velocity is cvel_b = Σ_i A_bi cdof_i qvel_i (the dofs of b and its ancestors), and dof j's
    cdof_dot_j = cdof_j crossed (motion) by Σ_i P_ji cdof_i qvel_i (its parent's velocity and the
    dofs of the joints before its own in its body; none for a free joint's translations), in
    MJX's order of accumulation. Raises NotImplementedError for a free joint that shares its body
    (MJX's own loop assumes it does not) and TracerArrayConversionError for a traced model."""
    parent, jadr, jnum = (np.asarray(m.body_parentid), np.asarray(m.body_jntadr), np.asarray(m.body_jntnum))
    jtype, dofadr = np.asarray(m.jnt_type), np.asarray(m.jnt_dofadr)
    A = ancestor_dofs(m).astype(bool)              # cvel_b: the dofs of b and of its ancestors
    P = np.zeros((m.nv, m.nv), bool)
    for b in range(1, m.nbody):
        acc = A[parent[b]].copy()                  # within a body, each joint sees the ones before it
        for j in range(jadr[b], jadr[b] + jnum[b]):
            a, w = dofadr[j], _JointType(jtype[j]).dof_width()
            if jtype[j] == _JointType.FREE:
                if jnum[b] != 1:
                    raise NotImplementedError("a free joint sharing its body")
                acc[a:a + 3] = True                # translations first; their cdof_dot rows are zero
                P[a + 3:a + 6] = acc
                acc[a + 3:a + 6] = True
            else:
                P[a:a + w] = acc
                acc[a:a + w] = True
    return A.astype(np.float64), P.astype(np.float64)


def _cross_rows(a, b):
    a0, a1, a2 = jnp.split(a, 3, axis=-1)
    b0, b1, b2 = jnp.split(b, 3, axis=-1)
    return jnp.concatenate([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def com_vel_twin(A, P, cdof, qvel):
    """(cvel (nbody, 6), cdof_dot (nv, 6)) of MJX's com_vel from cdof (nv, 6) and qvel (nv,) as
    products with `com_vel_masks`' A and P and one motion cross product per dof (MJX scans the
    tree level by level, gathering each parent's velocity; the transposes of those gathers are
    scatter-adds)."""
    X = cdof * qvel[:, None]
    cvel = jnp.asarray(A, X.dtype) @ X
    pre = jnp.asarray(P, X.dtype) @ X
    ang = _cross_rows(pre[:, :3], cdof[:, :3])
    lin = _cross_rows(pre[:, 3:], cdof[:, :3]) + _cross_rows(pre[:, :3], cdof[:, 3:])
    return cvel, jnp.concatenate([ang, lin], axis=1)


def _field(d, key):
    for k in key.split("."):
        d = getattr(d, k)
    return d


def stage_rule(orig, reads, writes, twin_of):
    """MJX's stage `orig(m, d)` (a function of the Data fields `reads`, writing the fields
    `writes`; keys as Data.tree_replace takes them) with the derivative of the twin
    `twin_of(m)(*reads) -> writes`: values MJX's own (orig on a Data whose other fields are zeros,
    so no value of the caller's trace is closed over), tangents the twin's linearisation. Extra
    arguments, a traced model or one the twin does not cover (twin_of raises NotImplementedError
    or TracerArrayConversionError) keep MJX's own derivative."""
    def ruled(m, d, *args, **kw):
        if args or kw:
            return orig(m, d, *args, **kw)
        try:
            twin = twin_of(m)
        except (NotImplementedError, jax.errors.TracerArrayConversionError):
            return orig(m, d)
        leaves, treedef = jax.tree_util.tree_flatten(d)
        proto = [jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)) for x in leaves]

        def primal(*ins):
            blank = jax.tree_util.tree_unflatten(treedef, [jnp.zeros(p.shape, p.dtype) for p in proto])
            out = orig(m, blank.tree_replace(dict(zip(reads, ins))))
            return tuple(_field(out, k) for k in writes)

        f = jax.custom_jvp(primal)

        @f.defjvp
        def f_jvp(primals, tangents):
            return primal(*primals), jax.jvp(twin, primals, tangents)[1]

        return d.tree_replace(dict(zip(writes, f(*(_field(d, k) for k in reads)))))

    ruled = functools.wraps(orig)(ruled)
    ruled.mjx_rule = True
    return ruled


def com_vel_rule(orig):
    """MJX's `smooth.com_vel` with the derivative of `com_vel_twin`."""
    return stage_rule(orig, ("cdof", "qvel"), ("cvel", "cdof_dot"),
                      lambda m: functools.partial(com_vel_twin, *com_vel_masks(m)))


#: (module, name) of an MJX stage → the wrapper that gives it its rule
STAGE_RULES = {("smooth", "com_vel"): com_vel_rule}
_MODULES = {"smooth": _mjx_smooth}


def _swaps():
    """(module, name, ruled function) of every rule whose MJX function is found and not yet ruled."""
    out = []
    rules = [(_mjx_math, n, lambda o, n=n: with_rule(o, *TWINS[n])) for n in TWINS]
    rules += [(_MODULES[mod], name, make) for (mod, name), make in STAGE_RULES.items()]
    for module, name, make in rules:
        orig = getattr(module, name, None)
        if orig is not None and not getattr(orig, "mjx_rule", False):
            out.append((module, name, orig, make))
    return out


@contextlib.contextmanager
def derivative_rules():
    """Within the block, MJX's math functions named in TWINS and its stages named in STAGE_RULES
    carry their rules (nothing is changed where MJX's modules or a function are not found;
    re-entrant: a block inside another, as a nested jit traced from a ruled one, leaves the outer
    block's rules)."""
    if _mjx_math is None:                       # pragma: no cover
        yield
        return
    saved = _swaps()
    try:
        for module, name, orig, make in saved:
            setattr(module, name, make(orig))
        yield
    finally:
        for module, name, orig, _ in saved:
            setattr(module, name, orig)


def traced_with_rules(fn):
    """fn, tracing its body inside `derivative_rules()` (for jax.jit(traced_with_rules(fn)): the
    rules hold while JAX traces fn, and the compiled program keeps them)."""
    @functools.wraps(fn)
    def g(*args, **kw):
        with derivative_rules():
            return fn(*args, **kw)
    return g
