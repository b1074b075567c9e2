"""The proprioceptive classifiers side by side (issue: terrain classifiers that hold on data they
have never seen): the default chain (statistical features, linear SVM) and the CNN chain (log
spectrograms, the CNN node) on a dataset folder, each under run-grouped CV (the honest test of a
place the robot has not been) and the BorealTC publication's protocol (pooled 5 s partitions),
per window and with decision smoothing, beside the publication's figures.
Writes protocols.json and protocols.png; prints the table.
Usage: python experiments/proprio_protocols.py [DATA] [--chains default,cnn] [--out DIR] [--json]
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from iartec_jax.classify import chain, datasets, protocol, spec
from iartec_jax.io import atomic_savefig, atomic_write_text
import expargs

# LaRocque et al. (IROS 2024), all BorealTC runs, their protocol (per window)
PUBLISHED = {"SVM (published)": 0.780, "CNN (published)": 0.9396, "Mamba (published)": 0.9368}


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("data", nargs="?", default=str(Path(__file__).resolve().parents[2] / "shared" / "data" / "borealtc"),
                    help="dataset folder <class>/<run>.csv (default ../shared/data/borealtc)")
    ap.add_argument("--chains", default="default,cnn", help="built-in chains to compare (default default,cnn)")
    def check(a):
        bad = [c for c in a.chains.split(",") if c.strip() not in spec.BUILTIN]
        if bad or not a.chains.strip():
            return f"--chains: unknown chain(s) {', '.join(bad) or '(none)'} (built-in: {', '.join(spec.BUILTIN)})"
        if not Path(a.data).is_dir():
            return f"{a.data}: not a folder (expected <class>/<run>.csv)"
        return None

    a, out = expargs.parse(ap, argv, "experiments/results/proprio_protocols", check)
    names = [c.strip() for c in a.chains.split(",") if c.strip()]
    rows = []
    for name in names:
        sp = spec.load_spec(name)
        try:
            runs, classes = datasets.load_dataset(a.data, min_seconds=sp["source"]["min_seconds"])
            data = chain.extract(sp, runs, classes)
        except datasets.DatasetError as e:
            ap.error(str(e))
        for prot in protocol.PROTOCOLS:
            t = time.perf_counter()
            m = protocol.cross_validate(sp, data, prot)
            rows.append(dict(chain=name, protocol=prot, window_accuracy=m["window_accuracy"], accuracy=m["accuracy"],
                             balanced_accuracy=m["balanced_accuracy"], fold_accuracy=m["fold_accuracy"],
                             n_windows=m["n_windows"], wall_s=time.perf_counter() - t))
            r = rows[-1]
            print(f"{name:<8} {prot:<9} per window {100 * r['window_accuracy']:5.1f} %   smoothed "
                  f"{100 * r['accuracy']:5.1f} %   balanced {100 * r['balanced_accuracy']:5.1f} %   "
                  f"{r['n_windows']} windows, {r['wall_s']:.0f} s", flush=True)
    res = dict(data=Path(a.data).name, n_runs=len(runs), classes=classes, rows=rows, published=PUBLISHED)
    atomic_write_text(out / "protocols.json", json.dumps(res, indent=1) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.2))
    labels = [f"{r['chain']}\n{r['protocol']}" for r in rows] + [k.replace(" (", "\n(") for k in PUBLISHED]
    x = np.arange(len(labels))
    ax.bar(x[:len(rows)] - 0.2, [100 * r["window_accuracy"] for r in rows], 0.4, label="per window")
    ax.bar(x[:len(rows)] + 0.2, [100 * r["accuracy"] for r in rows], 0.4, label="smoothed (DecisionSmoothing)")
    ax.bar(x[len(rows):], [100 * v for v in PUBLISHED.values()], 0.4, color="grey", label="published, BorealTC protocol")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("accuracy [%]")
    ax.set_ylim(50, 100)
    ax.set_title(f"{Path(a.data).name}: {len(runs)} runs; runs = run-grouped CV, borealtc = pooled 5 s partitions")
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(axis="y", alpha=0.3)
    atomic_savefig(fig, out / "protocols.png")
    print(f"→ {out}/protocols.json, {out}/protocols.png")
    if a.json:
        print(json.dumps({f"{r['chain']}_{r['protocol']}": dict(window_accuracy=r["window_accuracy"],
                                                                 accuracy=r["accuracy"]) for r in rows}))


if __name__ == "__main__":
    main()
