"""Fit the PTP model of the robot's final foot (S60F) on each built-in soil and write the fits to
fits/S60F_<soil>.json (lookup tables + parameters + provenance) — the soil → simulation contract.

Logs: RE20 (S60F, 20 mm penetration) and RE37 (S60F, 30 mm deep 150 mm drag) on the reference soil,
sensor noise 0.2 N, seeds 0 and 1 — each regenerable with `iartec soil experiment NAME --soil SOIL
--seed N --out LOG.csv`, whose sha256 the provenance records (the same library calls: testbed →
logs.write_log → logs.read_log → fit.fit → soilfit). Each fit is checked on an unseen log (RE45,
seed 2) before it is written. Usage:
  python experiments/make_fits.py [--soils a,b] [--out fits]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from iartec_jax.soil import fit, logs, objects, soilfit, soils, testbed

FIT_ON = ("RE20", "RE37")
CELL = 0.004                     # the CLI's default `soil fit --cell`
MAX_NRMSE_FZ = 0.2               # a broken fit fails; snow, the softest soil, predicts RE45 to 12 %


def _log(exp: str, soil_name: str, seed: int, folder: Path) -> dict:
    """The log `iartec soil experiment EXP --soil SOIL --seed SEED` writes, read back (with sha256)."""
    path = folder / f"{exp}_{soil_name}_seed{seed}.csv"
    logs.write_log(path, testbed.run_experiment(testbed.get_profile(exp), soils.get_soil(soil_name), noise=0.2, seed=seed))
    return logs.read_log(path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--soils", default=",".join(soils.SOILS))
    ap.add_argument("--out", default="fits")
    a = ap.parse_args(argv)
    shape = objects.get_object("S60F")
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.soils.split(","):
            data = [_log(exp, name, seed, Path(tmp)) for seed, exp in enumerate(FIT_ON)]
            res = fit.fit(data, shape, h=CELL)
            sf = soilfit.from_result(res, shape, (CELL,) * 3, data)
            # record how to regenerate each log, not the temporary path
            how = [f"iartec soil experiment {exp} --soil {name} --seed {seed} --noise 0.2 --out {exp}.csv"
                   for seed, exp in enumerate(FIT_ON)]
            entries = [dict(e, path=h) for e, h in zip(sf.provenance["logs"], how)]
            sf = soilfit.with_provenance(sf, logs=entries,
                                         fit_error_nrmse=dict(zip(how, sf.provenance["fit_error_nrmse"].values())))
            check = _log("RE45", name, 2, Path(tmp))
            f, _ = fit.predict(sf, check)
            err = fit.nrmse(f[:, 2], check["fz"])
            if not err <= MAX_NRMSE_FZ:
                raise SystemExit(f"{name}: the fit predicts the unseen RE45 with fz NRMSE {err:.3f} > {MAX_NRMSE_FZ}")
            out = Path(a.out) / f"S60F_{name}.json"
            soilfit.write_fit(out, sf)
            print(f"{name}: fz NRMSE on the unseen RE45 {err * 100:.1f} % → {out}", flush=True)


if __name__ == "__main__":
    main()
