"""Soil identification from the robot's own walk: the embodied counterpart of fitting force logs.

A walk log written by `iartec sim walk` carries, on its first line, the settings it was run with
(gait, command, log rate, seed, the world's layout without its soils; `sim.sensors.read_meta`).
Identification replays that walk in the differentiable simulator on a candidate soil and fits the
soil's parameters θ to the logged proprioception by Levenberg–Marquardt on the residuals

    r_k,j(θ) = (y_sim,k,j(θ) − y_log,k,j) / σ_j      (sample k, channel j; σ_j: the channel's noise)

over the 215 channels (joint torques and currents, leg-mount forces, sole pressures, foot and body
accelerations, attitude …). The Jacobian comes from forward-mode AD through the MJX walk (one JVP
per parameter: cheaper than reverse mode for a handful of parameters over a long log).

Identified: k_c [Pa/m^(n−1)], k_phi [Pa/m^n], n, c [Pa], φ [rad], K [m] — what the foot–soil
penalty model (soil.penalty) sees. k_c and k_phi separate because a spherical foot's contact width
grows with sinkage (k = k_c/b + k_phi). γ and k_e do not act on a penalty-contact walk; they are
kept at the starting soil's values and reported as not identified. Sensor noise is independent of
the dynamics, so the noiseless replay on the true soil reproduces the walk exactly: θ is a
maximum-likelihood estimate. The terrain's geometry (its roughness heightfield, from the layout's
seed) and its damping are taken as known from the log. Units: SI.
"""
from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.sim import gait as gait_mod
from iartec_jax.sim import rollout, sensors, world
from iartec_jax.soil import soils

IDENTIFIED = ("k_c", "k_phi", "n", "c", "phi", "K")
#: starting soil: a generic deformable soil in the middle of the published ranges (not any one soil)
START = dict(k_c=2e3, k_phi=1e6, n=1.0, c=1.5e3, phi=math.radians(28.0), K=0.02, gamma=15e3, k_e=2e8)


class IdError(ValueError):
    """A walk log that cannot be replayed for identification (the message names the file)."""


class WalkRecord(NamedTuple):
    """A walk log: its settings (meta), t (S,) [s], the 215 channels (S, 215), the terrain labels
    per sample, and the file it came from."""

    meta: dict
    t: np.ndarray
    channels: np.ndarray
    labels: list
    path: str


class Replay(NamedTuple):
    """What a replay needs: the Sim, SimParams (noiseless), the World (soils to be replaced), the
    number of physics steps, the class index walked on, channel weights 1/σ (215,), the walk's
    start (x, y, yaw) [m, m, rad]."""

    sim: object
    params: object
    world: object
    n_steps: int
    cls: int
    inv_sigma: np.ndarray
    start: tuple = (0.0, 0.0, 0.0)


class SoilId(NamedTuple):
    """Result: soil (dict of the 8 BekkerSoil fields, SI), identified field names, the loss (mean
    squared normalised residual; ≈ 1 at the noise level) per iteration of the final LM run, rollouts
    used, the standard error of each identified field from the Gauss–Newton covariance (SI), the
    loss at the starting soil, and trace: (rollouts so far, best loss so far) after every replay (a
    Jacobian evaluation — one replay carrying 6 tangents — counts as one rollout)."""

    soil: dict
    identified: tuple
    history: list
    rollouts: int
    stderr: dict
    start_loss: float
    trace: tuple = ()


def read_walk(path) -> WalkRecord:
    """A walk log of `iartec sim walk` / `sim batch` with its settings line (IdError otherwise)."""
    from iartec_jax.classify.datasets import DatasetError, read_stream

    try:
        meta = sensors.read_meta(path)
    except (OSError, UnicodeDecodeError) as e:
        raise IdError(f"{path}: cannot read ({getattr(e, 'strerror', None) or e})") from None
    except ValueError as e:
        raise IdError(str(e)) from None
    if meta is None:
        raise IdError(f"{path}: line 1: no walk settings line ('{sensors.META_TAG} {{…}}'): identification needs a "
                      "log written by `iartec sim walk` or `iartec sim batch`")
    try:
        t, X, names = read_stream(path)
    except DatasetError as e:
        raise IdError(str(e)) from None
    want = sensors.channel_names()
    missing = [n for n in want if n not in names]
    if missing:
        raise IdError(f"{path}: missing channel column '{missing[0]}' (and {len(missing) - 1} more)")
    X = X[:, [names.index(n) for n in want]]
    if not np.all(np.isfinite(X)):
        k = int(np.argwhere(~np.isfinite(X))[0, 0])
        raise IdError(f"{path}: line {k + 3}: a channel value is not a finite number")
    import csv

    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    col = rows[0].index("terrain") if "terrain" in rows[0] else None
    labels = [r[col] for r in rows[1:] if r and any(c.strip() for c in r)] if col is not None else []
    return WalkRecord(meta, t, X, labels, str(path))


