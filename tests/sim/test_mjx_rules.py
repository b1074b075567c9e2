"""sim.mjx_rules: MJX's quat_to_mat, matmul_unroll, quat_mul, rotate and its com_vel stage with
derivative rules keep MJX's values bitwise and MJX's own derivatives (forward and reverse) to
float rounding; the swap is scoped; and the walk's pose (MJX kinematics + com_pos, traced with
the rules by rollout.mjx_blocks) has the values of plain MJX and its vector-Jacobian products (the
walk's gradients themselves are checked against finite differences in test_walk.py and tests/tune)."""
import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mujoco import mjx
from mujoco.mjx._src import math as mjx_math

from iartec_jax.sim import mjx_rules, rollout

floats = st.floats(-2.0, 2.0, allow_nan=False, width=32)


def _check_rule(name, args, tangents):
    orig = getattr(mjx_math, name)
    twin, fits = mjx_rules.TWINS[name]
    assert fits(*args)
    ruled = mjx_rules.with_rule(orig, twin, fits)
    # values: bitwise MJX's; the twin computes the same function
    np.testing.assert_array_equal(np.asarray(ruled(*args)), np.asarray(orig(*args)))
    np.testing.assert_allclose(np.asarray(twin(*args)), np.asarray(orig(*args)), rtol=1e-5, atol=1e-5)
    # forward mode
    _, t_ref = jax.jvp(orig, args, tangents)
    _, t = jax.jvp(ruled, args, tangents)
    np.testing.assert_allclose(np.asarray(t), np.asarray(t_ref), rtol=1e-5, atol=1e-5)
    # reverse mode (the transposes the rules are for)
    ct = jnp.cos(jnp.arange(np.size(t_ref), dtype=jnp.float32)).reshape(np.shape(t_ref))
    g_ref = jax.vjp(orig, *args)[1](ct)
    g = jax.vjp(ruled, *args)[1](ct)
    for a, b in zip(g, g_ref):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)


@settings(max_examples=10, deadline=None)   # eager: each example runs op by op
@given(st.lists(floats, min_size=8, max_size=8))
def test_quat_to_mat_rule_keeps_values_and_derivatives(v):
    q, dq = jnp.asarray(v[:4], jnp.float32), jnp.asarray(v[4:], jnp.float32)
    _check_rule("quat_to_mat", (q,), (dq,))


@settings(max_examples=10, deadline=None)   # eager: each example runs op by op
@given(st.sampled_from([(3, 3, 3), (4, 4, 4), (3, 1, 3), (2, 3, 4)]), st.integers(0, 2**31 - 1))
def test_matmul_rule_keeps_values_and_derivatives(shape, seed):
    n, k, m = shape
    r = np.random.default_rng(seed)
    a, b, da, db = (jnp.asarray(r.normal(size=s), jnp.float32) for s in ((n, k), (k, m), (n, k), (k, m)))
    _check_rule("matmul_unroll", (a, b), (da, db))


@settings(max_examples=10, deadline=None)   # eager: each example runs op by op
@given(st.lists(floats, min_size=16, max_size=16))
def test_quaternion_product_and_rotation_rules_keep_values_and_derivatives(v):
    x = jnp.asarray(v, jnp.float32)
    q = x[:4] / jnp.maximum(jnp.linalg.norm(x[:4]), 1e-3)
    _check_rule("quat_mul", (x[:4], x[4:8]), (x[8:12], x[12:]))
    _check_rule("rotate", (x[4:7], q), (x[8:11], x[12:]))


def test_rule_falls_back_to_mjx_where_the_twin_does_not_fit():
    orig = mjx_math.quat_to_mat
    ruled = mjx_rules.with_rule(orig, lambda q: jnp.full((3, 3), jnp.nan), lambda q: False)
    q, dq = jnp.array([0.9, 0.1, -0.3, 0.2]), jnp.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(np.asarray(jax.jvp(ruled, (q,), (dq,))[1]),
                               np.asarray(jax.jvp(orig, (q,), (dq,))[1]), rtol=1e-6)


def test_the_swap_is_scoped_and_undone_on_error():
    before = {n: getattr(mjx_math, n) for n in mjx_rules.TWINS}
    with mjx_rules.derivative_rules():
        inside = {n: getattr(mjx_math, n) for n in before}
        assert all(inside[n] is not before[n] for n in before)
        with mjx_rules.derivative_rules():          # re-entrant: the rules are not wrapped twice
            assert all(getattr(mjx_math, n) is inside[n] for n in before)
        assert all(getattr(mjx_math, n) is inside[n] for n in before)
    assert all(getattr(mjx_math, n) is before[n] for n in before)
    try:
        with mjx_rules.derivative_rules():
            raise RuntimeError("inside")
    except RuntimeError:
        pass
    assert all(getattr(mjx_math, n) is before[n] for n in before)


