"""Parameter sweeps of the visual classifier (thesis Table 8.3, Figs 8.33–8.37) on a folder of ground
photographs: accuracy (thesis protocol: 1/3 of the views train, 2/3 test, `--sets` random sets)
against the number of words, k-means iterations, features per image, image size and training
samples per class, for the thesis pipeline (U-SURF words + linear SVM), the colour-histogram
baseline and the fused pipeline where the parameter applies. Writes one CSV and one PNG per sweep.

The thesis ranges are the defaults of `--full` (words 10:10:400, iterations 5:5:200, features
20:10:300, size 192:64:576, samples 1:1:40); without it a coarse subset of each range runs.
Usage: python experiments/visual_sweeps.py [DATA] [--out DIR] [--full] [--sweeps words,size] [--views 24]
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

import numpy as np

from iartec_jax.classify.report import curve_png
from iartec_jax.vision import terrain, views

FULL = dict(words=range(10, 401, 10), kmeans_iter=range(5, 201, 5), features=range(20, 301, 10),
            size=range(192, 577, 64), samples=range(1, 41))
COARSE = dict(words=[10, 50, 150, 300], kmeans_iter=[5, 20, 50, 100], features=[20, 100, 250],
              size=[192, 320, 448, 576], samples=[1, 5, 10, 20])
BASE = dict(size=448, words=150, features=250, kmeans_iter=50)


def spec_for(pipeline, p):
    if pipeline == "thesis":
        return terrain.VisualSpec.thesis(size=p["size"], n_features=(p["features"],), words=(p["words"],),
                                         kmeans_iter=p["kmeans_iter"], C=(0.1,))
    if pipeline == "colour":
        return terrain.VisualSpec(size=p["size"], scales=(), n_features=(), words=(), stats=False, texture=False, C=(0.1,))
    return terrain.VisualSpec(size=p["size"], n_features=(p["features"], max(20, 3 * p["features"] // 5)),
                              words=(p["words"], max(10, 2 * p["words"] // 3)), kmeans_iter=p["kmeans_iter"], C=(0.1,))


def accuracy(photos, classes, spec, n_views, sets, samples=None, seed=0):
    V, lab, src = views.make_views(photos, n_views, spec.size, seed=seed)
    y = np.array([classes.index(v) for v in lab])
    acc = []
    for s in range(sets):
        rng = np.random.default_rng(s)
        p = rng.permutation(len(y))
        tr, te = p[: len(y) // 3], p[len(y) // 3:]
        if samples is not None:                                          # training samples per class
            tr = np.concatenate([tr[y[tr] == c][:samples] for c in range(len(classes))])
        m = terrain.fit(dataclasses.replace(spec), V[tr], y[tr], classes, seed=s)
        acc.append(float(np.mean(terrain.predict(m, V[te]) == y[te])))
    return float(np.mean(acc)), float(np.std(acc))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("data", nargs="?", default="../shared/data/textures")
    ap.add_argument("--out", default="visual_sweeps")
    ap.add_argument("--full", action="store_true", help="the thesis ranges (long)")
    ap.add_argument("--sweeps", default="words,kmeans_iter,features,size,samples")
    ap.add_argument("--views", type=int, default=24, help="views per photograph")
    ap.add_argument("--sets", type=int, default=3)
    ap.add_argument("--base-size", type=int, default=BASE["size"], help="image size of the other sweeps [px]")
    a = ap.parse_args(argv)
    photos, classes = views.load_folder(a.data)
    grid = FULL if a.full else COARSE
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    for sweep in [s.strip() for s in a.sweeps.split(",") if s.strip()]:
        if sweep not in grid:
            raise SystemExit(f"unknown sweep {sweep!r} (known: {', '.join(grid)})")
        rows = []
        pipes = ("thesis", "colour", "fused") if sweep in ("size", "samples") else ("thesis", "fused")
        for v in grid[sweep]:
            p = dict(BASE, size=a.base_size)
            if sweep != "samples":
                p[sweep] = int(v)
            row = {sweep: int(v)}
            for pipe in pipes:
                t = time.perf_counter()
                row[pipe], row[pipe + "_std"] = accuracy(photos, classes, spec_for(pipe, p), a.views, a.sets,
                                                         samples=int(v) if sweep == "samples" else None)
                row[pipe + "_s"] = time.perf_counter() - t
            rows.append(row)
            print(f"{sweep} = {v}: " + ", ".join(f"{q} {100 * row[q]:.1f} %" for q in pipes), flush=True)
        with open(out / f"{sweep}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        curve_png(out / f"{sweep}.png", [r[sweep] for r in rows], {q: [r[q] for r in rows] for q in pipes}, sweep,
                  f"visual classifier vs {sweep}")
    print(f"→ {out}/<sweep>.csv, <sweep>.png")


if __name__ == "__main__":
    main()
