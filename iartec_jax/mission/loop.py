"""The iARTEC loop (thesis ch. 3, Fig 3.1–3.5; §8.7): see → map → plan → walk → feel → associate → replan.

Every `image_every` seconds of walking, for each run of a batch:
1. remote acquisition (iARTEC on): the head camera scans (`remote.HeadCamera.pans`), the visual
   classifier labels the visible cells (its reject option, where the model has one, marks views
   of a material it was not trained on), the views are fused into the run's remote map and stored;
2. costs: Λ per class (the mission's MTCN, or learned from the store's associated experience,
   `metric.learned_mtcn`) → J = 1/(τΛ) per cell (`map_lambda`); unseen cells and cells felt
   unknown by the mission's unknown strategy; cells seen unknown (most of their views rejected,
   `remote.seen_unknown`) too, until the robot has felt such cells of this world: with Λ learned,
   what the feet felt where the camera saw the new material is its cost (near to far: the
   store's `SEEN_UNKNOWN` experience) and the cells seen unknown ahead take it; a world's
   exploring run ("explore" strategy) values a new material seen as a patch of at least
   `metric.MIN_CELLS` cells, not felt yet, as it values a class seen but not felt (optimistically, `metric.learned_mtcn`), so the
   robot goes and feels it
   (iARTEC off: a uniform map, Λ = 1 everywhere);
3. planning: the navigation function (`plan.navfn.navigation`, or `replan` when only some cells
   changed) and the path from the robot's position (`plan.path.extract`);
4. walking: the path follower drives the MJX robot on soil for the next period (`walk.segment_fn`,
   all runs of the batch in one vmapped call);
5. local acquisition: cells the feet have left are closed, classified by what each foot felt there
   (`feet`: one chain per leg; the whole-body chain where no per-foot models are given), their
   metrics recorded (`local`), and associated with the remote class (`store`).
The batch ends when every run is within `goal_tol` of its goal or after `max_time`.
Units: m, s, rad.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.mission import analysis, local, metric, remote, textures, walk
from iartec_jax.mission.store import SEEN_UNKNOWN
from iartec_jax.mission import grid as G
from iartec_jax.plan import follow, navfn, path as P
from iartec_jax.sim import rollout


GAIT_CYCLE = 1.0      # [s] the tripod gait's cycle (sim.gait default): walked lengths are measured on the
                      # body track averaged over one cycle (the gait's sway removed)


#: cost of unknown ground, × the dearest known cell's, where a plan must cross it (`_plan`): dearer
#: than any known cell, and within the contrast the factored planner resolves (at 10 × its descent
#: from a start inside such ground failed on a mostly unseen map)
UNKNOWN_ESCAPE = 3.0


class MissionRunError(RuntimeError):
    """A mission that cannot be run as given (unreachable goal, obstacle start): one line."""


@dataclass(frozen=True)
class LoopConfig:
    """Loop settings: runs per batch; image period [s]; log/control rate [Hz]; forward speed [m/s];
    turn-rate limit [rad/s]; heading error [rad] beyond which the chained-form laws first turn toward
    the path (`plan.follow.Gains.te_max`; the law alone corrects a heading error over about 1/k3
    metres of travel: half a metre off a path that turns at the start); controller
    (`plan.follow.CONTROLLERS`); time limit [s]; stop and reached radii [m]; a cell closes after
    this long untouched [s]; summed confidence for a cell to count as seen; sensor-noise scale;
    footprint [m²] (unknown strategy "intermediate"); share of a cell's views the visual reject option
    must call unknown for the cell to be seen unknown; metrics Λ is learned from; head camera and
    image effects; planner order; standard deviation of the start position error [m] (heading:
    0.03 rad), which with the sensor noise and the camera images makes the runs of a batch differ.
    gaits: a gait per terrain class ((class name, GaitParams) pairs, e.g. from `iartec tune gait`):
    each segment walks the gait of the class the remote map reports under the robot (the tripod
    default where it reports none, or without iARTEC)."""

    runs: int = 3
    image_every: float = 2.0
    rate: float = 50.0
    speed: float = 0.2
    w_max: float = 0.8
    te_max: float = 0.5
    controller: str = "input-scaling"
    max_time: float = 90.0
    goal_tol: float = 0.2
    reach_tol: float = 0.3
    close_after: float = 1.0
    min_weight: float = 0.2
    noise: float = 1.0
    footprint: float = 0.25
    max_unknown: float = 0.5
    learn_metrics: tuple = metric.LEARN_METRICS
    head: remote.HeadCamera = remote.HeadCamera()
    degradation: remote.Degradation = remote.Degradation()
    order: int = 1
    start_error: float = 0.02
    gaits: tuple | None = None


@dataclass
class RunTrace:
    """One run's record: the mission, seed, iARTEC flag, store run id, remote map, tracker, walked
    log segments, planned paths (time, world points), closed cells, Λ used last, and the cells
    whose felt terrain the proprioceptive classifier's reject option called unknown."""

    mission: object
    seed: int
    iartec: bool
    run_id: int
    remote: remote.RemoteMap
    tracker: local.Tracker = field(default_factory=local.Tracker)
    segments: list = field(default_factory=list)
    plans: list = field(default_factory=list)
    cells: list = field(default_factory=list)
    lam: dict = field(default_factory=dict)
    J: np.ndarray | None = None
    T: np.ndarray | None = None
    done_t: float | None = None
    felt_unknown: set = field(default_factory=set)    # cells (ix, iy) the reject option called new terrain

    def log(self) -> dict:
        return {k: np.concatenate([s[k] for s in self.segments]) for k in self.segments[0]} if self.segments else {}


