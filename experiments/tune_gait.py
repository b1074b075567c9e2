"""A gait per terrain class (issue: gradients end to end, demonstration 2; thesis §9.2): cycle, lift,
body height and duty of the tripod tuned per class by Adam through the MJX walk from the best of a
forward screen of 8 gaits (cost of transport at 0.15 m/s, mean sinkage bounded at 2 cm), trained on
two roughness seeds, judged on three others and on walks twice as long; CMA-ES and random search per
class on the same training objective with three times the gradient's rollouts. Writes gaits.json
(the file `--gaits` reads), gait.json (summary) and gait.png (cost vs rollouts per class).
Usage: python experiments/tune_gait.py [--terrains tile,grass,sand] [--iters 12] [--screen 8] [--out DIR] [--json]
"""
from __future__ import annotations

import json
import time

import jax.numpy as jnp
import numpy as np

from iartec_jax import tune
from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.tune import gait_tune as GT
from iartec_jax.tune import search
import expargs


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--terrains", default="tile,grass,sand")
    ap.add_argument("--iters", type=int, default=12)
    ap.add_argument("--screen", type=int, default=8, help="gaits screened before Adam (default 8)")
    a, out = expargs.parse(ap, argv, "tune_gait_out")
    names = [t for t in a.terrains.split(",") if t]
    sim = tune.tune_sim()
    task = GT.GaitTask()
    seeds = (0, 1)
    t0 = time.perf_counter()
    res = GT.tune_gaits(sim, names, task, iters=a.iters, seeds=seeds, screen=a.screen,
                        progress=lambda i, c: print(f"  Adam {i}: mean training cost {c:.3f}", flush=True))
    t_grad = time.perf_counter() - t0
    budget = res.history[-1][0]                       # rollouts per class
    bc = GT.batch_cost(sim, task)
    x0 = GT.x_of(GT.start_gait())
    per_class = {}
    for c, n in enumerate(names):
        ws = [GT.class_worlds(names, s) for s in seeds]
        wc = [jax_tree_index(w, c) for w in ws]
        fb = lambda X: np.mean([np.asarray(bc(jnp.asarray(X, jnp.float32), w)) for w in wc], 0)   # noqa: E731
        cm = search.cma_es(None, x0, 0.5, 3 * budget, rollouts_per_eval=len(seeds), lo=-4.0, hi=4.0, batch=fb, seed=c)
        rs = search.random_search(None, np.full(4, -4.0), np.full(4, 4.0), 3 * budget, rollouts_per_eval=len(seeds),
                                  batch=fb, seed=c)
        gh = [(0, float(res.start_cost[c]))] + [(k, float(v[c])) for k, v in res.history]
        per_class[n] = dict(gradient=gh, cma=cm, random=rs,
                            cma_reaches=search.rollouts_to_reach(cm.history, gh[-1][1]),
                            random_reaches=search.rollouts_to_reach(rs.history, gh[-1][1]),
                            gradient_reaches_cma=search.rollouts_to_reach(gh, cm.cost))
        print(f"{n}: gradient {gh[0][1]:.3f} → {gh[-1][1]:.3f} in {budget} rollouts (screen {gh[1][1]:.3f} after "
              f"{gh[1][0]}; non-finite gradients {res.nonfinite[c]}); CMA-ES {cm.cost:.3f} in "
              f"{cm.history[-1][0]} (reaches the gradient's after {per_class[n]['cma_reaches']}; the gradient reaches "
              f"CMA-ES's after {per_class[n]['gradient_reaches_cma']}); random "
              f"{rs.cost:.3f} (after {per_class[n]['random_reaches']})", flush=True)
    start = {n: dict(GT.START) for n in names}
    cma_gaits = {n: {k: float(getattr(GT.gait_of(per_class[n]["cma"].x, GT.start_gait()), k)) for k in GT.FIELDS}
                 for n in names}
    long = task._replace(seconds=2 * task.seconds)
    judged = {}
    for label, g in (("start", start), ("gradient", res.gaits), ("cma_es", cma_gaits)):
        judged[label] = dict(held_out=GT.evaluate(sim, names, g, task).tolist(),
                             held_out_long=GT.evaluate(sim, names, g, long).tolist())
    print("held-out cost per class (roughness seeds 11–13; then walks twice as long):")
    for label, v in judged.items():
        print(f"  {label:9s} " + "  ".join(f"{n} {a_:.3f} / {b:.3f}" for n, a_, b in
                                        zip(names, v["held_out"], v["held_out_long"])))
    for n in names:
        g = res.gaits[n]
        print(f"  tuned {n}: cycle {g['cycle']:.3f} s, lift {g['lift'] * 100:.1f} cm, body height "
              f"{g['body_height'] * 100:.1f} cm, duty {g['duty']:.3f}")
    GT.write_gaits(out / "gaits.json", res.gaits, provenance=dict(source="experiments/tune_gait.py", task=task._asdict()))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.4), squeeze=False)
    for i, n in enumerate(names):
        pc, x = per_class[n], ax[0, i]
        x.plot(*zip(*pc["gradient"]), label="gradient (Adam)")
        x.plot(*zip(*pc["cma"].history), label="CMA-ES")
        x.plot(*zip(*pc["random"].history), label="random search")
        x.set(title=n, xlabel="rollouts", ylabel="best training cost (CoT + sinkage penalty)" if i == 0 else None)
        x.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, out / "gait.png")
    summary = dict(classes=names, gaits=res.gaits, cma_gaits=cma_gaits, judged=judged, gradient_rollouts=budget,
                   gradient_wall_s=t_grad,
                   search={n: dict(gradient_final=v["gradient"][-1][1], cma_final=v["cma"].cost,
                                   random_final=v["random"].cost, cma_reaches=v["cma_reaches"],
                                   random_reaches=v["random_reaches"],
                                   gradient_reaches_cma=v["gradient_reaches_cma"]) for n, v in per_class.items()})
    atomic_write_text(out / "gait.json", json.dumps(summary, indent=1))
    if a.json:
        print(json.dumps(summary))


def jax_tree_index(tree, i):
    import jax

    return jax.tree_util.tree_map(lambda v: v[i], tree)


if __name__ == "__main__":
    main()
