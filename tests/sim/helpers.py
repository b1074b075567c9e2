"""Shared set-up of the simulation tests."""
import mujoco
from mujoco import mjx

from iartec_jax.sim import crex


def standing_mjx(clearance: float = 0.005):
    """(MuJoCo model, mjx.Model, mjx.Data) with the hexapod in its normal posture, feet just above z = 0."""
    m = crex.load_model()
    d = mujoco.MjData(m)
    d.qpos[:] = crex.stand_qpos(m, clearance=clearance)
    mujoco.mj_forward(m, d)
    return m, mjx.put_model(m), mjx.put_data(m, d)