@functools.lru_cache(maxsize=4)
def loop_sim(rate: float) -> rollout.Sim:
    """The loop's Sim at log rate `rate` [Hz] (one object per rate: its compiled walks are shared)."""
    return rollout.make_sim(rate=rate)


@functools.lru_cache(maxsize=4)
def loop_params(noise: float) -> walk.Static:
    """The loop's SimParams (default tripod, sensor-noise scale `noise`), wrapped for `walk.segment_fn`."""
    return walk.Static(rollout.sim_params("tripod", noise=noise))


def _class_under(tr: RunTrace, g, pose, vis, cfg: LoopConfig):
    """The class the remote map reports in the robot's cell (None where it is not seen enough or seen unknown)."""
    c = G.cell_index(g, pose[:2])
    if c[0] < 0:
        return None
    k = int(remote.map_classes(tr.remote, cfg.min_weight, cfg.max_unknown)[c[1], c[0]])
    return vis[k] if k >= 0 else None


def world_key(mission) -> str:
    """The store's key of a mission world: its source and navigation-grid geometry."""
    g = mission.grid
    return f"{mission.source}|cell={g.cell:g}|origin={g.origin[0]:g},{g.origin[1]:g}|shape={g.shape[0]}x{g.shape[1]}"


def _lam_for(trace: RunTrace, store, vis, cfg: LoopConfig, present) -> tuple[dict, float | None]:
    """(Λ per class, Λ of unseen cells or None for the strategy's own): the mission's, or learned
    from the store (exploring only in the world's first iARTEC runs, `metric.EXPLORE_RUNS`)."""
    m = trace.mission
    if m.mtcn is not None:
        return dict(m.mtcn), None
    explore = store.complete_runs(world_key(m), iartec=True) < metric.EXPLORE_RUNS
    # a new material seen as a patch of enough cells is one to go and feel, where the mission explores
    su = remote.seen_unknown(trace.remote, cfg.min_weight, cfg.max_unknown)
    if m.unknown == "explore" and largest_patch(su) >= metric.MIN_CELLS:
        present = list(present) + [SEEN_UNKNOWN]
    lam, ec = learned_lambda(store, [trace.run_id], m, vis, cfg, present if explore else ())
    return lam, (metric.explore_lambda(lam, ec) if m.unknown == "explore" else None)


