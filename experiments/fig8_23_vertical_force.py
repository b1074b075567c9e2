"""Fig 8.23 style: vertical force vs depth of the flat Ø50 mm plate — reference soil, the PTP model
fitted to it (smooth and discrete forms) — and the fit error, for each built-in soil.

Writes PNG + CSV to --out (default experiments/out/fig8_23). Usage:
  python experiments/fig8_23_vertical_force.py [--soils dry_sand,snow] [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from iartec_jax.io import atomic_savefig, atomic_write_text  # noqa: E402
from iartec_jax.soil import fit, objects, soils, testbed  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--soils", default=",".join(soils.SOILS))
    ap.add_argument("--out", default="experiments/out/fig8_23")
    a = ap.parse_args()
    out = Path(a.out)
    shape = objects.OBJECTS["plate50"]
    names = a.soils.split(",")
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.5), squeeze=False)
    rows = ["soil,form,nrmse_fz"]
    for ax, name in zip(axes[0], names):
        soil = soils.get_soil(name)
        cols = testbed.run_experiment(testbed.get_profile("RE41"), soil, noise=0.2, seed=0)
        cols.update(path=name, sha256="-")
        res = fit.fit([cols], shape, h=0.004, iters=20)
        case = fit.prepare(cols, shape, 0.004, stride=1)
        ax.plot(-cols["z"] * 1e3, cols["fz"], "k", lw=0.8, label="reference")
        for smooth, style in ((True, "tab:blue"), (False, "tab:orange")):
            f = np.asarray(fit.forces(fit.model_params({k: jnp.asarray(v) for k, v in res.params.items()}, case),
                                      case, smooth=smooth))
            e = fit.nrmse(f[:, 2], cols["fz"])
            rows.append(f"{name},{'smooth' if smooth else 'discrete'},{e:.4f}")
            ax.plot(-cols["z"] * 1e3, f[:, 2], color=style, lw=1,
                    label=f"PTP {'smooth' if smooth else 'discrete'} ({e * 100:.1f}%)")
        ax.set_title(name)
        ax.set_xlabel("depth [mm]")
        ax.set_ylabel("fz [N]")
        ax.legend(fontsize=7)
        print(rows[-2], rows[-1])
    fig.tight_layout()
    atomic_savefig(fig, out / "fig8_23.png", dpi=90)
    atomic_write_text(out / "fig8_23.csv", "\n".join(rows) + "\n")
    print(f"wrote {out}/fig8_23.png and .csv")


if __name__ == "__main__":
    main()
