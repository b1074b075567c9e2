"""Acceptance table for the soil fit: for each soil, fit the S60 foot's penetration cycles plus one
drag log, then predict experiments the fit has not seen (other depths, loading cycles, drag depth,
force-controlled drag) exactly as `iartec soil predict` does. Prints and writes NRMSE of fz and fx
per soil and experiment, beside the noise floor (NRMSE of the noisy log against the noise-free one).

Usage: python experiments/soil_acceptance.py [--soils a,b] [--cell 0.004] [--out DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

from iartec_jax.io import atomic_write_text
from iartec_jax.soil import fit, objects, soilfit, soils, testbed

FIT_ON = ("S60_cycles", "S60_drag")
PREDICT = ("S60_steps", "RE24", "RE44", "S60_force_drag")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--soils", default=",".join(soils.SOILS))
    ap.add_argument("--cell", type=float, default=0.004)
    ap.add_argument("--out", default="experiments/out/soil_acceptance")
    a = ap.parse_args()
    shape = objects.OBJECTS["S60"]
    rows = ["soil,experiment,role,nrmse_fz,nrmse_fx,noise_floor_fz,noise_floor_fx,cell_m"]
    for name in a.soils.split(","):
        soil = soils.get_soil(name)
        logs, clean = {}, {}
        for i, exp in enumerate(FIT_ON + PREDICT):
            prof = testbed.get_profile(exp)
            logs[exp] = testbed.run_experiment(prof, soil, noise=0.2, seed=i)
            logs[exp].update(path=exp, sha256="-")
            if prof.force_target is None:   # closed-loop runs take another path without noise
                clean[exp] = testbed.run_experiment(prof, soil, noise=0.0, seed=i)
        res = fit.fit([logs[e] for e in FIT_ON], shape, h=a.cell)
        sf = soilfit.from_result(res, shape, (a.cell,) * 3, [logs[e] for e in FIT_ON])
        for e in FIT_ON + PREDICT:
            role = "fit" if e in FIT_ON else "predict"
            f, info = fit.predict(sf, logs[e])
            ez, ex = fit.nrmse(f[:, 2], logs[e]["fz"]), fit.nrmse(f[:, 0], logs[e]["fx"])
            nz = fit.nrmse(clean[e]["fz"], logs[e]["fz"]) if e in clean else float("nan")
            nx = fit.nrmse(clean[e]["fx"], logs[e]["fx"]) if e in clean else float("nan")
            rows.append(f"{name},{e},{role},{ez:.4f},{ex:.4f},{nz:.4f},{nx:.4f},{info['cell']:.4f}")
            print(f"{name:14s} {e:15s} {role:8s} fz {ez * 100:5.1f}% (floor {nz * 100:4.1f}%)  "
                  f"fx {ex * 100:5.1f}% (floor {nx * 100:4.1f}%)  cell {info['cell'] * 1e3:.1f} mm", flush=True)
    out = Path(a.out)
    atomic_write_text(out / "soil_acceptance.csv", "\n".join(rows) + "\n")
    print(f"wrote {out}/soil_acceptance.csv")


if __name__ == "__main__":
    main()