def learned_lambda(store, run_ids, mission, vis, cfg: LoopConfig, present=()) -> tuple[dict, dict]:
    """(Λ per class, `metric.embodied_costs`) learned from the store's experience of complete runs
    and `run_ids` (`metric.learned_mtcn`), for the visual classes `vis` and this world's new
    material (`SEEN_UNKNOWN`: kept only where it was felt or is in `present`, to be explored;
    otherwise it is unknown terrain)."""
    exp = store.experience(run_ids, world=world_key(mission))
    lam, ec = metric.learned_mtcn(exp, list(vis) + [SEEN_UNKNOWN], present, cfg.learn_metrics)
    if SEEN_UNKNOWN not in ec and SEEN_UNKNOWN not in present:
        lam.pop(SEEN_UNKNOWN)
    return lam, ec


def largest_patch(mask) -> int:
    """Cells of the largest 4-connected patch of a (H, W) bool mask (0 if none): a new material
    is a patch; the reject option's false alarms on known ground are scattered cells."""
    from scipy import ndimage

    lab, n = ndimage.label(np.asarray(mask, bool))
    return int(np.bincount(lab.ravel())[1:].max()) if n else 0


def map_lambda(rmap: remote.RemoteMap, lam: dict, vis, cfg: LoopConfig) -> np.ndarray:
    """Λ per cell (H, W) of a remote map (NaN: unknown terrain, planned by the mission's strategy):
    the soft class assignment of `metric.cell_lambda` under Λ per class `lam`; cells seen unknown
    take lam[SEEN_UNKNOWN], the Λ learned from what the feet felt in such cells, where there is one
    (else NaN)."""
    lc = metric.cell_lambda(remote.distribution(rmap), rmap.weight, metric.lambda_vector(lam, vis), cfg.min_weight)
    return np.where(remote.seen_unknown(rmap, cfg.min_weight, cfg.max_unknown), lam.get(SEEN_UNKNOWN, np.nan), lc)


def check_reachable(mission, lam_by_name, unknown=None) -> None:
    """MissionRunError when the goal cannot be reached from the start on the true map under Λ
    (an all-obstacle map, an enclosed goal, a start in an obstacle)."""
    g = mission.grid
    true = G.true_classes(g, mission.world)
    lam = metric.lambda_vector({n: lam_by_name.get(n, 1.0) for n in mission.names}, mission.names)
    J = metric.cost_map(true, lam, unknown or mission.unknown, g.cell)
    if not np.isfinite(J).any():
        raise MissionRunError(f"{mission.source}: every cell is an obstacle under the MTCN (Λ = 0 everywhere)")
    gp = G.to_plan(g, mission.goal)
    r, c = G.cell_index(g, mission.goal)[::-1]
    if not np.isfinite(J[r, c]):
        raise MissionRunError(f"{mission.source}: the goal ({mission.goal[0]:g}, {mission.goal[1]:g}) m lies in an obstacle")
    T = np.asarray(navfn.navigation(J, gp, g.cell))
    sx, sy = G.cell_index(g, mission.start[:2])
    if not np.isfinite(T[sy, sx]):
        raise MissionRunError(f"{mission.source}: the goal cannot be reached from the start "
                              f"({mission.start[0]:g}, {mission.start[1]:g}) m on the true map")


def _plan(trace: RunTrace, J, pose, cfg: LoopConfig, unknown=None):
    """World path (k, 2) from the body position (x, y) [m] to the goal under the cost map J (H, W)
    [1/m]; raises MissionRunError when the goal cannot be reached. `unknown` (H, W) bool: the cells
    of unknown terrain (unseen, seen or felt unknown). Under "avoid" they are obstacles, and the
    robot may stand in one (its own cell under the body, which the camera does not see) or be cut
    off by them: when the goal cannot be reached under J, they are made passable at
    `UNKNOWN_ESCAPE` × the dearest known cost and the plan is made again, so the robot takes the
    shortest way through unknown ground, and only then."""
    m = trace.mission
    g = m.grid
    gp = G.to_plan(g, m.goal)
    if trace.T is not None and trace.J is not None and trace.J.shape == J.shape and cfg.order == 1:
        T, _ = navfn.replan(trace.T, trace.J, J, gp, g.cell)
    else:
        T = navfn.navigation(J, gp, g.cell, order=cfg.order)
    T = np.asarray(T)
    sp = np.clip(G.to_plan(g, pose[:2]), 0.0, (np.array(g.shape[::-1]) - 1) * g.cell)
    try:
        pts = P.extract(T, sp, gp, g.cell)
    except ValueError as e:
        blocked = None if unknown is None else np.asarray(unknown, bool) & np.isinf(J)
        if blocked is None or not blocked.any():
            raise MissionRunError(f"{m.source}: no path to the goal from ({pose[0]:g}, {pose[1]:g}) m ({e})") from None
        known = J[np.isfinite(J)]
        J = np.where(blocked, UNKNOWN_ESCAPE * (float(known.max()) if known.size else 1.0), J).astype(np.asarray(J).dtype)
        T = np.asarray(navfn.navigation(J, gp, g.cell, order=cfg.order))
        try:
            pts = P.extract(T, sp, gp, g.cell)
        except ValueError as e2:
            raise MissionRunError(f"{m.source}: no path to the goal from ({pose[0]:g}, {pose[1]:g}) m, "
                                  f"not even through unknown ground ({e2})") from None
    trace.J, trace.T = J, T
    return G.from_plan(g, pts)


