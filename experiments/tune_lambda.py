"""Λ per class from embodied cost (issue: gradients end to end, demonstration 1; thesis §7.5).

Embodied cost per metre of tile, grass and sand from MJX walks; Λ tuned by Adam through the planner
(navfn adjoint) and the relaxed path on random training worlds; compared on held-out random worlds
with the thesis's user-given Λ, the association rule's Λ (best class's cost / class cost, the
loop's learning rule applied to energy per metre) and uniform Λ — by route cost and by full
closed-loop MJX missions (planner → path → controller → walk). CMA-ES and random search on the same
objective with the same rollout budget. Writes lambda.json and lambda.png (cost vs rollouts).
Usage: python experiments/tune_lambda.py [--train 8] [--eval 8] [--walks 16] [--iters 30] [--out DIR] [--json]
"""
from __future__ import annotations

import json
import time

import jax.numpy as jnp
import numpy as np

from iartec_jax import tune
from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.mission.scenario import DEFAULT_MTCN
from iartec_jax.tune import lambda_tune as LT
from iartec_jax.tune import search
import expargs


def _paired(a, b) -> dict:
    """Paired difference a − b over the same worlds: mean, standard error, count of worlds with a < b."""
    d = np.asarray(a) - np.asarray(b)
    se = float(np.std(d, ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan")
    return dict(mean=float(np.mean(d)), stderr=se, lower=int(np.sum(d < 0)))


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--train", type=int, default=8)
    ap.add_argument("--eval", type=int, default=8)
    ap.add_argument("--walks", type=int, default=16, help="held-out worlds judged by full MJX missions")
    ap.add_argument("--iters", type=int, default=30)
    a, out = expargs.parse(ap, argv, "tune_lambda_out")
    t0 = time.perf_counter()
    sim = tune.tune_sim()
    train = [tune.problem_of(tune.tune_world(s), sim) for s in range(a.train)]
    held = [tune.problem_of(tune.tune_world(1000 + s), sim) for s in range(a.eval)]
    names = tune.tune_world(0).names
    rates = LT.class_rates(sim, train[0].world)
    print("embodied cost per class (MJX walks, 6 s at 0.15 m/s; turning: an arc at 0.3 rad/s):")
    for n, e, v, c, er, tr, cr in zip(names, rates.energy_per_m, rates.speed, rates.cost_per_m, rates.energy_per_rad,
                                      rates.time_per_rad, rates.cost_per_rad):
        print(f"  {n:6s} {e:7.0f} J/m  {v:.3f} m/s  cost {c:.3f} per m;  turning {er:6.0f} J/rad  {tr:.2f} s/rad  "
              f"cost {cr:.3f} per rad")
    cpr = rates.cost_per_rad
    t1 = time.perf_counter()
    res = LT.tune_lambda(train, rates.cost_per_m, np.ones(len(names)), iters=a.iters, cost_per_rad=cpr)
    t_grad = time.perf_counter() - t1
    f_train, _ = LT.mean_route_cost_fn(train, rates.cost_per_m, cost_per_rad=cpr)
    f_held, _ = LT.mean_route_cost_fn(held, rates.cost_per_m, cost_per_rad=cpr)
    budget = res.history[-1][0]
    per = len(train)
    fx = lambda th: float(f_train(jnp.asarray(th, jnp.float32)))                   # noqa: E731
    cm = search.cma_es(fx, np.zeros(len(names)), 0.7, 3 * budget, rollouts_per_eval=per, lo=np.log(0.02), hi=0.0)
    rs = search.random_search(fx, np.full(len(names), np.log(0.02)), np.zeros(len(names)), 3 * budget,
                              rollouts_per_eval=per)
    cands = dict(uniform=np.ones(len(names)), thesis=np.array([DEFAULT_MTCN[n] for n in names]),
                 association=rates.energy_per_m.min() / rates.energy_per_m, tuned=res.lam,
                 cma_es=np.exp(cm.x) / np.exp(cm.x).max())
    route = {k: dict(train=fx(np.log(v)), held_out=float(f_held(jnp.log(jnp.asarray(v, jnp.float32)))))
             for k, v in cands.items()}
    print("Λ (max 1) and mean route cost, train / held-out:")
    for k, v in cands.items():
        print(f"  {k:12s} {' '.join(f'{n}={x:.3f}' for n, x in zip(names, v))}   {route[k]['train']:.3f} / "
              f"{route[k]['held_out']:.3f}")
    grad_hist = list(zip([n for n, _ in res.history], np.minimum.accumulate([c for _, c in res.history])))
    grad_final = float(grad_hist[-1][1])
    reach = dict(cma_es=search.rollouts_to_reach(cm.history, grad_final),
                 random=search.rollouts_to_reach(rs.history, grad_final),
                 gradient_to_cma=search.rollouts_to_reach(grad_hist, cm.cost))
    print(f"gradient (Adam, best so far): {grad_final:.4f} after {budget} rollouts ({t_grad:.1f} s), CMA-ES's final "
          f"cost reached after {reach['gradient_to_cma']}; CMA-ES {cm.cost:.4f} after {cm.history[-1][0]} (reaches "
          f"the gradient's after {reach['cma_es']}); random search {rs.cost:.4f} after {rs.history[-1][0]} "
          f"(reaches it after {reach['random']})")
    walks = [tune.problem_of(tune.tune_world(1000 + s), sim) for s in range(a.walks)]
    t2 = time.perf_counter()
    per_world = LT.mission_costs({k: cands[k] for k in ("uniform", "thesis", "association", "tuned")}, walks)
    judged = {k: float(np.mean(v)) for k, v in per_world.items()}
    paired = {k: _paired(v, per_world["uniform"]) for k, v in per_world.items() if k != "uniform"}
    print(f"full closed-loop MJX missions on {len(walks)} held-out worlds (mean energy/(m g) + 5 × distance left; "
          f"{time.perf_counter() - t2:.0f} s); paired difference to uniform Λ, mean ± standard error, and the "
          "worlds where it is lower:")
    for k, v in judged.items():
        pr = paired.get(k)
        extra = "" if pr is None else (f"   {pr['mean']:+.3f} ± {pr['stderr']:.3f}, lower on {pr['lower']} of "
                                       f"{len(walks)}")
        print(f"  {k:12s} {v:.3f}{extra}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.plot([n for n, _ in res.history], np.minimum.accumulate([c for _, c in res.history]), label="gradient (Adam)")
    ax.plot([n for n, _ in cm.history], [c for _, c in cm.history], label="CMA-ES")
    ax.plot([n for n, _ in rs.history], [c for _, c in rs.history], label="random search")
    ax.set(xlabel="rollouts (route evaluations on one world)", ylabel="mean route cost on the training worlds",
           title="Λ per class by embodied route cost")
    ax.legend()
    fig.tight_layout()
    atomic_savefig(fig, out / "lambda.png")
    summary = dict(classes=list(names), energy_per_m=rates.energy_per_m.tolist(), speed=rates.speed.tolist(),
                   energy_per_rad=rates.energy_per_rad.tolist(), time_per_rad=rates.time_per_rad.tolist(),
                   cost_per_rad=rates.cost_per_rad.tolist(),
                   lam={k: v.tolist() for k, v in cands.items()}, route_cost=route, walk_check=judged,
                   walk_check_per_world={k: v.tolist() for k, v in per_world.items()}, walk_check_vs_uniform=paired,
                   gradient=dict(final=grad_final, rollouts=budget, wall_s=t_grad,
                                 reaches_cma=reach["gradient_to_cma"]),
                   cma_es=dict(final=cm.cost, rollouts=cm.history[-1][0], reaches_gradient=reach["cma_es"]),
                   random=dict(final=rs.cost, rollouts=rs.history[-1][0], reaches_gradient=reach["random"]),
                   wall_s=time.perf_counter() - t0)
    atomic_write_text(out / "lambda.json", json.dumps(summary, indent=1))
    if a.json:
        print(json.dumps(summary))


if __name__ == "__main__":
    main()
