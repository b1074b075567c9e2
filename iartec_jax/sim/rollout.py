"""The walk API: the hexapod in a terrain world, a command and a seed → final state and the log.

`rollout(sim, params, world, command, key, n_steps)` is pure (jit with n_steps static, vmap over
params, world, command, key); `rollout_batch` shards a batch over jax.devices(); `metrics` gives
differentiable walk objectives. Feet meet the ground only through soil forces (the penalty model
per foot, or one shared PTP bed), applied at the contact points. Building blocks with one soil and
a fixed control live in sim.blocks. Units: m, s, N, rad.
"""
from __future__ import annotations

import functools
import math

from dataclasses import dataclass
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from iartec_jax import cluster
from iartec_jax.xla_options import jit_with
from iartec_jax.sim import mjx_rules
from iartec_jax.sim.blocks import FeetOnBed, feet_on_bed, ptp_feet_step, step_from_kinematics
from iartec_jax.sim.crex import (JOINTS, LEG_NAMES, CrexGeometry, foot_body_ids, foot_wrench, load_model,
                                 stand_ctrl, stand_qpos)
from iartec_jax.sim.gait import GaitParams, actuator_index, ctrl_vector, foot_targets, gait_params, leg_ik
from iartec_jax.sim.sensors import T_AMB, measure
from iartec_jax.sim.world import World, cell_of, ground, is_exact, soft_soil_at, soil_at
from iartec_jax.soil.bekker import BekkerSoil
from iartec_jax.soil.penalty import PenaltyState, penalty_step


@chex.dataclass(frozen=True)
class SimParams:
    """Differentiable parameters of a walk besides the world's soils: gait (GaitParams) and the
    sensor-noise scale `noise` () (1 = nominal sensor noise, 0 = noiseless)."""

    gait: GaitParams
    noise: chex.Array


def sim_params(gait_name: str = "tripod", noise: float = 1.0, **gait_kw) -> SimParams:
    """SimParams of a named gait (see gait.gait_params for the keywords)."""
    return SimParams(gait=gait_params(gait_name, **gait_kw), noise=jnp.asarray(noise, jnp.float32))


BELLY_R = 0.04    # radius of the four belly contact spheres [m]


class Contact(NamedTuple):
    """The contact state of a walk: penalty: PenaltyState of the 6 feet and 4 belly points (fields
    (10, …)); ptp: the feet on the shared particle bed (blocks.FeetOnBed) or None (penalty contact);
    held: the class each point stands in (10,) int32, −1 in the air (a foot keeps the soil it
    touched down on until it lifts off)."""

    penalty: PenaltyState
    ptp: FeetOnBed | None
    held: jax.Array


class SimState(NamedTuple):
    """State of a walk: MJX data d; contact: Contact; winding temperatures temp (24,) [°C]; clock:
    gait cycles walked () (the integrated 1/cycle, so a gait whose cycle changes during the walk
    keeps a continuous phase)."""

    d: mjx.Data
    contact: Contact
    temp: jax.Array
    clock: jax.Array


class WalkLog(NamedTuple):
    """Per-sample log (S = n_steps / substeps samples at the sensor rate):
    t (S,) [s]; channels (S, 215) (sensors.channel_names); body_pos (S, 3) [m]; up_z (S,) body up-axis
    z component; sinkage (S, 6) [m] below the local ground; contact (S, 6) 0/1; foot_force (S, 6, 3)
    [N]; cls (S,) terrain class under the body; cell (S, 2) map cell (ix, iy) under the body;
    energy (S,) positive mechanical work of the joints since the last sample [J]; foot_pos (S, 6, 3)
    lowest points of the six foot spheres (the contact points) [m]; body_yaw (S,) heading [rad]."""

    t: jax.Array
    channels: jax.Array
    body_pos: jax.Array
    up_z: jax.Array
    sinkage: jax.Array
    contact: jax.Array
    foot_force: jax.Array
    cls: jax.Array
    cell: jax.Array
    energy: jax.Array
    foot_pos: jax.Array
    body_yaw: jax.Array


