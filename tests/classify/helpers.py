"""Synthetic proprioceptive datasets for the classifier tests: per class a vibration frequency and
level on channel `vib`, a slow `cur` channel, a useless noise channel, a constant channel."""
from __future__ import annotations

import numpy as np

FREQS = {"grass": 3.0, "gravel": 9.0, "tile": 17.0}


def write_dataset(root, n_runs: int = 4, seconds: float = 8.0, rate: float = 100.0, seed: int = 0,
                  classes=("grass", "gravel", "tile"), extra_columns: bool = False):
    """DATA/<class>/run_NN.csv files with `t,vib,cur,noise,const[,terrain]`; returns the root."""
    rng = np.random.default_rng(seed)
    for ci, c in enumerate(classes):
        d = root / c
        d.mkdir(parents=True, exist_ok=True)
        for r in range(n_runs):
            t = np.arange(int(seconds * rate)) / rate
            f = FREQS.get(c, 5.0 + 7 * ci) * (1 + 0.05 * rng.standard_normal())
            vib = np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) * (1 + 0.2 * ci) + 0.3 * rng.standard_normal(len(t))
            cur = 1.0 + 0.2 * ci + 0.05 * rng.standard_normal(len(t))
            noise = rng.standard_normal(len(t))
            cols = [t, vib, cur, noise, np.full(len(t), 3.0)]
            header = "t,vib,cur,noise,const"
            lines = [header + (",terrain" if extra_columns else "")]
            for row in zip(*cols):
                lines.append(",".join(f"{v:.6g}" for v in row) + (f",{c}" if extra_columns else ""))
            (d / f"run_{r:02d}.csv").write_text("\n".join(lines) + "\n")
    return root


SMALL_CHAIN = ("source: {window: 1.0, stride: 0.5}\nnode_chain:\n  - NaN2Number: {}\n"
               "  - ChannelNameSelector: {include: ['*'], exclude: [noise]}\n"
               "  - Decimation: {target_rate: 50}\n  - Statistical_Features: {order: 3, bands: 4}\n"
               "  - GaussianFeatureNormalization: {}\n  - SVM: {C: [0.1, 1.0]}\n"
               "  - DecisionSmoothing: {windows: 3}\n  - PerformanceSink: {}\n")


def small_chain_dataset(root):
    """(data folder, spec path): write_dataset's 3 runs × 6 s with metadata columns under root/data
    and a small node chain (1 s windows, two C values) in root/chain.yaml."""
    data = write_dataset(root / "data", n_runs=3, seconds=6.0, extra_columns=True)
    spec = root / "chain.yaml"
    spec.write_text(SMALL_CHAIN)
    return data, spec
