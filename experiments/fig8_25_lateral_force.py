"""Figs 8.25–8.26 style: lateral force of a dragged foot vs time and vs drag distance — the reference
soil ("measured"), and the PTP model fitted to it predicting a drag deeper than any it was fitted on.

Two fits per soil: the protocol the README recommends (a 10/20/30 mm penetration staircase and drags
at two depths, 10 and 15 mm: the cohesive and the frictional bulldozing part, and shear, are then
separable) and the same staircase with one drag (15 mm) only. Both predict a 25 mm drag; with
--transport both are fitted a second time with the model's particle transport (the pile). Writes
fig8_25.png (per soil: fx vs time; fx vs drag distance) and fig8_25.csv (NRMSE of fx and fz per
soil, fit and experiment) to --out. Sensor noise 0.2 N; the reference is soil.reference (Bekker
pressure, Janosi shear, Rankine bulldozing with both its terms), independent of the PTP model.
Usage: python experiments/fig8_25_lateral_force.py [--soils dry_sand,clayey_soil] [--object S60]
       [--transport SHARE] [--out DIR] [--json]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import expargs  # noqa: E402
from iartec_jax.io import atomic_savefig, atomic_write_text  # noqa: E402
from iartec_jax.soil import fit, objects, soilfit, soils, testbed  # noqa: E402

CELL = 0.004          # [m], the CLI's default `soil fit --cell`
DRAG = 0.150          # [m] drag length at 12.5 mm/s


def _pen(depth, v=0.0075):
    return (("z", depth, v), ("hold", 0.5, 0.0), ("up", 0.0, v))


def _drag(obj: str, depth: float) -> testbed.Profile:
    return testbed.Profile(f"drag{depth * 1e3:.0f}", obj, (("z", depth, 0.0075), ("hold", 0.5, 0.0),
                                                          ("x", DRAG, 0.0125), ("up", 0.0, 0.0075)),
                           description=f"{depth * 1e3:.0f} mm deep, {DRAG * 1e3:.0f} mm drag")


def _soil_list(text: str) -> dict:
    """argparse type: comma-separated soils → {name: BekkerSoil} (checked before any output is made)."""
    names = [n for n in text.split(",") if n]
    if not names:
        raise argparse.ArgumentTypeError("no soil given")
    try:
        return {n: soils.get_soil(n) for n in names}
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _object(text: str):
    """argparse type: an object name or JSON spec → (the text, its Shape)."""
    try:
        return text, objects.get_object(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _share(text: str) -> float:
    """argparse type: a transport share in [0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be within [0, 1], got {v:g}")
    return v


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--soils", type=_soil_list, default="dry_sand,clayey_soil",
                    help="built-in soils or soil JSON files, comma-separated")
    ap.add_argument("--object", type=_object, default="S60", help="the dragged object (built-in name or JSON shape spec)")
    ap.add_argument("--transport", type=_share, metavar="SHARE",
                    help="also fit both protocols with particle transport (the pile share in [0, 1])")
    a, out = expargs.parse(ap, argv, "experiments/out/fig8_25")
    (obj, shape), soil_of = a.object, a.soils
    names = list(soil_of)
    stairs = testbed.Profile("steps", obj, _pen(0.010) + _pen(0.020) + _pen(0.030))
    fits = {"two depths": (stairs, _drag(obj, 0.010), _drag(obj, 0.015)),
            "one depth": (stairs, _drag(obj, 0.015))}
    variants = [(label, used, None) for label, used in fits.items()]
    if a.transport is not None:
        variants += [(f"{label}, pile {a.transport:g}", used, a.transport) for label, used in fits.items()]
    target = _drag(obj, 0.025)
    fig, axes = plt.subplots(len(names), 2, figsize=(10, 3.4 * len(names)), squeeze=False)
    rows, summary = ["soil,fit,experiment,role,nrmse_fz,nrmse_fx"], {}
    for (ax_t, ax_x), name in zip(axes, names):
        soil = soil_of[name]
        profiles = {p.name: p for p in (stairs, *fits["two depths"][1:], target)}
        logs = {n: dict(testbed.run_experiment(p, soil, noise=0.2, seed=i), path=n, sha256="-")
                for i, (n, p) in enumerate(profiles.items())}
        ref = logs[target.name]
        ax_t.plot(ref["t"], ref["fx"], "k", lw=0.8, label="reference (measured)")
        ax_x.plot(ref["x"] * 1e3, ref["fx"], "k", lw=0.8, label="reference (measured)")
        summary[name] = {}
        for (label, used, share), colour in zip(variants, ("tab:blue", "tab:orange", "tab:green", "tab:red")):
            res = fit.fit([logs[p.name] for p in used], shape, h=CELL, transport=share)
            sf = soilfit.from_result(res, shape, (CELL,) * 3, [logs[p.name] for p in used])
            errs = {}
            for p in (*used, target):
                f, _ = fit.predict(sf, logs[p.name])
                ez, ex = fit.nrmse(f[:, 2], logs[p.name]["fz"]), fit.nrmse(f[:, 0], logs[p.name]["fx"])
                role = "predict" if p is target else "fit"
                rows.append(f"{name},{label},{p.name},{role},{ez:.4f},{ex:.4f}")
                errs[p.name] = dict(role=role, nrmse_fz=ez, nrmse_fx=ex)
                if p is target:
                    tag = f"PTP fit on {label} (fx {ex * 100:.1f}%)"
                    ax_t.plot(ref["t"], f[:, 0], color=colour, lw=1, label=tag)
                    ax_x.plot(ref["x"] * 1e3, f[:, 0], color=colour, lw=1, label=tag)
            summary[name][label] = errs
            print(f"{Path(name).stem:12s} fit on {label:18s}: predicts the 25 mm drag with NRMSE fz "
                  f"{errs[target.name]['nrmse_fz'] * 100:.1f}%, fx {errs[target.name]['nrmse_fx'] * 100:.1f}% "
                  f"(c {res.params['c']:.0f} Pa, φ {np.degrees(np.arctan(res.params['tan_phi'])):.1f}°, "
                  f"B {res.params['B']:.3g} N/m³)", flush=True)
        short = Path(name).stem
        ax_t.set(xlabel="time [s]", ylabel="lateral force fx [N]", title=f"{short}: {target.description}")
        ax_x.set(xlabel="drag distance x [mm]", ylabel="lateral force fx [N]", title=f"{short}: fx vs drag distance")
        ax_x.set_xlim(0, DRAG * 1e3)
        ax_t.legend(fontsize=7)
        ax_x.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, out / "fig8_25.png", dpi=90)
    atomic_write_text(out / "fig8_25.csv", "\n".join(rows) + "\n")
    print(f"wrote {out}/fig8_25.png and fig8_25.csv")
    if a.json:
        print(json.dumps(dict(object=shape.to_dict(), predicted=target.name, soils=summary)))


if __name__ == "__main__":
    main()
