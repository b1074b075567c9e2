"""Terrain-aware route choice and following (thesis Fig 8.49/8.50, as reconstructed here): a tile
block lies on the direct line from start to goal, grass around it. With the metric the thesis
reports behaviour for (`mtcn.FIG_8_49`: Λ_grass = 1, Λ_tile = 0.25) the planner detours over the
grass; with the text's values (swapped) it crosses the tile. For each metric and for order 1 and 2
of the navigation function: T at the start, path length, share of the path on tile; then the
input-scaling controller follows the extracted path (resampled and smoothed) from a start pose
off the path. Writes terrain_route.png (T, class map, both routes, the followed trajectory) and
terrain_route.json.
Usage: python experiments/terrain_route.py [--cell 0.1] [--out DIR] [--json]
"""
from __future__ import annotations

import json

import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.plan import follow, mtcn, navfn, path
import expargs


def layout(cell: float):
    """Class map (rows = y) of a 12 m × 8 m field: grass, with a 9 m × 4.4 m tile block centred on
    the line from start (0.6, 4) m to goal (11.4, 4) m."""
    H, W = int(round(8.0 / cell)), int(round(12.0 / cell))
    names = list(mtcn.FIG_8_49)
    g, t = names.index("grass"), names.index("tile")
    cls = np.full((H, W), g)
    y, x = np.mgrid[0:H, 0:W] * cell
    cls[(np.abs(x - 6.0) <= 4.5) & (np.abs(y - 4.0) <= 2.2)] = t
    return cls, names, (0.6, 4.0), (11.4, 4.0)


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--cell", type=float, default=0.1, help="cell size [m]")
    a, out = expargs.parse(ap, argv, "terrain_route_out")
    cls, names, start, goal = layout(a.cell)
    t_idx = names.index("tile")
    metrics = {"fig_8_49": [mtcn.FIG_8_49[n] for n in names],
               "text": [0.25 if n == "grass" else 1.0 for n in names]}
    res, keep = {}, {}
    for label, lam in metrics.items():
        J = np.asarray(mtcn.class_cost(cls, lam))
        for order in (1, 2):
            T = np.asarray(navfn.navigation(J, goal, a.cell, order=order))
            P = path.extract(T, start, goal, a.cell)
            ij = np.clip(np.round(P[:, ::-1] / a.cell).astype(int), 0, np.array(cls.shape) - 1)
            i0, j0 = int(round(start[1] / a.cell)), int(round(start[0] / a.cell))
            res[f"{label}_order{order}"] = dict(T_start=float(T[i0, j0]), path_length=path.length(P),
                                                on_tile=float((cls[ij[:, 0], ij[:, 1]] == t_idx).mean()))
            keep[(label, order)] = (T, P)
            print(f"{label:<9} order {order}: T(start) {T[i0, j0]:.3f}, path {path.length(P):.2f} m, "
                  f"{100 * res[f'{label}_order{order}']['on_tile']:.0f} % on tile", flush=True)
    # follow the reported route with the input-scaling law from a pose 0.4 m off it, 0.5 rad askew
    T, P = keep[("fig_8_49", 1)]
    ref = follow.make_path(follow.resample(P, 0.05, smooth=5), smooth=2)
    g = follow.Gains()
    pose = np.array([start[0], start[1] - 0.4, 0.5])
    steps = int(1.3 * path.length(P) / g.v / 0.02)
    run = follow.simulate("input-scaling", g, ref, pose, dt=0.02, steps=steps)
    m = follow.metrics(run)
    res["follow"] = m
    print(f"following the grass route: final |d| {m['final_d']:.4f} m, |d| < 1 cm after {m['converged_after']} m, "
          f"|v| ≤ {m['max_v']:.2f} m/s, |ω| ≤ {m['max_omega']:.2f} rad/s")
    _plot(out / "terrain_route.png", cls, t_idx, keep, run, a.cell)
    atomic_write_text(out / "terrain_route.json", json.dumps(res, indent=1))
    if a.json:
        print(json.dumps(res, separators=(",", ":")))
    return res


def _plot(png, cls, t_idx, keep, run, h):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    H, W = cls.shape
    ext = (-h / 2, (W - 0.5) * h, -h / 2, (H - 0.5) * h)
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, label in zip(axs, ("fig_8_49", "text")):
        T, _ = keep[(label, 1)]
        ax.imshow(T, origin="lower", extent=ext, cmap="viridis")
        ax.contour(cls == t_idx, levels=[0.5], colors="w", extent=ext, origin="lower")
        for order, style in ((1, "r-"), (2, "m--")):
            P = keep[(label, order)][1]
            ax.plot(P[:, 0], P[:, 1], style, lw=1.5, label=f"path, order {order}")
        if label == "fig_8_49":
            ax.plot(np.asarray(run["x"]), np.asarray(run["y"]), "y-", lw=1, label="followed (input scaling)")
        ax.set_title({"fig_8_49": "Λ grass 1, tile 0.25 (reported behaviour)",
                      "text": "Λ grass 0.25, tile 1 (the text's values)"}[label])
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, png)
    plt.close(fig)


if __name__ == "__main__":
    main()
