"""Scenarios as a user runs them: a mission world walked without iARTEC (a uniform map: the straight
line) and with it, each as one batch of noisy runs; with no MTCN in the world, the iARTEC runs go one
after another so that each learns Λ from what the ones before it felt (the store); random worlds
batched. Returns the traces and the summary (`--json`). Units: m, s.
"""
from __future__ import annotations

import time

import numpy as np

from iartec_jax.mission import analysis, loop
from iartec_jax.mission.store import SEEN_UNKNOWN


def validate(mission, models) -> None:
    """MissionRunError / MissionError before any work: the goal unreachable on the true map under
    the mission's Λ (learned Λ: every class passable), or textures that cannot be read."""
    from iartec_jax.mission import textures

    loop.check_reachable(mission, mission.mtcn if mission.mtcn is not None else {n: 1.0 for n in mission.names})
    for p in mission.textures:
        try:
            textures.load(p, f"{mission.source}: texture")
        except textures.TextureError as e:
            from iartec_jax.mission.scenario import MissionError

            raise MissionError(str(e)) from None


def _finish(store, trace, cfg, vis, wall_s) -> None:
    r = loop.summarize(trace, cfg, vis, None, wall_s)
    store.finish_run(trace.run_id, r["path_length_m"], r["reached_goal"], wall_s)


def mission_lambda(mission, store, run_ids, vis, cfg: loop.LoopConfig) -> dict:
    """Λ per class name the α–β condition is judged by: the mission's, or what the store learned
    by the end of the runs `run_ids`. A terrain of the world that is none of the visual classes
    `vis` takes the Λ learned for the new material the camera saw as unknown in this world (the
    store's `SEEN_UNKNOWN` experience), where the feet have felt it: the camera cannot name it, so
    one new material per world is assumed."""
    if mission.mtcn is not None:
        return dict(mission.mtcn)
    lam, _ = loop.learned_lambda(store, run_ids, mission, vis, cfg)
    new = lam.pop(SEEN_UNKNOWN, None)
    if new is not None:
        lam.update({n: new for n in mission.names if n not in vis})
    return lam


def _decision(summaries, better):
    alt = [s["route"] == "alternative" for s in summaries if s["iartec"]]
    if not alt:
        return None
    return "alternative" if np.mean(alt) >= 0.5 else "direct"


def run_mission(mission, models, cfg: loop.LoopConfig, store, *, iartec=(False, True), seed: int = 0,
                progress=None) -> tuple[dict, list]:
    """Run `cfg.runs` runs per iARTEC setting; returns (summary, traces)."""
    vis = list(models.visual.classes)
    traces, wall = [], {}
    for on in iartec:
        seeds = [seed * 1000 + 10 * i + int(on) for i in range(cfg.runs)]
        groups = [seeds] if (mission.mtcn is not None or not on) else [[s] for s in seeds]
        for grp in groups:
            t0 = time.perf_counter()
            label = f"{'with' if on else 'without'} iARTEC"
            tr = loop.run_batch([mission] * len(grp), models, cfg, on, grp, store,
                                progress=(lambda k, n, t, d, lb=label: progress(lb, k, n, t, d)) if progress else None)
            dt = time.perf_counter() - t0
            for x in tr:
                wall[id(x)] = dt / len(grp)
                _finish(store, x, cfg, vis, wall[id(x)])      # complete: later runs learn from it
            traces += tr
    lam = mission_lambda(mission, store, [t.run_id for t in traces], vis, cfg)
    ab = analysis.alpha_beta_of(mission.world, mission.names, mission.start, mission.goal, lam)
    runs = [loop.summarize(t, cfg, vis, ab["better"], wall[id(t)]) for t in traces]
    decision = _decision(runs, ab["better"])
    accs = [r["map_accuracy"] for r in runs if r["map_accuracy"] is not None]
    agr = [r["remote_local_agreement"] for r in runs if r["remote_local_agreement"] is not None]
    summary = dict(world=mission.source, decision=decision, alpha=ab["alpha"], beta=ab["beta"], alpha_star=ab["alpha_star"],
                   a_m=ab["a"], D_m=ab["D"], line_terrain=ab["line"], better_terrain=ab["better"], condition=ab["condition"],
                   condition_matches=(None if ab["condition"] is None or decision is None else ab["condition"] == decision),
                   mtcn=lam, mtcn_source="given" if mission.mtcn is not None else "learned",
                   map_accuracy=float(np.mean(accs)) if accs else None,
                   remote_local_agreement=float(np.mean(agr)) if agr else None, runs=runs)
    return summary, traces


def run_random(missions, models, cfg: loop.LoopConfig, store, seed: int = 0, progress=None) -> tuple[dict, list]:
    """Random worlds (one run each, all in one batch, with iARTEC): summary with per-run routes."""
    vis = list(models.visual.classes)
    t0 = time.perf_counter()
    traces = loop.run_batch(list(missions), models, cfg, True, [seed * 1000 + i for i in range(len(missions))], store,
                            progress=(lambda k, n, t, d: progress("random worlds", k, n, t, d)) if progress else None)
    dt = (time.perf_counter() - t0) / max(len(missions), 1)
    runs = []
    for t, m in zip(traces, missions):
        ab = analysis.alpha_beta_of(m.world, m.names, m.start, m.goal, m.mtcn or {})
        r = loop.summarize(t, cfg, vis, ab["better"], dt)
        r["world"] = m.source
        runs.append(r)
        _finish(store, t, cfg, vis, dt)
    accs = [r["map_accuracy"] for r in runs if r["map_accuracy"] is not None]
    return dict(world="random", decision=None, alpha=None, beta=None, map_accuracy=float(np.mean(accs)) if accs else None,
                runs=runs), traces
