"""The α–β rule (thesis §7.4, Fig 7.3, Eq 7.20) against the planner: for random (α, β) draws, the
route the planner takes on the Fig 7.3 layout (see `plan/alpha_beta.py`) versus the rule
α > (β² + 4)/(β² − 4). Writes alpha_beta.csv (α, β, threshold, rule, planner) and alpha_beta.png
(the draws in the α–β plane over the rule's boundary), prints the agreement outside the ±5 % band.
Usage: python experiments/alpha_beta.py [--n 200] [--seed 0] [--out DIR] [--json]
"""
from __future__ import annotations

import json

import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.plan import alpha_beta as AB
import expargs


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--band", type=float, default=0.05, help="relative band around the boundary left out of the score")
    a, out = expargs.parse(ap, argv, "alpha_beta_out")
    rng = np.random.default_rng(a.seed)
    rows = []
    for k in range(a.n):
        al, be = float(rng.uniform(1.02, 6.0)), float(rng.uniform(1.8, 8.0))
        th = float(AB.threshold(be))
        rule = bool(AB.prefers_alternative(al, be))
        plan = AB.planner_route(al, be) == "alternative"
        rows.append((al, be, th, rule, plan))
        if (k + 1) % 20 == 0:
            print(f"{k + 1}/{a.n} draws", flush=True)
    R = np.array(rows, dtype=float)
    outside = ~(np.isfinite(R[:, 2]) & (np.abs(R[:, 0] / R[:, 2] - 1) < a.band))
    agree = float(np.mean(R[outside, 3] == R[outside, 4]))
    agree_all = float(np.mean(R[:, 3] == R[:, 4]))
    atomic_write_text(out / "alpha_beta.csv", "alpha,beta,threshold,rule_alternative,planner_alternative\n" +
                      "".join(f"{r[0]:.5f},{r[1]:.5f},{r[2]:.5f},{int(r[3])},{int(r[4])}\n" for r in R))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    b = np.linspace(2.02, 8, 300)
    ax.plot(b, AB.threshold(b), "k-", label="α = (β²+4)/(β²−4)")
    for val, mk, lab in ((1, "o", "planner: alternative"), (0, "x", "planner: direct")):
        m = R[:, 4] == val
        ax.scatter(R[m, 1], R[m, 0], marker=mk, s=18, label=lab)
    ax.set_ylim(1, 6)
    ax.set_xlabel("β = D / a")
    ax.set_ylabel("α = J_worse / J_better")
    ax.set_title(f"planner vs rule: {100 * agree:.1f} % agree outside ±{100 * a.band:.0f} %")
    ax.legend(fontsize=8)
    atomic_savefig(fig, out / "alpha_beta.png")
    print(f"agreement outside the ±{100 * a.band:.0f} % band: {100 * agree:.1f} % of {int(outside.sum())} draws "
          f"(all draws: {100 * agree_all:.1f} %) → {out}/alpha_beta.csv, alpha_beta.png")
    res = dict(agreement=agree, agreement_all=agree_all, n=a.n, n_outside_band=int(outside.sum()))
    if a.json:
        print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
