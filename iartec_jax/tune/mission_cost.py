"""The differentiable mission cost: Λ per class, soils, controller gains and a gait per terrain class
→ cost map → navigation function → path → path-following law → MJX walk on soil → embodied cost.

    J = 1 / Λ_cell,  Λ_cell = Σ_c p_c Λ_c       (soft class assignment, as the loop plans; §7.5)
    T = navfn.navigation(J, goal, softness=τ_plan)  (E*; differentiable by its implicit adjoint)
    path = relax.soft_path(T, start, goal, τ_path)  (the descent of plan.path, relaxed)
    walk: per sensor sample, mission.walk.loop_command → sim.rollout.walker sample, the gait
          Σ_c q_c(x) gait_c with q = soft_lookup(sharpen(P, τ_cls), x, τ_cls) under the body
    cost = w_E E/(m g) + w_t t_goal + w_v vib + w_d d_end

with E the joints' positive mechanical work [J], t_goal the time spent farther than goal_tol from
the goal [s] (each sample's indicator relaxed to a sigmoid of width τ_arrive [m]), vib the mean
squared body angular rate [rad²/s²], d_end the distance left at the end [m]. Every τ = 0 is the
exact mission step (see tune.relax); the relaxed cost converges to the exact one as they fall.

`mission_cost(params, problem, temps)` is pure; jit it with problem static and temps static or
traced (`cost_fn` traces the positive ones: one compilation per annealing schedule). Sensor noise
is off (the cost is deterministic). Units: SI.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.mission import walk as mwalk
from iartec_jax.plan import follow, navfn
from iartec_jax.sim import rollout
from iartec_jax.sim.gait import GaitParams
from iartec_jax.sim.sensors import channel_names
from iartec_jax.sim.world import is_exact
from iartec_jax.soil.bekker import BekkerSoil
from iartec_jax.tune import relax

_GYRO = np.array([channel_names().index(f"body_gyro_{a}") for a in "xyz"])


@chex.dataclass(frozen=True)
class LoopGains:
    """The tuned gains of the input-scaling law (plan.follow, Eq 7.27): k2 [1/m²], k3 [1/m], and the
    forward speed command v [m/s]."""

    k2: chex.Array
    k3: chex.Array
    v: chex.Array


@chex.dataclass(frozen=True)
class TuneParams:
    """Everything the mission cost is differentiable in: lam (C,) Λ per class (> 0); soil: the
    world's BekkerSoil, fields (C,); gains: LoopGains; gait: GaitParams with a leading (C,) axis
    (the gait walked on each terrain class)."""

    lam: chex.Array
    soil: BekkerSoil
    gains: LoopGains
    gait: GaitParams


class Temps(NamedTuple):
    """Temperatures of the relaxations (0 = exact): plan: navfn soft-min softness [s]; path:
    soft_path ring radius [cells]; cls: class-lookup width [cells] and sharpening exponent of the
    planner's class map (the gait choice); edges: width of the world's soil edges under the feet
    [world cells] (sim.rollout.walker soft_edges); arrive: width of the at-goal sigmoid [m]."""

    plan: float = 0.0
    path: float = 0.0
    cls: float = 0.0
    edges: float = 0.0
    arrive: float = 0.0


class Weights(NamedTuple):
    """Weights of the cost terms: energy (per m g metre of work), time [1/s], vibration
    [s²/rad²], miss (distance left) [1/m]."""

    energy: float = 1.0
    time: float = 0.0
    vibration: float = 0.0
    miss: float = 5.0


@dataclass(frozen=True, eq=False)
class MissionProblem:
    """The static part of a mission cost (hashable by identity, so it can be a jit static): sim, the
    World (its soils replaced by the params'), the planner's class distributions class_prob (H, W,
    C) on nav cells of h [m] from origin (x, y) [m], start (x, y, yaw), goal (x, y) [m], path steps
    n_path, walk samples n_samples, goal_tol [m], cost weights."""

    sim: rollout.Sim
    world: object
    class_prob: np.ndarray
    origin: tuple
    h: float
    start: tuple
    goal: tuple
    n_path: int
    n_samples: int
    goal_tol: float = 0.15
    weights: Weights = Weights()
    path_points: int = 128
    plan_tol: float = 1e-6


def default_params(problem: MissionProblem, lam, gait_name: str = "tripod", gains=(1.0, 2.0, 0.15)) -> TuneParams:
    """TuneParams with Λ = lam (C,), the world's own soils, the given (k2, k3, v) and one gait for
    every class."""
    C = problem.class_prob.shape[-1]
    g = rollout.sim_params(gait_name).gait
    gait = jax.tree_util.tree_map(lambda v: jnp.stack([v] * C), g)
    f = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    return TuneParams(lam=f(lam), soil=problem.world.soil, gains=LoopGains(k2=f(gains[0]), k3=f(gains[1]), v=f(gains[2])),
                      gait=gait)


def plan_path(lam, problem: MissionProblem, temps: Temps):
    """(T (H, W), path points (n_path + 1, 2) world [m], reached) of the planner on Λ = lam (C,)."""
    P = jnp.asarray(problem.class_prob, lam.dtype)
    lam_cell = jnp.sum(P * lam, -1)
    J = 1.0 / lam_cell
    o = jnp.asarray(problem.origin, J.dtype) + problem.h / 2                  # planner frame offset
    goal_p = tuple(float(v) for v in np.asarray(problem.goal) - np.asarray(problem.origin) - problem.h / 2)
    T = navfn.navigation(J, goal_p, problem.h, softness=temps.plan, tol=problem.plan_tol)
    start_p = jnp.asarray(problem.start[:2], J.dtype) - o
    pts, reached = relax.soft_path(T, start_p, jnp.asarray(goal_p, J.dtype), problem.h, problem.n_path, 0.5, temps.path)
    return T, pts + o, reached


def mission_cost(params: TuneParams, problem: MissionProblem, temps: Temps = Temps()):
    """(cost (), aux dict) of the mission (see the module docstring). aux: energy_J, time_s,
    vibration, miss_m, reached (the path reached the goal), path (n, 2), track (S, 2).

    The gradient is exact (checked against finite differences on short missions). Over long walks
    the exact gradient of walking on stiff soils grows exponentially with the walk's length
    (measured: ~10¹⁹ after 14 s on tile, grass and sand, overflowing by 26 s), so tuning over whole
    missions uses the route cost of `tune.lambda_tune` and short walks (`tune.gait_tune`)."""
    sim, W = problem.sim, problem.weights
    T, pts, reached = plan_path(params.lam, problem, temps)
    path = relax.path_of(pts, problem.path_points)
    world = problem.world.replace(soil=params.soil)
    dtype = params.lam.dtype
    base = rollout.SimParams(gait=jax.tree_util.tree_map(lambda v: v[0], params.gait), noise=jnp.zeros((), dtype))
    init, sample = rollout.walker(sim, base, world, dtype, soft_edges=temps.edges)
    gains = follow.Gains(k2=params.gains.k2, k3=params.gains.k3, v=params.gains.v)
    P = jnp.asarray(problem.class_prob, dtype)
    Q = relax.sharpen(P, temps.cls)
    goal = jnp.asarray(problem.goal, dtype)
    dt_s = sim.dt * sim.substeps

    def step(carry, k):
        st, z = carry
        pose = mwalk.body_pose(st.d)
        cmd, zdot = mwalk.loop_command("input-scaling", gains, path, goal, problem.goal_tol, pose, z)
        q = relax.soft_lookup(Q, problem.origin, problem.h, pose[:2], temps.cls)
        gait = jax.tree_util.tree_map(lambda g: jnp.tensordot(q, g, axes=1), params.gait)
        st, row = sample(st, cmd, k, gait)
        return (st, z + dt_s * zdot), row

    keys = jax.random.split(jax.random.PRNGKey(0), problem.n_samples)
    st0 = init(jnp.asarray(problem.start, dtype))
    _, log = jax.lax.scan(step, (st0, jnp.zeros((), dtype)), keys)
    dist = jnp.sqrt(jnp.sum((log.body_pos[:, :2] - goal) ** 2, 1) + 1e-12)
    if not is_exact(temps.arrive):
        away = jax.nn.sigmoid((dist - problem.goal_tol) / temps.arrive)
    else:
        away = (dist > problem.goal_tol).astype(dtype)
    energy = jnp.sum(log.energy)
    time_s = jnp.sum(away) * dt_s
    vib = jnp.mean(jnp.sum(log.channels[:, _GYRO] ** 2, 1))
    miss = dist[-1]
    cost = W.energy * energy / (sim.mass * 9.81) + W.time * time_s + W.vibration * vib + W.miss * miss
    return cost, dict(energy_J=energy, time_s=time_s, vibration=vib, miss_m=miss, reached=reached, path=pts,
                      track=log.body_pos[:, :2])


@functools.lru_cache(maxsize=8)
def _jitted(problem: MissionProblem, positive: tuple, plan: float, grad: bool):
    """One compilation per problem, pattern of positive temperatures, planner softness and mode:
    the positive temperatures are traced (`tv`), so their values can change without recompiling."""
    def f(p, tv):
        t = Temps(*[tv[i] if on else 0.0 for i, on in enumerate(positive)])
        return mission_cost(p, problem, t._replace(plan=plan))[0]
    return rollout.jit_walk(jax.value_and_grad(f) if grad else f)


def cost_fn(problem: MissionProblem, temps: Temps = Temps(), grad: bool = False):
    """jit of params → cost (and with grad=True, (cost, ∂cost/∂params)) for one problem. Calls with
    other values of the same positive temperatures (an annealing schedule) reuse one compilation;
    temps.plan (the planner's soft-min) is static."""
    positive = tuple(bool(float(t) > 0) for t in temps)
    fn = _jitted(problem, positive, float(temps.plan), bool(grad))
    return lambda p: fn(p, jnp.asarray([float(t) for t in temps], p.lam.dtype))
