"""Planning benchmark: our navigation function (JAX fast sweeping, factored at the goal; order 1 =
E*'s update, the default, and order 2) against scikit-fmm `travel_time(order=2)` on n² grids of the
unit square, in this run, with exact answers: (a) a point source in uniform cost (T = distance),
(b) two media with a straight interface (refraction, Snell's law; slowness 1 below, 2 above) and
(c) a smooth medium, speed 1 + 2y (circular rays, closed form). Errors are mean |T − exact| over
all cells (max in the table too); the empirical order is the log–log slope of the mean error over
n. The acceptance keys (time_ratio_vs_skfmm: the mean over (a) and (b) per size,
error_ratio_vs_skfmm, …) are for order 1; time_ratio_linear is (c)'s; `order2` holds the same for
order 2 (`order2_time_ratio_vs_skfmm` repeats its time ratio per size at the top level).
Replanning: a 10 × 10-cell cost change (raise ×5, new obstacle, lowering ×0.5) beside the goal's
quadrant (`replan_ratio`: their mean), `navfn.replan` from the previous solution against a full
solve of the changed map; then the same changes at random places (`replan_random`: median, p90,
max of the ratio). `patches`: three maps of high-contrast cost patches (no exact answer), both
orders' time and mean difference against scikit-fmm. `order2_profile`: where order 2's time goes at
the largest size (rounds, the sweeps' time per diagonal step, the Jacobi stop test).
Usage: python benchmarks/plan.py [--json] [--quick] [--sizes 256,512,1024] [--random-changes 8]
"""
from __future__ import annotations

import argparse
import json
import os
import platform

import jax
import numpy as np

from iartec_jax.plan import analytic, navfn
from iartec_jax.plan import eikonal as E
from iartec_jax.plan import second_order as S2
from timing import best_of_each


def best_of(fn, reps):
    return best_of_each([fn], reps)[0]


