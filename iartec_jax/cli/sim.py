"""`iartec sim …`: walks of the hexapod on terrain worlds → proprioceptive CSV logs (parse, call, print)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from iartec_jax.cli.common import (CLIError, Progress, add_cluster_args, check_output_folders, check_outputs, join_cluster,
                                   plural)


def add_parser(sub) -> None:
    p = sub.add_parser("sim", help="hexapod walks on soil: one walk or a batch → proprioceptive logs")
    s = p.add_subparsers(dest="sim_cmd", required=True, metavar="{walk,batch,terrains}")

    w = s.add_parser("walk", help="one walk → CSV log (t, 215 channels, terrain, map cell) and metrics")
    g = w.add_mutually_exclusive_group(required=True)
    g.add_argument("--terrain", help="terrain name (see `iartec sim terrains`)")
    g.add_argument("--world", help="world JSON file (terrains, class map, cell size)")
    w.add_argument("--seconds", type=float, required=True, help="walk duration [s]")
    w.add_argument("--soil", help="soil of the --terrain walk instead of the terrain's own: a built-in soil name, a soil "
                                  "JSON (SI fields, as `iartec tune soil` writes) or a fit file")
    w.add_argument("--gait", default="tripod", choices=("tripod", "ripple", "wave"), help="walking pattern (default tripod)")
    w.add_argument("--gaits", metavar="FILE", help="tuned gaits per class (`iartec tune gait`): walk the --terrain's")
    w.add_argument("--speed", type=float, default=0.1, help="forward speed command [m/s] (default 0.1)")
    w.add_argument("--lateral", type=float, default=0.0, help="lateral speed command [m/s]")
    w.add_argument("--turn", type=float, default=0.0, help="turn-rate command [rad/s]")
    w.add_argument("--rate", type=float, default=100.0, help="log rate [Hz], a divisor of 500 (default 100)")
    w.add_argument("--noise", type=float, default=1.0, help="sensor-noise scale (0: noiseless; default 1)")
    w.add_argument("--seed", type=int, default=0, help="seed of sensor noise and roughness")
    w.add_argument("--contact", choices=("penalty", "ptp"), default="penalty",
                   help="foot–soil model: Bekker penalty per foot (default) or the shared PTP particle bed")
    w.add_argument("--bed", choices=("world", "moving"), default="world",
                   help="PTP bed: covering the whole world (default) or a 2 m × 2 m one that follows the feet")
    w.add_argument("--out", required=True, help="output CSV log")
    w.add_argument("--plot", metavar="PNG", help="trajectory / body height / sinkage figure")
    w.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    w.set_defaults(func=cmd_walk)

    b = s.add_parser("batch", help="N walks (vmapped) → DIR/<terrain>/walk_NNNN.csv + DIR/index.csv")
    b.add_argument("--n", type=int, required=True, help="number of walks")
    b.add_argument("--terrains", required=True, help="comma-separated terrain names, taken in turn")
    b.add_argument("--seconds", type=float, required=True, help="duration of each walk [s]")
    b.add_argument("--gaits", default="tripod", help="comma-separated gaits drawn at random (default tripod)")
    b.add_argument("--rate", type=float, default=100.0, help="log rate [Hz] (default 100)")
    b.add_argument("--noise", type=float, default=1.0, help="sensor-noise scale (default 1)")
    b.add_argument("--chunk", type=int, default=16, help="walks per vmapped call (default 16)")
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--contact", choices=("penalty", "ptp"), default="penalty", help="foot–soil model (default penalty)")
    b.add_argument("--bed", choices=("world", "moving"), default="moving",
                   help="PTP bed: a 2 m × 2 m one that follows the feet (default; memory independent of the world) "
                        "or one covering the whole world")
    b.add_argument("--out", required=True, help="output folder (a classifier dataset: one sub-folder per terrain)")
    b.add_argument("--json", action="store_true")
    add_cluster_args(b)
    b.set_defaults(func=cmd_batch)

    t = s.add_parser("terrains", help="list the built-in terrains")
    t.add_argument("--json", action="store_true")
    t.set_defaults(func=cmd_terrains)


def _rate(rate: float):
    from iartec_jax.sim import rollout

    try:
        rollout.make_sim(rate=rate)
    except ValueError as e:
        raise CLIError(f"--rate: {e}") from None


def _check(seconds, noise):
    import math

    if not (math.isfinite(seconds) and seconds > 0):
        raise CLIError(f"--seconds must be a positive number of seconds, got {seconds}")
    if not (math.isfinite(noise) and noise >= 0):
        raise CLIError(f"--noise must be >= 0, got {noise}")


def cmd_walk(args) -> dict:
    from iartec_jax.sim import runs, world

    _check(args.seconds, args.noise)
    check_outputs(out=args.out, plot=args.plot)
    out = Path(args.out)
    try:
        if args.soil is not None and args.terrain is None:
            raise CLIError("--soil replaces the soil of a --terrain walk (a --world file names its own soils)")
        if args.terrain is not None:
            world.terrain_spec(args.terrain, "--terrain")
            if args.soil is not None:
                world.terrain_spec(dict(like=args.terrain, name=args.terrain, soil=args.soil), "--soil")
        else:
            world.load_world(args.world)           # validate before the (long) run
    except world.WorldError as e:
        raise CLIError(str(e)) from None
    _rate(args.rate)
    fields, gait = None, args.gait
    if args.gaits:
        from iartec_jax.tune import gait_tune

        if args.terrain is None:
            raise CLIError("--gaits chooses the gait of a --terrain walk (one class)")
        try:
            gait, table = gait_tune.read_gaits(args.gaits)
        except gait_tune.GaitError as e:
            raise CLIError(str(e)) from None
        if args.terrain not in table:
            raise CLIError(f"{args.gaits}: no gait for terrain '{args.terrain}' (it has: {', '.join(table)})")
        fields = table[args.terrain]
    print(f"walking {args.seconds:g} s on {args.terrain or args.world} (compiling the rollout first)…", file=sys.stderr)
    t0 = time.perf_counter()
    res = runs.walk(args.rate, args.terrain, args.seconds, gait=gait, gait_fields=fields,
                    command=(args.speed, args.lateral, args.turn),
                    seed=args.seed, noise=args.noise, world_file=args.world, contact=args.contact, soil=args.soil,
                    bed=args.bed)
    wall = time.perf_counter() - t0
    runs.write_walk(out, res)
    if args.plot:
        runs.plot_walk(args.plot, res)
    m = res.metrics
    print(f"{res.terrain}: distance {m['distance_m']:.3f} m, speed {m['speed_m_s']:.3f} m/s, mean sinkage "
          f"{m['mean_sinkage_m'] * 1e3:.1f} mm, cost of transport {m['cost_of_transport']:.2f} → {out} "
          f"({len(res.log.t)} samples × {res.log.channels.shape[1]} channels, {wall:.1f} s)")
    return dict(terrain=res.terrain, contact=args.contact, seconds=float(res.log.t[-1]), samples=len(res.log.t),
                channels=int(res.log.channels.shape[1]), out=str(out), wall_s=wall,
                **{k: m[k] for k in ("distance_m", "speed_m_s", "mean_sinkage_m", "cost_of_transport")})


def cmd_batch(args) -> dict:
    node = join_cluster(args)                  # before any JAX computation (the sim modules make arrays)
    import jax
    import numpy as np

    from iartec_jax.sim import runs, world

    _check(args.seconds, args.noise)
    if args.n < 1:
        raise CLIError(f"--n must be at least 1, got {args.n}")
    if args.chunk < 1:
        raise CLIError(f"--chunk must be at least 1, got {args.chunk}")
    check_output_folders(out=args.out)
    terrains = [t.strip() for t in args.terrains.split(",") if t.strip()]
    gaits = [g.strip() for g in args.gaits.split(",") if g.strip()]
    for g in gaits:
        if g not in ("tripod", "ripple", "wave"):
            raise CLIError(f"--gaits: unknown gait '{g}' (known: tripod, ripple, wave)")
    if not terrains:
        raise CLIError("--terrains: give at least one terrain name")
    try:
        plan = runs.batch_plan(args.n, terrains, args.seed, tuple(gaits))
    except world.WorldError as e:
        raise CLIError(str(e)) from None
    _rate(args.rate)
    sim = runs.batch_sim(args.rate, args.contact, plan, args.seconds, args.bed)
    prog = Progress("walks", len(plan)) if node.writer else None
    if prog:
        prog.update(0, "(compiling)" if node.processes == 1 else f"(compiling; {node.processes} processes)")
    t0 = time.perf_counter()
    rows = runs.run_batch(sim, plan, args.seconds, args.out, chunk=args.chunk, noise=args.noise,
                          progress=prog and (lambda i: prog.update(i, f"{time.perf_counter() - t0:.0f} s")))
    if prog:
        prog.close()
    wall = time.perf_counter() - t0
    per = {t: float(np.mean([r["speed_m_s"] for r in rows if r["terrain"] == t])) for t in terrains}
    sink = {t: float(np.mean([r["mean_sinkage_m"] for r in rows if r["terrain"] == t])) for t in terrains}
    for t in terrains:
        print(f"{t}: mean speed {per[t]:.3f} m/s, mean sinkage {sink[t] * 1e3:.1f} mm")
    where = "" if node.processes == 1 else f" (process {node.process_id} of {node.processes}; process 0 wrote them)"
    print(f"{plural(len(rows), 'walk')} → {args.out}/<terrain>/walk_NNNN.csv, index {args.out}/index.csv ({wall:.1f} s)"
          + where)
    return dict(n_walks=len(rows), out=str(args.out), index=str(Path(args.out) / "index.csv"), wall_s=wall,
                speed_m_s=per, mean_sinkage_m=sink, processes=node.processes, process_id=node.process_id,
                devices=len(jax.devices()))


def cmd_terrains(args) -> dict:
    from iartec_jax.sim.world import TERRAINS

    for name, t in TERRAINS.items():
        print(f"{name:14s} roughness {t['roughness'] * 1e3:4.1f} mm  {t['source']}")
    return dict(terrains=list(TERRAINS))
