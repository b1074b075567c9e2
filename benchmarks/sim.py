"""Simulation benchmark: batched soil-coupled MJX walks (env-steps/s at batch 1, 64, 256, 1024,
forward and with reverse-mode gradients) against (a) MuJoCo C `mj_step1`/`mj_step2` in a Python loop with the
same penalty-soil forces computed in numpy each step (what a user would write today; one process
per core, all cores) and (b) `mujoco.rollout` of the same robot with MuJoCo's rigid contacts on a
floor (an upper bound without soil), all on this machine in this run.

Ours also computes the 215 sensor channels at 100 Hz; the peers do not. Also: the memory per
environment of batched PTP walks (`sim batch --contact ptp`: 10 s walks, a world of 6 m × 6 m)
with the PTP bed covering the world and with the moving bed, from XLA's memory analysis of the
compiled batched walk (arguments + outputs + temporaries, divided by the batch). `grad_over_forward`
is the gradient's throughput over the forward's at the gradient's batch, the two timed in turn (3
rounds, best of each); `grad_over_forward_rows` the same from the rows, measured minutes apart.
Usage: python benchmarks/sim.py [--json] [--quick]
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from iartec_jax.sim import crex, gait, rollout, runs, world
from timing import best_of_each

TERRAIN = "grass"


def _ctrl_sequence(sim, n_steps):
    """Servo targets (n_steps, nu) of the default tripod walk at 0.1 m/s (as the rollout computes)."""
    p = gait.gait_params()
    fn = jax.jit(jax.vmap(gait.command_ctrl(p, jnp.array([0.1, 0.0, 0.0]), sim.act_index, sim.ramp_time)))
    return np.asarray(fn(jnp.arange(n_steps) * sim.dt), np.float64)


def _np_sphere_force(z, R, k_c, k_phi, n):
    z = np.maximum(z, 0.0)
    zc = np.minimum(z, R)
    a = np.sqrt(np.maximum(2 * R * zc - zc * zc, 0.0))
    k = k_c / np.maximum(2 * a, 1e-6) + k_phi
    w_lo = np.maximum(z - R, 0.0)
    return 2 * np.pi * k * ((R - z) * (z ** (n + 1) - w_lo ** (n + 1)) / (n + 1) + (z ** (n + 2) - w_lo ** (n + 2)) / (n + 2))


def peer_numpy_loop(n_steps: int, seed: int = 0) -> float:
    """(a): MuJoCo C + numpy soil (6 feet + 4 belly points, heightfield lookup) in a Python loop.
    Returns steps/s of one process."""
    sim = rollout.make_sim()
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = crex.stand_qpos(m, clearance=0.005)
    mujoco.mj_forward(m, d)
    w, _ = world.uniform_world(TERRAIN, seed=seed)
    soil = {f: float(getattr(w.soil, f)[0]) for f in ("k_c", "k_phi", "n", "c", "phi", "K")}
    damp = float(w.damping[0])
    hh, hc, org = np.asarray(w.height, np.float64), float(w.height_cell), np.asarray(w.origin, np.float64)
    ctrl = _ctrl_sequence(sim, n_steps)
    feet = np.asarray(sim.feet)
    bx, by, bz = (v / 2 for v in sim.geometry.body_size)
    corners = np.array([[sx * (bx - 0.05), sy * (by - 0.04), -bz / 2 + 0.04] for sx in (1, -1) for sy in (1, -1)])
    R = np.array([0.03] * 6 + [0.04] * 4)
    ez = np.c_[np.zeros(10), np.zeros(10), R]
    slip, prev = np.zeros((10, 2)), None
    dt = m.opt.timestep
    t0 = time.perf_counter()
    for k in range(n_steps):
        mujoco.mj_step1(m, d)                   # the points where they are now (the walker's split step)
        low = np.concatenate([d.xpos[feet], d.xpos[1] + corners @ d.xmat[1].reshape(3, 3).T]) - ez
        u = np.clip((low[:, :2] - org) / hc, 0, np.array(hh.shape[::-1]) - 1.001)
        i0 = u.astype(int)
        f = u - i0
        h = ((1 - f[:, 0]) * (1 - f[:, 1]) * hh[i0[:, 1], i0[:, 0]] + f[:, 0] * (1 - f[:, 1]) * hh[i0[:, 1], i0[:, 0] + 1]
             + (1 - f[:, 0]) * f[:, 1] * hh[i0[:, 1] + 1, i0[:, 0]] + f[:, 0] * f[:, 1] * hh[i0[:, 1] + 1, i0[:, 0] + 1])
        rel = low.copy()
        rel[:, 2] -= h
        prev = rel if prev is None else prev
        vel = (rel - prev) / dt
        z = np.maximum(-rel[:, 2], 0.0)
        on = z > 0
        fn = _np_sphere_force(z, R, soil["k_c"], soil["k_phi"], soil["n"]) + damp * np.maximum(-vel[:, 2], 0) * on
        slip = np.where(on[:, None], slip + rel[:, :2] - prev[:, :2], 0.0)
        jm = np.sqrt((slip**2).sum(1) + 1e-16)
        zc = np.minimum(z, R)
        area = np.pi * np.maximum(2 * R * zc - zc**2, 0)
        ft = (soil["c"] * area + fn * np.tan(soil["phi"])) * (1 - np.exp(-jm / soil["K"]))
        F = np.c_[-ft[:, None] * slip / jm[:, None], fn]
        prev = rel
        d.xfrc_applied[feet] = crex.foot_wrench(F[:6], low[:6], d.xipos[feet])
        d.xfrc_applied[1] = crex.foot_wrench(F[6:], low[6:], d.xipos[1]).sum(0)
        d.ctrl[:] = ctrl[k]
        mujoco.mj_step2(m, d)
    return n_steps / (time.perf_counter() - t0)


def peer_rollout_rigid(batch: int, n_steps: int, nthread: int) -> float:
    """(b): mujoco.rollout of the robot with MuJoCo's rigid contacts (feet and floor); env-steps/s."""
    from mujoco import rollout as mjr

    xml = crex.crex_mjcf()
    xml = xml.replace('<flag contact="disable"/>', "").replace('iterations="1" ls_iterations="1" ', "")
    floor = '<geom name="floor" type="plane" size="0 0 1" contype="1" conaffinity="1"/>'
    xml = xml.replace("<worldbody>", "<worldbody>\n    " + floor)
    xml = xml.replace('<geom name="{}_foot"', "")
    for leg in crex.LEG_NAMES:
        xml = xml.replace(f'<geom name="{leg}_foot" type="sphere"',
                          f'<geom name="{leg}_foot" contype="1" conaffinity="1" type="sphere"')
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.qpos[:] = crex.stand_qpos(m, clearance=0.005)
    mujoco.mj_forward(m, d)
    sim = rollout.make_sim()
    state = np.zeros(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.tile(state, (batch, 1))
    ctrl = np.tile(_ctrl_sequence(sim, n_steps)[None], (batch, 1, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with mjr.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, init, ctrl[:, :10], nstep=10)        # warm-up
        t0 = time.perf_counter()
        r.rollout(m, datas, init, ctrl, nstep=n_steps)
        return batch * n_steps / (time.perf_counter() - t0)


def program(sim, batch: int, n_steps: int, grad: bool = False):
    """A no-argument callable running rollout_batch (forward), or the value-and-grad of the mean
    forward distance with respect to soil k_phi and gait lift, on `batch` walks of `n_steps`, and
    waiting for its result."""
    w, _ = world.uniform_world(TERRAIN)
    worlds = rollout.stack([w] * batch)
    params = rollout.stack([rollout.sim_params()] * batch)
    cmds = jnp.tile(jnp.array([[0.1, 0.0, 0.0]]), (batch, 1))
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    if not grad:
        return lambda: jax.block_until_ready(rollout.rollout_batch(sim, params, worlds, cmds, keys, n_steps)[1].body_pos)

    def objective(th):
        p = params.replace(gait=params.gait.replace(lift=params.gait.lift * th[1]))
        ws = worlds.replace(soil=worlds.soil.replace(k_phi=worlds.soil.k_phi * th[0]))
        log = jax.vmap(lambda p, w, c, k: rollout.rollout(sim, p, w, c, k, n_steps)[1])(p, ws, cmds, keys)
        return jnp.mean(log.body_pos[:, -1, 0])
    vg = rollout.jit_walk(jax.value_and_grad(objective))
    return lambda: jax.block_until_ready(vg(jnp.ones(2)))


def ours(sim, batch: int, n_steps: int, grad: bool = False):
    """Env-steps/s of `program` (forward or gradient); returns (steps/s, first-call seconds, the
    compiled callable)."""
    run = program(sim, batch, n_steps, grad)
    t0 = time.perf_counter()
    run()
    first = time.perf_counter() - t0
    reps = 2 if batch * n_steps < 100_000 else 1
    t0 = time.perf_counter()
    for _ in range(reps):
        run()
    per = (time.perf_counter() - t0) / reps
    return batch * n_steps / per, first - per, run


def ptp_bytes_per_env(bed: str, batch: int, seconds: float = 10.0) -> float:
    """Bytes per environment of the compiled batched PTP walk of `sim batch` on `bed`."""
    plan = runs.batch_plan(batch, ["sand", "tile"], 0)
    sim = runs.batch_sim(100.0, "ptp", plan, seconds, bed)
    cells = runs._batch_cells(plan, seconds)
    ws = rollout.stack([runs.square_world(["sand", "tile"], i % 2, cells)[0] for i in range(batch)])
    params = rollout.stack([rollout.sim_params()] * batch)
    cmds = jnp.asarray([p["command"] for p in plan], jnp.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), batch)
    starts = jnp.zeros((batch, 3), jnp.float32)
    n_steps = runs.n_steps_for(sim, seconds)
    ma = rollout.batched_rollout(sim, n_steps).lower(params, ws, cmds, keys, starts).compile().memory_analysis()
    total = ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes - ma.alias_size_in_bytes
    return total / batch


def _peer_worker(args):
    return peer_numpy_loop(*args)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="smaller sizes (smoke test)")
    a = ap.parse_args()
    cores = os.cpu_count() or 1
    batches = (1, 16) if a.quick else (1, 64, 256, 1024)
    n_steps = 100 if a.quick else 250
    sim = rollout.make_sim()
    info = dict(machine=platform.machine(), cpu_count=cores, jax=jax.__version__, mujoco=mujoco.__version__,
                devices=str(jax.devices()), xla_flags=os.environ.get("XLA_FLAGS", ""), terrain=TERRAIN,
                n_steps=n_steps, dt_s=sim.dt)
    print(f"machine: {info['machine']}, {cores} cores, jax {info['jax']} on {info['devices']}, mujoco {info['mujoco']}")
    fwd, compile_s, fwd_runs = {}, None, {}
    for b in batches:
        sps, c, run = ours(sim, b, n_steps)
        fwd_runs[b] = run
        fwd[b] = sps
        if b == batches[1]:
            compile_s = c
        print(f"ours forward   batch {b:5d}: {sps:10,.0f} env-steps/s  (first call +{c:.1f} s)")
    gb = batches[1]
    gsps, gc, grad_run = ours(sim, gb, n_steps, grad=True)
    print(f"ours gradient  batch {gb:5d}: {gsps:10,.0f} env-steps/s  (first call +{gc:.1f} s)")
    # grad_over_forward from the forward and the gradient at that batch timed in turn (both compiled
    # by now): the rows above ran minutes apart, and this machine's speed drifts over minutes
    t_fwd, t_grad = best_of_each([fwd_runs[gb], grad_run], 3, warm=False)
    print(f"  in turn at batch {gb}: forward {gb * n_steps / t_fwd:10,.0f}, gradient {gb * n_steps / t_grad:10,.0f} "
          f"env-steps/s = {t_fwd / t_grad:.2f}x")
    n_peer = 500 if a.quick else 2000
    one = peer_numpy_loop(n_peer)
    with mp.get_context("spawn").Pool(cores) as pool:
        t0 = time.perf_counter()
        pool.map(_peer_worker, [(n_peer, i) for i in range(cores)])
        wall = time.perf_counter() - t0
    # the pool's wall includes process start and model build; use each worker's loop rate instead
    with mp.get_context("spawn").Pool(cores) as pool:
        rates = pool.map(_peer_worker, [(n_peer, i) for i in range(cores)])
    peer_a = float(sum(rates))
    print(f"peer (a) C mj_step + numpy soil: {one:10,.0f} steps/s on one core, {peer_a:10,.0f} on {cores} processes "
          f"(pool wall {wall:.1f} s)")
    peer_b = peer_rollout_rigid(64 if not a.quick else 8, n_steps, cores)
    print(f"peer (b) mujoco.rollout, rigid contact, {cores} threads: {peer_b:10,.0f} env-steps/s")
    mb = 4 if a.quick else 16
    ptp_mem = {bed: ptp_bytes_per_env(bed, mb) for bed in runs.BEDS}
    print(f"batched PTP walks (10 s, 6 m x 6 m world, batch {mb}): {ptp_mem['world'] / 2**20:.1f} MiB per environment "
          f"with the world bed, {ptp_mem['moving'] / 2**20:.1f} MiB with the moving bed "
          f"(1024 walks: {1024 * ptp_mem['world'] / 2**30:.1f} vs {1024 * ptp_mem['moving'] / 2**30:.1f} GiB)")
    best_b = max(fwd, key=fwd.get)
    r = dict(best_env_steps_per_s=fwd[best_b], best_batch=best_b, speedup_vs_c_numpy=fwd[best_b] / peer_a,
             ratio_vs_rollout_rigid=fwd[best_b] / peer_b, grad_env_steps_per_s=gsps, grad_batch=gb, compile_s=compile_s,
             grad_compile_s=gc, grad_over_forward=t_fwd / t_grad, grad_over_forward_rows=gsps / fwd[gb],
             ptp_batch_bytes_per_env=ptp_mem["moving"],
             ptp_batch_bytes_per_env_world_bed=ptp_mem["world"], forward_env_steps_per_s={str(k): v for k, v in fwd.items()},
             c_numpy_steps_per_s_one_core=one, c_numpy_steps_per_s_all_cores=peer_a, rollout_rigid_env_steps_per_s=peer_b,
             **info)
    print(f"best: {r['best_env_steps_per_s']:,.0f} env-steps/s at batch {best_b} = {r['speedup_vs_c_numpy']:.2f}x peer (a) "
          f"on {cores} cores, {r['ratio_vs_rollout_rigid']:.2f}x peer (b); gradient {gsps:,.0f} env-steps/s "
          f"({r['grad_over_forward']:.2f}x the forward, in turn); "
          f"compile {compile_s:.1f} s")
    if a.json:
        print(json.dumps(r, separators=(",", ":")))


if __name__ == "__main__":
    main()