def ptp_class_params(soil: BekkerSoil, hz: float, n_levels: int):
    """Stacked PTPParams (fields (C, …)) of the world's class soils: λ tables of the Bekker law
    quantised to cell height hz (Eq 4.27), c, tan φ, K, k_e, and a Rankine bulldozing coefficient
    B = γ tan²(45° + φ/2) [Pa/m]. Differentiable in the soil parameters."""
    from iartec_jax.soil import fit, soilfit

    def one(s):
        p = dict(soilfit.law_of_bekker(s.k_c, s.k_phi, s.n)._asdict(), c=s.c, tan_phi=jnp.tan(s.phi), K=s.K,
                 B=soilfit.rankine_B(s.gamma, s.phi), B_c=soilfit.rankine_Bc(s.c, jnp.tan(s.phi)), k_e=s.k_e)
        return fit.ptp_params(p, hz, n_levels)

    return jax.vmap(one)(soil)


@dataclass(frozen=True, eq=False)
class Sim:
    """The static part of a simulation: the MuJoCo/MJX model, the standing start, index arrays,
    sensor rate. Build with make_sim; hashable by identity (so jitted rollouts are cached per Sim)."""

    model: object
    mx: object
    dx0: object
    feet: tuple
    idx: dict
    act_index: np.ndarray
    substeps: int
    radius: float
    ramp_time: float
    geometry: CrexGeometry
    mass: float
    contact: str = "penalty"
    ptp_grid: object = None
    ptp_levels: int = 16
    ptp_smooth: bool = False

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def rate(self) -> float:
        return 1.0 / (self.dt * self.substeps)


def make_sim(rate: float = 100.0, geometry: CrexGeometry = CrexGeometry(), ramp_time: float = 1.0,
             clearance: float = 0.005, contact: str = "penalty", ptp_grid=None, ptp_levels: int = 16,
             ptp_smooth: bool = False) -> Sim:
    """A Sim of the CREX-like hexapod logging at `rate` [Hz] (a divisor of the 500 Hz physics rate).

    The same arguments (on the same device, with the same float width: `jax_enable_x64` decides the
    dtype of the model's arrays) give the same Sim object: a Sim is immutable, and the programs
    compiled for it (rollouts, walk programs, MJX traces; all cached per Sim) then serve every
    later caller in the process instead of being traced and compiled again.

    contact: "penalty" (the spherical-foot Bekker model per foot, soil.penalty) or "ptp" (the six
    feet on one shared PTP particle bed, soil.ptp: deformation persists, footprints stay);
    ptp_grid: the bed's ptp.Grid (static; default 1 cm cells over x ∈ [−1, 3] m, y ∈ [−1, 1] m,
    8 cm deep), which must cover the walk, or a moving bed (ptp.moving_grid, at least the feet's
    spread plus a foot window on a side) that goes wherever the walk goes; ptp_levels: λ(N) table
    length; ptp_smooth: the smooth (differentiable) PTP form instead of the discrete one.
    """
    return _make_sim(float(rate), geometry, float(ramp_time), float(clearance), contact, ptp_grid, int(ptp_levels),
                     bool(ptp_smooth), jax.local_devices()[0], bool(jax.config.jax_enable_x64))