def _look(trace: RunTrace, models, cfg, ground, pose, z, t, k, true_names, rng):
    """Remote acquisition of one run at body pose (x, y, yaw), height z: fuse and return store rows."""
    m = trace.mission
    g = m.grid
    vis = models.visual.classes
    rows = []
    cc = G.cell_centres(g)
    # before setting off, the head surveys: every pan at the normal and at the steeper tilt
    looks = [(p, cfg.head.tilt) for p in cfg.head.pans] + ([(p, cfg.head.survey_tilt) for p in cfg.head.pans] if k == 0 else [])
    for pan, tilt in looks:
        cam = remote.head_camera(cfg.head, (pose[0], pose[1], z), pose[2], pan, tilt)
        img = remote.render(cam, ground[0], ground[1], cfg.head.size, rng, cfg.degradation)
        pt = remote.cell_patches(cam, img, g, models.visual.spec.size)
        pc = remote.classify_patches(models.visual, pt.patches)
        trace.remote = remote.fuse(trace.remote, pt.cells, pc.probs, pt.confidence, pc.unknown)
        for (ix, iy), p, u, c in zip(pt.cells, pc.probs, pc.unknown, pt.confidence):
            rows.append(dict(cell=(ix, iy), xy=cc[iy, ix], true_class=true_names[iy, ix], t=t,
                             **{"class": vis[int(np.argmax(p))]}, confidence=float(c), unknown=bool(u),
                             distribution={v: round(float(q), 4) for v, q in zip(vis, p)}))
    return rows


