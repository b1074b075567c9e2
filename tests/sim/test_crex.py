"""The CREX-like MJCF: loads in MuJoCo C, matches Table 3.1, MJX agrees with C under applied forces."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from iartec_jax.sim import blocks, crex
from tests.conftest import enable_x64


@pytest.fixture(scope="module")
def model():
    return crex.load_model()


def test_model_matches_table_3_1(model):
    assert model.nu == 26                                   # 6 legs × 4 joints + 2-DoF head
    assert sum(1 for i in range(model.nu) if model.actuator(i).name.split("_")[0] in crex.LEG_NAMES) == 24
    assert float(np.sum(model.body_mass)) == pytest.approx(27.0, rel=0.05)
    assert model.opt.iterations == 1
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    lims = model.actuator_forcerange[:24]
    assert np.allclose(lims, [-28.0, 28.0])
    # six passive spring joints
    springs = [model.joint(f"{n}_spring") for n in crex.LEG_NAMES]
    assert all(float(j.stiffness[0]) > 0 for j in springs)


def test_each_foot_is_a_body_centred_on_its_contact_sphere(model):
    for b in crex.foot_body_ids(model):
        assert np.allclose(model.body_ipos[b], 0.0)
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b]
        assert len(geoms) == 1 and model.geom_type[geoms[0]] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert np.allclose(model.geom_pos[geoms[0]], 0.0)


def test_foot_wrench_equals_force_at_contact_point(model):
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    b = int(crex.foot_body_ids(model)[2])
    com = d.xipos[b].copy()
    contact = com - np.array([0.0, 0.0, 0.03])
    F = np.array([12.0, -3.0, 80.0])
    w = crex.foot_wrench(F, contact, com)
    q1, q2 = np.zeros(model.nv), np.zeros(model.nv)
    mujoco.mj_applyFT(model, d, w[:3], w[3:], com, b, q1)
    mujoco.mj_applyFT(model, d, F, np.zeros(3), contact, b, q2)
    np.testing.assert_allclose(q1, q2, atol=1e-10)


def test_mjx_matches_mujoco_c_with_applied_foot_forces(model, x64):
    rng = np.random.default_rng(0)
    d = mujoco.MjData(model)
    d.ctrl[:] = rng.uniform(-0.3, 0.3, model.nu)
    feet = crex.foot_body_ids(model)
    xfrc = np.zeros((model.nbody, 6))
    xfrc[feet, :3] = rng.normal(size=(6, 3)) * [5, 5, 40]
    d.xfrc_applied[:] = xfrc
    mx = mjx.put_model(model)
    dx = mjx.put_data(model, d)
    # the walks' step: kinematics first (the soil forces are placed there), the step from them
    step = jax.jit(lambda m, d: blocks.step_from_kinematics(m, mjx.kinematics(m, d)))
    for _ in range(100):
        mujoco.mj_step(model, d)
        dx = step(mx, dx)
    assert np.max(np.abs(np.asarray(dx.qpos) - d.qpos)) <= 1e-5
    assert np.max(np.abs(np.asarray(dx.qvel) - d.qvel)) <= 1e-4


def test_applied_body_wrenches_map_to_joint_forces_as_in_mujoco_c(model):
    """blocks.xfrc_accumulate (the walks' static-mask sum of J_bᵀ w_b) equals MuJoCo C's
    mj_applyFT summed over the bodies, at a random pose with random wrenches on every body, and
    mjx.xfrc_accumulate, in float64."""
    rng = np.random.default_rng(5)
    d = mujoco.MjData(model)
    d.qpos[:3] = [0.3, -0.2, 0.4]
    q = rng.normal(size=4)
    d.qpos[3:7] = q / np.linalg.norm(q)
    d.qpos[7:] = rng.uniform(-1.0, 1.0, model.nq - 7)
    d.xfrc_applied[1:] = rng.normal(size=(model.nbody - 1, 6)) * 10.0
    mujoco.mj_forward(model, d)
    ref = np.zeros(model.nv)
    for b in range(1, model.nbody):
        mujoco.mj_applyFT(model, d, d.xfrc_applied[b, :3], d.xfrc_applied[b, 3:], d.xipos[b], b, ref)
    with enable_x64():
        mx = mjx.put_model(model)
        both = jax.jit(lambda dx: (lambda dx: (blocks.xfrc_accumulate(mx, dx), mjx.xfrc_accumulate(mx, dx)))(
            mjx.com_pos(mx, mjx.kinematics(mx, dx))))
        ours, theirs = (np.asarray(v) for v in both(mjx.put_data(model, d)))
    assert np.abs(ref).max() > 10.0
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-10)
    # a wrench on one foot moves only the dofs of its own chain and the base
    foot = int(crex.foot_body_ids(model)[0])
    anc = blocks.ancestor_dofs(mx)
    chain = {i for i in range(model.nv) if model.dof_bodyid[i] == 1}
    b = foot
    while b > 1:
        chain |= {i for i in range(model.nv) if model.dof_bodyid[i] == b}
        b = int(model.body_parentid[b])
    assert set(np.flatnonzero(anc[foot])) == chain


def test_split_step_only_where_it_equals_mjx_step(model):
    """The walks' split step is taken for the CREX model; a joint limit (a constraint), the implicit
    integrator, contacts on, or Euler without implicit damping take mjx.step itself."""
    assert blocks.split_step_exact(mjx.put_model(model))
    base = crex.crex_mjcf()
    for xml in (base.replace('type="hinge" axis="0 0 1"/>', 'type="hinge" axis="0 0 1" range="-0.1 0.1"/>', 1),
                base.replace('ls_iterations="1"', 'ls_iterations="1" integrator="implicitfast"'),
                base.replace('<flag contact="disable"/>', ''),
                base.replace('<flag contact="disable"/>', '<flag contact="disable" eulerdamp="disable"/>')):
        assert not blocks.split_step_exact(mjx.put_model(mujoco.MjModel.from_xml_string(xml)))


def test_no_constraints(model):
    d = mujoco.MjData(model)
    d.qpos[7:] = np.random.default_rng(1).uniform(-3, 3, model.nq - 7)
    mujoco.mj_forward(model, d)
    assert d.nefc == 0 and not np.any(model.jnt_limited)


def test_the_damped_solve_differentiates_like_a_plain_solve():
    """blocks.spd_solve: its values are the Cholesky solve's; its derivatives (the solve's own rule,
    the factor reused) equal jnp.linalg.solve's (LU, JAX's own rule) in both modes and central
    finite differences, for random SPD matrices in float64."""
    rng = np.random.default_rng(3)
    with enable_x64():
        for n in (3, 12):
            A = rng.normal(size=(n, n))
            M = jnp.asarray(A @ A.T + n * np.eye(n))
            b = jnp.asarray(rng.normal(size=n))
            np.testing.assert_allclose(blocks.spd_solve(M, b), np.linalg.solve(np.asarray(M), np.asarray(b)), rtol=1e-12)
            for jac in (jax.jacrev, jax.jacfwd):
                for arg in (0, 1):
                    ours = jac(blocks.spd_solve, argnums=arg)(M, b)
                    ref = jac(jnp.linalg.solve, argnums=arg)(M, b)
                    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-12)
            dM = jnp.asarray(rng.normal(size=(n, n)))
            dM = dM + dM.T
            eps = 1e-6
            fd = (blocks.spd_solve(M + eps * dM, b) - blocks.spd_solve(M - eps * dM, b)) / (2 * eps)
            _, jv = jax.jvp(blocks.spd_solve, (M, b), (dM, jnp.zeros(n)))
            np.testing.assert_allclose(jv, fd, rtol=1e-6, atol=1e-9)


def test_the_damped_euler_step_equals_mjx_euler_with_its_derivative(model):
    """blocks.damped_euler (the walks' step tail) gives mjx.euler's state (bitwise with the dense
    solve, to float rounding with the tree's), and its
    derivative (forward mode: the mode spd_solve's rule defines; reverse mode is its transpose,
    checked above) w.r.t. the mass matrix, the forces and the velocity equals mjx.euler's, whose
    derivative goes through MJX's own factorisation."""
    mx = mjx.put_model(model)
    d = jax.jit(lambda d: mjx.forward(mx, d))(mjx.put_data(model, mujoco.MjData(model)))
    rng = np.random.default_rng(5)
    M0 = d._impl.M
    dM = jnp.asarray(rng.normal(size=M0.shape), jnp.float32) * 0.01 * jnp.max(jnp.abs(M0))
    tang = (dM + dM.T, jnp.asarray(rng.normal(size=mx.nv), jnp.float32), jnp.asarray(rng.normal(size=mx.nv), jnp.float32))

    def after(euler):
        def f(M, qfrc, qvel):
            e = euler(mx, d.tree_replace({"_impl.M": M}).replace(qfrc_smooth=qfrc, qvel=qvel))
            return jnp.concatenate([e.qpos, e.qvel])
        return jax.jit(lambda: jax.jvp(f, (M0, d.qfrc_smooth + 5.0, d.qvel + 0.1), tang))()

    v1, t1 = after(blocks.damped_euler)
    v2, t2 = after(mjx.euler)
    np.testing.assert_allclose(v1, v2, rtol=1e-6, atol=1e-6)     # the tree's solve: float32 rounding
    assert blocks.mass_layout(mx) is not None
    vd, _ = after(lambda m, d: blocks.damped_euler(m, d, tree=False))  # the dense solve: mjx.euler's bitwise
    np.testing.assert_array_equal(vd, v2)
    np.testing.assert_allclose(t1, t2, rtol=1e-4, atol=1e-4 * float(jnp.max(jnp.abs(t2))))
