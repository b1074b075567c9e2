"""Practice walks: labelled training data for the mission's short-range (proprioceptive)
classifiers, walked the way the loop walks (thesis §3.2.2: the robot learns its terrain classes
from walks on known ground).

The loop classifies what the feet felt in a cell while the path follower steers
(`walk.segment_fn`): turning on the spot at the start, curving along extracted paths, slowing and
stopping at the goal, heading anywhere, along and across class edges, after tens of seconds of
walking. A classifier trained on straight walks at constant commands on uniform ground does not
carry to that. Practice walks use the same closed loop: each walk on its own world of random
patches of the classes (Voronoi cells about `patch` metres across, every class present), along a
random smooth path from a random heading (the first metres turn toward it, as the loop's first
segment does), of a random length (some walks reach its end and stand), for `seconds` at the loop's
log rate, speed, turn limit and controller, with sensor noise. Each sample records the class under
every foot, so that training segments can be cut per leg (`leg_runs`: the time a foot stays on one
class) or for the whole body (`body_runs`: all six feet on one class).

Channels that record where the robot heads or how long it has walked rather than what it stands on
(`HISTORY_CHANNELS`: heading, winding temperatures) are what a classifier must not learn from;
`practice_spec` excludes them from a node-chain spec.
Units: m, s, rad.
"""
from __future__ import annotations

import copy
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.classify import datasets
from iartec_jax.plan import follow
from iartec_jax.sim import rollout, sensors, world

#: channel patterns (fnmatch) of quantities that depend on the walk's heading or history, not on the
#: ground: the absolute heading [rad] and the motor winding temperatures [°C] (they integrate the
#: load since the start: 20 °C at a standing start, more than 35 °C after 40 s of turning)
HISTORY_CHANNELS = ("body_yaw", "*_temp")
WAYPOINT = 0.75          # [m] spacing of a practice path's waypoints
CELL = 0.5               # [m] class-map cell of a practice world


def practice_spec(spec: dict) -> dict:
    """A copy of a node-chain spec whose ChannelNameSelector also excludes HISTORY_CHANNELS."""
    s = copy.deepcopy(spec)
    sel = s["nodes"].setdefault("ChannelNameSelector", {"include": ["*"], "exclude": []})
    sel["exclude"] = list(dict.fromkeys(list(sel.get("exclude", [])) + list(HISTORY_CHANNELS)))
    return s


def random_path(rng: np.random.Generator, start, length: float, turn: float) -> np.ndarray:
    """Waypoints (k, 2) [m] of a random smooth path of about `length` [m] from start (x, y, yaw):
    its first leg leaves at an angle of up to ±1.5 rad to the start heading, later legs of WAYPOINT
    metres turn by normal steps of standard deviation `turn` [rad]."""
    x, y, yaw = (float(v) for v in start)
    h = yaw + rng.uniform(-1.5, 1.5)
    pts = [(x, y)]
    for _ in range(max(2, int(np.ceil(length / WAYPOINT)))):
        x, y = x + WAYPOINT * np.cos(h), y + WAYPOINT * np.sin(h)
        pts.append((x, y))
        h += rng.normal(0.0, turn)
    return np.asarray(pts)


class PracticeWalk(NamedTuple):
    """One practice walk: id, time (S,) [s] from 0, channels (S, 215), class index under each foot
    (S, 6) (into `names`; `sim.world.ground` at the foot), class names, foot sinkage (S, 6) [m]."""

    walk_id: str
    t: np.ndarray
    X: np.ndarray
    foot_class: np.ndarray
    names: tuple
    sinkage: np.ndarray | None = None