def test_walk_pose_has_plain_mjx_values_and_reverse_derivatives():
    sim = rollout.make_sim()
    mb = rollout.mjx_blocks(sim)
    mx, d0 = sim.mx, sim.dx0
    r = np.random.default_rng(0)
    dq = jnp.asarray(r.normal(size=d0.qpos.shape) * 0.1, d0.qpos.dtype)
    qpos = d0.qpos + 0.05 * dq
    fields = ("xpos", "xmat", "ximat", "xipos", "subtree_com", "geom_xmat")

    def out(pose):
        def f(q):
            d = pose(d0.replace(qpos=q))
            return jnp.concatenate([jnp.ravel(getattr(d, k)) for k in fields] + [jnp.ravel(d._impl.cinert)])
        return f

    def value_and_vjp(pose):
        @jax.jit
        def f(q, ct):
            y, back = jax.vjp(out(pose), q)
            return y, back(ct)[0]
        return f

    n_out = int(out(mb.pose)(qpos).size)
    ct = jnp.asarray(r.normal(size=n_out), qpos.dtype)
    y_ref, g_ref = value_and_vjp(lambda d: mjx.com_pos(mx, mjx.kinematics(mx, d)))(qpos, ct)
    y, g = value_and_vjp(mb.pose)(qpos, ct)
    np.testing.assert_array_equal(np.asarray(y), np.asarray(y_ref))
    np.testing.assert_allclose(np.asarray(g), np.asarray(g_ref), rtol=1e-4, atol=1e-5 * float(jnp.abs(g_ref).max()))


# a model with every joint type: a free body, a hinge + ball body, a body with two joints (slide
# then hinge), a welded (jointless) body and a hinge below it
_ALL_JOINTS = """
<mujoco>
  <worldbody>
    <body pos="0 0 1"><freejoint/><geom size="0.1" mass="1"/>
      <body pos="0.2 0 0"><joint type="hinge" axis="0 1 0"/><joint type="ball"/><geom size="0.05" mass="0.5"/>
        <body pos="0.1 0.1 0"><joint type="slide" axis="1 0 0"/><joint type="hinge" axis="0 0 1"/>
          <geom size="0.04" mass="0.3"/>
          <body pos="0 0.1 0"><geom size="0.03" mass="0.2"/>
            <body pos="0 0 -0.1"><joint type="hinge" axis="1 0 0"/><geom size="0.02" mass="0.1"/></body>
          </body>
        </body>
      </body>
    </body>
    <body pos="1 0 0.5"><joint type="hinge" axis="0 1 0"/><geom size="0.05" mass="0.4"/></body>
  </worldbody>
</mujoco>
"""


def _com_vel_case(mx):
    """jitted (qpos, qvel, tangents, cotangents) → MJX's com_vel and the ruled one: values, jvp, vjp."""
    from mujoco.mjx._src import smooth

    ruled = mjx_rules.com_vel_rule(smooth.com_vel)
    d0 = mjx.make_data(mx)

    def outs(fn):
        def f(cdof, qvel):
            d = fn(mx, d0.replace(cdof=cdof, qvel=qvel))
            return d.cvel, d.cdof_dot
        return f

    @jax.jit
    def run(qpos, qvel, t_cdof, t_qvel, ct_cvel, ct_dot):
        cdof = mjx.com_pos(mx, mjx.kinematics(mx, d0.replace(qpos=qpos))).cdof
        res = {}
        for key, fn in (("mjx", smooth.com_vel), ("ruled", ruled)):
            y, t = jax.jvp(outs(fn), (cdof, qvel), (t_cdof, t_qvel))
            g = jax.vjp(outs(fn), cdof, qvel)[1]((ct_cvel, ct_dot))
            res[key] = (y, t, g)
        A, P = mjx_rules.com_vel_masks(mx)
        res["twin"] = mjx_rules.com_vel_twin(A, P, cdof, qvel)
        return res
    return run


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_com_vel_rule_keeps_values_and_derivatives(seed):
    import mujoco

    r = np.random.default_rng(seed)
    if not _CASES:
        for mx in (rollout.make_sim().mx, mjx.put_model(mujoco.MjModel.from_xml_string(_ALL_JOINTS))):
            _CASES.append((mx, _com_vel_case(mx)))
    for mx, case in _CASES:
        qpos = np.asarray(mjx.make_data(mx).qpos) + 0.3 * r.normal(size=mx.nq)
        for j in np.flatnonzero(np.asarray(mx.jnt_type) <= 1):        # free and ball: unit quaternions
            a = int(mx.jnt_qposadr[j]) + (3 if int(mx.jnt_type[j]) == 0 else 0)
            qpos[a:a + 4] /= np.linalg.norm(qpos[a:a + 4])
        f = lambda *s: jnp.asarray(r.normal(size=s), jnp.float32)   # noqa: E731
        res = case(jnp.asarray(qpos, jnp.float32), f(mx.nv), f(mx.nv, 6), f(mx.nv), f(mx.nbody, 6), f(mx.nv, 6))
        (y_ref, t_ref, g_ref), (y, t, g) = res["mjx"], res["ruled"]
        for a, b in zip(y, y_ref):                                   # values: bitwise MJX's
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(res["twin"], y_ref):                         # the twin: the same function
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5)
        for a, b in zip(list(t) + list(g), list(t_ref) + list(g_ref)):   # forward and reverse mode
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-5 * max(1.0, float(jnp.abs(b).max())))


_CASES = []                     # (model, its jitted case), built once


def test_stage_rules_are_scoped_and_apply_under_jit():
    from mujoco.mjx._src import smooth

    before = smooth.com_vel
    with mjx_rules.derivative_rules():
        assert smooth.com_vel is not before and smooth.com_vel.mjx_rule
    assert smooth.com_vel is before
    # inside a jit the model is a constant: the rule's masks are built and its custom_jvp is used
    # (not the fallback to MJX's own derivative, which would pass the value checks above too)
    sim = rollout.make_sim()
    ruled = mjx_rules.com_vel_rule(smooth.com_vel)
    text = str(jax.make_jaxpr(jax.jit(lambda d: ruled(sim.mx, d).cvel))(sim.dx0))
    assert "custom_jvp_call" in text
