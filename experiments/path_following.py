"""Path following (thesis §7.6–7.8, §8.5): thousands of starts simulated at once (vmap) for each
controller on a curved path and on a GPS-like arbitrary path (a noisy random polyline of waypoints,
as a route from a map), reporting convergence in distance travelled (|d| < 1 cm), overshoot, final
error and command bounds; and the region of attraction of the input-scaling law compared with the
region (7.28) as read in `plan/follow.py`. Writes path_following.csv, path_following.png.
Usage: python experiments/path_following.py [--n 2000] [--out DIR] [--json]
"""
from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.plan import follow as F
import expargs


def gps_path(seed=0, n_way=12, spacing=2.0, noise=0.15):
    """A route through random waypoints (turns up to ±60°), resampled and lightly smoothed, with
    GPS-like jitter on the waypoints."""
    rng = np.random.default_rng(seed)
    hd, p, pts = 0.0, np.zeros(2), [np.zeros(2)]
    for _ in range(n_way):
        hd += rng.uniform(-np.pi / 3, np.pi / 3)
        p = p + spacing * np.array([np.cos(hd), np.sin(hd)])
        pts.append(p + rng.normal(0, noise, 2))
    return F.resample(np.array(pts), 0.05, smooth=8)


def run(name, g, path, starts, dt, steps):
    sim = jax.jit(jax.vmap(lambda s: F.simulate(name, g, path, s, dt, steps)))
    r = sim(jnp.asarray(starts, jnp.float32))
    return {k: np.asarray(v) for k, v in r.items()}


def summarise(r, tol=0.01):
    """Per-run `follow.metrics` of a batch of runs, pooled: share converged, distances, overshoot."""
    ms = [F.metrics({k: v[i] for k, v in r.items()}, tol) for i in range(len(r["d"]))]
    conv = np.array([np.nan if m["converged_after"] is None else m["converged_after"] for m in ms])
    return dict(converged=float(np.mean(np.isfinite(conv))), conv_median_m=float(np.nanmedian(conv)),
                conv_p95_m=float(np.nanpercentile(conv, 95)) if np.isfinite(conv).any() else None,
                overshoot_median_m=float(np.median([m["overshoot"] for m in ms])),
                final_d_max_m=float(max(m["final_d"] for m in ms)), max_v=float(max(m["max_v"] for m in ms)),
                max_omega=float(max(m["max_omega"] for m in ms))), conv


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a, out = expargs.parse(ap, argv, "path_following_out")
    rng = np.random.default_rng(a.seed)
    g = F.Gains(v=0.2, w_max=1.5)
    dt = 0.05
    th = np.linspace(0, 1.5 * np.pi, 800)
    paths = {"circle_r4": F.make_path(np.c_[4 * np.cos(th), 4 * np.sin(th)]), "gps": F.make_path(gps_path(a.seed))}
    d0 = rng.uniform(-1.0, 1.0, a.n)
    te0 = rng.uniform(-1.45, 1.45, a.n)
    rows, res = [], {}
    for pname, P in paths.items():
        p0, h0 = np.asarray(P.pts[0]), float(P.heading[0])
        nrm = np.array([-np.sin(h0), np.cos(h0)])
        starts = np.c_[p0[0] + d0 * nrm[0], p0[1] + d0 * nrm[1], h0 + te0]
        steps = int(1.2 * float(P.s[-1]) / g.v / dt)
        for name in F.CONTROLLERS:
            r = run(name, g, P, starts, dt, steps)
            s, conv = summarise(r)
            res[f"{pname}/{name}"] = s
            rows += [(pname, name, d0[k], te0[k], conv[k]) for k in range(a.n)]
            print(f"{pname:<10}{name:<15} converged {100 * s['converged']:5.1f} %  median {s['conv_median_m']:.2f} m  "
                  f"p95 {s['conv_p95_m']}  overshoot {100 * s['overshoot_median_m']:.1f} cm  "
                  f"max v {s['max_v']:.2f}  max ω {s['max_omega']:.2f}", flush=True)
    c_max = float(np.max(np.abs(np.asarray(paths["circle_r4"].curv))))
    inside = np.array([F.in_region(d0[k], te0[k], g, c_max) for k in range(a.n)])
    circ = [r for r in rows if r[0] == "circle_r4" and r[1] == "input-scaling"]
    ok = np.array([np.isfinite(r[4]) for r in circ])
    res["region"] = dict(in_region=int(inside.sum()), converged_in_region=float(ok[inside].mean()) if inside.any() else None,
                         converged_outside=float(ok[~inside].mean()) if (~inside).any() else None)
    r = res["region"]
    outside = "no starts outside it" if r["converged_outside"] is None else \
        f"{int((~inside).sum())} outside it, {100 * r['converged_outside']:.1f} % of them converge"
    print(f"input-scaling on the circle: {int(inside.sum())} starts inside the (7.28) region, "
          f"{100 * r['converged_in_region']:.1f} % of them converge; {outside}")
    atomic_write_text(out / "path_following.csv", "path,controller,d0,theta_e0,converged_after_m\n" +
                      "".join(f"{p},{c},{d:.4f},{t:.4f},{'' if not np.isfinite(v) else f'{v:.3f}'}\n" for p, c, d, t, v in rows))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    v = np.array([r[4] for r in circ])
    sc = ax.scatter(te0, d0, c=np.where(np.isfinite(v), v, np.nan), s=6, cmap="viridis")
    ax.scatter(te0[~ok], d0[~ok], c="r", marker="x", s=10, label="not converged")
    fig.colorbar(sc, ax=ax, label="distance to |d| < 1 cm [m]")
    ax.set_xlabel("θ_e0 [rad]")
    ax.set_ylabel("d0 [m]")
    ax.set_title("input scaling, circle r = 4 m")
    ax.legend(fontsize=8)
    atomic_savefig(fig, out / "path_following.png")
    if a.json:
        print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
