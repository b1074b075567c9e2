"""Building blocks of the soil-coupled MJX rollouts: a fixed control (or a function of time) and
one soil, with the feet meeting the ground only through soil forces applied to the foot bodies,
the soil state carried through the scan. `penalty_rollout`: the spherical-foot Bekker model per foot
(soil.penalty, Eq 4.15–4.20); `ptp_rollout`: the six feet on one shared PTP particle bed (soil.ptp).
The walk API on terrain worlds (sim.rollout.rollout) uses `ptp_feet_step` for its PTP contact.
Units: m, s, N, rad.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from iartec_jax.sim import treesolve
from iartec_jax.sim.crex import foot_wrench
from iartec_jax.soil.bekker import BekkerSoil
from iartec_jax.soil.penalty import PenaltyState, penalty_step


class StandLog(NamedTuple):
    """Per-step log: body height [m] (T,), body position x, y [m] (T, 2), body up-axis z component
    (T,), foot sinkage [m] (T, 6),
    foot forces [N] (T, 6, 3)."""

    body_z: jax.Array
    body_xy: jax.Array
    up_z: jax.Array
    sinkage: jax.Array
    foot_force: jax.Array


def split_step_exact(mx: mjx.Model) -> bool:
    """Whether `step_from_kinematics` equals mjx.step for this model: Euler integration and nothing
    that builds constraints, tendons or MuJoCo sensors (the CREX model: contacts disabled, no joint
    limits, the ground acting only through applied forces)."""
    try:
        flags = int(mx.opt.disableflags)
        return (int(mx.opt.integrator) == int(mjx.IntegratorType.EULER) and bool(flags & int(mjx.DisableBit.CONTACT))
                and not flags & int(mjx.DisableBit.EULERDAMP)          # euler then solves for qacc itself
                and mx.ntendon == 0 and mx.neq == 0 and mx.nsensor == 0
                and not np.any(np.asarray(mx.jnt_limited)) and not np.any(np.asarray(mx.dof_frictionloss) > 0))
    except jax.errors.TracerArrayConversionError:       # a traced model: take the full step
        return False


def step_from_kinematics(mx: mjx.Model, d: mjx.Data) -> mjx.Data:
    """mjx.step on data `d` whose kinematics (xpos, xmat, xipos …) are already those of its qpos
    (`mjx.kinematics` computed them to place the soil forces): the step without computing them
    again, and without the undamped mass-matrix factorisation and solve whose acceleration the
    Euler integrator's implicit damping replaces, and with the applied body wrenches summed by
    `xfrc_accumulate` (a static tree mask instead of MJX's per-body Jacobians). qpos, qvel and
    every field the walks read are those of mjx.step to float rounding (d.qacc holds the damped
    acceleration, the camera frames, unused by the walks, keep their previous values), and its
    derivatives go through the damped solve by `spd_solve`'s rule; a model with constraints,
    tendons, sensors, another integrator or Euler without implicit damping takes mjx.step itself.
    Checked against MuJoCo C in tests/sim/test_crex.py."""
    if not split_step_exact(mx):
        return mjx.step(mx, d)
    d = mjx.com_pos(mx, d)
    d = mjx.crb(mx, d)
    d = mjx.transmission(mx, d)
    d = mjx.fwd_velocity(mx, d)
    d = mjx.fwd_actuation(mx, d)
    d = d.replace(qfrc_smooth=d.qfrc_passive - d.qfrc_bias + d.qfrc_actuator + d.qfrc_applied
                  + xfrc_accumulate(mx, d))
    return damped_euler(mx, d)


def ancestor_dofs(mx: mjx.Model) -> np.ndarray:
    """(nbody, nv) 0/1 matrix, static: whether dof i moves body b (its body is b or an ancestor)."""
    parent, dof_body = np.asarray(mx.body_parentid), np.asarray(mx.dof_bodyid)
    anc = np.eye(mx.nbody, dtype=bool)
    for b in range(1, mx.nbody):                     # parents precede children in MuJoCo's body order
        anc[b] |= anc[parent[b]]
    return anc[:, dof_body].astype(np.float32)


def xfrc_accumulate(mx: mjx.Model, d: mjx.Data) -> jax.Array:
    """Generalised force (nv,) of d.xfrc_applied (force [N] and torque [N·m] at each body's centre
    of mass): Σ_b J_bᵀ w_b, as mjx.xfrc_accumulate. MJX builds each body's Jacobian (nv, 3) from a
    traced one-hot mask pushed down the tree, for every body; here the mask is the static
    `ancestor_dofs` and the sum is taken per dof first, J_bᵀ f = Σ (cdof_lin · f + cdof_ang ·
    (o × f)), o the point's offset from its tree's centre of mass: two small matrix products
    instead of nbody Jacobians (a quarter of a batched walk step's time on CPU, benchmarks/sim.py)."""
    anc = jnp.asarray(ancestor_dofs(mx), d.qpos.dtype)
    f, tq = d.xfrc_applied[:, :3], d.xfrc_applied[:, 3:]
    off = d.xipos - d.subtree_com[np.asarray(mx.body_rootid)]
    F = anc.T @ f                                    # (nv, 3) force on the bodies each dof moves
    T = anc.T @ (jnp.cross(off, f) + tq)             # (nv, 3) their moment about the tree's COM
    return jnp.sum(d.cdof[:, 3:] * F, axis=1) + jnp.sum(d.cdof[:, :3] * T, axis=1)


def damped_euler(mx: mjx.Model, d: mjx.Data, tree: bool = True) -> mjx.Data:
    """mjx.euler (semi-implicit Euler with implicit joint damping) with the damped solve by
    `spd_solve`: the same values (bitwise with `tree` False, the dense solve; to float rounding
    with the tree's block elimination where the model has one), a cheaper derivative. d.qacc
    holds the damped acceleration."""
    M = d._impl.M
    if M.shape[-2:] != (mx.nv, mx.nv) or mx.opt.disableflags & mjx.DisableBit.EULERDAMP:
        return mjx.euler(mx, d)            # a sparse mass matrix, or no implicit damping: MJX's own step
    # (M + dt·D) qacc = qfrc, solved as mjx.euler solves it, then the state advanced by mjx.euler
    # itself told that the acceleration is already damped
    qacc = spd_solve(M + jnp.diag(mx.opt.timestep * mx.dof_damping), d.qfrc_smooth + d.qfrc_constraint,
                     mass_layout(mx) if tree else None)
    undamped = mx.replace(opt=mx.opt.replace(disableflags=mx.opt.disableflags | mjx.DisableBit.EULERDAMP))
    return mjx.euler(undamped, d.replace(qacc=qacc))


def mass_layout(mx: mjx.Model):
    """The trunk/branch split of the model's dof tree for `spd_solve` (`sim.treesolve`), or None
    (a dense solve) where it has none or the model is traced."""
    try:
        return treesolve.tree_layout(np.asarray(mx.dof_parentid))
    except jax.errors.TracerArrayConversionError:
        return None


def _factor(M, layout):
    return jax.scipy.linalg.cho_factor(M, lower=True) if layout is None else treesolve.tree_factor(M, layout)


def _solve(c, b, layout):
    return jax.scipy.linalg.cho_solve(c, b) if layout is None else treesolve.tree_solve(c, b, layout)


@functools.partial(jax.custom_jvp, nondiff_argnums=(2,))
def spd_solve(M, b, layout=None):
    """x = M⁻¹ b for a symmetric positive definite M (n, n): with `layout` (`mass_layout`: a mass
    matrix of a branched tree) by the tree's block elimination (`sim.treesolve`), else by dense
    Cholesky factorisation (the values of MJX's Euler step). Its derivative is the solve's own,
    ẋ = M⁻¹(ḃ − Ṁ x), with the factor reused: automatic differentiation would go through the
    factorisation instead (for the dense one, two triangular solves with (n, n) right-hand sides
    per step and their transposes: the rule halved the reverse-mode cost of a walk's physics
    step on a 2-core CPU, `benchmarks/tune.py`)."""
    return _solve(_factor(M, layout), b, layout)


@spd_solve.defjvp
def _spd_solve_jvp(layout, primals, tangents):
    M, b = primals
    dM, db = tangents
    c = _factor(M, layout)
    x = _solve(c, b, layout)
    return x, _solve(c, db - dM @ x, layout)


def penalty_rollout(mx: mjx.Model, dx: mjx.Data, soil: BekkerSoil, ctrl, n_steps: int, *, feet,
                    radius: float = 0.03, damping: float = 80.0):
    """Run `n_steps` MJX steps, foot forces from the penalty soil model.

    Args: mx, dx: MJX model and data; soil: BekkerSoil; ctrl: servo targets (nu,), or a function of
    the simulation time t [s] returning them (a gait, see sim.gait); feet: (6,) foot body ids
    (static); radius: foot sphere radius [m]; damping: normal contact damping [N·s/m] (applied forces
    are explicit: keep damping·dt/m_foot well below 1).
    Returns (final mjx.Data, StandLog).
    """
    feet = jnp.asarray(feet)
    dt = mx.opt.timestep
    ctrl_at = ctrl if callable(ctrl) else (lambda t, c=jnp.asarray(ctrl, dx.qpos.dtype): c)
    low0 = dx.xpos[feet] - jnp.array([0.0, 0.0, radius])
    s0 = PenaltyState(slip=jnp.zeros((6, 2), dx.qpos.dtype), pos=low0)
    step_feet = jax.vmap(lambda st, p: penalty_step(soil, st, p, dt, R=radius, damping=damping))

    def body(carry, _):
        d, s = carry
        d = mjx.kinematics(mx, d)               # the feet where they are now (see rollout.walker)
        com = d.xipos[feet]
        low = d.xpos[feet] - jnp.array([0.0, 0.0, radius])   # the spheres' lowest points
        s, f = step_feet(s, low)
        w = foot_wrench(f, low, com, xp=jnp)
        d = d.replace(xfrc_applied=d.xfrc_applied.at[feet].set(w), ctrl=ctrl_at(d.time).astype(d.qpos.dtype))
        d = step_from_kinematics(mx, d)
        up = d.xmat[1, 2, 2]
        return (d, s), StandLog(d.qpos[2], d.qpos[:2], up, jnp.maximum(-low[:, 2], 0.0), f)

    (d, _), log = jax.lax.scan(body, (dx, s0), None, length=n_steps)
    return d, log


class PTPLog(NamedTuple):
    """Per-step log of a PTP-coupled rollout: body position (T, 3) [m], body up-axis z (T,), foot
    sinkage (T, 6) [m], foot forces (T, 6, 3) [N]."""

    body_pos: jax.Array
    up_z: jax.Array
    sinkage: jax.Array
    foot_force: jax.Array


class Bed(NamedTuple):
    """The particle bed the feet share (the soil part of soil.ptp.PTPState): N particles per cell
    (nx, ny, nz), zb_prev (nx, ny) [m], zs plastic surface height (nx, ny) [m]; tag (nx, ny, 2) the
    world column each cell column holds, on a moving bed (ptp.moving_grid), else None."""

    N: jax.Array
    zb_prev: jax.Array
    zs: jax.Array
    tag: jax.Array | None = None


class Feet(NamedTuple):
    """Each foot's own PTP state, stacked over the feet: lowest point pos (6, 3) [m], yaw (6,)
    [rad], translation slip (6, 2) [m], twist (6,) [rad]."""

    pos: jax.Array
    yaw: jax.Array
    slip: jax.Array
    twist: jax.Array


class FeetOnBed(NamedTuple):
    """The PTP contact state of a walk: the shared Bed and the Feet on it."""

    bed: Bed
    feet: Feet


def feet_on_bed(grid, low, dtype=jnp.float32) -> FeetOnBed:
    """A fresh bed (every cell below the surface one particle) with the feet at `low` (6, 3) [m]."""
    from iartec_jax.soil import ptp

    st = ptp.init_state(grid, dtype=dtype)
    n = low.shape[0]
    return FeetOnBed(Bed(st.N, st.zb_prev, st.zs, st.tag), Feet(jnp.asarray(low, dtype), jnp.zeros(n, dtype),
                                                        jnp.zeros((n, 2), dtype), jnp.zeros(n, dtype)))


def ptp_feet_step(params, state: FeetOnBed, low, yaw, dt, *, grid, shape, smooth, cls=None):
    """Advance one shared soil bed under six feet, one foot after another (each updates its own
    window of the same bed). With `cls` (6,) ints, `params` holds one set per class (leading axis)
    and foot i uses class cls[i]. Returns (FeetOnBed, forces (6, 3) [N])."""
    from iartec_jax.soil import ptp

    bed = state.bed
    forces, new_feet = [], []
    for i in range(low.shape[0]):
        prm = params if cls is None else jax.tree_util.tree_map(lambda v: v[cls[i]], params)
        fs = jax.tree_util.tree_map(lambda v: v[i], state.feet)
        st = ptp.PTPState(N=bed.N, zb_prev=bed.zb_prev, zs=bed.zs, pos=fs.pos, yaw=fs.yaw, slip=fs.slip, twist=fs.twist,
                          tag=bed.tag)
        st, out = ptp.ptp_step(prm, st, low[i], yaw[i], dt, grid=grid, shape=shape, smooth=smooth)
        bed = Bed(st.N, st.zb_prev, st.zs, st.tag)
        new_feet.append(Feet(st.pos, st.yaw, st.slip, st.twist))
        forces.append(out.force)
    feet = jax.tree_util.tree_map(lambda *v: jnp.stack(v), *new_feet)
    return FeetOnBed(bed, feet), jnp.stack(forces)


def ptp_rollout(mx: mjx.Model, dx: mjx.Data, params, grid, ctrl, n_steps: int, *, feet, shape,
                radius: float = 0.03, smooth: bool = False):
    """Run `n_steps` MJX steps with the feet on one shared PTP soil bed (soil.ptp), the soil state
    carried through the scan; deformation persists across steps and feet.

    Args: params: PTPParams; grid: the bed's ptp.Grid (it must cover the walk); ctrl: (nu,) or a
    function of time; feet: foot body ids; shape: the foot's soil.objects.Shape.
    Returns (final mjx.Data, final Bed, PTPLog).
    """
    feet = jnp.asarray(feet)
    dt = mx.opt.timestep
    ctrl_at = ctrl if callable(ctrl) else (lambda t, c=jnp.asarray(ctrl, dx.qpos.dtype): c)
    state0 = feet_on_bed(grid, (dx.xpos[feet] - jnp.array([0.0, 0.0, radius])).astype(jnp.float32))

    def body(carry, _):
        d, state = carry
        d = mjx.kinematics(mx, d)               # the feet where they are now (see rollout.walker)
        low = d.xpos[feet] - jnp.array([0.0, 0.0, radius])
        state, f = ptp_feet_step(params, state, low.astype(jnp.float32), jnp.zeros(6), dt, grid=grid, shape=shape,
                                 smooth=smooth)
        f = f.astype(d.qpos.dtype)
        w = foot_wrench(f, low, d.xipos[feet], xp=jnp)
        d = d.replace(xfrc_applied=d.xfrc_applied.at[feet].set(w), ctrl=ctrl_at(d.time).astype(d.qpos.dtype))
        d = step_from_kinematics(mx, d)
        return (d, state), PTPLog(d.qpos[:3], d.xmat[1, 2, 2], jnp.maximum(-low[:, 2], 0.0), f)

    (d, state), log = jax.lax.scan(body, (dx, state0), None, length=n_steps)
    return d, state.bed, log
