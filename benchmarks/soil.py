"""Soil benchmark: PTP force steps (6 feet; 1024 robots) vs a plain numpy implementation of the same
discrete model, and fit time for a 30 s log vs scipy.optimize.least_squares on the same model.

Usage: python benchmarks/soil.py [--json] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from iartec_jax.soil import fit, objects, ptp, soils, testbed

SHAPE = objects.OBJECTS["S60F"]
H = 0.01
GRID = ptp.make_grid((-0.1, 0.1), (-0.1, 0.1), 0.05, H)   # one foot's local bed


def _params():
    s = soils.get_soil("dry_sand")
    N = jnp.arange(12, dtype=jnp.float32)
    table = (s.k_c / SHAPE.width + s.k_phi) * jnp.maximum(N - 1, 0) ** s.n * H**s.n
    return ptp.PTPParams(table=table, c=s.c, tan_phi=jnp.tan(s.phi), K=s.K, B=jnp.asarray(2e5), k_e=jnp.asarray(1e8))


def numpy_step(p, N, occ, pos_prev, pos, slip, dt):
    """Plain numpy port of one discrete PTP step (window = whole local bed), one foot."""
    nx, ny, nz = N.shape
    hx, hy, hz = GRID.h
    cx = GRID.origin[0] + (np.arange(nx) + 0.5) * hx - pos[0]
    cy = GRID.origin[1] + (np.arange(ny) + 0.5) * hy - pos[1]
    cz = GRID.origin[2] + (np.arange(nz) + 0.5) * hz
    r = SHAPE.dims[0]
    rho2 = cx[:, None] ** 2 + cy[None, :] ** 2
    cov = rho2 < r * r
    zb = pos[2] + r - np.sqrt(np.maximum(r * r - rho2, 0))
    O = (cov[:, :, None] & (cz[None, None, :] > zb[:, :, None])).astype(float)
    moved = N * O * (1 - occ)
    behind = np.concatenate([O[:, :, 1:], np.zeros((nx, ny, 1))], axis=2)
    D = (1 - O) * behind
    tot = D.sum(2, keepdims=True)
    end = np.zeros_like(D)
    end[:, :, 0] = 1
    w = np.where(tot > 1e-6, D / np.where(tot > 1e-6, tot, 1), end)
    N = N - moved + w * moved.sum(2, keepdims=True)
    table = np.asarray(p.table)
    L = table.size
    i = np.clip(np.floor(N), 0, L - 2).astype(int)
    lam = np.maximum(table[i] + (N - i) * (table[i + 1] - table[i]), 0)
    sig = (D * lam).sum(2)
    chi = cov * (D * np.clip(N, 0, 1)).sum(2)
    contact = float(chi.sum() > 0.5)
    delta = pos - pos_prev
    slip = (slip + delta[:2]) * contact
    sm = np.sqrt(slip @ slip + 1e-14)
    tau = (float(p.c) * chi + sig * float(p.tan_phi)) * (1 - np.exp(-sm / float(p.K)))
    fx = -(hx * hy * tau).sum() * slip[0] / sm
    fy = -(hx * hy * tau).sum() * slip[1] / sm
    g = np.sign(delta[0] / dt)
    if g != 0:
        Ob = O
        sh = np.zeros_like(Ob)
        if g > 0:
            sh[1:] = Ob[:-1]
        else:
            sh[:-1] = Ob[1:]
        press = float(p.B) * np.maximum(-cz, 0)
        fx -= g * hy * hz * ((1 - Ob) * sh * np.clip(N, 0, 1) * press).sum()
    return N, O, slip, np.array([fx, fy, hx * hy * sig.sum()])


def feet_trajs(T, n_feet, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.002
    ph = rng.uniform(0, 2 * np.pi, n_feet)
    z = -0.012 + 0.02 * np.sin(2 * np.pi * 1.0 * t[None, :] + ph[:, None])
    x = 0.03 * np.sin(2 * np.pi * 0.5 * t[None, :] + ph[:, None])
    return np.stack([x, 0 * x, z, 0 * x], -1).astype(np.float32)   # (n_feet, T, 4)


def bench_steps(quick):
    p = _params()
    T = 200 if quick else 1000
    trajs = jnp.asarray(feet_trajs(T, 6))
    # three compiled steps: the model without transport on the benchmark's bed, the same on the
    # taller bed the pile needs (3 cells above the surface), and with transport on that bed; timed
    # in turn within each round and the best round kept, so a slow spell of a shared machine hits
    # all three rather than one (the ratios are what the benchmark is for)
    grid_t = ptp.make_grid((-0.1, 0.1), (-0.1, 0.1), 0.05, H, n_above=3)
    p_t = p.replace(transport=jnp.asarray(1.0))
    runs = {}
    # and the transport step slumping every 4th step (`ptp.simulate(slump_every=4)`: cheaper, the
    # pile relaxes slower; its force difference to every step is reported)
    # and the smooth form (the one fits differentiate) on the taller bed, without and with transport;
    # its forces depend on the cells only through the pile, so it returns the final cells too (else
    # XLA drops the cells' update from the step without transport)
    def run(pp, grid, k, sm):
        def one(s, tr):
            final, out = ptp.simulate(pp, s, tr, 0.002, grid=grid, shape=SHAPE, unroll=4, slump_every=k, smooth=sm)
            return (out.force, final.N) if sm else out.force
        return jax.jit(jax.vmap(one))

    for key, pp, grid, k, sm in (("plain", p, GRID, 1, False), ("tall", p, grid_t, 1, False),
                                 ("transport", p_t, grid_t, 1, False), ("slump4", p_t, grid_t, 4, False),
                                 ("smooth", p, grid_t, 1, True), ("smooth_transport", p_t, grid_t, 1, True)):
        sim = run(pp, grid, k, sm)
        st = jax.vmap(lambda tr, grid=grid: ptp.init_state(grid, tr[0, :3]))(trajs)
        t0 = time.perf_counter()
        forces = jax.block_until_ready(sim(st, trajs))
        runs[key] = dict(fn=sim, state=st, forces=forces, compile_s=time.perf_counter() - t0, us=[])
    for _ in range(10):
        for r in runs.values():
            t0 = time.perf_counter()
            jax.block_until_ready(r["fn"](r["state"], trajs))
            r["us"].append((time.perf_counter() - t0) / T * 1e6)
    us_6, us_6_tall, us_6_t, us_6_k4, us_sm, us_sm_t = (min(runs[k]["us"]) for k in (
        "plain", "tall", "transport", "slump4", "smooth", "smooth_transport"))
    dfx = np.asarray(runs["slump4"]["forces"][..., 0] - runs["transport"]["forces"][..., 0])
    st6, ref_forces, compile_s = runs["plain"]["state"], runs["plain"]["forces"], runs["plain"]["compile_s"]
    # numpy: same model, same trajectories
    Tn = min(T, 200)
    t0 = time.perf_counter()
    np_forces = np.zeros((6, Tn, 3))
    for k in range(6):
        N = np.asarray(st6.N[k], float)
        occ = np.zeros_like(N)
        slip = np.zeros(2)
        prev = np.asarray(trajs[k, 0, :3], float)
        for t in range(Tn):
            pos = np.asarray(trajs[k, t, :3], float)
            N, occ, slip, f = numpy_step(p, N, occ, prev, pos, slip, 0.002)
            np_forces[k, t] = f
            prev = pos
    us_np = (time.perf_counter() - t0) / Tn * 1e6
    err = float(np.max(np.abs(np_forces - np.asarray(ref_forces[:, :Tn]))) / max(1.0, float(np.abs(np_forces).max())))
    # batch of robots
    B = 128 if quick else 1024
    Tb = 20 if quick else 50
    tb = jnp.asarray(np.tile(feet_trajs(Tb, 6), (B, 1, 1)))
    stb = jax.vmap(lambda tr: ptp.init_state(GRID, tr[0, :3]))(tb)
    simb = jax.jit(jax.vmap(lambda s, tr: ptp.simulate(p, s, tr, 0.002, grid=GRID, shape=SHAPE, unroll=4)[1].force))
    simb(stb, tb).block_until_ready()
    t0 = time.perf_counter()
    simb(stb, tb).block_until_ready()
    batch_steps = B * Tb / (time.perf_counter() - t0)
    return dict(us_per_step_6_feet=us_6, us_per_step_6_feet_transport=us_6_t, transport_step_ratio=us_6_t / us_6,
                us_per_step_6_feet_tall_bed=us_6_tall, transport_step_ratio_same_bed=us_6_t / us_6_tall,
                us_per_step_6_feet_transport_slump4=us_6_k4, transport_slump4_step_ratio=us_6_k4 / us_6,
                transport_slump4_fx_rms_diff_n=float(np.sqrt(np.mean(dfx ** 2))),
                us_per_step_6_feet_smooth=us_sm, us_per_step_6_feet_smooth_transport=us_sm_t,
                transport_step_ratio_smooth=us_sm_t / us_sm,
                numpy_us_per_step_6_feet=us_np, speedup_vs_numpy=us_np / us_6,
                numpy_max_rel_force_diff=err, batch_robots=B, batch_steps_per_s=batch_steps,
                compile_s=compile_s)


def bench_fit(quick):
    soil = soils.get_soil("dry_sand")
    cols = testbed.run_experiment(testbed.get_profile("S60_cycles"), soil, noise=0.2, seed=1)
    cols.update(path="S60_cycles", sha256="-")
    shape = objects.OBJECTS["S60"]
    h = 0.004
    iters = 10 if quick else 30
    case = fit.prepare(cols, shape, h)
    theta0 = fit.initial_theta([case]).astype(float)
    rf = jax.jit(lambda th: fit.residual_fn(case)(th)[0])

    def ours():
        return fit.fit([cols], shape, h=h, iters=iters)

    def theirs():
        return scipy.optimize.least_squares(lambda th: np.asarray(rf(jnp.asarray(th, jnp.float32)), float), theta0,
                                            method="trf", x_scale="jac", diff_step=1e-3, max_nfev=iters * 10)

    times = {}
    for name, f in (("ours", ours), ("scipy", theirs)):
        t0 = time.perf_counter()
        out = f()                       # cold: includes compiling the model
        times[name + "_cold"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = f()                       # warm: compiled functions reused (a second fit of the same setup)
        times[name + "_warm"] = time.perf_counter() - t0
        times[name + "_cost"] = float(out.history[-1]) if name == "ours" else float(np.sum(out.fun**2))
        if name == "ours":
            ours_run = out
    # at equal accuracy: when our (warm) fit first reached scipy's final cost
    reach = [t for c, t in zip(ours_run.history, ours_run.times) if c <= times["scipy_cost"]]
    to_scipy_cost = reach[0] if reach else float("inf")
    return dict(log_seconds=float(cols["t"][-1]), fit_s=times["ours_warm"], fit_s_to_scipy_cost=to_scipy_cost,
                fit_to_scipy_cost_vs_scipy=to_scipy_cost / times["scipy_warm"], scipy_fit_s=times["scipy_warm"],
                fit_vs_scipy=times["ours_warm"] / times["scipy_warm"], fit_cold_s=times["ours_cold"],
                scipy_fit_cold_s=times["scipy_cold"], fit_cold_vs_scipy=times["ours_cold"] / times["scipy_cold"],
                fit_cost=times["ours_cost"], scipy_cost=times["scipy_cost"])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="smaller sizes (smoke test)")
    a = ap.parse_args()
    info = dict(machine=platform.machine(), cpu_count=os.cpu_count(), jax=jax.__version__,
                devices=str(jax.devices()), xla_flags=os.environ.get("XLA_FLAGS", ""))
    r = dict(**bench_steps(a.quick), **bench_fit(a.quick), **info)
    print(f"machine: {info['machine']}, {info['cpu_count']} cores, jax {info['jax']} on {info['devices']}")
    print(f"PTP step, 6 feet (one robot):   {r['us_per_step_6_feet']:8.1f} us   numpy same model: "
          f"{r['numpy_us_per_step_6_feet']:8.1f} us   speedup {r['speedup_vs_numpy']:.1f}x "
          f"(max rel force diff {r['numpy_max_rel_force_diff']:.1e})")
    print(f"PTP step, 6 feet, with particle transport (pile, slumping): {r['us_per_step_6_feet_transport']:8.1f} us "
          f"= {r['transport_step_ratio']:.2f}x the step without ({r['transport_step_ratio_same_bed']:.2f}x the step "
          f"without on the same taller bed, {r['us_per_step_6_feet_tall_bed']:.1f} us)")
    print(f"  the same slumping every 4th step: {r['us_per_step_6_feet_transport_slump4']:8.1f} us = "
          f"{r['transport_slump4_step_ratio']:.2f}x the step without (fx rms {r['transport_slump4_fx_rms_diff_n']:.2f} N "
          f"from slumping every step)")
    print(f"  smooth form (fits), same taller bed: {r['us_per_step_6_feet_smooth']:8.1f} us without transport, "
          f"{r['us_per_step_6_feet_smooth_transport']:8.1f} us with it = {r['transport_step_ratio_smooth']:.2f}x")
    print(f"PTP batch of {r['batch_robots']} robots x 6 feet: {r['batch_steps_per_s']:,.0f} robot-steps/s "
          f"(compile {r['compile_s']:.1f} s)")
    print(f"fit of a {r['log_seconds']:.0f} s log: ours (LM, jacfwd) {r['fit_s']:.2f} s warm / {r['fit_cold_s']:.2f} s cold, "
          f"cost {r['fit_cost']:.4g}; scipy least_squares (same jitted model, 2-point) {r['scipy_fit_s']:.2f} s warm / "
          f"{r['scipy_fit_cold_s']:.2f} s cold, cost {r['scipy_cost']:.4g} -> ratio {r['fit_vs_scipy']:.2f} warm, "
          f"{r['fit_cold_vs_scipy']:.2f} cold; ours reaches scipy's final cost after {r['fit_s_to_scipy_cost']:.2f} s "
          f"(ratio {r['fit_to_scipy_cost_vs_scipy']:.2f})")
    if a.json:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
