"""Λ per class tuned by gradient from embodied cost (thesis §7.5 and §9.2).

The planner's Λ decide where the robot walks; what a route costs is embodied: the energy and time
the robot spends per metre of each terrain class. Both parts are differentiable here:

    rates r_c = w_E e_c / (m g) + w_t / v_c        per metre of class c, from MJX walks on class c
                                                   (e_c energy per metre [J/m], v_c speed [m/s])
    turns u_c = w_E e'_c / (m g) + w_t t'_c        per radian of heading change on class c, from
                                                   MJX walks along an arc on class c (e'_c [J/rad]
                                                   and t'_c [s/rad] beyond what the arc's length
                                                   costs at the straight walk's rates)
    route cost R(Λ) = Σ_k |p_{k+1} − p_k| Σ_c q_c(m_k) r_c  along the planned (soft) path p(Λ)
                      + Σ_j |κ_j| Δs_j Σ_c q_c(x_j) u_c + |ψ_0 − ψ_start| Σ_c q_c(start) u_c
                      + w_miss |p_end − goal|

with q the soft class lookup (relax.soft_lookup, width τ_cls) of the true class map at the segment
midpoints m_k, p(Λ) the planner (navfn) and the relaxed descent, κ the curvature of the path the
walk follows (relax.path_of: resampled and smoothed as the mission's path follower sees it) and
ψ_0 its first heading (the robot turns onto the path at the start). ∂R/∂Λ runs through the
navigation function's adjoint and the path. Λ = exp(θ) is tuned with optax (Adam) on a training set
of worlds; the result is then judged by full closed-loop MJX missions (`mission_cost`) on other
worlds. The exact gradient through a whole mission's walk is not used here: over a long walk on
stiff soils it grows exponentially (see `mission_cost`). Units: SI.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.sim import rollout, runs
from iartec_jax.tune import relax
from iartec_jax.tune.mission_cost import MissionProblem, Temps, plan_path


class Rates(NamedTuple):
    """Embodied cost per class: energy_per_m (C,) [J/m], speed (C,) [m/s], cost_per_m (C,) (the
    weighted sum of the route cost); turning: energy_per_rad (C,) [J/rad] and time_per_rad (C,)
    [s/rad] of heading change beyond the arc's length, cost_per_rad (C,) (their weighted sum);
    zeros when not measured (`turn_rate` 0)."""

    energy_per_m: np.ndarray
    speed: np.ndarray
    cost_per_m: np.ndarray
    energy_per_rad: np.ndarray | None = None
    time_per_rad: np.ndarray | None = None
    cost_per_rad: np.ndarray | None = None


def class_rates(sim: rollout.Sim, world, gaits=None, speed: float = 0.15, seconds: float = 6.0, seed: int = 0,
                energy: float = 1.0, time: float = 0.0, turn_rate: float = 0.3) -> Rates:
    """Energy per metre and speed of straight walks on each class c of `world`: the world's ground
    (heightfield) with class c everywhere, from 0.5 m inside its west edge along +x, with one gait
    per class (GaitParams with a leading (C,) axis; default tripod), at forward command `speed`
    [m/s] for `seconds` [s] after the start ramp. cost_per_m = energy·e/(m g) + time/v.
    With turn_rate ω > 0 [rad/s], also walks along an arc (command (speed, 0, ω), from the world's
    centre) on each class: the energy and time they spend beyond the arc length's cost at the
    straight rates, per radian of heading change (≥ 0), and cost_per_rad = energy·e'/(m g) + time·t'.
    The arc (radius speed/ω) must fit in the world."""
    C = int(world.damping.shape[0])
    n_steps = runs.n_steps_for(sim, seconds + sim.ramp_time)
    H, W = np.asarray(world.classes).shape
    cell = float(world.cell)
    if W * cell < 1.0 + speed * (seconds + sim.ramp_time):
        raise ValueError(f"the world ({W * cell:g} m long) is too short for {seconds:g} s at {speed:g} m/s")
    ox, oy = float(world.origin[0]), float(world.origin[1])
    starts = [jnp.asarray([ox + 0.5, oy + H * cell / 2, 0.0], jnp.float32)]
    commands = [jnp.asarray([speed, 0.0, 0.0], jnp.float32)]
    if turn_rate > 0:
        radius = speed / turn_rate
        if 2 * radius + 0.6 > min(H, W) * cell:
            raise ValueError(f"an arc of radius {radius:g} m (speed {speed:g} m/s, turn rate {turn_rate:g} rad/s) "
                             f"does not fit in the world ({W * cell:g} × {H * cell:g} m)")
        # centre of the circle at the world's centre: start on its south side heading +x
        starts.append(jnp.asarray([ox + W * cell / 2, oy + H * cell / 2 - radius, 0.0], jnp.float32))
        commands.append(jnp.asarray([speed, 0.0, turn_rate], jnp.float32))

    def one(c, command, start):
        w = world.replace(classes=jnp.full((H, W), c, jnp.int32))
        g = rollout.sim_params().gait if gaits is None else jax.tree_util.tree_map(lambda v: v[c], gaits)
        p = rollout.SimParams(gait=g, noise=jnp.zeros((), jnp.float32))
        _, log = rollout.rollout(sim, p, w, command, jax.random.PRNGKey(seed), n_steps, start)
        # distance walked: the chord from start to end, as an arc of the angle turned (a straight
        # walk's chord; the body's sway within each step does not count)
        chord = rollout.metrics(sim, log, start)["distance_m"]
        turned = jnp.abs(jnp.sum(jnp.diff(jnp.unwrap(log.body_yaw))))
        half = jnp.clip(0.5 * turned, 1e-4, 0.5 * jnp.pi)
        return jnp.sum(log.energy), chord * half / jnp.sin(half), log.t[-1], turned

    cls = jnp.repeat(jnp.arange(C), len(commands))
    cmd = jnp.tile(jnp.stack(commands), (C, 1))
    st = jnp.tile(jnp.stack(starts), (C, 1))
    out = rollout.jit_walk(jax.vmap(one))(cls, cmd, st)
    E, L, T, turned = (np.asarray(a, np.float64).reshape(C, len(commands)) for a in out)
    e, v = E[:, 0] / L[:, 0], L[:, 0] / T[:, 0]
    cost_m = energy * e / (sim.mass * 9.81) + time / np.maximum(v, 1e-3)
    if turn_rate <= 0:
        z = np.zeros(C)
        return Rates(e, v, cost_m, z, z, z)
    rad = np.maximum(turned[:, 1], 1e-3)
    e_rad = np.maximum(E[:, 1] - e * L[:, 1], 0.0) / rad
    t_rad = np.maximum(T[:, 1] - L[:, 1] / np.maximum(v, 1e-3), 0.0) / rad
    return Rates(e, v, cost_m, e_rad, t_rad, energy * e_rad / (sim.mass * 9.81) + time * t_rad)


def route_cost(lam, problem: MissionProblem, cost_per_m, temps: Temps = Temps(cls=0.3, path=0.3), miss: float = 5.0,
               cost_per_rad=None):
    """(R (), path points) of the route the planner takes with Λ = lam (C,) (see the module
    docstring); cost_per_rad (C,): the turning cost per radian (None: turns cost nothing)."""
    _, pts, _ = plan_path(lam, problem, temps)
    mid = 0.5 * (pts[1:] + pts[:-1])
    ds = jnp.sqrt(jnp.sum(jnp.diff(pts, axis=0) ** 2, 1) + 1e-12) - 1e-6
    P = jnp.asarray(problem.class_prob, lam.dtype)
    look = jax.vmap(lambda x: relax.soft_lookup(P, problem.origin, problem.h, x, temps.cls))
    r = jnp.sum(ds * (look(mid) @ jnp.asarray(cost_per_m, lam.dtype)))
    if cost_per_rad is not None:
        r = r + turning_cost(pts, problem, jnp.asarray(cost_per_rad, lam.dtype), look)
    goal = jnp.asarray(problem.goal, lam.dtype)
    return r + miss * jnp.sqrt(jnp.sum((pts[-1] - goal) ** 2) + 1e-12), pts


def turning_cost(pts, problem: MissionProblem, cost_per_rad, look):
    """Σ_j |κ_j| Δs_j u(x_j) + |ψ_0 − ψ_start| u(start) along the path the walk follows (the
    points resampled and smoothed by relax.path_of, as the mission's follower sees them); |·| is
    smoothed (√(x² + 10⁻⁶)) so the cost stays differentiable on straight stretches. `look`: the
    vmapped soft class lookup (k, 2) → (k, C)."""
    path = relax.path_of(pts, problem.path_points)
    ds = jnp.diff(path.s)
    mids = 0.5 * (path.curv[1:] + path.curv[:-1])
    u = look(0.5 * (path.pts[1:] + path.pts[:-1])) @ cost_per_rad
    bend = jnp.sum(jnp.sqrt(mids**2 + 1e-6) * ds * u)
    d0 = path.heading[0] - problem.start[2]
    d0 = jnp.arctan2(jnp.sin(d0), jnp.cos(d0))
    return bend + jnp.sqrt(d0**2 + 1e-6) * (look(path.pts[:1]) @ cost_per_rad)[0]


def mean_route_cost_fn(problems, cost_per_m, temps: Temps = Temps(cls=0.3, path=0.3), cost_per_rad=None):
    """jit of θ = log Λ (C,) → (mean route cost over `problems`, its gradient); cost_per_rad (C,)
    adds the turning cost (see `route_cost`)."""
    def f(theta):
        return jnp.mean(jnp.stack([route_cost(jnp.exp(theta), pb, cost_per_m, temps, cost_per_rad=cost_per_rad)[0]
                                   for pb in problems]))

    return jax.jit(f), jax.jit(jax.value_and_grad(f))


class TuneResult(NamedTuple):
    """Λ (C,) tuned; history: list of (rollouts so far, mean cost) after each evaluation."""

    lam: np.ndarray
    history: list


def tune_lambda(problems, cost_per_m, lam0, iters: int = 30, lr: float = 0.15, temps: Temps = Temps(cls=0.3, path=0.3),
                progress=None, cost_per_rad=None) -> TuneResult:
    """Adam (optax) on log Λ minimising the mean route cost over `problems` (one route evaluation
    per problem per iteration counts as one rollout). Λ normalised so its largest entry is 1 (J =
    1/Λ: the route depends on Λ's ratios only)."""
    import optax

    _, vg = mean_route_cost_fn(problems, cost_per_m, temps, cost_per_rad)
    theta = jnp.log(jnp.asarray(lam0, jnp.float32))
    opt = optax.adam(lr)
    state = opt.init(theta)
    hist, best = [], (np.inf, theta)
    for it in range(iters):
        c, g = vg(theta)
        c = float(c)
        hist.append((len(problems) * (it + 1), c))
        if c < best[0]:
            best = (c, theta)
        if progress:
            progress(it + 1, c)
        upd, state = opt.update(g, state)
        theta = theta + upd
    lam = np.exp(np.asarray(best[1], np.float64))
    return TuneResult(lam / lam.max(), hist)


def mission_costs(lams: dict, problems, temps: Temps = Temps()) -> dict:
    """Full closed-loop mission cost (`mission_cost`: planner, path, controller, MJX walk) of each
    named Λ on each of `problems` (forward only): {name: (len(problems),) array}, the embodied
    judge of the tuned Λ (paired: every Λ walks the same worlds)."""
    from iartec_jax.tune.mission_cost import cost_fn, default_params

    costs = {name: [] for name in lams}
    for pb in problems:                      # one compilation per problem (its goal is static to the planner)
        f = cost_fn(pb, temps)
        for name, lam in lams.items():
            costs[name].append(float(f(default_params(pb, np.asarray(lam, np.float32)))))
    return {name: np.asarray(c) for name, c in costs.items()}


def walk_check(lams: dict, problems, temps: Temps = Temps()) -> dict:
    """The mean of `mission_costs` over the problems, per named Λ."""
    return {name: float(np.mean(c)) for name, c in mission_costs(lams, problems, temps).items()}


def write_mtcn(path, names, lam, provenance: dict | None = None) -> None:
    """{"mtcn": {class: Λ}, …provenance}: the `mtcn` field of a mission world (and `iartec mission --mtcn`)."""
    import json

    from iartec_jax.io import atomic_write_text

    d = dict(mtcn={n: float(v) for n, v in zip(names, lam)}, **(provenance or {}))
    atomic_write_text(path, json.dumps(d, indent=1))
