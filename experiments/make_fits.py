"""Fit the PTP model of the robot's final foot (S60F) on each built-in soil and write the fits to
fits/S60F_<soil>.json (lookup tables + parameters + provenance) — the soil → simulation contract.

Logs: RE20 (S60F, 20 mm penetration) and RE37 (S60F, 30 mm deep 150 mm drag) on the reference soil,
sensor noise 0.2 N, seeds 0 and 1 — each regenerable with `iartec soil experiment NAME --soil SOIL
--seed N --out LOG.csv`, whose sha256 the provenance records. Usage:
  python experiments/make_fits.py [--soils a,b] [--out fits]
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import json

from iartec_jax.cli.main import main as iartec
from iartec_jax.io import atomic_write_json
from iartec_jax.soil import soils


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--soils", default=",".join(soils.SOILS))
    ap.add_argument("--out", default="fits")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in a.soils.split(","):
            logs = []
            for seed, exp in enumerate(("RE20", "RE37")):
                log = Path(tmp) / f"{exp}_{name}_seed{seed}.csv"
                assert iartec(["soil", "experiment", exp, "--soil", name, "--seed", str(seed), "--out", str(log)]) == 0
                logs.append(str(log))
            out = Path(a.out) / f"S60F_{name}.json"
            assert iartec(["soil", "fit", *logs, "--object", "S60F", "--out", str(out)]) == 0
            doc = json.loads(out.read_text())   # record how to regenerate each log, not the temp path
            for entry, (seed, exp) in zip(doc["provenance"]["logs"], enumerate(("RE20", "RE37"))):
                entry["path"] = f"iartec soil experiment {exp} --soil {name} --seed {seed} --noise 0.2 --out {exp}.csv"
            doc["provenance"]["fit_error_nrmse"] = {e["path"]: v for e, v in zip(doc["provenance"]["logs"],
                                                                                   doc["provenance"]["fit_error_nrmse"].values())}
            atomic_write_json(out, doc)
            check = Path(tmp) / f"RE45_{name}.csv"
            assert iartec(["soil", "experiment", "RE45", "--soil", name, "--seed", "2", "--out", str(check)]) == 0
            assert iartec(["soil", "predict", str(out), "--log", str(check), "--out", str(Path(tmp) / "p.csv")]) == 0


if __name__ == "__main__":
    main()