def _field(meta, key, path, kind=float):
    if key not in meta:
        raise IdError(f"{path}: line 1: walk settings lack field '{key}'")
    try:
        return kind(meta[key])
    except (TypeError, ValueError):
        raise IdError(f"{path}: line 1: walk settings field '{key}' is not a {kind.__name__}: {meta[key]!r}") from None


def replay_of(rec: WalkRecord, seconds: float | None = None, dtype=jnp.float32) -> Replay:
    """The Replay of a walk record (its first `seconds` [s], default all of it)."""
    m, p = rec.meta, rec.path
    if m.get("contact", "penalty") != "penalty":
        raise IdError(f"{p}: line 1: identification replays penalty-contact walks; this walk used "
                      f"contact '{m.get('contact')}'")
    rate, ramp = _field(m, "rate", p), _field(m, "ramp_time", p)
    try:
        sim = _sim(rate, ramp)
    except ValueError as e:
        raise IdError(f"{p}: line 1: {e}") from None
    gp = m.get("gait_params")
    if not isinstance(gp, dict) or set(gp) != set(gait_mod.GaitParams.__dataclass_fields__):
        raise IdError(f"{p}: line 1: walk settings field 'gait_params' must hold the gait's "
                      f"{', '.join(gait_mod.GaitParams.__dataclass_fields__)}")
    try:
        g = gait_mod.GaitParams(**{k: jnp.asarray(v, jnp.float32) for k, v in gp.items()})
    except (TypeError, ValueError):
        raise IdError(f"{p}: line 1: walk settings field 'gait_params' holds a non-number") from None
    params = rollout.SimParams(gait=g, noise=jnp.asarray(0.0, jnp.float32))
    lay = m.get("world")
    if not isinstance(lay, dict):
        raise IdError(f"{p}: line 1: walk settings lack the world layout (field 'world')")
    try:
        w, names = world.from_layout(lay, [START] * len(lay.get("terrains", [])), where=f"{p}: line 1: world")
    except world.WorldError as e:
        raise IdError(str(e)) from None
    walked = sorted(set(rec.labels)) or list(names)
    if len(walked) != 1 or walked[0] not in names:
        raise IdError(f"{p}: the walk crosses {len(walked)} terrain classes ({', '.join(walked)}); identification "
                      "needs a walk on one soil")
    S = len(rec.t)
    if seconds is not None:
        S = min(S, max(int(round(seconds * sim.rate)), 1))
    n_logged = _field(m, "n_steps", p, int)
    if n_logged != len(rec.t) * sim.substeps:
        raise IdError(f"{p}: {len(rec.t)} samples, but the settings say {n_logged} physics steps "
                      f"({n_logged // sim.substeps} samples at {rate:g} Hz)")
    noise = _field(m, "noise", p)
    inv = 1.0 / (sensors.SIGMAS * (noise if noise > 0 else 1.0))
    st = m.get("start", [0.0, 0.0, 0.0])
    if not (isinstance(st, list) and len(st) == 3 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in st)):
        raise IdError(f"{p}: line 1: walk settings field 'start' must be [x, y, yaw] (finite numbers), got {st!r}")
    return Replay(sim, params, w, S * sim.substeps, names.index(walked[0]), inv, tuple(float(v) for v in st))


