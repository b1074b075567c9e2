"""Homogeneous visual classification on a folder of ground photographs (default
../shared/data/textures): many augmented views per photograph, then
(a) the thesis protocol: 3 random sets, 1/3 of the views to train, 2/3 to test;
(b) leave-one-photo-out: every photograph's views tested by a model that never saw it; per
photograph, its accuracy and what its views were called (a second CSV, `<out>_per_photo.csv`, and a
table: which materials do not carry to the class).
Pipelines: "thesis" (U-SURF words + linear SVM), "colour" (colour statistics only, the Fig 8.33
baseline), "fused" (default pipeline), "texture" (fused with the spectral texture instead of the
descriptor statistics). Prints a table, writes a CSV.
Usage: python experiments/visual_acceptance.py [DATA] [--views 40] [--size 192] [--out visual.csv]
"""
from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from iartec_jax.vision import terrain, views


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="../shared/data/textures")
    ap.add_argument("--views", type=int, default=40, help="views per photograph")
    ap.add_argument("--size", type=int, default=448)
    ap.add_argument("--out", default="visual_acceptance.csv")
    ap.add_argument("--no-lopo", action="store_true")
    ap.add_argument("--boundary", type=int, default=0, help="boundary views per photograph added to every training set")
    ap.add_argument("--pipelines", default="thesis,colour,fused,texture")
    a = ap.parse_args(argv)
    photos, classes = views.load_folder(a.data)
    V, lab, src = views.make_views(photos, a.views, a.size, seed=0)
    y = np.array([classes.index(v) for v in lab])
    print(f"{len(photos)} photographs, {len(classes)} classes, {len(V)} views of {a.size} px")
    specs = {"thesis": terrain.VisualSpec.thesis(size=a.size, C=(0.1,)),
             "colour": terrain.VisualSpec(size=a.size, scales=(), n_features=(), words=(), stats=False, texture=False, C=(0.1,)),
             "fused": terrain.VisualSpec(size=a.size, C=(0.1,)),
             "texture": terrain.VisualSpec.textured(size=a.size, C=(0.1,))}
    specs = {k: v for k, v in specs.items() if k in a.pipelines.split(",")}
    Vb, lb, sb = views.boundary_views(photos, a.boundary, a.size, seed=1)
    yb = np.array([classes.index(v) for v in lb], int)
    rows = []

    per_photo = []

    def run(protocol, splits, photo_of_split=None):
        for name, spec in specs.items():
            t = time.perf_counter()
            acc = []
            for seed, (tr, te) in enumerate(splits):
                Vt, yt = V[tr], y[tr]
                if a.boundary:
                    used = np.unique(src[tr])                   # both sides from training photos only
                    if len(used) == len(photos):
                        B, yB = Vb, yb
                    else:
                        B, lB, _ = views.boundary_views([photos[k] for k in used], a.boundary, a.size, seed=1)
                        yB = np.array([classes.index(v) for v in lB], int)
                    Vt, yt = np.concatenate([Vt, B]), np.concatenate([yt, yB])
                m = terrain.fit(spec, Vt, yt, classes, seed=seed)
                pred = terrain.predict(m, V[te])
                acc.append(float(np.mean(pred == y[te])))
                if photo_of_split is not None:
                    k = photo_of_split[seed]
                    counts = np.bincount(pred, minlength=len(classes))
                    per_photo.append(dict(pipeline=name, index=k, photo=Path(photos[k].path).name if photos[k].path else str(k),
                                          label=photos[k].label, accuracy=acc[-1],
                                          called=" ".join(f"{c}:{n}" for c, n in zip(classes, counts) if n)))
            rows.append(dict(protocol=protocol, pipeline=name, accuracy=float(np.mean(acc)), std=float(np.std(acc)),
                             n_splits=len(acc), seconds=time.perf_counter() - t))
            print(f"{protocol:<22}{name:<8} accuracy {100 * np.mean(acc):5.1f} % ± {100 * np.std(acc):4.1f}  "
                  f"({len(acc)} splits, {time.perf_counter() - t:.0f} s)", flush=True)

    thesis = []
    for s in range(3):
        p = np.random.default_rng(s).permutation(len(y))
        thesis.append((p[: len(y) // 3], p[len(y) // 3:]))
    run("thesis (1/3 train)", thesis)
    if not a.no_lopo:
        run("leave-one-photo-out", [(np.where(src != i)[0], np.where(src == i)[0]) for i in range(len(photos))],
            list(range(len(photos))))
        names = list(specs)
        print(f"\nper photograph (leave-one-photo-out accuracy; what {names[-1]} called its views):")
        for k in range(len(photos)):
            got = {r["pipeline"]: r for r in per_photo if r["index"] == k}
            print(f"  {got[names[0]]['label']:<9}{got[names[0]]['photo'][:34]:<35}"
                  + "".join(f"{name} {100 * got[name]['accuracy']:5.1f} %  " for name in names) + got[names[-1]]["called"])
    with open(a.out, "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"→ {a.out}")
    if per_photo:
        out2 = str(Path(a.out).with_suffix("")) + "_per_photo.csv"
        with open(out2, "w", newline="") as f:
            w = csv.DictWriter(f, list(per_photo[0]))
            w.writeheader()
            w.writerows(per_photo)
        print(f"→ {out2}")


if __name__ == "__main__":
    main()
