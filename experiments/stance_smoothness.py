"""Stance on rigid and soft floors (issue: soil that moves, rigid floors): the default tripod walks
4 s at 0.1 m/s on each terrain, logged at the 500 Hz physics rate; per terrain the touchdowns per
foot per gait cycle (1 = no chatter), the stance sinkage (mean, max), and the 95th percentile of its
second difference inside stances (a bouncing foot makes it millimetres). Writes stance.json and
stance.png (one foot's sinkage against time per terrain).
Usage: python experiments/stance_smoothness.py [--terrains tile,pavement,grass,sand] [--out DIR] [--json]
"""
from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.sim import rollout, world
import expargs


def stance_stats(sim, log, cycle: float, settle: float) -> dict:
    """Touchdowns per foot per cycle, stance sinkage [mm] and its second difference [mm] after
    `settle` [s], from a WalkLog of one walk."""
    t = np.asarray(log.t)
    keep = t > settle
    c, z = np.asarray(log.contact)[keep] > 0, np.asarray(log.sinkage)[keep]
    cycles = (t[keep][-1] - t[keep][0]) / cycle
    touch = np.sum(~c[:-1] & c[1:], 0) / cycles
    steady = c[2:] & c[1:-1] & c[:-2]
    jerk = np.abs(z[2:] - 2 * z[1:-1] + z[:-2])[steady]
    return dict(touchdowns_per_cycle=[round(float(v), 2) for v in touch], sinkage_mean_mm=float(z[c].mean() * 1e3),
                sinkage_max_mm=float(z[c].max() * 1e3), second_difference_p95_mm=float(np.percentile(jerk, 95) * 1e3))


def _terrains(text: str) -> list:
    names = [n for n in text.split(",") if n]
    unknown = [n for n in names if n not in world.TERRAINS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown {unknown or text!r} (built-in: {', '.join(sorted(world.TERRAINS))})")
    return names


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--terrains", default="tile,pavement,grass,sand", type=_terrains,
                    help="comma-separated built-in terrains (default tile,pavement,grass,sand)")
    a, out = expargs.parse(ap, argv, "stance_out")             # a bad --terrains fails before --out is made
    names = a.terrains
    sim = rollout.make_sim(rate=500.0, ramp_time=0.5)
    p = rollout.sim_params(noise=0.0)
    n_steps = 2000
    walk = jax.jit(lambda w: rollout.rollout(sim, p, w, jnp.array([0.1, 0.0, 0.0]), jax.random.PRNGKey(0), n_steps)[1])
    rows, traces = {}, {}
    for n in names:
        log = walk(world.uniform_world(n, seed=0)[0])
        rows[n] = stance_stats(sim, log, float(p.gait.cycle), sim.ramp_time + 0.5)
        traces[n] = (np.asarray(log.t), np.asarray(log.sinkage)[:, 0] * 1e3)
        r = rows[n]
        print(f"{n:9s} touchdowns/foot/cycle {r['touchdowns_per_cycle']}  stance sinkage mean {r['sinkage_mean_mm']:.2f} "
              f"max {r['sinkage_max_mm']:.2f} mm  second difference p95 {r['second_difference_p95_mm']:.3f} mm", flush=True)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    for n, (t, z) in traces.items():
        ax.plot(t, z, lw=0.8, label=n)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("left front foot sinkage [mm]")
    ax.set_title("Stance sinkage at the 500 Hz physics rate, default tripod, 0.1 m/s")
    ax.legend()
    atomic_savefig(fig, out / "stance.png", dpi=120)
    atomic_write_text(out / "stance.json", json.dumps(rows, indent=1))
    if a.json:
        worst = max(max(r["touchdowns_per_cycle"]) for r in rows.values())
        print(json.dumps(dict(terrains=rows, max_touchdowns_per_cycle=worst)))


if __name__ == "__main__":
    main()