G = 9.81                              # [m/s²]
THETA = ("kc_share", "log_z_s", "n", "c", "phi", "log_K")
SCALE = np.array([0.2, 1.0, 0.3, 2e3, 0.1, 1.0])        # typical size of each θ (balances LM's damping)
LO = np.array([0.0, math.log(2e-4), 0.3, 0.0, math.radians(5), math.log(2e-3)])
HI = np.array([0.9, math.log(0.6), 1.8, 2e4, math.radians(48), math.log(0.1)])


def stance_force(sim) -> float:
    """The foot's share of the robot's weight in a tripod stance, m g / 3 [N]: the force at which
    the pressure law is parametrised (its static sinkage)."""
    return sim.mass * G / 3.0


def _unit_force(z, n, R):
    """The foot's normal force per unit k at sinkage z [m] (k = 1: 2π ∫ (z − u)^n (R − u) du, with
    the shaft past R), and the contact width b at z [m]."""
    from iartec_jax.soil.bekker import BekkerSoil
    from iartec_jax.soil.penalty import sphere_normal_force

    one = BekkerSoil(k_c=0.0 * n, k_phi=1.0 + 0.0 * n, n=n, c=0.0 * n, phi=0.0 * n, K=1.0 + 0.0 * n,
                     gamma=0.0 * n, k_e=1.0 + 0.0 * n)
    zc = jnp.minimum(z, R)
    b = 2 * jnp.sqrt(2 * R * zc - zc * zc)
    return sphere_normal_force(z, R, one), b


def theta_to_soil(theta, R: float, force: float):
    """Soil fields (dict of jnp scalars) of θ. The pressure law is parametrised by its static
    sinkage z_s (the sinkage at which the foot carries `force` [N], its stance share: the walk's
    posture), n (the law's shape about that posture) and the k_c share of k = k_c/b + k_phi at
    z_s — coordinates far less correlated than (k_c, k_phi, n), which trade off along a narrow
    valley. z_s spans stiff ground (0.2 mm) to snow, where a foot would sink 0.27 m."""
    rho, logz, n, c, phi, logk = (theta[i] for i in range(6))
    unit, b = _unit_force(jnp.exp(logz), n, R)
    k_eq = force / unit
    return dict(k_c=rho * k_eq * b, k_phi=(1 - rho) * k_eq, n=n, c=c, phi=phi, K=jnp.exp(logk))


def soil_to_theta(soil: dict, R: float, force: float) -> np.ndarray:
    """θ of a soil dict (inverse of theta_to_soil): z_s found on log-spaced grids, each the last
    one's bracket (3 rounds of 64 points: log z to 1e-4)."""
    from iartec_jax.soil.bekker import BekkerSoil
    from iartec_jax.soil.penalty import sphere_normal_force

    s = BekkerSoil(**{f: jnp.asarray(soil[f], jnp.float32) for f in ("k_c", "k_phi", "n", "c", "phi", "K", "gamma", "k_e")})
    lo, hi = math.log(1e-6), math.log(5.0)
    for _ in range(3):
        u = np.linspace(lo, hi, 64)
        f = np.asarray(sphere_normal_force(jnp.asarray(np.exp(u), jnp.float32), R, s), np.float64)
        i = int(np.clip(np.searchsorted(f, force), 1, 63))
        lo, hi = u[i - 1], u[i]
    z = math.exp(lo + (hi - lo) * float(np.clip((force - f[i - 1]) / max(f[i] - f[i - 1], 1e-30), 0.0, 1.0)))
    _, b = _unit_force(z, jnp.asarray(soil["n"], jnp.float32), R)
    k_eq = soil["k_c"] / float(b) + soil["k_phi"]
    return np.array([soil["k_c"] / float(b) / k_eq, math.log(z), soil["n"], soil["c"], soil["phi"], math.log(soil["K"])])


def _residuals(sim, n_steps: int, theta, command, y, inv, params, world, cls, start):
    """Residuals (S·215,) of the replay of θ (THETA order) from start (3,) against channels y (S, 215)."""
    vals = theta_to_soil(theta.astype(jnp.float32), sim.radius, stance_force(sim))
    base = world.soil
    soil = base.replace(**{f: getattr(base, f).at[cls].set(v) for f, v in vals.items()})
    _, log = rollout.rollout(sim, params, world.replace(soil=soil), command, jax.random.PRNGKey(0), n_steps, start)
    return ((log.channels - y) * inv).reshape(-1)


