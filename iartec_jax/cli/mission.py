"""`iartec demo` and `iartec mission`: the iARTEC loop on a built-in scenario or a user's mission world
(parse, call, print)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from iartec_jax.cli.common import CLIError, Progress, plural


def _common(p, runs_default=3):
    p.add_argument("--runs", type=int, default=runs_default, help=f"noisy runs per setting (default {runs_default})")
    p.add_argument("--store", metavar="FILE", help="SQLite association store to use and extend (default: in memory)")
    p.add_argument("--seed", type=int, default=0, help="seed of the runs' noise (default 0)")
    p.add_argument("--image-every", type=float, default=2.0, help="seconds between camera looks (default 2)")
    p.add_argument("--max-time", type=float, default=90.0, help="time limit of a run [s] (default 90)")
    p.add_argument("--gaits", metavar="FILE", help="a gait per terrain class (`iartec tune gait`): each segment walks the "
                                                   "gait of the class the camera map reports under the robot")
    p.add_argument("--json", action="store_true", help="print a one-line JSON summary last")


def add_parsers(sub) -> None:
    d = sub.add_parser("demo", help="the main job: the iARTEC loop on the default scenario (thesis Figs 8.47–8.50), "
                                    "with and without iARTEC → HTML report")
    d.add_argument("--out", default="iartec-demo", help="report folder (default ./iartec-demo)")
    _common(d)
    d.set_defaults(func=cmd_demo)
    m = sub.add_parser("mission", help="run the iARTEC loop on a mission world (JSON) or a built-in scenario")
    src = m.add_mutually_exclusive_group(required=True)
    src.add_argument("--world", metavar="WORLD.json", help="mission world file (sim world + start, goal, mtcn, unknown)")
    src.add_argument("--scenario", choices=("default", "learned", "random"),
                     help="built-in: default (Λ given), learned (Λ learned from the store), random (patch worlds)")
    m.add_argument("--worlds", type=int, default=3, help="random scenario: number of worlds, batched (default 3)")
    m.add_argument("--no-iartec", action="store_true", help="only runs with iARTEC disabled (uniform map)")
    m.add_argument("--report", metavar="DIR", help="write an HTML report (figures, table) to this folder")
    m.add_argument("--mtcn", metavar="FILE", help="Λ per class from a JSON {\"mtcn\": {class: Λ}} (`iartec tune lambda`) "
                                                  "instead of the world's own")
    _common(m)
    m.set_defaults(func=cmd_mission)


def _check_outputs(args, report_dir):
    for name, v in (("--runs", args.runs), ("--image-every", args.image_every), ("--max-time", args.max_time)):
        if not v > 0:
            raise CLIError(f"{name} must be positive, got {v}")
    if args.runs > 16:
        raise CLIError(f"--runs {args.runs}: at most 16 runs per setting")
    if report_dir is not None:
        r = Path(report_dir)
        if r.exists() and not r.is_dir():
            raise CLIError(f"{r}: exists and is not a folder")
        if r.is_dir() and any(r.iterdir()) and not (r / "report.html").exists():
            raise CLIError(f"{r}: folder exists, is not empty and holds no earlier report (choose another --report)")
        if not r.parent.exists():
            raise CLIError(f"{r.parent}: folder does not exist")
    if args.store:
        s = Path(args.store)
        if s.is_dir():
            raise CLIError(f"{s}: is a folder, not a store file")
        if not s.parent.exists():
            raise CLIError(f"{s.parent}: folder does not exist")


def _progress():
    bars = {}

    def cb(label, k, n, t, dist):
        if label not in bars:
            for b in bars.values():
                b.close()
            bars.clear()
            bars[label] = Progress(label, n)
        bars[label].update(k, f"t = {t:.0f} s, distance to goal {', '.join(f'{d:.2f}' for d in dist)} m")
    return cb, bars


def _run(mission, args, report_dir, iartec=(False, True), random_missions=None):
    from iartec_jax.mission import loop, models, report, runner, scenario, store

    try:
        mdl = models.load_models()
    except ValueError as e:
        raise CLIError(str(e)) from None
    cfg = loop.LoopConfig(runs=args.runs, image_every=args.image_every, max_time=args.max_time, gaits=_gaits(args))
    try:                                  # a mission that cannot be run fails before anything is written
        for m in (random_missions or [mission]):
            runner.validate(m, mdl)
    except (loop.MissionRunError, scenario.MissionError) as e:
        raise CLIError(str(e)) from None
    try:
        st = store.open_store(args.store or ":memory:")
    except store.StoreError as e:
        raise CLIError(str(e)) from None
    cb, bars = _progress()
    t0 = time.perf_counter()
    try:
        if random_missions is not None:
            summary, traces = runner.run_random(random_missions, mdl, cfg, st, args.seed, progress=cb)
        else:
            summary, traces = runner.run_mission(mission, mdl, cfg, st, iartec=iartec, seed=args.seed, progress=cb)
    except loop.MissionRunError as e:
        raise CLIError(str(e)) from None
    finally:
        for b in bars.values():
            b.close()
        st.close()
    summary["wall_s"] = time.perf_counter() - t0
    summary["store"] = args.store
    _print(summary)
    if report_dir is not None:
        page = report.write_report(report_dir, random_missions[0] if random_missions else mission, summary,
                                   traces, mdl.visual.classes, cfg.min_weight, cfg.max_unknown)
        summary["report"] = str(page)
        print(f"report → {page}")
    return summary


def _gaits(args):
    if not getattr(args, "gaits", None):
        return None
    from iartec_jax.tune import gait_tune

    try:
        name, g = gait_tune.read_gaits(args.gaits)
    except gait_tune.GaitError as e:
        raise CLIError(str(e)) from None
    return tuple((c, gait_tune.gait_for(name, f)) for c, f in sorted(g.items()))


def _with_mtcn(m, path):
    """The mission with Λ from an mtcn file (validated against its classes)."""
    import dataclasses

    from iartec_jax.io import read_json
    from iartec_jax.mission import scenario

    d = read_json(path, scenario.MissionError, "mtcn file")
    if not isinstance(d, dict) or not isinstance(d.get("mtcn"), dict):
        raise CLIError(f"{path}: expected a JSON object with a field 'mtcn' ({{class: Λ}})")
    lam = scenario.check_mtcn(d["mtcn"], m.names, f"{path}: field 'mtcn'")
    return dataclasses.replace(m, mtcn=lam)


def _print(s):
    for i, r in enumerate(s["runs"]):
        fr = ", ".join(f"{k} {100 * v:.0f} %" for k, v in r["fraction_on"].items())
        extra = f", map accuracy {100 * r['map_accuracy']:.0f} %" if r.get("map_accuracy") is not None else ""
        if r.get("cells_seen_unknown"):
            extra += f", {r['cells_seen_unknown']} cells seen unknown terrain"
        if r.get("cells_felt_unknown"):
            extra += f", {r['cells_felt_unknown']} of {r['cells_felt']} felt cells unknown terrain"
        print(f"run {i} ({'with' if r['iartec'] else 'without'} iARTEC): {r['path_length_m']:.2f} m walked ({fr}), "
              f"{r['route']} route, goal {'reached' if r['reached_goal'] else 'NOT reached'} "
              f"({r['final_distance_m']:.2f} m){extra}")
    if s.get("alpha") is not None:
        print(f"α–β: α = {s['alpha']:.2f}, β = {s['beta']:.2f}, α* = {s['alpha_star']:.2f} → condition: {s['condition']}; "
              f"decision: {s['decision']} ({'matches' if s['condition_matches'] else 'does NOT match'})")
    if s.get("map_accuracy") is not None:
        agr = s.get("remote_local_agreement")
        print(f"remote map accuracy {100 * s['map_accuracy']:.1f} % of seen cells"
              + (f"; remote–local agreement {100 * agr:.1f} % of traversed cells" if agr is not None else ""))
    if s.get("mtcn_source") == "learned":
        print("learned Λ: " + ", ".join(f"{k} {v:.2f}" for k, v in s["mtcn"].items()))


def cmd_demo(args) -> dict:
    from iartec_jax.mission import scenario

    _check_outputs(args, args.out)
    print("iARTEC demo: default scenario (tile on the straight line, grass beside it, β = 5), "
          f"{plural(args.runs, 'run')} without and {args.runs} with iARTEC", file=sys.stderr)
    return _run(scenario.default_mission(), args, args.out)


def cmd_mission(args) -> dict:
    from iartec_jax.mission import scenario

    _check_outputs(args, args.report)
    try:
        if args.world:
            m = scenario.load_mission(args.world)
        elif args.scenario == "random":
            if not 1 <= args.worlds <= 16:
                raise CLIError(f"--worlds must be in [1, 16], got {args.worlds}")
            return _run(None, args, args.report, random_missions=[scenario.random_mission(args.seed * 100 + i)
                                                                   for i in range(args.worlds)])
        else:
            m = scenario.default_mission(mtcn=args.scenario == "default")
        if args.mtcn:
            m = _with_mtcn(m, args.mtcn)
    except scenario.MissionError as e:
        raise CLIError(str(e)) from None
    return _run(m, args, args.report, iartec=(False,) if args.no_iartec else (False, True))