@functools.lru_cache(maxsize=16)
def _make_sim(rate, geometry, ramp_time, clearance, contact, ptp_grid, ptp_levels, ptp_smooth, dev, x64) -> Sim:
    import mujoco

    from iartec_jax.soil import ptp

    if contact not in ("penalty", "ptp"):
        raise ValueError(f"contact must be 'penalty' or 'ptp', got {contact!r}")
    if contact == "ptp" and ptp_grid is None:
        ptp_grid = ptp.make_grid((-1.0, 3.0), (-1.0, 1.0), 0.08, 0.01)

    model = load_model(geometry)
    sub = 1.0 / (rate * model.opt.timestep)
    if not (rate > 0 and abs(sub - round(sub)) < 1e-6 and round(sub) >= 1):
        raise ValueError(f"rate {rate!r} Hz must divide the physics rate {1 / model.opt.timestep:g} Hz")
    d = mujoco.MjData(model)
    d.qpos[:] = stand_qpos(model, clearance=clearance, g=geometry)
    d.ctrl[:] = stand_ctrl(model)
    mujoco.mj_forward(model, d)
    jn = [model.joint(f"{leg}_{j}").id for leg in LEG_NAMES for j in JOINTS]
    idx = dict(jq=jnp.asarray(model.jnt_qposadr[jn]), jv=jnp.asarray(model.jnt_dofadr[jn]),
               act=jnp.asarray(actuator_index(model).reshape(-1)),
               sq=jnp.asarray([model.jnt_qposadr[model.joint(f"{leg}_spring").id] for leg in LEG_NAMES]),
               feet=jnp.asarray(foot_body_ids(model)),
               hips=jnp.asarray([model.body(f"{leg}_coxa").id for leg in LEG_NAMES]),
               leg_mass=jnp.asarray([model.body_subtreemass[model.body(f"{leg}_coxa").id] for leg in LEG_NAMES],
                                    jnp.float32))
    # dev: this process's first device (mjx's default, jax.devices()[0], may be another process's)
    return Sim(model=model, mx=mjx.put_model(model, device=dev), dx0=mjx.put_data(model, d, device=dev),
               feet=tuple(foot_body_ids(model)),
               idx=idx, act_index=actuator_index(model), substeps=int(round(sub)), radius=geometry.foot_radius,
               ramp_time=ramp_time, geometry=geometry, mass=float(model.body_subtreemass[1]), contact=contact,
               ptp_grid=ptp_grid if contact == "ptp" else None, ptp_levels=ptp_levels, ptp_smooth=ptp_smooth)


#: XLA options of every program that walks the robot. On a CPU the classic fusion emitters compile
#: an MJX walk faster than the MLIR ones (XLA's default): 21.7 s vs 27.8 s for a 4-walk batch on a
#: 2-core x86_64; batches run faster (256 walks: 23.1k vs 21.0k env-steps/s), a single walk
#: slower (7.1k vs 8.9k). The planner's sweeps run faster with the default, so this is set per
#: program (`jit_walk`), not for the process. Other backends ignore it.
WALK_XLA_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


def small_products_saveable(prim, *avals, **params) -> bool:
    """jax.checkpoint policy: keep the results of matrix products without batch dimensions of at
    most SMALL_PRODUCT elements (a single walk's tree-mask, rotation and actuator products; under
    vmap the same products are a batch larger and are recomputed instead)."""
    if prim is not jax.lax.dot_general_p:
        return False
    (lc, rc), (lb, rb) = params["dimension_numbers"]
    if lb or rb:
        return False
    lhs, rhs = avals[:2]
    free = [n for i, n in enumerate(lhs.shape) if i not in lc] + [n for i, n in enumerate(rhs.shape) if i not in rc]
    return math.prod(free) <= SMALL_PRODUCT             # the product's size


#: What reverse mode keeps of each physics step beside its start state (the rest is recomputed,
#: step by step, in the backward pass): `small_products_saveable`. Measured on the 2-core x86_64
#: (programs with and without a policy traced in one process and timed in turn): the mission
#: cost's gradient (one walk) 4–8 % faster in five runs with every unbatched product kept, but a
#: batch of 64 walks' gradient 3–8 % slower (their residuals 64× larger), hence the size bound
#: (a single walk's products have ≤ 300 elements; the batch of 64 then runs as without a policy).
#: Keeping every residual (no recomputation) was 8 % slower, reductions and gathers kept as well
#: 2 % faster, the kinematics' outputs kept no faster.
SMALL_PRODUCT = 1024
STEP_REMAT_POLICY = small_products_saveable


def jit_walk(fn, **kw):
    """jax.jit for a program that walks the robot (compiled with WALK_XLA_OPTIONS)."""
    return jit_with(WALK_XLA_OPTIONS, fn, **kw)