@functools.lru_cache(maxsize=4)
def compiled(sim, n_steps: int):
    """(loss, (residuals, Jacobian)) jitted for one (Sim, n_steps): logs of the same rate and
    length share one compilation. `identify` evaluates its search points one after another with
    `loss`: on a CPU a vmapped batch runs ~3× faster per point but costs its own compilation,
    longer than all of identification's forward replays together."""
    r = functools.partial(_residuals, sim, n_steps)
    loss = rollout.jit_walk(lambda th, *a: jnp.mean(r(th, *a) ** 2))
    def jac(th, *a):                    # residuals and Jacobian from one forward-mode pass (the primal rides along)
        J, res = jax.jacfwd(lambda q: (lambda v: (v, v))(r(q, *a)), has_aux=True)(th)
        return res, J

    return loss, rollout.jit_walk(jac)


@functools.lru_cache(maxsize=4)
def compiled_batch(sim, n_steps: int):
    """The loss vmapped over a batch of θ (B, 6) for population searches (CMA-ES, random search)."""
    r = functools.partial(_residuals, sim, n_steps)
    return rollout.jit_walk(jax.vmap(lambda th, *a: jnp.mean(r(th, *a) ** 2), in_axes=(0,) + (None,) * 7))


def _sim(rate: float, ramp_time: float):
    return rollout.make_sim(rate=rate, ramp_time=ramp_time)          # one Sim per arguments (make_sim)


def residual_fn(rp: Replay, y_log, command):
    """θ (6,) in THETA order → residuals (S·215,) of the replay against the logged channels y_log."""
    S = rp.n_steps // rp.sim.substeps
    args = (jnp.asarray(command, jnp.float32), jnp.asarray(y_log[:S], jnp.float32),
            jnp.asarray(rp.inv_sigma, jnp.float32), rp.params, rp.world, rp.cls, jnp.asarray(rp.start, jnp.float32))
    return lambda theta: _residuals(rp.sim, rp.n_steps, theta, *args), args


Z_GRID = (0.003, 0.01, 0.03, 0.1, 0.3)     # [m] static sinkages of the coarse search
FIT_LOSS = 1.15                      # loss (mean squared noise-normalised residual) of a converged fit
HOP = np.array([0.08, 0.12, 0.08, 800.0, 0.04, 0.3])   # perturbation scale of a hop (THETA order)


