"""Mission figures and the HTML report.

- trajectories: the walked paths with and without iARTEC over the true map;
- maps: the true class map beside the remote (classified) map of an iARTEC run (unseen cells grey);
- terrain over time: the true terrain under the body along each run;
- report.html: one self-contained page (figures inline as PNG data), the scenario, the α–β
  condition and the decision, and the results table (the same numbers as the `--json` line; each
  cell carries `data-run` and `data-key`).
All files written atomically. Lengths in m, times in s.
"""
from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
from iartec_jax.mission import grid as G
from iartec_jax.mission import remote

COLOURS = {"tile": "#9fb6cd", "pavement": "#7f7f7f", "grass": "#4caf50", "sand": "#f2d16b", "gravel": "#8d6e63"}
#: colours of other classes (a world's own terrains), in turn: none close to the built-in ones
OTHER_COLOURS = ("#ff7f0e", "#d62728", "#17becf", "#e377c2", "#bcbd22", "#9467bd", "#1f77b4")
SEEN_UNKNOWN_COLOUR = "#212121"      # cells the visual reject option called a new material


def _colour(name, i):
    return COLOURS.get(name, OTHER_COLOURS[i % len(OTHER_COLOURS)])


def _class_image(classes, names):
    from matplotlib.colors import to_rgb

    rgb = np.full(np.asarray(classes).shape + (3,), 0.85)
    for i, n in enumerate(names):
        rgb[np.asarray(classes) == i] = to_rgb(_colour(n, i))
    return rgb


def _legend_patches(names):
    from matplotlib.patches import Patch

    return [Patch(color=_colour(n, i), label=n) for i, n in enumerate(names)]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trajectories_png(path, mission, traces):
    plt = _plt()
    m = mission
    g = m.grid
    x0, y0, x1, y1 = g.extent
    fig, ax = plt.subplots(figsize=(8, 6))
    ax.imshow(_class_image(np.asarray(m.world.classes), m.names), origin="lower",
              extent=(float(m.world.origin[0]), float(m.world.origin[0]) + m.world.classes.shape[1] * float(m.world.cell),
                      float(m.world.origin[1]), float(m.world.origin[1]) + m.world.classes.shape[0] * float(m.world.cell)))
    first = {True: True, False: True}
    for tr in traces:
        lg = tr.log()
        if not lg:
            continue
        xy = lg["body_pos"][:, :2]
        style = dict(color="#1f3fbf", lw=1.6) if tr.iartec else dict(color="#c62828", lw=1.4, ls="--")
        ax.plot(xy[:, 0], xy[:, 1], label=("with iARTEC" if tr.iartec else "without iARTEC") if first[tr.iartec] else None,
                **style)
        first[tr.iartec] = False
    ax.plot(*m.start[:2], "ko", ms=7, label="start")
    ax.plot(*m.goal, "k*", ms=12, label="goal")
    ax.legend(handles=ax.get_legend_handles_labels()[0] + _legend_patches(m.names), loc="upper right", fontsize=8)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("walked paths over the true terrain map")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)


def maps_png(path, mission, trace, vis, min_weight, max_unknown):
    from matplotlib.colors import to_rgb
    from matplotlib.patches import Patch

    plt = _plt()
    g = mission.grid
    true = G.true_classes(g, mission.world)
    cm = remote.map_classes(trace.remote, min_weight, max_unknown)
    su = remote.seen_unknown(trace.remote, min_weight, max_unknown)
    # remote classes as names, mapped to the true map's colours by name
    names = list(mission.names) + [v for v in vis if v not in mission.names]
    idx = np.where(cm >= 0, np.vectorize(lambda c: names.index(vis[c]) if c >= 0 else -1)(cm), -1)
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.6))
    ext = g.extent
    rm = _class_image(idx, names)
    rm[su] = to_rgb(SEEN_UNKNOWN_COLOUR)
    for ax, img, title in ((axs[0], _class_image(true, mission.names), "true classes per navigation cell"),
                           (axs[1], rm, "remote (camera) map, grey = unseen")):
        ax.imshow(img, origin="lower", extent=(ext[0], ext[2], ext[1], ext[3]))
        ax.set_title(title)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.plot(*mission.start[:2], "ko", ms=6)
        ax.plot(*mission.goal, "k*", ms=10)
    axs[1].legend(handles=_legend_patches(names) + [Patch(color=SEEN_UNKNOWN_COLOUR, label="seen unknown")],
                  loc="upper right", fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)