class MjxBlocks(NamedTuple):
    """The MJX calls of a walk, each a jitted function of mjx.Data with the Sim's model closed over:
    kinematics (mjx.kinematics), pose (kinematics and com_pos: what a resting start needs) and
    step (blocks.step_from_kinematics). A walk program holds them as nested computations, so JAX
    traces MJX's Python once per Sim, dtype and batch layout and reuses the trace in every later
    program (other lengths, batches, contact models, gradients: ~20 s of tracing per program on a
    2-core CPU otherwise). The compiled program and its results are those of the plain calls;
    MJX's Python is traced inside `mjx_rules.derivative_rules()`, so its small-vector math and its
    com_vel stage carry derivative rules whose transposes are cheap (the same values; the walk's
    reverse-mode gradient about 1.8× faster on CPU)."""

    kinematics: object
    pose: object
    step: object


@functools.lru_cache(maxsize=8)
def mjx_blocks(sim: Sim) -> MjxBlocks:
    """The Sim's MjxBlocks (cached per Sim, like batched_rollout)."""
    mx = sim.mx
    rules = mjx_rules.traced_with_rules
    kinematics = jax.jit(rules(lambda d: mjx.kinematics(mx, d)))
    return MjxBlocks(kinematics=kinematics, pose=jax.jit(rules(lambda d: mjx.com_pos(mx, kinematics(d)))),
                     step=jax.jit(rules(lambda d: step_from_kinematics(mx, d))))