def patch_world(classes, half: float, patch: float, seed: int):
    """(World, class map (H, W)) of a square [−half, half]² [m] of Voronoi patches about `patch`
    metres across on CELL-metre cells, every class present (classes: terrain names or objects)."""
    n = int(np.ceil(2 * half / CELL))
    rng = np.random.default_rng([seed, 5])
    k = max(len(classes), int(round((2 * half / patch) ** 2)))
    for _ in range(100):
        seeds = rng.uniform(0, n, (k, 2))
        lab = rng.permutation(np.arange(k) % len(classes))
        yy, xx = np.mgrid[0:n, 0:n] + 0.5
        cm = lab[np.argmin((xx[..., None] - seeds[:, 0]) ** 2 + (yy[..., None] - seeds[:, 1]) ** 2, 2)]
        if len(np.unique(cm)) == len(classes):
            break
    w, _ = world.make_world(list(classes), cm, CELL, (-n * CELL / 2, -n * CELL / 2), seed=seed, where="practice world")
    return w, cm


def practice_walks(classes, cfg=None, *, walks: int, seconds: float, patch: float = 2.0, turn: float = 0.5,
                   batch: int = 10, seed: int = 0, progress=None) -> list[PracticeWalk]:
    """`walks` closed-loop practice walks of `seconds` [s] over patch worlds of `classes` (built-in
    terrain names or objects, `sim.world.terrain_spec`); see the module docstring. `cfg`
    (`loop.LoopConfig`, default its defaults) gives the loop settings the models will classify
    under: log rate, speed, turn limit, realignment angle, controller, goal radius, sensor noise and
    the segment length (`image_every`: the loop's own compiled segment is reused). `turn` [rad]: the
    paths' heading steps per waypoint. Walks run `batch` at a time (vmapped); progress(done, total)
    after each batch. Memory: the walks' logs (walks × seconds × rate × 215 float32)."""
    from iartec_jax.mission import loop, walk

    cfg = loop.LoopConfig() if cfg is None else cfg
    classes = list(classes)
    names = tuple(world.terrain_spec(c, f"classes[{i}]")["name"] for i, c in enumerate(classes))
    if walks < 1 or batch < 1 or not seconds > 0 or not patch > 0:
        raise ValueError("walks and batch must be at least 1, seconds and patch positive")
    sim = loop.loop_sim(float(cfg.rate))
    params = loop.loop_params(float(cfg.noise))
    n_samples = max(1, int(round(cfg.image_every * cfg.rate)))
    n_seg = int(np.ceil(seconds * cfg.rate / n_samples))
    gains = follow.Gains(v=cfg.speed, w_max=cfg.w_max, te_max=cfg.te_max)
    seg = walk.segment_fn(sim, params, n_samples, gains, cfg.controller, float(cfg.goal_tol))
    init = walk.init_fn(sim, params)
    reach = cfg.speed * n_seg * n_samples / cfg.rate                  # [m] walked at full speed
    half = 1.4 * reach + 1.5
    rng = np.random.default_rng([seed, 11])
    n_keep = int(round(seconds * cfg.rate))
    out = []
    for lo in range(0, walks, batch):
        ids = list(range(lo, min(lo + batch, walks)))
        wseeds = [int(rng.integers(1 << 30)) for _ in ids]
        built = [patch_world(classes, half, patch, s) for s in wseeds]
        worlds = rollout.stack([w for w, _ in built])
        starts = np.c_[np.zeros((len(ids), 2)), rng.uniform(-np.pi, np.pi, len(ids))]
        # a third of the walks reach the path's end and stand, as the loop does at the goal
        paths = [walk.fixed_path(random_path(rng, s, reach * rng.uniform(0.7, 1.4), turn)) for s in starts]
        goals = jnp.asarray(np.stack([np.asarray(p.pts[-1]) for p in paths]), jnp.float32)
        states = init(worlds, jnp.asarray(starts, jnp.float32))
        z0 = jnp.zeros(len(ids), jnp.float32)
        keys = jnp.stack([jax.random.PRNGKey(s) for s in wseeds])
        ts, xs, fps, sks = [], [], [], []
        for _ in range(n_seg):
            keys, sub = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
            states, z0, rows, _ = seg(worlds, states, z0, rollout.stack(paths), goals, sub)
            ts.append(np.asarray(rows.t))
            xs.append(np.asarray(rows.channels))
            fps.append(np.asarray(rows.foot_pos)[..., :2])
            sks.append(np.asarray(rows.sinkage))
        t = np.concatenate(ts, axis=1)[:, :n_keep]
        X = np.concatenate(xs, axis=1)[:, :n_keep]
        fp = np.concatenate(fps, axis=1)[:, :n_keep]
        sk = np.concatenate(sks, axis=1)[:, :n_keep]
        for j, i in enumerate(ids):
            fc = np.asarray(world.ground(built[j][0], jnp.asarray(fp[j]))[1])
            out.append(PracticeWalk(f"walk{i:04d}", t[j] - t[j, 0], X[j], fc, names, sk[j]))
        if progress:
            progress(ids[-1] + 1, walks)
    return out


