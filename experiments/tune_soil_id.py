"""Soil identification from the robot's own walk (issue: gradients end to end, demonstration 3):
walks logged as `iartec sim walk` writes them (215 noisy channels, settings line) on soils that the
identification was never tuned on — published soils and random soils drawn inside the accepted
ranges — then the soil recovered by Levenberg–Marquardt with forward-mode Jacobians through the MJX
walk, against CMA-ES and random search on the same loss with a larger budget of rollouts.
Writes soil_id.csv and soil_id.png (loss vs rollouts); prints a table and the errors.
Usage: python experiments/tune_soil_id.py [--soils N] [--budget 200] [--seconds 4] [--out DIR] [--json]
"""
from __future__ import annotations

import json
import math
import tempfile
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.sim import runs
from iartec_jax.soil import soils
from iartec_jax.tune import search, soil_id
import expargs

PUBLISHED = ("sandy_loam", "clayey_soil", "snow", "lete_sand")


def random_soil(rng) -> dict:
    """A deformable soil drawn inside the published span (log-uniform moduli)."""
    return dict(k_c=float(rng.uniform(0, 2e4)), k_phi=float(np.exp(rng.uniform(np.log(2e5), np.log(6e6)))),
                n=float(rng.uniform(0.5, 1.5)), c=float(rng.uniform(200, 5e3)), phi=math.radians(rng.uniform(15, 38)),
                K=float(rng.uniform(0.006, 0.04)), gamma=15e3, k_e=2e8)


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--soils", type=int, default=1, help="random soils besides the published ones (default 1)")
    ap.add_argument("--budget", type=int, default=200, help="rollouts of CMA-ES and of random search (default 200)")
    ap.add_argument("--seconds", type=float, default=4.0)
    a, out = expargs.parse(ap, argv, "tune_soil_id_out")
    rng = np.random.default_rng(7)
    cases = [(n, dict(soils.SOILS[n])) for n in PUBLISHED] + [(f"random_{i}", random_soil(rng)) for i in range(a.soils)]
    rows, curves = [], {}
    for k, (name, truth) in enumerate(cases):
        truth = {f: truth[f] for f in soils.FIELDS}
        with tempfile.TemporaryDirectory() as td:
            sf = Path(td) / "soil.json"
            soils.write_soil(sf, truth)
            res = runs.walk(100.0, "sand", a.seconds, seed=k, soil=str(sf))
            log = Path(td) / "run.csv"
            runs.write_walk(log, res)
            rec = soil_id.read_walk(log)
        t0 = time.perf_counter()
        lm = soil_id.identify(rec, seconds=a.seconds)
        t_lm = time.perf_counter() - t0
        rp = soil_id.replay_of(rec, a.seconds)
        _, args = soil_id.residual_fn(rp, rec.channels, rec.meta["command"])
        batch = soil_id.compiled_batch(rp.sim, rp.n_steps)
        bf = lambda X: np.asarray(batch(jnp.asarray(X, jnp.float32), *args))      # noqa: E731
        x0 = soil_id.soil_to_theta(soil_id.START, rp.sim.radius, soil_id.stance_force(rp.sim))
        t0 = time.perf_counter()
        cm = search.cma_es(None, x0 / soil_id.SCALE, 0.5, a.budget, lo=soil_id.LO / soil_id.SCALE,
                           hi=soil_id.HI / soil_id.SCALE, batch=lambda X: bf(X * soil_id.SCALE), seed=k)
        cm = cm._replace(x=cm.x * soil_id.SCALE)
        t_cma = time.perf_counter() - t0
        rs = search.random_search(None, soil_id.LO, soil_id.HI, a.budget, batch=bf, seed=k)
        cma_soil = {f: float(v) for f, v in soil_id.theta_to_soil(jnp.asarray(cm.x, jnp.float32), rp.sim.radius,
                                                                 soil_id.stance_force(rp.sim)).items()}
        err = {f: abs(lm.soil[f] - truth[f]) / abs(truth[f]) for f in ("k_phi", "n", "phi")}
        err_cma = {f: abs(cma_soil[f] - truth[f]) / abs(truth[f]) for f in ("k_phi", "n", "phi")}
        lm_hist = lm.trace
        rows.append(dict(soil=name, **{f"true_{f}": truth[f] for f in ("k_phi", "n", "phi", "k_c", "c", "K")},
                         **{f"lm_{f}": lm.soil[f] for f in ("k_phi", "n", "phi", "k_c", "c", "K")},
                         lm_loss=lm.history[-1], lm_rollouts=lm.rollouts, lm_wall_s=t_lm,
                         err_k_phi=err["k_phi"], err_n=err["n"], err_phi=err["phi"],
                         cma_loss=cm.cost, cma_rollouts=a.budget, cma_wall_s=t_cma,
                         cma_err_k_phi=err_cma["k_phi"], cma_err_n=err_cma["n"], cma_err_phi=err_cma["phi"],
                         cma_to_lm=search.rollouts_to_reach(cm.history, lm.history[-1]),
                         lm_to_cma=search.rollouts_to_reach(lm.trace, cm.cost),
                         random_loss=rs.cost, random_to_lm=search.rollouts_to_reach(rs.history, lm.history[-1])))
        curves[name] = (lm_hist, cm.history, rs.history)
        r = rows[-1]
        print(f"{name:12s} k_phi {truth['k_phi']:.3g}→{lm.soil['k_phi']:.3g} ({err['k_phi']:.1%}), n {truth['n']:.3f}→"
              f"{lm.soil['n']:.3f} ({err['n']:.1%}), φ {math.degrees(truth['phi']):.1f}°→{math.degrees(lm.soil['phi']):.1f}° "
              f"({err['phi']:.1%}); LM loss {lm.history[-1]:.3f} in {lm.rollouts} rollouts ({t_lm:.0f} s); CMA-ES "
              f"{cm.cost:.3f} in {a.budget} (reaches LM's: {r['cma_to_lm']}; LM reaches CMA-ES's after {r['lm_to_cma']}); "
              f"random {rs.cost:.3f} "
              f"(reaches: {r['random_to_lm']})", flush=True)
    keys = list(rows[0])
    atomic_write_text(out / "soil_id.csv", ",".join(keys) + "\n" + "\n".join(
        ",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys) for r in rows) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, len(curves), figsize=(3.2 * len(curves), 3.2), squeeze=False)
    for i, (name, (lmh, ch, rh)) in enumerate(curves.items()):
        x = ax[0, i]
        x.semilogy([n for n, _ in ch], [c for _, c in ch], label="CMA-ES")
        x.semilogy([n for n, _ in rh], [c for _, c in rh], label="random search")
        x.semilogy([n for n, _ in lmh], [c for _, c in lmh], "k-", label="gradient (LM)")
        x.set(title=name, xlabel="rollouts", ylabel="loss (1 = sensor noise)" if i == 0 else None)
        x.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, out / "soil_id.png")
    worst = {f: max(r[f"err_{f}"] for r in rows) for f in ("k_phi", "n", "phi")}
    summary = dict(soils=len(rows), worst_error=worst, within_10pct=all(v <= 0.10 for v in worst.values()),
                   cma_reaches_lm=[r["cma_to_lm"] for r in rows], lm_reaches_cma=[r["lm_to_cma"] for r in rows],
                   lm_rollouts=[r["lm_rollouts"] for r in rows])
    print(f"worst relative error: k_phi {worst['k_phi']:.1%}, n {worst['n']:.1%}, φ {worst['phi']:.1%}")
    if a.json:
        print(json.dumps(summary))


if __name__ == "__main__":
    main()