def _start(sim: Sim, world: World, start, dtype):
    """Standing data at start (x, y, yaw), lifted so no foot starts below the local ground: the
    standing pose's data (at rest: zero velocities) moved there, its kinematics and centres of mass
    computed again (every other field is recomputed by the first physics step)."""
    x, y, yaw = start[0], start[1], start[2]
    d = sim.dx0
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rot = jnp.array([[c, -s], [s, c]])
    feet0 = d.xpos[jnp.asarray(sim.feet), :2] - d.qpos[:2]
    h, _ = ground(world, feet0 @ rot.T + jnp.array([x, y]))
    qpos = d.qpos.at[0].set(x).at[1].set(y).at[2].add(jnp.max(h)).at[3:7].set(
        jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
    d = jax.tree_util.tree_map(lambda v: v.astype(dtype) if jnp.issubdtype(v.dtype, jnp.floating) else v,
                               d.replace(qpos=qpos))
    return mjx_blocks(sim).pose(d)


def walker(sim: Sim, params: SimParams, world: World, dtype=jnp.float32, soft_edges: float = 0.0):
    """(init, sample) of a walk in `world`: `init(start)` → the standing SimState at start (x, y, yaw)
    [m, m, rad]; `sample(state, command, key, gait=None)` → (state, WalkLog row): one sensor period
    (sim.substeps physics steps) under the body-frame command (v_x [m/s], v_y [m/s], ω [rad/s]);
    `gait` (GaitParams) replaces params.gait for this sample, its phase taken from the state's gait
    clock (a gait chosen per terrain class as the robot walks; differentiable in its fields).
    Pure jnp: `rollout` scans `sample` over a command sequence; a closed-loop caller (the mission
    loop) computes each command from the state and scans its own controller around `sample`.
    soft_edges > 0 [world cells]: the soil under each contact point is a Gaussian blend of the
    classes around it (`world.soft_soil_at`, the relaxation of the class edges, so a walk's cost is
    differentiable in where it crosses them; feet then take the soil where they stand, without the
    hold to lift-off); 0 = the exact class lookup."""
    K = sim.substeps
    mb = mjx_blocks(sim)
    feet, R, dt = jnp.asarray(sim.feet), sim.radius, sim.dt
    # contact points: the six feet, and four belly spheres under the body box's corners (the body
    # rests on its belly where the feet sink deep, as in snow, instead of passing through the ground)
    bx, by, bz = (v / 2 for v in sim.geometry.body_size)
    corners = jnp.array([[sx * (bx - 0.05), sy * (by - 0.04), -bz / 2 + BELLY_R] for sx in (1, -1) for sy in (1, -1)],
                        dtype)
    radii = jnp.asarray([R] * 6 + [BELLY_R] * 4, dtype)
    ez = jnp.stack([jnp.zeros(10), jnp.zeros(10), radii], 1)
    contact_step = jax.vmap(lambda soil, st, p, damp, r: penalty_step(soil, st, p, dt, R=r, damping=damp))

    def foot_velocity(d):
        """World linear velocity (6, 3) [m/s] of the foot centres (cvel is about the tree's COM)."""
        cv = d.cvel[feet]
        return cv[:, 3:] + jnp.cross(cv[:, :3], d.xpos[feet] - d.subtree_com[1])

    def points(d):
        """Lowest points (10, 3) of the foot and belly spheres [m]."""
        belly = d.xpos[1] + corners @ d.xmat[1].T
        return jnp.concatenate([d.xpos[feet], belly]) - ez

    use_ptp = sim.contact == "ptp"
    if use_ptp:
        from iartec_jax.soil import objects

        foot_shape = objects.OBJECTS["S60F"]
        class_ptp = ptp_class_params(world.soil, sim.ptp_grid.h[2], sim.ptp_levels)

    def foot_contact(d, contact: Contact):
        # a foot keeps the soil it touched down on until it leaves the ground (a foot sunk into sand
        # that slides over a class edge stays in its footprint instead of meeting tile at depth)
        low = points(d)
        h, cls_now = ground(world, low[:, :2])
        cls = jnp.where(contact.held >= 0, contact.held, cls_now)
        if not is_exact(soft_edges):
            soil, damp = soft_soil_at(world, low[:, :2], soft_edges)
        else:
            soil, damp = soil_at(world, cls)
        rel = low - jnp.stack([jnp.zeros(10), jnp.zeros(10), h], 1).astype(dtype)
        pen, f = contact_step(soil, contact.penalty, rel, damp, radii)
        sink = jnp.maximum(-rel[:, 2], 0.0)
        bed = contact.ptp
        if use_ptp:   # the feet on the shared particle bed (the belly keeps the penalty model)
            bed, f_ptp = ptp_feet_step(class_ptp, bed, rel[:6].astype(jnp.float32), jnp.zeros(6, jnp.float32), dt,
                                       grid=sim.ptp_grid, shape=foot_shape, smooth=sim.ptp_smooth, cls=cls[:6])
            f = f.at[:6].set(f_ptp.astype(dtype))
        w_feet = foot_wrench(f[:6], low[:6], d.xipos[feet], xp=jnp)
        w_body = jnp.sum(foot_wrench(f[6:], low[6:], d.xipos[1], xp=jnp), 0)
        xfrc = d.xfrc_applied.at[feet].set(w_feet).at[1].set(w_body)
        return Contact(pen, bed, jnp.where(sink > 0, cls, -1)), xfrc, f[:6], low[:6], sink[:6]

    def physics(carry, _, c, g):
        d, contact, e, clk = carry
        # the soil acts where the points are now: MJX's data after a step carry the kinematics
        # (xpos, xmat) of the step's start, one step behind qpos; a soil force computed there lags
        # the motion by a step, and on stiff floors that lag made the feet chatter (tile: 6–20
        # touchdowns per foot per gait cycle, the sinkage jumping by up to 8 mm within one 2 ms
        # step; now one touchdown per stance). The step then goes on from these kinematics
        # (blocks.step_from_kinematics) instead of computing them again.
        d = mb.kinematics(d)
        contact, xfrc, f, low, sink = foot_contact(d, contact)
        scale = jnp.clip(d.time / sim.ramp_time, 0.0, 1.0) if sim.ramp_time > 0 else 1.0
        gp = params.gait if g is None else g
        t_gait = d.time if g is None else clk * gp.cycle
        target = leg_ik(foot_targets(gp, t_gait, c * scale, sim.geometry), sim.geometry)
        ctrl = ctrl_vector(target, sim.act_index).astype(dtype)
        d = d.replace(xfrc_applied=xfrc, ctrl=ctrl)
        d = mb.step(d)
        pw = jnp.abs(d.actuator_force[sim.idx["act"]] * d.qvel[sim.idx["jv"]])
        return (d, contact, e + jnp.sum(pw) * dt, clk + dt / gp.cycle), (f, low, sink)

    def sample(state: SimState, c, k, gait=None):
        d, contact, temp, clk = state
        c = jnp.asarray(c, dtype)
        v_feet, v_body = foot_velocity(d), d.qvel[:3]
        # reverse mode recomputes each physics step from its saved start (memory: one state per
        # step) but keeps the results of its small matrix products (STEP_REMAT_POLICY)
        (d, contact, e, clk), (f, low, sink) = jax.lax.scan(
            jax.checkpoint(lambda cr, x: physics(cr, x, c, gait), policy=STEP_REMAT_POLICY),
            (d, contact, jnp.zeros((), dtype), clk), None, length=K)
        f, low, sink = f[-1], low[-1], sink[-1]
        # accelerometers read the mean acceleration over the sample period (anti-aliased)
        acc = (foot_velocity(d) - v_feet) / (K * dt)
        body_acc = (d.qvel[:3] - v_body) / (K * dt)
        ch, temp, _ = measure(sim.idx, d, temp, f, low, acc, body_acc, K * dt, k, params.noise)
        body = d.qpos[:3]
        _, cls = ground(world, body[:2])
        xm = d.xmat[1]
        out = WalkLog(t=d.time, channels=ch, body_pos=body, up_z=xm[2, 2], sinkage=sink,
                      contact=(sink > 0).astype(dtype), foot_force=f, cls=cls, cell=cell_of(world, body[:2]), energy=e,
                      foot_pos=low, body_yaw=jnp.arctan2(xm[1, 0], xm[0, 0]))
        return SimState(d, contact, temp, clk), out

    def init(start) -> SimState:
        d0 = _start(sim, world, jnp.asarray(start, dtype), dtype)
        bed0 = feet_on_bed(sim.ptp_grid, points(d0)[:6]) if use_ptp else None
        c0 = Contact(PenaltyState(slip=jnp.zeros((10, 2), dtype), pos=points(d0)), bed0, jnp.full(10, -1, jnp.int32))
        return SimState(d0, c0, jnp.full(24, T_AMB, dtype), jnp.zeros((), dtype))

    return init, sample


def rollout(sim: Sim, params: SimParams, world: World, command, key, n_steps: int, start=(0.0, 0.0, 0.0)):
    """Walk `n_steps` physics steps (dt = sim.dt) in `world`.

    Args: params: SimParams; world: World; command: (3,) (v_x [m/s], v_y [m/s], ω [rad/s]) in the
    body frame, or (S, 3) one per log sample; key: PRNG key (sensor noise); n_steps: a multiple of
    sim.substeps (static); start: (x, y, yaw) [m, m, rad].
    Returns (SimState, WalkLog). Pure: jit with n_steps static, vmap over any of params, world,
    command, key (see rollout_batch).
    """
    if n_steps <= 0 or n_steps % sim.substeps:
        raise ValueError(f"n_steps={n_steps} must be a positive multiple of {sim.substeps} (the sensor period)")
    S = n_steps // sim.substeps
    dtype = world.soil.k_phi.dtype
    command = jnp.asarray(command, dtype)
    cmd = jnp.broadcast_to(command, (S, 3)) if command.ndim == 1 else command
    if cmd.shape != (S, 3):
        raise ValueError(f"command must be (3,) or ({S}, 3), got {command.shape}")
    init, sample = walker(sim, params, world, dtype)
    keys = jax.random.split(key, S)
    return jax.lax.scan(lambda st, ck: sample(st, *ck), init(start), (cmd, keys))


def metrics(sim: Sim, log: WalkLog, start=None) -> dict:
    """Walk metrics (jnp scalars, differentiable): distance_m (planar, from the start to the last
    sample), speed_m_s (over the log's duration), forward_m (along the start heading), mean_sinkage_m
    (over feet in contact), cost_of_transport (joint positive mechanical work / (m g distance))."""
    p0 = sim.dx0.qpos[:2] if start is None else jnp.asarray(start)[:2]
    yaw0 = 0.0 if start is None else jnp.asarray(start)[2]
    disp = log.body_pos[-1, :2] - p0
    dist = jnp.sqrt(jnp.sum(disp**2) + 1e-12)
    duration = log.t[-1]
    sink = jnp.sum(log.sinkage * log.contact) / jnp.maximum(jnp.sum(log.contact), 1.0)
    return dict(distance_m=dist, speed_m_s=dist / duration,
                forward_m=disp[0] * jnp.cos(yaw0) + disp[1] * jnp.sin(yaw0), mean_sinkage_m=sink,
                cost_of_transport=jnp.sum(log.energy) / (sim.mass * 9.81 * jnp.maximum(dist, 1e-3)))


@functools.lru_cache(maxsize=8)
def walk_program(sim: Sim, n_steps: int):
    """jit(rollout) of one walk, (params, world, command, key, start) → (SimState, WalkLog); cached
    per (Sim, n_steps) like `batched_rollout`, so walks of the same Sim and length (other soils,
    worlds of the same shape, gaits, commands) share one compilation."""
    return jit_walk(lambda p, w, c, key, s: rollout(sim, p, w, c, key, n_steps, s))


@functools.lru_cache(maxsize=8)
def batched_rollout(sim: Sim, n_steps: int):
    """jit(vmap(rollout)) over a leading batch axis of params, world, command, key and start;
    cached per (Sim, n_steps) (Sims hash by identity; the 8 most recent are kept, and with them
    their compilations) so repeated calls share one compilation."""
    return jit_walk(jax.vmap(lambda p, w, c, key, s: rollout(sim, p, w, c, key, n_steps, s)))


def rollout_batch(sim: Sim, params, worlds, commands, keys, n_steps: int, starts=None, devices=None):
    """Run a batch of walks, the batch sharded over `devices` (default jax.devices()).

    Every argument carries a leading batch axis B (use `stack` to build one from lists); B is padded
    to a multiple of the device count and the padding dropped from the result. The same call runs on
    one CPU, many accelerators, or the devices of several processes joined by `cluster.join`
    (a 1-D `batch` mesh, jax.sharding; every process makes the same call with the same arguments).
    Returns (SimState, WalkLog) with leading axis B; when the devices span several processes,
    every process gets the whole batch, as numpy (`cluster.gather`).
    """
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devices = list(jax.devices() if devices is None else devices)
    B = int(jax.tree_util.tree_leaves(keys)[0].shape[0])
    if starts is None:
        starts = jnp.zeros((B, 3), jnp.float32)
    args = (params, worlds, commands, keys, starts)
    for name, a in zip(("params", "worlds", "commands", "keys", "starts"), args):
        sizes = {int(v.shape[0]) if v.ndim else -1 for v in jax.tree_util.tree_leaves(a)}
        if sizes != {B}:
            raise ValueError(f"rollout_batch: every leaf of {name} needs a leading batch axis of {B}, got {sorted(sizes)}")
    pad = (-B) % len(devices)
    if pad:
        args = jax.tree_util.tree_map(lambda v: jnp.concatenate([v, jnp.repeat(v[-1:], pad, 0)]), args)
    if len(devices) > 1:
        sharding = NamedSharding(Mesh(np.asarray(devices), ("batch",)), PartitionSpec("batch"))
        args = jax.device_put(args, sharding)
    out = batched_rollout(sim, n_steps)(*args)
    if any(d.process_index != jax.process_index() for d in devices):
        out = cluster.gather(out)
    return jax.tree_util.tree_map(lambda v: v[:B], out) if pad else out


def stack(items):
    """Stack a list of pytrees (params, worlds of one shape, …) into one with a leading batch axis."""
    return jax.tree_util.tree_map(lambda *v: jnp.stack(v), *items)