def _segments(walk: PracticeWalk, cls, min_samples: int, tag: str) -> list[datasets.Run]:
    """Runs of the maximal stretches of a walk where `cls` (S,) (−1: mixed) is constant and ≥ 0."""
    edges = np.flatnonzero(np.diff(cls) != 0) + 1
    runs = []
    for k, (a, b) in enumerate(zip(np.r_[0, edges], np.r_[edges, len(cls)])):
        if cls[a] >= 0 and b - a >= min_samples:
            runs.append(datasets.Run(walk.names[int(cls[a])], f"{walk.walk_id}:{tag}:{k}", [f"practice {walk.walk_id}"],
                                     walk.t[a:b] - walk.t[a], walk.X[a:b], sensors.channel_names()))
    return runs


def leg_runs(walks, foot: int, min_seconds: float) -> list[datasets.Run]:
    """Labelled runs for one leg's classifier: the stretches of each walk in which foot `foot`
    (index in `sim.crex.LEG_NAMES`) stays on one class, at least min_seconds [s] long."""
    return [r for w in walks for r in _segments(w, w.foot_class[:, foot], _min_samples(w, min_seconds), f"foot{foot}")]


def body_runs(walks, min_seconds: float) -> list[datasets.Run]:
    """Labelled runs for the whole-body classifier: the stretches in which all six feet are on one
    class, at least min_seconds [s] long."""
    out = []
    for w in walks:
        fc = w.foot_class
        same = np.where(np.all(fc == fc[:, :1], axis=1), fc[:, 0], -1)
        out += _segments(w, same, _min_samples(w, min_seconds), "body")
    return out


def _min_samples(walk: PracticeWalk, seconds: float) -> int:
    """Samples of a stretch `seconds` [s] long at the walk's log rate."""
    rate = 1.0 / float(np.median(np.diff(walk.t)))
    return int(np.ceil(seconds * rate)) + 1


def walk_folds(runs, n_folds: int = 5, seed: int = 0):
    """Window-free fold assignment by walk: [(train run indices, test run indices)]: the runs cut
    from one walk (run_id `walkNNNN:…`) are never on both sides. Walks shuffled by `seed`."""
    walk_of = np.array([r.run_id.split(":")[0] for r in runs])
    ids = np.unique(walk_of)
    rng = np.random.default_rng(seed)
    fold = dict(zip(ids[rng.permutation(len(ids))], np.arange(len(ids)) % n_folds))
    f = np.array([fold[w] for w in walk_of])
    return [(np.flatnonzero(f != k), np.flatnonzero(f == k)) for k in range(n_folds) if np.any(f == k)]


def window_folds(data, run_folds):
    """Run folds (`walk_folds`) as window folds of chain.Data `data` (its groups index the runs)."""
    return [(np.flatnonzero(np.isin(data.groups, tr)), np.flatnonzero(np.isin(data.groups, te))) for tr, te in run_folds]