def identify(rec: WalkRecord, *, seconds: float | None = 4.0, iters: int = 12, start: dict | None = None,
             hops: int = 3, progress=None) -> SoilId:
    """Identify the soil under a walk (see the module docstring): Levenberg–Marquardt on θ from
    `start`, or (default) from the 3 best points of a coarse forward-only search over the k_c share,
    static sinkage z_s and n (4 iterations each), the best then on for up to `iters` iterations, and up to `hops`
    hops out of a local minimum while the loss is above FIT_LOSS; replaying the walk's first
    `seconds` [s]. Returns SoilId (history: the losses of the LM runs kept)."""
    rp = replay_of(rec, seconds)
    m = rec.meta
    command = _field(m, "command", rec.path, lambda v: [float(c) for c in v][:3])
    _, args = residual_fn(rp, rec.channels, command)
    loss_c, jac_c = compiled(rp.sim, rp.n_steps)
    trace = []                  # (rollouts so far, best loss so far) after every replay

    def note(f):
        prev = trace[-1][1] if trace else math.inf
        trace.append((len(trace) + 1, f if f < prev else prev))       # a NaN loss never becomes the best
        return f

    def loss(th):
        return note(float(loss_c(th, *args)))

    def jac(th):
        r, J = (np.asarray(a, np.float64) for a in jac_c(th, *args))
        note(float(np.mean(r**2)))
        return r, J

    losses_of = lambda X: np.array([loss(jnp.asarray(x, jnp.float32)) for x in X])   # noqa: E731
    base = dict(START if start is None else start)
    R, F_s = rp.sim.radius, stance_force(rp.sim)
    theta = soil_to_theta(base, R, F_s)
    start_loss = loss(jnp.asarray(theta, jnp.float32))
    if start is None:               # coarse search: the sinkage law sets the walk's posture first
        # k_c share, static sinkage z_s [m], n: LM from one start can end on the share's bound 0
        # (k_c and k_phi trade off), so the coarse search spans it; z_s spans stiff soils to snow
        grid = [(r, z, n) for r in (0.05, 0.35) for z in Z_GRID for n in (0.5, 0.9, 1.3, 1.7)]
        ths = np.stack([theta] * len(grid))
        for i, (r, z, n) in enumerate(grid):
            ths[i, 0], ths[i, 1], ths[i, 2] = r, math.log(z), n
        losses = losses_of(ths)
        theta = ths[int(np.nanargmin(losses))]

    def lm(theta, n_iter, history, report=None):
        """Levenberg–Marquardt from θ: (θ, loss, residuals, Jacobian)."""
        lam = 1e-2
        r, J = jac(jnp.asarray(theta, jnp.float32))
        f0 = float(np.mean(r**2))
        history.append(f0)
        for it in range(n_iter):
            Js = J * SCALE                                        # scaled parameters
            A, g = Js.T @ Js, Js.T @ r
            improved = False
            for _ in range(6):
                step = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g) * SCALE
                cand = np.clip(theta + step, LO, HI)
                fc = loss(jnp.asarray(cand, jnp.float32))
                if np.isfinite(fc) and fc < f0:
                    lam, improved = max(lam / 3, 1e-6), True
                    break
                lam *= 4
            if not improved:
                break
            r1, J1 = jac(jnp.asarray(cand, jnp.float32))
            f1 = float(np.mean(r1**2))
            if not f1 < f0:
                # the Jacobian's program replays the walk with other rounding than the loss's: near a
                # contact event that can flip a touchdown and the walk; keep the point both agree on
                break
            theta, r, J = cand, r1, J1
            history.append(f1)
            if report:
                report(f1)
            if f0 - f1 < 1e-5 * f0:
                f0 = f1
                break
            f0 = f1
        return theta, f0, r, J

    history = []
    if start is None:
        # LM from the 3 best starts for a few iterations (the loss has valleys where k_c, k_phi and
        # n trade off), then the best one on to convergence
        tries = [lm(ths[k], 4, []) for k in np.argsort(np.nan_to_num(losses, nan=np.inf))[:3]]
        theta = min(tries, key=lambda t: t[1])[0]
    step_no = [0]

    def report(f):
        step_no[0] += 1
        if progress:
            progress(step_no[0], f)

    theta, f0, r, J = lm(theta, iters, history, report)
    # the residuals are normalised by the sensor noise, so the loss is ≈ 1 at the true soil: above
    # FIT_LOSS the fit sits in a local minimum behind a contact-event discontinuity; hop from it
    # (a forward batch of perturbed soils), then LM again from the best
    rng = np.random.default_rng(0)
    for _ in range(hops if start is None else 0):
        if f0 <= FIT_LOSS:
            break
        X = np.clip(theta + rng.normal(0.0, 1.0, (24, len(theta))) * HOP, LO, HI)
        fx = losses_of(X)
        k = int(np.nanargmin(fx))
        if not fx[k] < f0:
            continue
        t2, f2, r2, J2 = lm(X[k], iters, h2 := [], report)
        if f2 < f0:
            theta, f0, r, J, history = t2, f2, r2, J2, history + h2
    rollouts = len(trace)
    cov = np.linalg.pinv(J.T @ J) * f0                       # Gauss–Newton covariance of θ
    fields = jax.jacfwd(lambda th: jnp.stack([theta_to_soil(th, R, F_s)[f] for f in IDENTIFIED]))(jnp.asarray(theta, jnp.float32))
    G = np.asarray(fields, np.float64)
    sd = np.sqrt(np.maximum(np.diag(G @ cov @ G.T), 0.0))
    soil = dict(base, **{f: float(v) for f, v in theta_to_soil(jnp.asarray(theta, jnp.float32), R, F_s).items()})
    stderr = {f: float(sd[i]) for i, f in enumerate(IDENTIFIED)}
    for f, (lo, hi) in soils.RANGES.items():
        soil[f] = float(min(max(soil[f], lo), hi))
    return SoilId(soil, IDENTIFIED, history, rollouts, stderr, start_loss, tuple(trace))