def run_batch(missions, models, cfg: LoopConfig, iartec: bool, seeds, store, progress=None) -> list[RunTrace]:
    """Run one batch: run i walks missions[i] (worlds of one shape) with seed seeds[i]. Returns the traces."""
    R = len(missions)
    sim = loop_sim(float(cfg.rate))
    params = loop_params(float(cfg.noise))
    vis = list(models.visual.classes)
    gs = [m.grid for m in missions]
    if len({g.shape for g in gs}) != 1:
        raise ValueError("the missions of a batch must share the navigation grid's shape")
    for m in missions:
        if m.mtcn is not None:
            check_reachable(m, m.mtcn)
    true = [G.true_classes(g, m.world) for g, m in zip(gs, missions)]
    true_names = [np.asarray(m.names, object)[t] for m, t in zip(missions, true)]
    grounds = {}
    for m in missions:
        if id(m) not in grounds:
            grounds[id(m)] = textures.ground_image(m.world, [textures.load(p, f"{m.source}: texture") for p in m.textures],
                                                   m.texture_sizes, seed=m.seed)
    worlds = rollout.stack([m.world for m in missions])
    # the runs of a batch differ by their sensor noise, camera images and a small start error
    jit_ = [np.random.default_rng([int(s), 3]).normal(0.0, [cfg.start_error, cfg.start_error, 0.03]) for s in seeds]
    starts = jnp.asarray([np.asarray(m.start) + j for m, j in zip(missions, jit_)], jnp.float32)
    goals = jnp.asarray([m.goal for m in missions], jnp.float32)
    states = walk.init_fn(sim, params)(worlds, starts)
    z0 = jnp.zeros(R, jnp.float32)
    n_samples = max(1, int(round(cfg.image_every * cfg.rate)))
    gains = follow.Gains(v=cfg.speed, w_max=cfg.w_max, te_max=cfg.te_max)
    seg = walk.segment_fn(sim, params, n_samples, gains, cfg.controller, float(cfg.goal_tol), cfg.gaits is not None)
    by_class = dict(cfg.gaits or ())
    traces = [RunTrace(m, int(s), iartec, store.begin_run(world_key(m), m.source, iartec, int(s), m.nav_cell, m.grid.origin),
                       remote.empty_map(g, len(vis))) for m, s, g in zip(missions, seeds, gs)]
    rngs = [np.random.default_rng([int(s), 7, int(iartec)]) for s in seeds]
    keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
    n_seg = int(np.ceil(cfg.max_time / cfg.image_every))
    t = 0.0
    for k in range(n_seg):
        poses = np.asarray(jax.vmap(walk.body_pose)(states.d))
        zs = np.asarray(states.d.qpos[:, 2])
        paths = []
        for i, tr in enumerate(traces):
            m, g = tr.mission, gs[i]
            if iartec:
                rows = _look(tr, models, cfg, grounds[id(m)], poses[i], zs[i], t, k, true_names[i], rngs[i])
                store.record(tr.run_id, world_key(m), remote=rows)
                present = metric.present_classes(remote.distribution(tr.remote), tr.remote.weight, vis, cfg.min_weight)
                tr.lam, unseen = _lam_for(tr, store, vis, cfg, present)
                lc = felt_unknown_lambda(map_lambda(tr.remote, tr.lam, vis, cfg), tr.felt_unknown)
                if unseen is not None:
                    lc = np.where(np.isnan(lc), unseen, lc)
                J = metric.lambda_cost(lc, m.unknown, g.cell, cfg.footprint)
                unk = np.isnan(lc)
            else:
                tr.lam = {}
                J, unk = np.ones(g.shape, np.float32), None
            pts = _plan(tr, J, poses[i], cfg, unk)
            tr.plans.append((t, pts))
            paths.append(walk.fixed_path(pts))
        keys, sub = jax.vmap(lambda kk: tuple(jax.random.split(kk)))(keys)
        extra = ()
        if cfg.gaits is not None:
            extra = (rollout.stack([by_class.get(_class_under(tr, gs[i], poses[i], vis, cfg) if iartec else None,
                                                 params.value.gait) for i, tr in enumerate(traces)]),)
        states, z0, rows, cmds = seg(worlds, states, z0, rollout.stack(paths), goals, sub, *extra)
        rows = jax.tree_util.tree_map(np.asarray, rows)
        t += n_samples / cfg.rate
        for i, tr in enumerate(traces):
            tr.segments.append(dict(t=rows.t[i], channels=rows.channels[i], body_pos=rows.body_pos[i],
                                    body_yaw=rows.body_yaw[i], sinkage=rows.sinkage[i], contact=rows.contact[i],
                                    foot_pos=rows.foot_pos[i], energy=rows.energy[i], cls=rows.cls[i],
                                    command=np.asarray(cmds[i])))
        final = False
        dist = np.hypot(*(np.asarray(rows.body_pos[:, -1, :2]) - np.asarray(goals)).T)
        for i, tr in enumerate(traces):
            if tr.done_t is None and dist[i] < cfg.goal_tol + 0.02:
                tr.done_t = t
        final = all(tr.done_t is not None for tr in traces) or k == n_seg - 1
        for i, tr in enumerate(traces):
            _feel(tr, models, cfg, store, gs[i], true_names[i], vis, final)
        if progress:
            progress(k + 1, n_seg, t, dist)
        if final:
            break
    return traces