def cases(n):
    h = 1.0 / n
    y, x = np.mgrid[0:n, 0:n] * h
    gi, gj = n // 4, n // 2                              # goal cell (row, col)
    goal = (gj * h, gi * h)
    yi = (n // 2 - 0.5) * h                              # interface between rows n/2 − 1 and n/2
    v0 = 1.0 + 2.0 * goal[1]
    return h, gi, gj, goal, {
        "uniform": (np.ones((n, n)), analytic.point_uniform(x, y, *goal)),
        "refraction": (np.where(y < yi, 1.0, 2.0), analytic.refraction(x, y, goal[0], goal[1], yi, 1.0, 2.0)),
        "linear": (1.0 / (1.0 + 2.0 * y), analytic.linear_velocity(x, y, goal[0], goal[1], v0, 2.0)),
    }


def patch_maps(skfmm, reps, n=256, seeds=(0, 1, 2)):
    """Maps of cost patches (8 × 8 cells, cost e^(1.5·N(0,1)): contrasts of up to ~100), no exact
    answer: both orders' time against scikit-fmm's and their mean |T − scikit-fmm|, per map (the
    factored update's weak spot: rounds grow with the patches, see plan.eikonal.causal and
    plan.second_order.solve2)."""
    h, goal = 1.0 / n, (0.3, 0.4)
    phi = np.ones((n, n))
    phi[int(round(goal[1] / h)), int(round(goal[0] / h))] = 0.0
    fs = {o: jax.jit(lambda J, o=o: navfn.navigation(J, goal, h, order=o)) for o in (1, 2)}
    rows = []
    for seed in seeds:
        J = np.exp(1.5 * np.random.default_rng(seed).normal(size=(n // 8, n // 8))).repeat(8, 0).repeat(8, 1)
        Jj = jax.numpy.asarray(J, jax.numpy.float32)
        t_sk, t1, t2 = best_of_each([lambda: skfmm.travel_time(phi, 1.0 / J, dx=h, order=2),
                                     lambda: fs[1](Jj).block_until_ready(),
                                     lambda: fs[2](Jj).block_until_ready()], reps)
        S = np.asarray(skfmm.travel_time(phi, 1.0 / J, dx=h, order=2))
        d = {o: float(np.abs(np.asarray(fs[o](Jj)) - S).mean()) for o in (1, 2)}
        rows.append(dict(seed=seed, time_ratio_order1=t1 / t_sk, time_ratio_order2=t2 / t_sk, skfmm_s=t_sk,
                         mean_diff_order1=d[1], mean_diff_order2=d[2], mean_T=float(S.mean())))
        print(f"patches    {n:>6} seed {seed}: order 1 {t1:.4f} s ({t1 / t_sk:.2f}×), order 2 {t2:.4f} s "
              f"({t2 / t_sk:.2f}×), scikit-fmm {t_sk:.4f} s; mean |T − scikit-fmm| order 1 {d[1]:.2e}, "
              f"order 2 {d[2]:.2e} (mean T {S.mean():.3f})")
    return dict(n=n, maps=rows, time_ratio_order1=float(np.median([r["time_ratio_order1"] for r in rows])),
                time_ratio_order2=float(np.median([r["time_ratio_order2"] for r in rows])))


def order2_profile(n, reps):
    """Where order 2's time goes on each exact case at n²: the rounds of sweeps `solve2` takes, and
    per part (compiled separately, best of `reps`): the whole `navigation(order=2)`, the sheared
    statics (`prepare2`), one round of the four sweeps (`sweep_round2`, from the goal values), one
    Jacobi pass (the stop test after each round); per diagonal step of a sweep, and the share of
    the solve in sweeps (rounds × round ÷ whole)."""
    h, gi, gj, goal, cs = cases(n)
    out = {}
    for name, (Jn, _) in cs.items():
        J = jax.numpy.asarray(Jn, jax.numpy.float32)
        fixed, dist = (jax.numpy.asarray(a) for a in navfn.goal_cells(J.shape, (goal,), h))
        T0 = jax.numpy.where(fixed, J * dist, jax.numpy.inf)
        fac = E.factor_of(E.Source(jax.numpy.asarray([gi, gj], jax.numpy.float32), E.factor_slowness(J, (gi, gj))), J.shape, h)
        nav = jax.jit(lambda J: navfn.navigation(J, goal, h, order=2))
        prep = jax.jit(lambda J, fac, fixed: S2.prepare2(J, fac, fixed))
        rnd = jax.jit(lambda T, p: S2.sweep_round2(T, p, h))
        jac = jax.jit(lambda T, J, fac, fixed: S2.jacobi_update2(T, J, fac, fixed, h))
        rounds = int(jax.jit(lambda T0, J, fac, fixed: S2.solve2(T0, J, fac, fixed, h)[1])(T0, J, fac, fixed))
        P = prep(J, fac, fixed)
        t_nav, t_prep, t_round, t_jac = best_of_each([lambda: nav(J).block_until_ready(),
                                                     lambda: jax.block_until_ready(prep(J, fac, fixed)),
                                                     lambda: rnd(T0, P).block_until_ready(),
                                                     lambda: jac(T0, J, fac, fixed).block_until_ready()], reps)
        steps = 4 * (2 * n - 1)
        out[name] = dict(rounds=rounds, solve_s=t_nav, prepare_s=t_prep, round_s=t_round, jacobi_s=t_jac,
                         step_us=1e6 * t_round / steps, sweep_share=rounds * t_round / t_nav)
        print(f"order 2 profile {name:<10} n={n}: {rounds} round(s); solve {1e3 * t_nav:.1f} ms = prepare "
              f"{1e3 * t_prep:.1f} + {rounds} × round {1e3 * t_round:.1f} (4 sweeps × {2 * n - 1} diagonals, "
              f"{1e6 * t_round / steps:.1f} µs per diagonal of {n} lanes) + {rounds} × Jacobi {1e3 * t_jac:.1f}; "
              f"sweeps {100 * rounds * t_round / t_nav:.0f} % of the solve")
    return out


def main(argv=None):
    import skfmm

    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="sizes 128, 256; one repetition")
    ap.add_argument("--sizes", default=None)
    ap.add_argument("--random-changes", type=int, default=8, help="random places of the replan change (0: none)")
    a = ap.parse_args(argv)
    sizes = [int(s) for s in a.sizes.split(",")] if a.sizes else ([128, 256] if a.quick else [256, 512, 1024])
    reps = 1 if a.quick else 5
    info = dict(machine=platform.machine(), cpu_count=os.cpu_count(), jax=jax.__version__,
                skfmm=getattr(skfmm, "__version__", "?"), backend=jax.default_backend())
    print(f"machine: {info['machine']}, {info['cpu_count']} cores, jax {info['jax']} ({info['backend']}), "
          f"scikit-fmm {info['skfmm']}")
    print(f"{'case':<11}{'n':>6}{'order':>6}{'ours s':>9}{'skfmm s':>9}{'t ratio':>8}{'ours mean':>11}{'skfmm mean':>11}"
          f"{'e ratio':>8}{'ours max':>10}{'skfmm max':>10}{'max ratio':>10}")
    names = ("uniform", "refraction", "linear")
    res = {o: dict(time={}, time_linear={}, err={}, maxr={}, errs={k: {} for k in names}) for o in (1, 2)}
    skerrs = {k: {} for k in names}
    for n in sizes:
        h, gi, gj, goal, cs = cases(n)
        tr = {1: [], 2: []}
        for name, (J, exact) in cs.items():
            phi = np.ones((n, n))
            phi[gi, gj] = 0.0
            S = skfmm.travel_time(phi, 1.0 / J, dx=h, order=2)
            e_s = np.abs(np.asarray(S) - exact)
            skerrs[name][n] = float(e_s.mean())
            Jj = jax.numpy.asarray(J, jax.numpy.float32)
            fs = {o: jax.jit(lambda J, goal=goal, h=h, o=o: navfn.navigation(J, goal, h, order=o)) for o in (1, 2)}
            t_sk, t1, t2 = best_of_each([lambda: skfmm.travel_time(phi, 1.0 / J, dx=h, order=2),
                                         lambda: fs[1](Jj).block_until_ready(),
                                         lambda: fs[2](Jj).block_until_ready()], reps)
            for order, t_ours in ((1, t1), (2, t2)):
                T = np.asarray(fs[order](Jj))
                e_o = np.abs(T - exact)
                r = res[order]
                r["errs"][name][n] = float(e_o.mean())
                r["err"][f"{name}_{n}"] = float(e_o.mean() / e_s.mean())
                r["maxr"][f"{name}_{n}"] = float(e_o.max() / e_s.max())
                if name == "linear":
                    r["time_linear"][str(n)] = t_ours / t_sk
                else:
                    tr[order].append(t_ours / t_sk)
                print(f"{name:<11}{n:>6}{order:>6}{t_ours:>9.4f}{t_sk:>9.4f}{t_ours / t_sk:>8.2f}{e_o.mean():>11.2e}"
                      f"{e_s.mean():>11.2e}{e_o.mean() / e_s.mean():>8.3f}{e_o.max():>10.2e}{e_s.max():>10.2e}"
                      f"{e_o.max() / e_s.max():>10.3f}")
        for o in (1, 2):
            res[o]["time"][str(n)] = float(np.mean(tr[o]))

    def order(d):
        ns = np.array(sorted(d))
        e = np.array([d[k] for k in ns])
        return float(np.polyfit(np.log(1.0 / ns), np.log(e), 1)[0]) if len(ns) > 1 else None

    orders = {o: {k: order(res[o]["errs"][k]) for k in names} for o in (1, 2)}
    sk_orders = {k: order(skerrs[k]) for k in names}
    errs = res[1]["errs"]
    uniform_exact = max(errs["uniform"].values()) < 1e-6
    # one grid size has no slope: n/a (issue 17, item 2)
    fmt = lambda d: ", ".join(f"{k} {v:.2f}" if v is not None else f"{k} n/a (one size)" for k, v in d.items())  # noqa: E731
    print(f"empirical order (log–log slope of the mean error over h): ours order 1: {fmt(orders[1])}"
          f"{' (uniform exact to rounding: error ≤ 1e-6 at every size)' if uniform_exact else ''}; "
          f"ours order 2: {fmt(orders[2])}; scikit-fmm: {fmt(sk_orders)}")
    time_ratio, err_ratio, max_ratio = res[1]["time"], res[1]["err"], res[1]["maxr"]

    # replanning
    n = sizes[-1]
    h, gi, gj, goal, cs = cases(n)
    J = np.asarray(cs["uniform"][0], np.float32)
    f = jax.jit(lambda J: navfn.navigation(J, goal, h))
    T = f(J)
    r, c = int(0.55 * n), int(0.6 * n)
    rep = {}
    for kind, val in (("raise", 5.0), ("obstacle", np.inf), ("lower", 0.5)):
        J2 = J.copy()
        J2[r:r + 10, c:c + 10] = val
        T_full = np.asarray(f(J2))
        t_full, t_rep = best_of_each([lambda: f(J2).block_until_ready(),
                                      lambda: navfn.replan(T, J, J2, goal, h)[0].block_until_ready()], reps)
        T_rep, info_r = navfn.replan(T, J, J2, goal, h)
        fin = np.isfinite(T_full)
        diff = float(np.abs(np.asarray(T_rep)[fin] - T_full[fin]).max())
        same = bool(np.array_equal(np.isfinite(np.asarray(T_rep)), fin))
        rep[kind] = dict(ratio=t_rep / t_full, full_s=t_full, replan_s=t_rep, max_diff=diff, same_reachable=same,
                         box_cells=int(info_r["cells"]))
        print(f"replan {kind:<9} n={n}: full {t_full:.4f} s, replan {t_rep:.4f} s → ratio {t_rep / t_full:.3f}; "
              f"max |ΔT| vs full solve {diff:.1e}, box {info_r['cells']} cells")
    # the same changes at random places (seeded): near the goal a change shadows much of the map
    rng = np.random.default_rng(0)
    ratios, worst = [], 0.0
    for _ in range(a.random_changes):
        r, c = (int(v) for v in rng.integers(0, n - 10, 2))
        for kind, val in (("raise", 5.0), ("obstacle", np.inf), ("lower", 0.5)):
            J2 = J.copy()
            J2[r:r + 10, c:c + 10] = val
            T_full = np.asarray(f(J2))
            t_full, t_rep = best_of_each([lambda: f(J2).block_until_ready(),
                                          lambda: navfn.replan(T, J, J2, goal, h)[0].block_until_ready()], 2)
            fin = np.isfinite(T_full)
            worst = max(worst, float(np.abs(np.asarray(navfn.replan(T, J, J2, goal, h)[0])[fin] - T_full[fin]).max()))
            ratios.append(t_rep / t_full)
    rand = None
    if ratios:
        q = np.percentile(ratios, [50, 90, 100])
        rand = dict(n=len(ratios), median=float(q[0]), p90=float(q[1]), max=float(q[2]), max_diff=worst)
        print(f"replan at {a.random_changes} random places × 3 kinds, n={n}: ratio median {q[0]:.3f}, p90 {q[1]:.3f}, "
              f"max {q[2]:.3f}; max |ΔT| vs full solve {worst:.1e}")
    patches = patch_maps(skfmm, reps)
    profile = order2_profile(sizes[-1], reps)
    out = dict(time_ratio_vs_skfmm=time_ratio, time_ratio_linear=res[1]["time_linear"], replan_random=rand,
               error_ratio_vs_skfmm=err_ratio, max_error_ratio_vs_skfmm=max_ratio,
               replan_ratio=float(np.mean([v["ratio"] for v in rep.values()])), replan=rep,
               order_uniform=orders[1]["uniform"], order_refraction=orders[1]["refraction"],
               order_linear=orders[1]["linear"], uniform_exact=uniform_exact,
               skfmm_order_uniform=sk_orders["uniform"], skfmm_order_refraction=sk_orders["refraction"],
               skfmm_order_linear=sk_orders["linear"], mean_error=errs, skfmm_mean_error=skerrs,
               order2=dict(time_ratio_vs_skfmm=res[2]["time"], time_ratio_linear=res[2]["time_linear"],
                           error_ratio_vs_skfmm=res[2]["err"],
                           max_error_ratio_vs_skfmm=res[2]["maxr"], empirical_order=orders[2], mean_error=res[2]["errs"]),
               order2_time_ratio_vs_skfmm=res[2]["time"], order2_profile=profile, patches=patches, **info)
    if a.json:
        print(json.dumps(out, separators=(",", ":")))
    return out


if __name__ == "__main__":
    main()
