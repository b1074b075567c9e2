"""Λ per class tuned by gradient from embodied cost (thesis §7.5 and §9.2).

The planner's Λ decide where the robot walks; what a route costs is embodied: the energy and time
the robot spends per metre of each terrain class. Both parts are differentiable here:

    rates r_c = w_E e_c / (m g) + w_t / v_c        per metre of class c, from MJX walks on class c
                                                   (e_c energy per metre [J/m], v_c speed [m/s])
    route cost R(Λ) = Σ_k |p_{k+1} − p_k| Σ_c q_c(m_k) r_c  along the planned (soft) path p(Λ)
                      + w_miss |p_end − goal|

with q the soft class lookup (relax.soft_lookup, width τ_cls) of the true class map at the segment
midpoints m_k, and p(Λ) the planner (navfn) and the relaxed descent. ∂R/∂Λ runs through the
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
    weighted sum of the route cost)."""

    energy_per_m: np.ndarray
    speed: np.ndarray
    cost_per_m: np.ndarray


def class_rates(sim: rollout.Sim, world, gaits=None, speed: float = 0.15, seconds: float = 6.0, seed: int = 0,
                energy: float = 1.0, time: float = 0.0) -> Rates:
    """Energy per metre and speed of straight walks on each class c of `world`: the world's ground
    (heightfield) with class c everywhere, from 0.5 m inside its west edge along +x, with one gait
    per class (GaitParams with a leading (C,) axis; default tripod), at forward command `speed`
    [m/s] for `seconds` [s] after the start ramp. cost_per_m = energy·e/(m g) + time/v."""
    C = int(world.damping.shape[0])
    n_steps = runs.n_steps_for(sim, seconds + sim.ramp_time)
    H, W = np.asarray(world.classes).shape
    cell = float(world.cell)
    if W * cell < 1.0 + speed * (seconds + sim.ramp_time):
        raise ValueError(f"the world ({W * cell:g} m long) is too short for {seconds:g} s at {speed:g} m/s")
    start = jnp.asarray([float(world.origin[0]) + 0.5, float(world.origin[1]) + H * cell / 2, 0.0], jnp.float32)

    def one(c):
        w = world.replace(classes=jnp.full((H, W), c, jnp.int32))
        g = rollout.sim_params().gait if gaits is None else jax.tree_util.tree_map(lambda v: v[c], gaits)
        p = rollout.SimParams(gait=g, noise=jnp.zeros((), jnp.float32))
        _, log = rollout.rollout(sim, p, w, jnp.asarray([speed, 0.0, 0.0]), jax.random.PRNGKey(seed), n_steps, start)
        m = rollout.metrics(sim, log, start)
        return jnp.sum(log.energy) / m["distance_m"], m["speed_m_s"]

    e, v = rollout.jit_walk(jax.vmap(one))(jnp.arange(C))
    e, v = np.asarray(e, np.float64), np.asarray(v, np.float64)
    return Rates(e, v, energy * e / (sim.mass * 9.81) + time / np.maximum(v, 1e-3))


def route_cost(lam, problem: MissionProblem, cost_per_m, temps: Temps = Temps(cls=0.3, path=0.3), miss: float = 5.0):
    """(R (), path points) of the route the planner takes with Λ = lam (C,) (see the module docstring)."""
    _, pts, _ = plan_path(lam, problem, temps)
    mid = 0.5 * (pts[1:] + pts[:-1])
    ds = jnp.sqrt(jnp.sum(jnp.diff(pts, axis=0) ** 2, 1) + 1e-12) - 1e-6
    P = jnp.asarray(problem.class_prob, lam.dtype)
    q = jax.vmap(lambda x: relax.soft_lookup(P, problem.origin, problem.h, x, temps.cls))(mid)
    r = jnp.sum(ds * (q @ jnp.asarray(cost_per_m, lam.dtype)))
    goal = jnp.asarray(problem.goal, lam.dtype)
    return r + miss * jnp.sqrt(jnp.sum((pts[-1] - goal) ** 2) + 1e-12), pts


def mean_route_cost_fn(problems, cost_per_m, temps: Temps = Temps(cls=0.3, path=0.3)):
    """jit of θ = log Λ (C,) → (mean route cost over `problems`, its gradient)."""
    def f(theta):
        return jnp.mean(jnp.stack([route_cost(jnp.exp(theta), pb, cost_per_m, temps)[0] for pb in problems]))

    return jax.jit(f), jax.jit(jax.value_and_grad(f))


class TuneResult(NamedTuple):
    """Λ (C,) tuned; history: list of (rollouts so far, mean cost) after each evaluation."""

    lam: np.ndarray
    history: list


def tune_lambda(problems, cost_per_m, lam0, iters: int = 30, lr: float = 0.15, temps: Temps = Temps(cls=0.3, path=0.3),
                progress=None) -> TuneResult:
    """Adam (optax) on log Λ minimising the mean route cost over `problems` (one route evaluation
    per problem per iteration counts as one rollout). Λ normalised so its largest entry is 1 (J =
    1/Λ: the route depends on Λ's ratios only)."""
    import optax

    _, vg = mean_route_cost_fn(problems, cost_per_m, temps)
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


def walk_check(lams: dict, problems, temps: Temps = Temps()) -> dict:
    """Mean full closed-loop mission cost (`mission_cost`: planner, path, controller, MJX walk) of
    each named Λ over `problems` (forward only): the embodied judge of the tuned Λ."""
    from iartec_jax.tune.mission_cost import cost_fn, default_params

    costs = {name: [] for name in lams}
    for pb in problems:                      # one compilation per problem (its goal is static to the planner)
        f = cost_fn(pb, temps)
        for name, lam in lams.items():
            costs[name].append(float(f(default_params(pb, np.asarray(lam, np.float32)))))
    return {name: float(np.mean(c)) for name, c in costs.items()}


def write_mtcn(path, names, lam, provenance: dict | None = None) -> None:
    """{"mtcn": {class: Λ}, …provenance}: the `mtcn` field of a mission world (and `iartec mission --mtcn`)."""
    import json

    from iartec_jax.io import atomic_write_text

    d = dict(mtcn={n: float(v) for n, v in zip(names, lam)}, **(provenance or {}))
    atomic_write_text(path, json.dumps(d, indent=1))