def felt_unknown_lambda(lam_cells, cells) -> np.ndarray:
    """Λ per cell (H, W) with the cells (ix, iy) whose felt terrain was rejected as unknown set to
    NaN, so the planner treats them by the mission's unknown-terrain strategy (`plan.mtcn`), as it
    does cells the camera has not classified: what the feet found there is no terrain the robot
    knows, whatever the camera made of it."""
    lc = np.array(lam_cells, dtype=float, copy=True)
    for ix, iy in cells:
        lc[iy, ix] = np.nan
    return lc


def _feel(tr: RunTrace, models, cfg, store, g, true_names, vis, final: bool) -> None:
    """Local acquisition of one run: close the cells the feet have left, classify, associate, store."""
    lg = tr.log()
    closing = local.update(tr.tracker, g, lg, cfg.close_after, final=final)
    if not closing:
        return
    obs = local.observe(models.proprio, lg, closing, models.feet)
    local_classes = models.feet.classes if models.feet is not None else models.proprio.classes
    cm = remote.map_classes(tr.remote, cfg.min_weight, cfg.max_unknown)
    su = remote.seen_unknown(tr.remote, cfg.min_weight, cfg.max_unknown)
    cc = G.cell_centres(g)
    rows = []
    for o in obs:
        ix, iy = o.cell
        rc = vis[int(cm[iy, ix])] if tr.iartec and cm[iy, ix] >= 0 else None
        lc = local_classes[o.local_class] if o.local_class >= 0 else None
        rows.append(dict(cell=o.cell, xy=cc[iy, ix], true_class=true_names[iy, ix], obs=o, local_class=lc,
                         remote_class=rc, remote_confidence=float(tr.remote.weight[iy, ix]) if rc else None,
                         remote_unknown=bool(tr.iartec and su[iy, ix])))
        tr.cells.append(dict(cell=o.cell, t0=o.t0, t1=o.t1, metrics=o.metrics, local_class=lc, remote_class=rc,
                             true_class=true_names[iy, ix], unknown=o.unknown, seen_unknown=bool(tr.iartec and su[iy, ix])))
        if o.unknown:
            tr.felt_unknown.add(tuple(o.cell))
    store.record(tr.run_id, world_key(tr.mission), local=rows)


def summarize(tr: RunTrace, cfg: LoopConfig, vis, better, wall_s: float) -> dict:
    """The run's line of the `--json` summary, measured on the true map."""
    m = tr.mission
    lg = tr.log()
    xy = lg["body_pos"][:, :2] if lg else np.zeros((0, 2))
    if tr.done_t is not None:
        xy = xy[lg["t"] <= tr.done_t + 1e-9]
    xy = analysis.smooth_track(xy, int(round(cfg.rate * GAIT_CYCLE)))
    fr = analysis.fraction_on(m.world, m.names, xy)
    final = float(np.hypot(*(lg["body_pos"][-1, :2] - np.asarray(m.goal)))) if lg else float("inf")
    cm = remote.map_classes(tr.remote, cfg.min_weight, cfg.max_unknown)
    seen_unk = int(remote.seen_unknown(tr.remote, cfg.min_weight, cfg.max_unknown).sum()) if tr.iartec else 0
    acc, seen = analysis.map_accuracy(cm, G.true_classes(m.grid, m.world), vis, m.names) if tr.iartec else (None, 0)
    both = [c for c in tr.cells if c["remote_class"] and c["local_class"]]
    agree = float(np.mean([c["remote_class"] == c["local_class"] for c in both])) if both else None
    local_ok = [c for c in tr.cells if c["local_class"]]
    local_acc = float(np.mean([c["local_class"] == c["true_class"] for c in local_ok])) if local_ok else None
    return dict(iartec=tr.iartec, seed=tr.seed, path_length_m=analysis.path_length(xy), fraction_on=fr,
                route=analysis.route_of(fr, better), reached_goal=bool(final <= cfg.reach_tol), final_distance_m=final,
                time_s=tr.done_t, wall_s=wall_s, cells_seen=seen, cells_seen_unknown=seen_unk, map_accuracy=acc,
                cells_felt=len(tr.cells),
                cells_felt_unknown=len(tr.felt_unknown), local_accuracy=local_acc, remote_local_agreement=agree,
                mtcn={k: round(v, 4) for k, v in tr.lam.items()})