def terrain_time_png(path, mission, traces):
    plt = _plt()
    from matplotlib.colors import ListedColormap

    names = mission.names
    fig, ax = plt.subplots(figsize=(10, 0.5 + 0.45 * len(traces)))
    T = max((tr.log()["t"][-1] for tr in traces if tr.segments), default=1.0)
    cmap = ListedColormap([_colour(n, i) for i, n in enumerate(names)])
    labels = []
    for r, tr in enumerate(traces):
        lg = tr.log()
        if not lg:
            continue
        ax.scatter(lg["t"], np.full(len(lg["t"]), r), c=lg["cls"], cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5,
                   marker="|", s=120, linewidths=2)
        labels.append(f"{'with' if tr.iartec else 'without'} #{tr.seed}")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlim(0, T)
    ax.set_xlabel("time [s]")
    ax.set_title("terrain under the body (true map)")
    ax.legend(handles=_legend_patches(names), loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)


def _img(path: Path) -> str:
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{base64.b64encode(path.read_bytes()).decode()}">'


def _fmt(v):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3f}"
    return html.escape(str(v))


def write_report(out, mission, summary, traces, vis, min_weight, max_unknown) -> Path:
    """Figures and report.html (+ summary.json) in folder `out`; returns the page's path. min_weight,
    max_unknown: the loop's (`LoopConfig`) thresholds of a cell seen and a cell seen unknown."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figs = [out / "trajectories.png", out / "maps.png", out / "terrain_time.png"]
    trajectories_png(figs[0], mission, traces)
    on = [t for t in traces if t.iartec]
    if on:
        maps_png(figs[1], mission, on[0], vis, min_weight, max_unknown)
    else:
        figs.remove(figs[1])
    terrain_time_png(figs[-1], mission, traces)
    names = list(mission.names)
    head = ["run", "iartec", "path_length_m"] + [f"on_{n}" for n in names] + ["route", "reached_goal", "final_distance_m",
                                                                                "map_accuracy", "cells_seen_unknown",
                                                                                "cells_felt_unknown", "remote_local_agreement",
                                                                                "wall_s"]
    rows = []
    for i, r in enumerate(summary["runs"]):
        vals = dict(run=i, **{k: r.get(k) for k in head if k in r}, **{f"on_{n}": r["fraction_on"].get(n) for n in names})
        rows.append("<tr>" + "".join(f'<td data-run="{i}" data-key="{k}">{_fmt(vals.get(k))}</td>' for k in head) + "</tr>")
    s = summary
    cond = (f"α = {_fmt(s['alpha'])}, β = {_fmt(s['beta'])}, α* = (β²+4)/(β²−4) = {_fmt(s['alpha_star'])} → "
            f"condition prefers the <b id='condition'>{_fmt(s['condition'])}</b>; the robot took the "
            f"<b id='decision'>{_fmt(s['decision'])}</b> route") if s.get("alpha") is not None \
        else "no better terrain than the line's"
    lam_json = html.escape(json.dumps({k: round(v, 3) for k, v in (s.get("mtcn") or {}).items()}))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>iARTEC mission report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #bbb;padding:3px 7px;text-align:right}}img{{max-width:100%;display:block;margin:1em 0}}</style>
</head><body>
<h1>iARTEC mission report</h1>
<h2>Scenario</h2>
<p>World <code>{html.escape(str(s['world']))}</code>: start ({mission.start[0]:g}, {mission.start[1]:g}) m heading
{mission.start[2]:g} rad, goal ({mission.goal[0]:g}, {mission.goal[1]:g}) m; terrains {html.escape(', '.join(names))};
navigation cells of {mission.nav_cell:g} m; unknown cells: {html.escape(mission.unknown)}.
Λ ({html.escape(s.get('mtcn_source', ''))}): {lam_json}.</p>
<h2>α–β condition and decision</h2>
<p>Line terrain {_fmt(s.get('line_terrain'))}, better terrain {_fmt(s.get('better_terrain'))}, D = {_fmt(s.get('D_m'))} m,
a = {_fmt(s.get('a_m'))} m. {cond}.</p>
<p>Remote map accuracy (cells seen): {_fmt(s.get('map_accuracy'))}; remote–local agreement per traversed cell:
{_fmt(s.get('remote_local_agreement'))}.</p>
<h2>Results</h2>
<table id="results"><tr>{''.join(f'<th>{h}</th>' for h in head)}</tr>
{''.join(rows)}
</table>
<h2>Figures</h2>
{''.join(_img(f) for f in figs)}
</body></html>
"""
    page_path = out / "report.html"
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=1, default=float) + "\n")
    atomic_write_text(page_path, page)
    return page_path
