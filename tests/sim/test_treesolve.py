"""sim.treesolve: the mass-matrix solve by the dof tree's block elimination, against numpy's dense
solve on MuJoCo C's mass matrix of the CREX model and on random trees (hypothesis), and its
derivative (blocks.spd_solve's rule with the tree's factor) against jnp.linalg.solve's."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from iartec_jax.sim import blocks, crex, treesolve
from tests.conftest import enable_x64


def _crex_mass(rng):
    model = crex.load_model()
    d = mujoco.MjData(model)
    d.qpos[:3] = [0.2, -0.1, 0.35]
    q = rng.normal(size=4)
    d.qpos[3:7] = q / np.linalg.norm(q)
    d.qpos[7:] = rng.uniform(-1.0, 1.0, model.nq - 7)
    mujoco.mj_forward(model, d)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, M)
    return model, M + model.opt.timestep * np.diag(model.dof_damping)


def test_the_crex_tree_splits_into_its_base_head_and_legs():
    model = crex.load_model()
    lay = treesolve.tree_layout(model.dof_parentid)
    assert lay.trunk == tuple(range(6))                                   # the free joint
    assert lay.groups == ((2, (6,)), (5, (8, 13, 18, 23, 28, 33)))        # the head, six legs
    assert treesolve.tree_layout([-1, 0, 1, 2]) is None                   # a chain: nothing to split
    assert treesolve.tree_layout([-1, 0, 0] + list(range(2, 12))) is None        # an 11-dof branch: over MAX_BLOCK


def test_the_crex_mass_matrix_solve_equals_a_dense_solve():
    rng = np.random.default_rng(0)
    with enable_x64():
        for _ in range(3):
            model, M = _crex_mass(rng)
            lay = treesolve.tree_layout(model.dof_parentid)
            B = rng.normal(size=(4, model.nv))
            x = np.asarray(treesolve.tree_solve(treesolve.tree_factor(jnp.asarray(M), lay), jnp.asarray(B), lay))
            ref = np.linalg.solve(M, B.T).T
            np.testing.assert_allclose(x, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


@st.composite
def trees(draw):
    """A random dof tree in depth-first order (a subtree's dofs contiguous), as MuJoCo numbers them."""
    n = draw(st.integers(3, 12))
    parent = [-1]
    for i in range(1, n):
        # the parent of dof i is on the path from the root to dof i − 1 (depth-first order)
        path, p = [], i - 1
        while p >= 0:
            path.append(p)
            p = parent[p]
        parent.append(draw(st.sampled_from(path + [-1])))
    return parent


@settings(max_examples=15, deadline=None)
@given(trees(), st.integers(0, 2**31 - 1))
def test_random_trees_solve_as_a_dense_solve(parent, seed):
    lay = treesolve.tree_layout(parent)
    n = len(parent)
    if lay is None:
        return
    rng = np.random.default_rng(seed)
    # M = Σ_k v_k v_kᵀ + I with v_k on dof k's ancestors: only ancestor pairs couple
    M = np.eye(n)
    for k in range(n):
        v, p = np.zeros(n), k
        while p >= 0:
            v[p] = rng.normal()
            p = parent[p]
        M += np.outer(v, v)
    b = rng.normal(size=n)
    covered = sorted(list(lay.trunk) + [i for m, starts in lay.groups for s in starts for i in range(s, s + m)])
    assert covered == list(range(n))                                       # every dof in one block
    with enable_x64():
        x = np.asarray(treesolve.tree_solve(treesolve.tree_factor(jnp.asarray(M), lay), jnp.asarray(b), lay))
    np.testing.assert_allclose(x, np.linalg.solve(M, b), rtol=1e-8, atol=1e-10)


def test_the_tree_solve_differentiates_like_a_plain_solve():
    """spd_solve with the tree's factor: jacfwd and jacrev w.r.t. M and b equal jnp.linalg.solve's
    (LU, JAX's own rule), float64, on the CREX mass matrix; a symmetric direction by central FD."""
    rng = np.random.default_rng(1)
    with enable_x64():
        model, M0 = _crex_mass(rng)
        lay = treesolve.tree_layout(model.dof_parentid)
        M, b = jnp.asarray(M0), jnp.asarray(rng.normal(size=model.nv))
        for argnum in (0, 1):
            for jac in (jax.jacfwd, jax.jacrev):
                ours = jax.jit(jac(lambda M, b: blocks.spd_solve(M, b, lay), argnum))(M, b)
                ref = jax.jit(jac(jnp.linalg.solve, argnum))(M, b)
                np.testing.assert_allclose(ours, ref, rtol=1e-8, atol=1e-10 * float(jnp.max(jnp.abs(ref))))
        dM = rng.normal(size=M0.shape) * (M0 != 0)
        dM = jnp.asarray(dM + dM.T)
        eps = 1e-6
        fd = (blocks.spd_solve(M + eps * dM, b, lay) - blocks.spd_solve(M - eps * dM, b, lay)) / (2 * eps)
        _, jv = jax.jvp(lambda M: blocks.spd_solve(M, b, lay), (M,), (dM,))
        np.testing.assert_allclose(jv, fd, rtol=1e-6, atol=1e-9)
