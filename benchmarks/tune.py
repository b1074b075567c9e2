"""Tuning benchmark: compile time and per-rollout cost of the gradients the tuning uses, against the
forward rollout measured in the same run: the full mission cost (planner → path → controller → MJX
walk; reverse mode), a walk's cost of transport w.r.t. gait and soil (reverse mode, and forward
mode with 1 and 4 tangents: the soil identification's Jacobian is forward mode), and the route
cost of the Λ tuning (navfn adjoint); and bare mjx.step calls, forward and reverse, for the
physics engine's own ratio, beside the walks' own physics step (its damped solve differentiated
by its own rule, sim.blocks.spd_solve). Batch 1 and a vmapped batch. Each row's forward and gradient
run in turn, 10 rounds, the best of each kept (`_pair`).
Usage: python benchmarks/tune.py [--seconds 2] [--batch 4] [--json]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import platform

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax import tune
from iartec_jax.sim import blocks, rollout, world
from iartec_jax.tune import lambda_tune as LT
from timing import best_of_each


def _pair(fwd, grad, *args, reps: int = 10):
    """((compile, best) of fwd, (compile, best) of grad), their runs taken in turn
    (`timing.best_of_each`). A compiled fwd reports its first compile time again."""
    first = []
    best = best_of_each([lambda fn=fn: jax.block_until_ready(fn(*args)) for fn in (fwd, grad)], reps, first=first)
    comp = [_COMPILED.setdefault(id(fn), t) for fn, t in zip((fwd, grad), first)]
    return (comp[0], best[0]), (comp[1], best[1])


_COMPILED = {}


def main(argv=None):
    ap = argparse.ArgumentParser(description="Compile time and per-rollout cost of the tuning's gradients "
                                             "against the forward rollout.")
    ap.add_argument("--seconds", type=float, default=2.0, help="walk length [s] (default 2)")
    ap.add_argument("--batch", type=int, default=4, help="vmapped batch of walks (default 4)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = []

    def add(name, timed, batch=1):
        (cf, tf), (cg, tg) = timed
        rows.append(dict(case=name, batch=batch, fwd_compile_s=cf, fwd_s=tf / batch, grad_compile_s=cg,
                         grad_s=tg / batch, ratio=tg / tf))
        print(f"{name:44s} batch {batch:3d}  forward {tf / batch * 1e3:8.1f} ms/rollout (compile {cf:5.1f} s)  "
              f"gradient {tg / batch * 1e3:8.1f} ms/rollout (compile {cg:5.1f} s)  ratio {tg / tf:5.2f}", flush=True)

    sim = rollout.make_sim(rate=50.0, ramp_time=0.5)
    n_steps = int(round(a.seconds / sim.dt / sim.substeps)) * sim.substeps
    w = world.uniform_world("sand", seed=0)[0]
    p0 = rollout.sim_params(noise=0.0, cycle=0.97)

    def cot(th):
        p = p0.replace(gait=p0.gait.replace(lift=th[0], cycle=th[1], body_height=th[2]))
        ww = w.replace(soil=w.soil.replace(k_phi=w.soil.k_phi * th[3]))
        _, log = rollout.rollout(sim, p, ww, jnp.array([0.15, 0.0, 0.0]), jax.random.PRNGKey(0), n_steps)
        return rollout.metrics(sim, log)["cost_of_transport"]

    th = jnp.array([0.085, 0.97, 0.225, 1.0])
    # MJX alone: the same number of bare mjx.step calls (no soil, no controller, no sensors), so
    # the walk's ratio can be read against the physics engine's own reverse-mode cost
    from mujoco import mjx

    def bare(q):
        d0 = sim.dx0.replace(qvel=sim.dx0.qvel.at[0].set(q[0]))
        d, _ = jax.lax.scan(lambda d, _: (mjx.step(sim.mx, d), None), d0, None, length=n_steps)
        return jnp.sum(d.qpos ** 2)

    def bare_walk_step(q):     # the walks' own physics step: MJX's stages, the damped solve by blocks.spd_solve
        d0 = sim.dx0.replace(qvel=sim.dx0.qvel.at[0].set(q[0]))
        d, _ = jax.lax.scan(jax.checkpoint(lambda d, _: (blocks.step_from_kinematics(sim.mx, mjx.kinematics(sim.mx, d)),
                                                         None)), d0, None, length=n_steps)
        return jnp.sum(d.qpos ** 2)

    q0 = jnp.array([0.1])
    jw = rollout.jit_walk
    add(f"bare mjx.step scan, reverse ({n_steps} steps)", _pair(jw(bare), jw(jax.grad(bare)), q0))
    add("bare walk step scan, reverse (checkpointed)", _pair(jw(bare_walk_step), jw(jax.grad(bare_walk_step)), q0))
    fwd = jw(cot)
    add(f"walk CoT, reverse (4 params, {a.seconds:g} s)", _pair(fwd, jw(jax.grad(cot)), th))
    add("walk CoT, forward mode 1 tangent", _pair(fwd, jw(lambda t: jax.jvp(cot, (t,), (jnp.eye(4)[0],))), th))
    add("walk CoT, forward mode 4 tangents (jacfwd)", _pair(fwd, jw(jax.jacfwd(cot)), th))
    B = a.batch
    thb = jnp.stack([th * (1 + 0.01 * i) for i in range(B)])
    add("walk CoT, reverse, vmapped", _pair(jw(jax.vmap(cot)), jw(jax.vmap(jax.grad(cot))), thb), batch=B)

    m = tune.tune_world(0)
    pb = dataclasses.replace(tune.problem_of(m, sim), n_samples=int(round(a.seconds * sim.rate)))
    p = tune.default_params(pb, [1.0, 1.0, 1.0])
    temps = tune.Temps(path=0.3, cls=0.3, edges=0.3, arrive=0.05)
    add("mission cost, reverse (all TuneParams)", _pair(tune.cost_fn(pb, temps), tune.cost_fn(pb, temps, grad=True), p))

    pbs = [tune.problem_of(tune.tune_world(s), sim) for s in range(4)]
    f, vg = LT.mean_route_cost_fn(pbs, np.array([6.3, 4.4, 7.5]))
    add("route cost (4 worlds), navfn adjoint", _pair(f, vg, jnp.zeros(3)), batch=4)

    summary = dict(machine=platform.processor() or platform.machine(), devices=str(jax.devices()), rows=rows)
    if a.json:
        print(json.dumps(summary))


if __name__ == "__main__":
    main()
