"""Near to far on a material the camera has never seen (issue: terrain classifiers that hold on data
they have never seen — novelty, in the loop): the default scenario's layout (a known terrain, `--line`, default
pavement, along the straight line to the goal, a 2 m band beside it from a = 1 m, β = 5) with the
band of a new material whose look no visual class has — a synthetic texture, since every shipped and shared
photograph is of one of the five classes — and the feel of a built-in terrain (`--feels`, default
grass,sand). Λ is learned (no `mtcn`), unknown strategy "explore"; the iARTEC runs go one after
another on one store. The visual reject option marks the band as seen unknown; the world's first
run explores it (a new material seen as a patch is valued as an unfelt class); the feet's
experience there becomes the material's Λ (the store's `SEEN_UNKNOWN`), and the later runs plan
the band by what was felt: over it when it feels better than the line's terrain, along the line
when it feels about as costly (the line is shorter). (Pavement, not the thesis's tile, by default:
the shipped visual model reads much of the tile as sand, and a sand it has not felt is explored
too, which blurs what this experiment shows.)
Writes new_material.json (per variant and run: route, share of the walk on the band, cells seen
unknown, Λ learned for the new material and for the line's terrain) and new_material.png; prints a
line per run.
Usage: python experiments/new_material.py [--line pavement] [--feels grass,sand] [--runs 3] [--seed 0] [--out DIR] [--json]
"""
from __future__ import annotations

import json
import time

import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
import expargs


def new_texture(side: int = 256, seed: int = 0) -> np.ndarray:
    """A synthetic ground material (float32 RGB in [0, 1]): saturated red-orange blotches over a
    fine speckle, unlike the photographs of the five classes."""
    import cv2

    rng = np.random.default_rng(seed)
    low = cv2.GaussianBlur(rng.random((side, side)).astype(np.float32), (0, 0), 6.0)
    low = (low - low.min()) / (low.max() - low.min() + 1e-9)
    speck = rng.random((side, side)).astype(np.float32)
    r = 0.75 + 0.25 * low
    g = 0.15 + 0.35 * low * speck
    b = 0.1 + 0.1 * speck
    return np.clip(np.stack([r, g, b], -1), 0.0, 1.0).astype(np.float32)


def mission_with(line: str, feels: str, texture_path: str):
    """The default scenario's layout, `line` along the line, the band a new material that feels like `feels`."""
    from iartec_jax.mission import scenario

    base = scenario.default_mission(mtcn=False)
    cm = np.asarray(base.world.classes).tolist()
    return scenario.build([line, dict(name="new", like=feels, texture=texture_path)], cm, float(base.world.cell),
                          tuple(float(v) for v in base.world.origin), base.start, base.goal, mtcn=None,
                          unknown="explore", seed=0, where=f"new material (feels like {feels})")


def _check(a):
    """An error message for bad arguments (before any output), or None."""
    from iartec_jax.sim import world

    if a.runs < 2:
        return f"--runs must be at least 2 (the first explores), got {a.runs}"
    bad = [t for t in [a.line] + a.feels.split(",") if t.strip() not in world.TERRAINS]
    if bad or not a.feels.strip():
        return f"--line/--feels: {', '.join(bad) or 'empty'}: not a built-in terrain ({', '.join(world.TERRAINS)})"
    return None


def main(argv=None):
    import cv2

    from iartec_jax.mission import loop, models, runner, store

    ap = expargs.parser(__doc__)
    ap.add_argument("--line", default="pavement", help="the built-in terrain along the straight line (default pavement)")
    ap.add_argument("--feels", default="grass,sand", help="built-in terrains whose feel the new material takes, comma-separated")
    ap.add_argument("--runs", type=int, default=3, help="iARTEC runs per variant, one after another (≥ 2)")
    ap.add_argument("--seed", type=int, default=0)
    a, out = expargs.parse(ap, argv, "new_material_out", check=_check)
    tex = out / "new_material_texture.png"
    cv2.imwrite(str(tex), (255 * new_texture(seed=a.seed)[..., ::-1]).astype(np.uint8))
    mdl = models.load_models()
    cfg = loop.LoopConfig(runs=a.runs)
    res = {}
    for feels in [f.strip() for f in a.feels.split(",") if f.strip()]:
        m = mission_with(a.line, feels, str(tex))
        db = out / f"store_{feels}.sqlite"
        db.unlink(missing_ok=True)
        t0 = time.perf_counter()
        with store.open_store(db) as st:
            summary, traces = runner.run_mission(m, mdl, cfg, st, iartec=(True,), seed=a.seed)
        rows = []
        for i, (r, tr) in enumerate(zip(summary["runs"], traces)):
            row = dict(run=i, route=r["route"], on_new=r["fraction_on"].get("new", 0.0), path_length_m=r["path_length_m"],
                       reached_goal=r["reached_goal"], cells_seen_unknown=r["cells_seen_unknown"],
                       cells_felt=r["cells_felt"], lam_new=tr.lam.get(store.SEEN_UNKNOWN), lam_line=tr.lam.get(a.line))
            rows.append(row)
            lam_new = "not learned" if row["lam_new"] is None else f"{row['lam_new']:.2f}"
            print(f"feels like {feels}, run {i}: {row['route']} route, {100 * row['on_new']:.0f} % of the walk on the new "
                  f"material, {row['path_length_m']:.2f} m, {row['cells_seen_unknown']} cells seen unknown, "
                  f"Λ(new material) {lam_new}, Λ({a.line}) {row['lam_line']:.2f}", flush=True)
        res[feels] = dict(runs=rows, wall_s=time.perf_counter() - t0)
        db.unlink(missing_ok=True)
    _figure(out / "new_material.png", res)
    atomic_write_text(out / "new_material.json", json.dumps(res, indent=1) + "\n")
    if a.json:
        print(json.dumps(res, separators=(",", ":")))
    return res


def _figure(path, res):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for feels, r in res.items():
        runs = [x["run"] for x in r["runs"]]
        axs[0].plot(runs, [100 * x["on_new"] for x in r["runs"]], "o-", label=f"feels like {feels}")
        axs[1].plot(runs, [np.nan if x["lam_new"] is None else x["lam_new"] / x["lam_line"] for x in r["runs"]], "o-",
                    label=f"feels like {feels}")
    axs[0].set_ylabel("walk on the new material [%]")
    axs[0].set_title("a material the camera never saw")
    axs[1].axhline(1.0, color="k", lw=0.8, ls=":")
    axs[1].set_ylabel("Λ(new material) / Λ(line terrain) at the run's end")
    axs[1].set_title("its Λ, learned by feel")
    for ax in axs:
        ax.set_xlabel("iARTEC run in the world (0: exploring)")
        ax.set_xticks(sorted({x["run"] for r in res.values() for x in r["runs"]}))
        ax.legend()
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    main()
