"""`iartec soil …`: reference experiments, fits and predictions (parse, call, print, plot)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from iartec_jax.cli.common import CLIError, Progress, check_outputs, plot_force_log


def add_parser(sub) -> None:
    p = sub.add_parser("soil", help="foot–soil contact: experiments, fits, predictions")
    s = p.add_subparsers(dest="soil_cmd", required=True, metavar="{demo,experiment,fit,predict,list}")

    d = s.add_parser("demo", help="reference experiments on a soil, a PTP fit, predictions of unseen experiments + figures")
    d.add_argument("--out", default="iartec-soil-demo", help="output folder (default ./iartec-soil-demo)")
    d.add_argument("--soil", default="dry_sand", help="reference soil (default dry_sand)")
    d.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    d.set_defaults(func=main_demo)

    e = s.add_parser("experiment", help="run a reference experiment on a reference soil → force log CSV")
    e.add_argument("name", help="profile name (see `iartec soil list`)")
    e.add_argument("--soil", required=True, help="built-in soil name or soil JSON file (SI fields)")
    e.add_argument("--out", required=True, help="output force log CSV")
    e.add_argument("--noise", type=float, default=0.2, help="sensor noise std [N] (default 0.2)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--plot", metavar="PNG", help="write force-vs-depth/time figure")
    e.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    e.set_defaults(func=cmd_experiment)

    f = s.add_parser("fit", help="fit the PTP model to force logs → fit JSON (table + params + provenance)")
    f.add_argument("logs", nargs="+", help="force log CSV files")
    f.add_argument("--object", required=True, help="built-in object name or JSON shape spec")
    f.add_argument("--out", required=True, help="output fit JSON")
    f.add_argument("--cell", type=float, default=0.004, help="PTP cell size [m] (default 0.004)")
    f.add_argument("--method", choices=("lm", "adam", "table"), default="lm",
                   help="lm: Levenberg–Marquardt on the soil law (default); adam: optax on the law; "
                        "table: optax on the table values themselves (starts from an lm fit)")
    f.add_argument("--iters", type=int, default=30, help="iterations (default 30; table: try 150)")
    f.add_argument("--transport", type=float, metavar="SHARE",
                   help="fit the model with particle transport: the share in [0, 1] of the soil a dragged "
                        "foot carries ahead onto a pile (default: none, every displaced particle compacted)")
    f.add_argument("--plot", metavar="PNG", help="figure of the first log against the fitted model")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_fit)

    r = s.add_parser("predict", help="replay a log's trajectory through a fitted model → predicted log")
    r.add_argument("fit", help="fit JSON from `iartec soil fit`")
    r.add_argument("--log", required=True, help="force log CSV whose trajectory is replayed")
    r.add_argument("--out", required=True, help="output predicted force log CSV")
    r.add_argument("--form", choices=("smooth", "discrete"), help="PTP form (default: the fit's)")
    r.add_argument("--cell", type=float, help="re-quantise the fitted law to this cell size [m] "
                                              "(default: the fit's, refined for shallow logs)")
    r.add_argument("--object", help="the object that made the log, if not the fit's (built-in name or JSON "
                                    "shape spec): the soil carries over to another foot")
    r.add_argument("--plot", metavar="PNG")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=cmd_predict)

    ls = s.add_parser("list", help="list built-in soils, objects and experiments")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=cmd_list)


def _errors():
    from iartec_jax.soil.logs import LogError
    from iartec_jax.soil.soilfit import FitFileError
    from iartec_jax.soil.objects import ObjectError
    from iartec_jax.soil.soils import SoilError
    from iartec_jax.soil.testbed import ProfileError

    return (LogError, FitFileError, ObjectError, SoilError, ProfileError)


def cmd_experiment(args) -> dict:
    from iartec_jax.soil import logs, soils, testbed

    check_outputs(out=args.out, plot=args.plot)
    try:
        prof = testbed.get_profile(args.name)
        soil = soils.get_soil(args.soil)
    except _errors() as e:
        raise CLIError(str(e)) from None
    if args.noise < 0:
        raise CLIError("--noise must be ≥ 0")
    t0 = time.perf_counter()
    cols = testbed.run_experiment(prof, soil, noise=args.noise, seed=args.seed)
    logs.write_log(args.out, cols)
    if args.plot:
        plot_force_log(args.plot, cols, None, title=f"{prof.name} ({prof.description}) on {args.soil}")
    summary = dict(experiment=prof.name, object=prof.object, soil=args.soil, rows=int(len(cols["t"])),
                   duration_s=float(cols["t"][-1]), fz_max_n=float(np.max(cols["fz"])),
                   fx_min_n=float(np.min(cols["fx"])), max_depth_m=float(-np.min(cols["z"])),
                   out=args.out, seconds=time.perf_counter() - t0)
    print(f"{prof.name}: {summary['rows']} rows, {summary['duration_s']:.1f} s, max fz {summary['fz_max_n']:.1f} N, "
          f"max depth {summary['max_depth_m'] * 1e3:.1f} mm → {args.out}")
    return summary


def cmd_fit(args) -> dict:
    check_outputs(out=args.out, plot=args.plot)
    from iartec_jax.soil import fit, logs, lookup, objects, soilfit

    try:
        shape = objects.get_object(args.object)
        data = [logs.read_log(p) for p in args.logs]
    except _errors() as e:
        raise CLIError(str(e)) from None
    if not (1e-3 <= args.cell <= 0.05):
        raise CLIError("--cell must be within [0.001, 0.05] m")
    if args.iters < 1:
        raise CLIError("--iters must be ≥ 1")
    if args.transport is not None and not 0.0 <= args.transport <= 1.0:
        raise CLIError(f"--transport must be within [0, 1], got {args.transport:g}")
    if args.transport is not None and args.method == "table":
        raise CLIError("--transport: a table fit uses the model without particle transport (use lm or adam)")
    prog = Progress("fit", args.iters)
    report = lambda i, n, c: prog.update(i, f"cost {c:.4g}")  # noqa: E731
    if args.method == "table":
        res, table = fit.fit_table(data, shape, h=args.cell, iters=args.iters, progress=report)
        sf = soilfit.from_result(res, shape, (args.cell,) * 3, data, table=table)
    else:
        res = fit.fit(data, shape, h=args.cell, method=args.method, iters=args.iters, progress=report,
                      transport=args.transport)
        sf = soilfit.from_result(res, shape, (args.cell,) * 3, data)
    done = len(res.history) - 1
    prog.update(done, f"cost {res.history[-1]:.4g}, " + ("converged (the cost stopped falling)" if done < args.iters
                                                        else "iteration limit reached"))
    prog.close()
    soilfit.write_fit(args.out, sf)
    if args.plot:
        preds = []
        for lg in data:
            f, _ = fit.predict(sf, lg)
            preds.append(dict(t=lg["t"], fx=f[:, 0], fz=f[:, 2]))
        plot_force_log(args.plot, data, preds, title=f"fit ({args.method})", names=[Path(q).name for q in args.logs])
    for path, errs in res.errors.items():
        print(f"{path}: " + ", ".join(f"NRMSE {a} {v * 100:.1f}%" for a, v in errs.items()))
    p = dict(res.params, B_c=sf.params["B_c"])
    depths = fit.drag_depths(data)
    if len(depths) == 1:
        print(f"note: the logs drag at one depth only ({depths[0] * 1e3:.0f} mm): there shear and the cohesive and "
              "frictional bulldozing parts act together and the fit splits them by guess; a drag at a second "
              "depth separates them (README: 'What to record for a fit that carries over')", file=sys.stderr)
    what = (f"table of {len(sf.table)} values" if sf.law is None else
            f"n={sf.law.n:.3f}, p_ref={sf.law.kphi_ref + sf.law.kc_ref / shape.width:.0f} Pa at {lookup.Z_REF * 1e3:.0f} mm")
    print(f"fit ({args.method}) in {res.seconds:.1f} s: {what}, c={p['c']:.0f} Pa, "
          f"phi={np.degrees(np.arctan(p['tan_phi'])):.1f} deg, K={p['K'] * 1e3:.1f} mm, B={p['B']:.3g} N/m^3, "
          f"B_c={p['B_c']:.3g} Pa, k_e={p['k_e']:.3g} Pa/m → {args.out}")
    return dict(out=args.out, method=args.method, fit_s=res.seconds, iterations=done,
                nrmse=res.errors, params=p, soil=sf.bekker(), drag_depths_m=depths)


def cmd_predict(args) -> dict:
    from iartec_jax.soil import fit, logs, objects, soilfit

    check_outputs(out=args.out, plot=args.plot)
    try:
        shape = None if args.object is None else objects.get_object(args.object)
        sf = soilfit.read_fit(args.fit)
        log = logs.read_log(args.log)
    except _errors() as e:
        raise CLIError(str(e)) from None
    if args.cell is not None and not (1e-3 <= args.cell <= 0.05):
        raise CLIError("--cell must be within [0.001, 0.05] m")
    smooth = None if args.form is None else args.form == "smooth"
    try:
        f, info = fit.predict(sf, log, cell=args.cell, smooth=smooth, shape=shape)
    except ValueError as e:
        raise CLIError(f"{args.fit}: {e}") from None
    out = {k: log[k] for k in ("t", "x", "y", "z", "yaw")}
    out.update(fx=f[:, 0], fy=f[:, 1], fz=f[:, 2])
    logs.write_log(args.out, out)
    errs = {a: fit.nrmse(f[:, i], log[a]) for i, a in enumerate(fit.AXES)}
    if args.plot:
        plot_force_log(args.plot, log, out, title=f"prediction by {Path(args.fit).name} ({info['form']}, "
                                                  f"{info['cell'] * 1e3:.1f} mm cells)")
    print(f"predicted {len(log['t'])} rows ({info['form']}, {info['cell'] * 1e3:.1f} mm cells) → {args.out}: "
          f"NRMSE fz {errs['fz'] * 100:.1f}%, fx {errs['fx'] * 100:.1f}%")
    return dict(out=args.out, object=(sf.shape if shape is None else shape).to_dict(), form=info["form"],
                cell_m=info["cell"], rows=int(len(log["t"])),
                nrmse_fz=errs["fz"], nrmse_fx=errs["fx"], nrmse_fy=errs["fy"])


def cmd_list(args) -> dict:
    from iartec_jax.soil import objects, soils, testbed

    print("soils:")
    for k, v in soils.SOILS.items():
        print(f"  {k:14s} n={v['n']:<5} k_c={v['k_c']:<9.4g} k_phi={v['k_phi']:<9.4g} c={v['c']:<7.4g} "
              f"phi={np.degrees(v['phi']):.1f}  ({v['source']}; placeholders: {', '.join(v['placeholders'])})")
    print("objects:")
    for k, v in objects.OBJECTS.items():
        print(f"  {k:10s} {v.to_dict()}")
    print("experiments:")
    for k, v in testbed.PROFILES.items():
        print(f"  {k:15s} {v.object:10s} {v.description}")
    return dict(soils=list(soils.SOILS), objects=list(objects.OBJECTS), experiments=list(testbed.PROFILES))


def main_demo(args) -> dict:
    """`iartec soil demo`: reference experiments on dry sand, a fit, predictions of unseen experiments."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    ns = argparse.Namespace
    steps = [("S60_cycles", 1), ("S60_drag", 2), ("S60_steps", 3), ("RE24", 4)]
    for name, seed in steps:
        cmd_experiment(ns(name=name, soil=args.soil, out=str(out / f"{name}.csv"), noise=0.2, seed=seed,
                          plot=None, json=False))
    fitted = cmd_fit(ns(logs=[str(out / "S60_cycles.csv"), str(out / "S60_drag.csv")], object="S60",
                        out=str(out / "fit_S60.json"), cell=0.004, method="lm", iters=30, json=False,
                        plot=str(out / "fit_S60.png")))
    summary["fit_s"] = fitted["fit_s"]
    for name in ("S60_steps", "RE24"):
        pr = cmd_predict(ns(fit=str(out / "fit_S60.json"), log=str(out / f"{name}.csv"),
                            out=str(out / f"{name}_pred.csv"), form=None, cell=None, plot=str(out / f"{name}_pred.png"),
                            json=False))
        summary[f"{name}_nrmse_fz"] = pr["nrmse_fz"]
        summary[f"{name}_nrmse_fx"] = pr["nrmse_fx"]
    summary["out"] = str(out)
    print(f"demo outputs in {out}/ (logs, fit_S60.json, *_pred.png)")
    return summary

