"""A gait per terrain class (thesis §9.2: "selecting a particular gait for each terrain type"),
tuned by gradient through the MJX walk on that class's soil.

Per class c the walking pattern's cycle [s], lift [m], body height [m] and duty factor are tuned to
minimise the cost of transport of a straight walk at a forward command v [m/s] with the mean
sinkage bounded:

    cost_c(x) = CoT(gait(x), soil_c) + w_s · max(0, sinkage / s_max − 1)²

x ∈ ℝ⁴ unconstrained, gait = lo + (hi − lo) σ(x) within BOUNDS. The walks are short (`seconds`
after the ramp) so the exact gradient stays well conditioned (see `mission_cost`); the tuned gaits
are judged on other roughness seeds and on longer walks. Units: SI.
"""
from __future__ import annotations

import json
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.io import atomic_write_text
from iartec_jax.sim import gait as G
from iartec_jax.sim import rollout, runs

FIELDS = ("cycle", "lift", "body_height", "duty")
BOUNDS = dict(cycle=(0.6, 1.6), lift=(0.04, 0.14), body_height=(0.17, 0.27), duty=(0.5, 0.75))
FORMAT = "iartec-gaits/1"
#: the starting gait: tripod near its defaults, at a generic point (cycle 1 s puts phase switches on
#: physics steps, duty ½ makes both tripods switch at one instant: kinks of the walk's cost)
START = dict(cycle=0.97, lift=0.085, body_height=0.225, duty=0.55)


def start_gait(name: str = "tripod") -> G.GaitParams:
    return G.gait_params(name, **START)


class GaitError(ValueError):
    """A gaits file that cannot be used (the message names the file and field)."""


class GaitTask(NamedTuple):
    """What a gait is tuned for: forward command speed [m/s], walk seconds after the ramp, the
    sinkage bound s_max [m] and its weight."""

    speed: float = 0.15
    seconds: float = 3.0
    max_sinkage: float = 0.02
    w_sink: float = 10.0


def gait_of(x, base: G.GaitParams) -> G.GaitParams:
    """GaitParams of x (4,) (FIELDS order, unconstrained) over `base`."""
    lo = jnp.asarray([BOUNDS[f][0] for f in FIELDS], jnp.float32)
    hi = jnp.asarray([BOUNDS[f][1] for f in FIELDS], jnp.float32)
    v = lo + (hi - lo) * jax.nn.sigmoid(jnp.asarray(x, jnp.float32))
    return base.replace(**{f: v[i] for i, f in enumerate(FIELDS)})


def x_of(g: G.GaitParams) -> np.ndarray:
    """Inverse of gait_of for a gait inside BOUNDS."""
    out = []
    for f in FIELDS:
        lo, hi = BOUNDS[f]
        u = np.clip((float(getattr(g, f)) - lo) / (hi - lo), 1e-4, 1 - 1e-4)
        out.append(np.log(u / (1 - u)))
    return np.asarray(out)


def class_worlds(names, seed: int = 0, cells: int = 12):
    """Stacked square worlds (a leading class axis) of one class each, roughness seed `seed`."""
    return rollout.stack([runs.square_world(list(names), c, cells, seed)[0] for c in range(len(names))])


def cost_fn(sim: rollout.Sim, task: GaitTask, base: G.GaitParams):
    """(x (4,), world) → (cost, metrics dict) of a walk on `world` with gait_of(x)."""
    n_steps = runs.n_steps_for(sim, task.seconds + sim.ramp_time)

    def f(x, world):
        p = rollout.SimParams(gait=gait_of(x, base), noise=jnp.zeros((), jnp.float32))
        _, log = rollout.rollout(sim, p, world, jnp.asarray([task.speed, 0.0, 0.0]), jax.random.PRNGKey(0), n_steps)
        m = rollout.metrics(sim, log)
        pen = task.w_sink * jnp.maximum(m["mean_sinkage_m"] / task.max_sinkage - 1.0, 0.0) ** 2
        return m["cost_of_transport"] + pen, m

    return f


class GaitResult(NamedTuple):
    """x (C, 4) tuned; gaits: {class: {field: value}}; history: [(rollouts per class, costs (C,))];
    nonfinite (C,): Adam iterations per class whose gradient was not finite (that class's step is
    then not taken); start_cost (C,): the starting gait's training cost."""

    x: np.ndarray
    gaits: dict
    history: list
    nonfinite: np.ndarray
    start_cost: np.ndarray


def screen_points(m: int) -> np.ndarray:
    """m points x (m, 4) of a Halton design over the inner 90 % of the gait box (the first is the
    starting gait): the forward screen that picks where the gradient starts."""
    def halton(i, b):
        f, r = 1.0, 0.0
        while i > 0:
            f /= b
            r += f * (i % b)
            i //= b
        return r

    u = np.array([[halton(i + 1, b) for b in (2, 3, 5, 7)] for i in range(max(m - 1, 0))]).reshape(-1, 4)
    u = 0.05 + 0.9 * u
    return np.concatenate([x_of(start_gait())[None], np.log(u / (1 - u))])[:m]


