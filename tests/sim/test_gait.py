"""Behaviour layer: leg IK against MuJoCo's forward kinematics, stance kinematics, walking on soil."""
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.sim.helpers import standing_mjx
from iartec_jax.sim import blocks, crex, gait
from iartec_jax.soil import soils


@pytest.fixture(scope="module")
def model():
    return crex.load_model()


@given(t=st.floats(0, 3), vx=st.floats(-0.15, 0.15), vy=st.floats(-0.1, 0.1), w=st.floats(-0.3, 0.3),
       name=st.sampled_from(list(gait.GAITS)))
def test_ik_reaches_the_targets_in_mujoco_forward_kinematics(model, t, vx, vy, w, name):
    p = gait.gait_params(name)
    tg = np.asarray(gait.foot_targets(p, t, jnp.array([vx, vy, w])))
    ang = np.asarray(gait.leg_ik(jnp.asarray(tg)))
    d = mujoco.MjData(model)
    d.qpos[2] = 0.5
    for i, leg in enumerate(crex.LEG_NAMES):
        for k, j in enumerate(crex.JOINTS):
            d.qpos[model.jnt_qposadr[model.joint(f"{leg}_{j}").id]] = ang[i, k]
    mujoco.mj_forward(model, d)
    low = d.xpos[crex.foot_body_ids(model)] - d.qpos[:3] - np.array([0, 0, 0.03])
    np.testing.assert_allclose(low, tg, atol=1e-5)


def test_stance_feet_move_against_the_body_motion():
    p = gait.gait_params("wave")
    cmd = jnp.array([0.1, 0.02, 0.2])
    dt = 1e-3
    a, b = gait.foot_targets(p, 0.4, cmd), gait.foot_targets(p, 0.4 + dt, cmd)
    phase = np.mod(0.4 / float(p.cycle) + np.asarray(p.offsets), 1.0)
    stance = (phase < float(p.duty)) & (phase + dt < float(p.duty))
    neutral = np.asarray(gait.foot_targets(p, 0.4, jnp.zeros(3)))   # with no command: the neutral posture
    expect = -(np.array([0.1, 0.02, 0.0]) + 0.2 * np.stack([-neutral[:, 1], neutral[:, 0], 0 * neutral[:, 0]], 1))
    vel = (np.asarray(b) - np.asarray(a)) / dt
    np.testing.assert_allclose(vel[stance, :2], expect[stance, :2], rtol=0.05, atol=2e-3)
    assert np.all(np.asarray(a)[stance, 2] == np.asarray(a)[stance, 2].min())   # stance feet on the ground plane


def test_walks_forward_on_stiff_ground_with_the_default_gait(model):
    model, mx, dx = standing_mjx(0.005)
    p = gait.gait_params()                                   # the default: tripod
    idx = gait.actuator_index(model)
    cmd = jnp.array([0.1, 0.0, 0.0])

    ctrl = gait.command_ctrl(p, cmd, idx)

    soil = soils.get_soil("dry_sand")
    soil = soil.replace(k_phi=soil.k_phi * 200.0)
    _, log = jax.jit(lambda dx: blocks.penalty_rollout(mx, dx, soil, ctrl, 2500,
                                                        feet=tuple(crex.foot_body_ids(model))))(dx)
    xy = np.asarray(log.body_xy)
    speed = (xy[-1, 0] - xy[-1500, 0]) / 3.0
    assert speed >= 0.05 and abs(xy[-1, 1]) < 0.05
    assert float(np.min(log.up_z)) > 0.99 and np.all(np.isfinite(xy))
