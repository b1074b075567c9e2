"""Walk runs as a user starts them: one walk or a batch of walks on named terrains, to CSV logs.

The orchestration behind `iartec sim walk` and `iartec sim batch` (the CLI only parses and prints):
size a world to the walk, turn seconds into physics steps, run the jitted (batched) rollout, turn
class indices into labels, write one CSV per walk (atomically) and an index. Units: m, s, rad.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax import cluster
from iartec_jax.io import atomic_write_text
from iartec_jax.sim import rollout, sensors, world


@dataclass
class WalkResult:
    """One walk: its labels and metrics (floats), the numpy log, and `meta`: the settings it was run
    with (written as the log's first line, see `walk_meta`)."""

    terrain: str
    command: tuple
    gait: str
    seed: int
    metrics: dict
    log: object
    names: tuple
    meta: dict | None = None


def n_steps_for(sim: rollout.Sim, seconds: float) -> int:
    """Physics steps of a walk of `seconds` [s], rounded up to whole sensor samples."""
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    return int(math.ceil(seconds / (sim.dt * sim.substeps) - 1e-9)) * sim.substeps


def world_layout(terrain: str | None, seconds: float, speed: float, world_file=None, seed: int = 0, soil=None):
    """(layout, terrain entries, start (x, y, yaw) [m, m, rad]) of a walk's world (see
    world.layout): the world file (and its `start`), or a square of one terrain centred on the start
    (0, 0, 0), big enough for `seconds` at `speed` [m/s] in any direction (at least 6 m). `soil` (a
    soil name, soil JSON or fit file) replaces the terrain's soil."""
    start = (0.0, 0.0, 0.0)
    if world_file is not None:
        d = world.read_world_file(world_file)
        entries, cm, cell, origin, hc = d["terrains"], d["map"], d["cell"], d["origin"], d["height_cell"]
        seed = d["seed"] if seed is None else seed
        start = d["start"]
    else:
        cells = _cells(speed, seconds)
        entries = [terrain if soil is None else dict(like=terrain, name=terrain, soil=soil)]
        cm, cell, origin, hc = np.zeros((cells, cells), int), 0.5, (-cells * 0.25, -cells * 0.25), 0.02
    where = str(world_file) if world_file is not None else "--soil" if soil is not None else "terrain"
    return world.layout(entries, cm, cell, origin, height_cell=hc, seed=seed, where=where), entries, start


def _cells(speed: float, seconds: float) -> int:
    """0.5 m cells per side of a square world for `seconds` at `speed` [m/s] (at least 6 m)."""
    return int(math.ceil(max(6.0, 3.0 + 2.2 * abs(speed) * seconds) / 0.5))


def square_world(terrains, index: int, cells: int, seed: int = 0):
    """A square world of `cells` × `cells` 0.5 m cells of terrain `terrains[index]`, centred on the
    origin (class indices cover all `terrains`, so such worlds stack)."""
    return world.make_world(list(terrains), np.full((cells, cells), index), 0.5,
                            origin=(-cells * 0.25, -cells * 0.25), seed=seed)


#: side [m] of the moving PTP bed: the CREX feet spread ≤ 1.3 m (diagonal, turning), plus a foot's window
MOVING_BED_M = 2.0
BEDS = ("world", "moving")


def sim_for(rate: float, contact: str, w: world.World | None = None, bed: str = "world") -> rollout.Sim:
    """The Sim of a run: penalty contact, or a PTP bed of 1 cm cells, 12 cm deep: covering world `w`
    (bed "world": every footprint kept, memory ∝ the world's area) or a moving bed of
    MOVING_BED_M × MOVING_BED_M that follows the feet (bed "moving", ptp.moving_grid: footprints
    kept within that distance, memory independent of the world)."""
    if contact == "penalty":
        return rollout.make_sim(rate=rate)
    from iartec_jax.soil import ptp

    if bed not in BEDS:
        raise ValueError(f"bed must be one of {', '.join(BEDS)}, got {bed!r}")
    ox, oy = (float(v) for v in w.origin)
    if bed == "moving":                        # on the world bed's lattice: the same walks while nothing wraps
        return rollout.make_sim(rate=rate, contact=contact,
                                ptp_grid=ptp.moving_grid(MOVING_BED_M, MOVING_BED_M, 0.12, 0.01, origin_xy=(ox, oy)))
    H, W = w.classes.shape
    c = float(w.cell)
    return rollout.make_sim(rate=rate, contact=contact,
                            ptp_grid=ptp.make_grid((ox, ox + W * c), (oy, oy + H * c), 0.12, 0.01))


def metrics_of(sim, log, start=None) -> dict:
    return {k: float(v) for k, v in rollout.metrics(sim, log, start).items()}


def walk_meta(sim: rollout.Sim, params: rollout.SimParams, gait: str, command, seed: int, n_steps: int,
              lay: dict, start=(0.0, 0.0, 0.0)) -> dict:
    """What a walk was run with, JSON-ready: enough to replay it (its world without the soils)."""
    g = {k: np.asarray(v).tolist() for k, v in params.gait.items()}
    bed = {} if sim.contact != "ptp" else dict(bed="moving" if sim.ptp_grid.wrap else "world")
    return dict(rate=sim.rate, contact=sim.contact, **bed, ramp_time=sim.ramp_time, gait=gait, gait_params=g,
                noise=float(params.noise), command=[float(c) for c in command], start=[float(v) for v in start],
                seed=int(seed), n_steps=int(n_steps), world=lay)


def walk(rate: float, terrain: str | None, seconds: float, *, gait: str = "tripod", command=(0.1, 0.0, 0.0),
         seed: int = 0, noise: float = 1.0, world_file=None, contact: str = "penalty", soil=None,
         gait_fields: dict | None = None, bed: str = "world") -> WalkResult:
    """One walk (jitted) logged at `rate` [Hz] with `contact` "penalty" or "ptp" (on a PTP `bed`,
    see `sim_for`); `soil` replaces the terrain's soil; `gait_fields` (cycle, lift, body_height,
    duty …) override the gait's defaults; returns a WalkResult (log as numpy, settings in `meta`)."""
    lay, entries, start = world_layout(terrain, seconds, float(np.hypot(command[0], command[1])), world_file, seed, soil)
    w, names = world.make_world(entries, np.asarray(lay["map"]), lay["cell"], lay["origin"],
                                height_cell=lay["height_cell"], seed=lay["seed"], where=str(world_file or "terrain"))
    sim = sim_for(rate, contact, w, bed)
    n_steps = n_steps_for(sim, seconds)
    params = rollout.sim_params(gait, noise=noise, **(gait_fields or {}))
    run = rollout.walk_program(sim, n_steps)
    _, log = run(params, w, jnp.asarray(command, jnp.float32), jax.random.PRNGKey(seed), jnp.asarray(start, jnp.float32))
    m = metrics_of(sim, log, start)
    log = jax.tree_util.tree_map(np.asarray, log)
    label = terrain if world_file is None else Path(world_file).stem
    meta = walk_meta(sim, params, gait, command, seed, n_steps, lay, start)
    return WalkResult(label, tuple(float(c) for c in command), gait, seed, m, log, names, meta)


def batch_sim(rate: float, contact: str, plan, seconds: float, bed: str = "moving") -> rollout.Sim:
    """The Sim shared by the walks of a batch: its PTP bed a moving one (default) or one covering
    the batch's world square (bed "world"), see `sim_for`."""
    if contact == "penalty":
        return rollout.make_sim(rate=rate)
    return sim_for(rate, contact, square_world(["tile"], 0, _batch_cells(plan, seconds))[0], bed)


def _batch_cells(plan, seconds):
    return _cells(max(np.hypot(p["command"][0], p["command"][1]) for p in plan), seconds)


def write_walk(path, res: WalkResult) -> None:
    """The walk's CSV log (sensors.write_csv) with per-sample terrain labels and map cells."""
    labels = [res.names[int(c)] for c in res.log.cls]
    sensors.write_csv(path, res.log.t, res.log.channels, labels, res.log.cell, meta=res.meta)


def batch_plan(n: int, terrains, seed: int = 0, gaits=("tripod",), speed=(0.05, 0.12), lateral=0.03, turn=0.2):
    """Walk specs of a batch: terrains in turn (balanced classes), commands and gaits drawn at random.
    Returns a list of dicts (terrain, gait, command, seed)."""
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    for t in terrains:
        world.terrain_spec(t, "terrains")
    rng = np.random.default_rng(seed)
    plan = []
    for i in range(n):
        cmd = (rng.uniform(*speed), rng.uniform(-lateral, lateral), rng.uniform(-turn, turn))
        plan.append(dict(terrain=terrains[i % len(terrains)], gait=gaits[rng.integers(len(gaits))],
                         command=tuple(float(c) for c in cmd), seed=seed * 100003 + i))
    return plan


INDEX_FIELDS = ("file", "terrain", "gait", "v_x", "v_y", "omega", "seed", "distance_m", "speed_m_s",
                "mean_sinkage_m", "cost_of_transport")


def run_batch(sim: rollout.Sim, plan, seconds: float, out_dir, *, chunk: int = 16, noise: float = 1.0,
              progress=None) -> list[dict]:
    """Run the walks of `plan` in vmapped chunks (sharded over the devices, those of every process
    of a run joined by `cluster.join` included) and write out_dir/<terrain>/walk_NNNN.csv (a
    classifier dataset folder) and out_dir/index.csv; of several processes only process 0 writes.
    Returns the index rows (on every process)."""
    out = Path(out_dir)
    writer = cluster.current().writer
    n_steps = n_steps_for(sim, seconds)
    cells = _batch_cells(plan, seconds)
    names = tuple(sorted({p["terrain"] for p in plan}))
    rows = []
    for lo in range(0, len(plan), chunk):
        part = plan[lo: lo + chunk]
        ws = [square_world(names, names.index(p["terrain"]), cells, p["seed"])[0] for p in part]
        params = rollout.stack([rollout.sim_params(p["gait"], noise=noise) for p in part])
        cmds = jnp.asarray([p["command"] for p in part], jnp.float32)
        keys = jnp.stack([jax.random.PRNGKey(p["seed"]) for p in part])
        _, log = rollout.rollout_batch(sim, params, rollout.stack(ws), cmds, keys, n_steps)
        for j, p in enumerate(part):
            lg = jax.tree_util.tree_map(lambda v: v[j], log)
            m = metrics_of(sim, lg)
            lg = jax.tree_util.tree_map(np.asarray, lg)
            i = lo + j
            rel = f"{p['terrain']}/walk_{i:04d}.csv"
            if writer:
                (out / p["terrain"]).mkdir(parents=True, exist_ok=True)
                idx = names.index(p["terrain"])
                lay = world.layout(names, np.full((cells, cells), idx), 0.5, (-cells * 0.25, -cells * 0.25),
                                   seed=p["seed"])
                meta = walk_meta(sim, rollout.sim_params(p["gait"], noise=noise), p["gait"], p["command"], p["seed"],
                                 n_steps, lay)
                write_walk(out / rel, WalkResult(p["terrain"], p["command"], p["gait"], p["seed"], m, lg, names, meta))
            rows.append(dict(file=rel, terrain=p["terrain"], gait=p["gait"], v_x=p["command"][0], v_y=p["command"][1],
                             omega=p["command"][2], seed=p["seed"], **m))
        if progress:
            progress(min(lo + chunk, len(plan)))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=INDEX_FIELDS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    if writer:
        atomic_write_text(out / "index.csv", buf.getvalue())
    return rows


def plot_walk(path, res: WalkResult) -> None:
    """Trajectory, body height and foot sinkage of one walk as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from iartec_jax.io import atomic_savefig

    lg = res.log
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    ax[0].plot(lg.body_pos[:, 0], lg.body_pos[:, 1], "k")
    ax[0].set(xlabel="x [m]", ylabel="y [m]", title=f"trajectory on {res.terrain}", aspect="equal")
    ax[1].plot(lg.t, lg.body_pos[:, 2], "k")
    ax[1].set(xlabel="t [s]", ylabel="body height [m]")
    from iartec_jax.sim.crex import LEG_NAMES

    for i, leg in enumerate(LEG_NAMES):
        ax[2].plot(lg.t, lg.sinkage[:, i] * 1e3, lw=0.7, label=leg)
    ax[2].set(xlabel="t [s]", ylabel="foot sinkage [mm]", title=f"mean {res.metrics['mean_sinkage_m'] * 1e3:.1f} mm")
    ax[2].legend(title="foot (left/right, front/middle/rear)", fontsize=7, ncol=2)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)
