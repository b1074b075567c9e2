"""Acceptance table for the soil fit: for each soil, fit the S60 foot's penetration cycles plus one
drag log, then predict experiments the fit has not seen (other depths, loading cycles, drag depth,
force-controlled drag). Prints and writes NRMSE of fz and fx per soil and experiment (CSV).

Usage: python experiments/soil_acceptance.py [--soils a,b] [--object S60] [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

from iartec_jax.io import atomic_write_text
from iartec_jax.soil import fit, objects, soils, testbed

FIT_ON = ("S60_cycles", "S60_drag")
PREDICT = ("S60_steps", "RE24", "RE44", "S60_force_drag")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--soils", default=",".join(soils.SOILS))
    ap.add_argument("--cell", type=float, default=0.004)
    ap.add_argument("--out", default="experiments/out/soil_acceptance")
    a = ap.parse_args()
    shape = objects.OBJECTS["S60"]
    rows = ["soil,experiment,role,nrmse_fz,nrmse_fx"]
    for name in a.soils.split(","):
        soil = soils.get_soil(name)
        logs = {}
        for i, exp in enumerate(FIT_ON + PREDICT):
            c = testbed.run_experiment(testbed.get_profile(exp), soil, noise=0.2, seed=i)
            c.update(path=exp, sha256="-")
            logs[exp] = c
        res = fit.fit([logs[e] for e in FIT_ON], shape, h=a.cell)
        errs = fit.evaluate(res.params, [fit.prepare(logs[e], shape, a.cell, stride=1) for e in FIT_ON + PREDICT])
        for e in FIT_ON + PREDICT:
            role = "fit" if e in FIT_ON else "predict"
            rows.append(f"{name},{e},{role},{errs[e]['fz']:.4f},{errs[e]['fx']:.4f}")
            print(f"{name:14s} {e:15s} {role:8s} fz {errs[e]['fz'] * 100:5.1f}%  fx {errs[e]['fx'] * 100:5.1f}%", flush=True)
    out = Path(a.out)
    atomic_write_text(out / "soil_acceptance.csv", "\n".join(rows) + "\n")
    print(f"wrote {out}/soil_acceptance.csv")


if __name__ == "__main__":
    main()
