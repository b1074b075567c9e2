"""`iartec tune …`: Λ, gaits and soil tuned by gradient through the simulator (parse, call, print)."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from iartec_jax.cli.common import CLIError, Progress, check_outputs


def add_parser(sub) -> None:
    p = sub.add_parser("tune", help="gradients end to end: Λ per class, a gait per class, the soil under a walk")
    s = p.add_subparsers(dest="tune_cmd", required=True, metavar="{soil,lambda,gait}")

    so = s.add_parser("soil", help="identify the soil under a walk logged by `iartec sim walk` → soil JSON")
    so.add_argument("log", help="walk log CSV written by `iartec sim walk` or `sim batch` (its first line holds the settings)")
    so.add_argument("--out", required=True, help="output soil JSON (SI fields; `--soil` of `iartec sim walk` reads it)")
    so.add_argument("--seconds", type=float, default=4.0, help="seconds of the log replayed (default 4)")
    so.add_argument("--iters", type=int, default=12, help="Levenberg–Marquardt iterations at most (default 12)")
    so.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    so.set_defaults(func=cmd_soil)

    la = s.add_parser("lambda", help="Λ per class minimising embodied route cost on random worlds → mtcn JSON")
    la.add_argument("--out", required=True, help="output JSON {\"mtcn\": {class: Λ}} (a mission world's mtcn; "
                                                 "`iartec mission --mtcn`)")
    la.add_argument("--train", type=int, default=8, help="training worlds (random, seeds 0…; default 8)")
    la.add_argument("--eval", type=int, default=8, help="held-out worlds (seeds 1000…; default 8)")
    la.add_argument("--iters", type=int, default=30, help="Adam iterations (default 30)")
    la.add_argument("--time-weight", type=float, default=0.0, help="weight of time [1/s] beside energy/(m g) (default 0)")
    la.add_argument("--walk-check", type=int, default=0, metavar="N",
                    help="also judge by N full closed-loop MJX missions on held-out worlds (default 0)")
    la.add_argument("--json", action="store_true")
    la.set_defaults(func=cmd_lambda)

    ga = s.add_parser("gait", help="a gait per terrain class (cycle, lift, body height, duty) → gaits JSON")
    ga.add_argument("--terrains", default="tile,grass,sand", help="comma-separated terrain names (default tile,grass,sand)")
    ga.add_argument("--out", required=True, help="output gaits JSON (`iartec sim walk --gaits`)")
    ga.add_argument("--iters", type=int, default=12, help="Adam iterations (default 12)")
    ga.add_argument("--screen", type=int, default=8,
                    help="gaits screened by forward walks before Adam starts from the best (default 8; 1: the start only)")
    ga.add_argument("--speed", type=float, default=0.15, help="forward speed command [m/s] (default 0.15)")
    ga.add_argument("--max-sinkage", type=float, default=0.02, help="mean sinkage bound [m] (default 0.02)")
    ga.add_argument("--json", action="store_true")
    ga.set_defaults(func=cmd_gait)


def _out(path: str) -> Path:
    check_outputs(out=path)
    return Path(path)


def _positive(name, v, integer=False):
    if not (math.isfinite(v) and v > 0) or (integer and v != int(v)):
        raise CLIError(f"{name} must be a positive {'integer' if integer else 'number'}, got {v}")


def cmd_soil(args) -> dict:
    from iartec_jax.soil import soils
    from iartec_jax.tune import soil_id

    out = _out(args.out)
    _positive("--seconds", args.seconds)
    _positive("--iters", args.iters, integer=True)
    if not Path(args.log).is_file():
        raise CLIError(f"{args.log}: no such file")
    try:
        rec = soil_id.read_walk(args.log)
        soil_id.replay_of(rec, args.seconds)            # every check before the (long) work
    except soil_id.IdError as e:
        raise CLIError(str(e)) from None
    print(f"identifying the soil under {args.log} ({min(args.seconds, float(rec.t[-1])):g} s replayed; "
          "compiling the walk's Jacobian first, ~1–2 min)…", file=sys.stderr)
    prog = Progress("Levenberg–Marquardt", args.iters)
    t0 = time.perf_counter()
    res = soil_id.identify(rec, seconds=args.seconds, iters=args.iters,
                           progress=lambda i, f: prog.update(i, f"loss {f:.3f}"))
    prog.close()
    wall = time.perf_counter() - t0
    s = res.soil
    soils.write_soil(out, s, dict(source=f"iartec tune soil {Path(args.log).name}", identified=list(res.identified),
                                  not_identified=["gamma", "k_e"], stderr=res.stderr, loss=res.history[-1]))
    print(f"k_phi {s['k_phi']:.4g} Pa/m^n, n {s['n']:.3f}, phi {math.degrees(s['phi']):.2f}°, k_c {s['k_c']:.4g}, "
          f"c {s['c']:.4g} Pa, K {s['K'] * 1e3:.2f} mm; loss {res.start_loss:.3g} (starting soil) → {res.history[-1]:.3g} "
          f"(1 = the sensor noise) in {res.rollouts} rollouts → {out} ({wall:.0f} s)")
    return dict(out=str(out), initial_cost=res.start_loss, final_cost=res.history[-1], rollouts=res.rollouts,
                wall_s=wall, k_phi=s["k_phi"], n=s["n"], phi_deg=math.degrees(s["phi"]), k_c=s["k_c"], c=s["c"],
                K=s["K"], stderr=res.stderr)


def cmd_lambda(args) -> dict:
    import numpy as np

    from iartec_jax import tune
    from iartec_jax.mission.scenario import DEFAULT_MTCN
    from iartec_jax.tune import lambda_tune as LT

    out = _out(args.out)
    for name, v in (("--train", args.train), ("--eval", args.eval), ("--iters", args.iters)):
        _positive(name, v, integer=True)
    if args.walk_check < 0 or args.time_weight < 0:
        raise CLIError("--walk-check and --time-weight must be >= 0")
    t0 = time.perf_counter()
    sim = tune.tune_sim()
    train = [tune.problem_of(tune.tune_world(s), sim) for s in range(args.train)]
    held = [tune.problem_of(tune.tune_world(1000 + s), sim) for s in range(args.eval)]
    names = tune.tune_world(0).names
    print("embodied cost per class: MJX walks on each class (compiling)…", file=sys.stderr)
    rates = LT.class_rates(sim, train[0].world, time=args.time_weight)
    for n, e, v, er in zip(names, rates.energy_per_m, rates.speed, rates.energy_per_rad):
        print(f"  {n}: {e:.0f} J/m at {v:.3f} m/s; turning {er:.0f} J/rad")
    prog = Progress("Adam on log Λ", args.iters)
    res = LT.tune_lambda(train, rates.cost_per_m, np.ones(len(names)), iters=args.iters,
                         progress=lambda i, c: prog.update(i, f"route cost {c:.3f}"), cost_per_rad=rates.cost_per_rad)
    prog.close()
    f_held, _ = LT.mean_route_cost_fn(held, rates.cost_per_m, cost_per_rad=rates.cost_per_rad)
    f_train, _ = LT.mean_route_cost_fn(train, rates.cost_per_m, cost_per_rad=rates.cost_per_rad)
    cands = dict(uniform=np.ones(len(names)), thesis=np.array([DEFAULT_MTCN[n] for n in names]),
                 association=rates.energy_per_m.min() / rates.energy_per_m, tuned=res.lam)
    ev = {k: float(f_held(np.log(np.asarray(v, np.float32)))) for k, v in cands.items()}
    for k, v in cands.items():
        print(f"  Λ {k:11s} {' '.join(f'{n}={x:.3f}' for n, x in zip(names, v))}: held-out route cost {ev[k]:.3f}")
    summary = dict(out=str(out), classes=list(names), mtcn={n: float(x) for n, x in zip(names, res.lam)},
                   initial_cost=float(f_train(np.zeros(len(names), np.float32))), final_cost=res.history[-1][1],
                   rollouts=res.history[-1][0], held_out=ev)
    if args.walk_check:
        checks = [tune.problem_of(tune.tune_world(1000 + s), sim) for s in range(args.walk_check)]
        print(f"judging by {len(checks)} full closed-loop MJX missions per Λ…", file=sys.stderr)
        summary["walk_check"] = LT.walk_check(cands, checks)
        for k, v in summary["walk_check"].items():
            print(f"  Λ {k:11s} mean mission cost {v:.3f} (energy/(m g) + 5 × distance left)")
    LT.write_mtcn(out, names, res.lam, dict(source="iartec tune lambda", held_out_route_cost=ev))
    summary["wall_s"] = time.perf_counter() - t0
    print(f"tuned Λ → {out} ({summary['wall_s']:.0f} s)")
    return summary


def cmd_gait(args) -> dict:
    from iartec_jax import tune
    from iartec_jax.sim import world
    from iartec_jax.tune import gait_tune as GT

    out = _out(args.out)
    _positive("--iters", args.iters, integer=True)
    _positive("--screen", args.screen, integer=True)
    _positive("--speed", args.speed)
    _positive("--max-sinkage", args.max_sinkage)
    names = [t.strip() for t in args.terrains.split(",") if t.strip()]
    if not names:
        raise CLIError("--terrains: give at least one terrain name")
    for n in names:
        try:
            world.terrain_spec(n, "--terrains")
        except world.WorldError as e:
            raise CLIError(str(e)) from None
    t0 = time.perf_counter()
    sim = tune.tune_sim()
    task = GT.GaitTask(speed=args.speed, max_sinkage=args.max_sinkage)
    print("tuning a gait per class through MJX walks (compiling the gradient first, ~1–2 min)…", file=sys.stderr)
    prog = Progress("Adam on the gaits", args.iters)
    res = GT.tune_gaits(sim, names, task, iters=args.iters, screen=args.screen,
                        progress=lambda i, c: prog.update(i, f"mean cost {c:.3f}"))
    prog.close()
    start = {n: dict(GT.START) for n in names}
    before, after = GT.evaluate(sim, names, start, task), GT.evaluate(sim, names, res.gaits, task)
    for i, n in enumerate(names):
        g = res.gaits[n]
        print(f"  {n}: cycle {g['cycle']:.3f} s, lift {g['lift'] * 100:.1f} cm, body height {g['body_height'] * 100:.1f} cm, "
              f"duty {g['duty']:.3f}; held-out cost {before[i]:.3f} → {after[i]:.3f}")
    GT.write_gaits(out, res.gaits, provenance=dict(source="iartec tune gait", task=task._asdict()))
    wall = time.perf_counter() - t0
    print(f"gaits → {out} ({wall:.0f} s)")
    return dict(out=str(out), gaits=res.gaits, initial_cost=float(res.start_cost.mean()),
                final_cost=float(res.history[-1][1].mean()), rollouts=int(res.history[-1][0]) * len(names),
                held_out_before=before.tolist(), held_out_after=after.tolist(), wall_s=wall)