def tune_gaits(sim: rollout.Sim, names, task: GaitTask = GaitTask(), base: G.GaitParams | None = None,
               iters: int = 20, lr: float = 0.1, seeds=(0, 1), screen: int = 8, progress=None) -> GaitResult:
    """A gait per class: a forward screen of `screen` gaits (screen_points: the cost of a short
    walk is discontinuous in the gait at contact events and has several basins, so one start is
    not enough), then Adam (optax) per class from the best of them on the mean cost over worlds of
    roughness `seeds`, every class and seed in one vmapped reverse-mode gradient call per
    iteration. Rollouts per class: len(seeds) per screened gait and per iteration. Returns the
    best x seen per class (by its training cost)."""
    import optax

    base = start_gait() if base is None else base
    C, S = len(names), len(seeds)
    worlds = rollout.stack([class_worlds(names, s) for s in seeds])          # (S, C, …)
    f = cost_fn(sim, task, base)
    x = jnp.asarray(np.stack([x_of(base)] * C), jnp.float32)
    best_c, best_x, hist, done, start_c = np.full(C, np.inf), np.asarray(x), [], 0, None
    if screen > 1:
        X = jnp.asarray(screen_points(screen), jnp.float32)
        fwd = rollout.jit_walk(jax.vmap(jax.vmap(jax.vmap(lambda x, w: f(x, w)[0], in_axes=(0, None)), in_axes=(None, 0)),
                               in_axes=(None, 0)))
        c = np.nanmean(np.asarray(fwd(X, worlds), np.float64), 0)          # (C, M)
        c = np.where(np.isfinite(c), c, np.inf)
        start_c = c[:, 0]
        k = np.argmin(c, 1)
        best_c, best_x = c[np.arange(C), k], np.asarray(X)[k]
        x = jnp.asarray(best_x)
        done = S * screen
        hist.append((done, best_c.copy()))
    # reverse mode: at this batch (3 classes × 2 seeds, 3 s walks) the value and gradient cost 4.3×
    # the forward walks against 5.9× for jacfwd's 4 tangents (programs of both timed in turn in one
    # process, 2-core x86_64, 2026-12-24; forward mode was the cheaper before sim.rollout's rules)
    value_and_grad = jax.value_and_grad(lambda x, w: f(x, w)[0])
    per = jax.vmap(jax.vmap(value_and_grad), in_axes=(None, 0))
    vg = rollout.jit_walk(lambda x, w: jax.tree_util.tree_map(lambda v: jnp.mean(v, 0), per(x, w)))
    opt = optax.adam(lr)
    st = opt.init(x)
    bad = np.zeros(C, int)
    for it in range(iters):
        c, g = vg(x, worlds)
        c = np.asarray(c, np.float64)
        start_c = c if start_c is None else start_c
        better = c < best_c
        best_c, best_x = np.where(better, c, best_c), np.where(better[:, None], np.asarray(x), best_x)
        hist.append((done + S * (it + 1), best_c.copy()))
        if progress:
            progress(it + 1, float(np.mean(best_c)))
        ok = np.all(np.isfinite(np.asarray(g)), 1)
        bad += ~ok
        upd, st = opt.update(jnp.where(jnp.asarray(ok)[:, None], g, 0.0), st)
        x = x + jnp.where(jnp.asarray(ok)[:, None], upd, 0.0)
    gaits = {n: {k: float(getattr(gait_of(best_x[i], base), k)) for k in FIELDS} for i, n in enumerate(names)}
    return GaitResult(best_x, gaits, hist, bad, start_c)


def batch_cost(sim: rollout.Sim, task: GaitTask, base: G.GaitParams | None = None):
    """jit of (X (n, 4), world) → costs (n,): candidates of one class (for the gradient-free search)."""
    base = start_gait() if base is None else base
    f = cost_fn(sim, task, base)
    return rollout.jit_walk(jax.vmap(lambda x, w: f(x, w)[0], in_axes=(0, None)))


def evaluate(sim: rollout.Sim, names, gaits: dict, task: GaitTask, seeds=(11, 12, 13), base=None) -> np.ndarray:
    """Mean cost (C,) of the gaits {class: fields} over worlds of roughness `seeds` (held out)."""
    base = start_gait() if base is None else base
    f = rollout.jit_walk(jax.vmap(lambda x, w: cost_fn(sim, task, base)(x, w)[0]))
    x = jnp.asarray(np.stack([x_of(base.replace(**{k: jnp.float32(v) for k, v in gaits[n].items()})) for n in names]))
    return np.mean([np.asarray(f(x, class_worlds(names, s))) for s in seeds], 0)


def write_gaits(path, gaits: dict, gait_name: str = "tripod", provenance: dict | None = None) -> None:
    """The gaits file: {"format": FORMAT, "gait": pattern, "classes": {class: {field: value}}} (SI)."""
    atomic_write_text(path, json.dumps(dict(format=FORMAT, gait=gait_name, classes=gaits, **(provenance or {})), indent=1))


def read_gaits(path) -> tuple[str, dict]:
    """(gait pattern name, {class: {field: value}}) of a gaits file; GaitError naming the field."""
    from iartec_jax.io import read_json

    d = read_json(path, GaitError, "gaits file")
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise GaitError(f"{path}: not a gaits file (field 'format' must be '{FORMAT}')")
    name = d.get("gait", "tripod")
    if name not in G.GAITS:
        raise GaitError(f"{path}: field 'gait': unknown gait '{name}' (known: {', '.join(G.GAITS)})")
    cl = d.get("classes")
    if not isinstance(cl, dict) or not cl:
        raise GaitError(f"{path}: field 'classes' must map class names to gait fields")
    out = {}
    for c, fields in cl.items():
        if not isinstance(fields, dict):
            raise GaitError(f"{path}: classes.{c} must be an object of gait fields")
        out[c] = {}
        for k, v in fields.items():
            if k not in BOUNDS:
                raise GaitError(f"{path}: classes.{c}.{k}: unknown gait field (known: {', '.join(FIELDS)})")
            lo, hi = BOUNDS[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                raise GaitError(f"{path}: classes.{c}.{k} must be a number in [{lo}, {hi}], got {v!r}")
            out[c][k] = float(v)
    return name, out


def gait_for(name: str, fields: dict) -> G.GaitParams:
    """GaitParams of pattern `name` with the tuned `fields`."""
    return G.gait_params(name, **fields)
