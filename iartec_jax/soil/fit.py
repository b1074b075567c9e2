"""Fit PTP soil parameters (or table values) to force logs by simulating the logged trajectories.

Every log's trajectory is replayed through the smooth PTP model (one jitted lax.scan per log); the
residuals are the force errors of each fitted axis divided by the log's range on that axis and by
√T, so the cost is Σ NRMSE² over logs and axes. Two optimisers:

* ``lm`` (default): Levenberg–Marquardt on the soil parameters, Jacobian by forward-mode
  differentiation (``jax.jacfwd``) through the scan — a handful of tangents, no finite differences;
* ``adam``: optax Adam on the same parameters, or on free, monotone table values (``table=True``).

Soil parameters (SI): the normalised Bekker law p = (k_c'/b + k_phi') (z / Z_REF)^n with
k_c' = k_c Z_REF^n [Pa·m], k_phi' = k_phi Z_REF^n [Pa]; cohesion c [Pa]; tan φ; Janosi K [m];
bulldozing B [N/m^3] (frictional; the cohesive part B_c = 2c√K_p follows from c and φ, see
soil.soilfit). With logs of one object only k_c'/b + k_phi' is identifiable; the split is kept
near its start by the damping.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from iartec_jax.soil import lookup, soilfit, ptp
from iartec_jax.soil.logs import trajectory_of
from iartec_jax.soil.objects import Shape
from iartec_jax.xla_options import jit_full_opt

AXES = ("fx", "fy", "fz")
NAMES = ("log_kphi_ref", "kc_ref_x100", "n", "c_raw", "tanphi_raw", "log_K", "log_B", "log_k_e")


def _softplus_inv(y):
    return math.log(math.expm1(y))


def decode(theta):
    """Unconstrained θ (7,) → dict of physical parameters (SI)."""
    return dict(
        kphi_ref=jnp.exp(theta[0]), kc_ref=100.0 * theta[1], n=jnp.clip(theta[2], 0.1, 2.5),
        c=1e3 * jax.nn.softplus(theta[3]), tan_phi=jax.nn.softplus(theta[4]),
        K=jnp.exp(theta[5]), B=jnp.exp(theta[6]), k_e=jnp.exp(theta[7]),
    )


def encode(kphi_ref, kc_ref, n, c, tan_phi, K, B, k_e):
    """Physical parameters (SI) → unconstrained θ (8,)."""
    return np.array([math.log(kphi_ref), kc_ref / 100.0, n, _softplus_inv(max(c, 1.0) / 1e3),
                     _softplus_inv(max(tan_phi, 1e-3)), math.log(K), math.log(B), math.log(k_e)],
                    dtype=np.float32)


def soil_table(p, hz, n_levels):
    """Tables (λ_φ [Pa], λ_c [Pa·m]) of decoded params (Eq 4.27), each jnp (n_levels,):
    λ(N, b) = λ_φ(N) + λ_c(N)/b = (k_phi' + k_c'/b) ((N − 1) h_z / Z_REF)^n (soilfit.quantise_law)."""
    return soilfit.quantise_law(soilfit.Law(p["kphi_ref"], p["kc_ref"], p["n"]), hz, n_levels)


@dataclass(frozen=True)
class LogCase:
    """One log prepared for fitting: trajectory (sub-sampled), targets, weights, static grid."""

    shape: Shape
    grid: ptp.Grid
    n_levels: int
    traj: np.ndarray
    dt: np.ndarray
    target: np.ndarray     # (T, 3) fx, fy, fz [N]
    weight: np.ndarray     # (3,) 1/(range·√T) per axis, 0 for axes not fitted
    stride: int
    log: dict


def prepare(log: dict, shape: Shape, h: float, stride: int | None = None, pile: bool = False) -> LogCase:
    """Grid, sub-sampling and residual weights of a log. Lateral axes are fitted where their range
    exceeds a tenth of fz's (elsewhere they hold only noise). `pile`: room above the surface for
    the pile of a model with transport (`pile_layers`)."""
    traj, dt = trajectory_of(log)
    stride = fit_stride(traj, h) if stride is None else stride
    idx = np.arange(0, traj.shape[0], stride)
    t = log["t"][idx]
    dts = np.diff(t, prepend=t[0] - (t[1] - t[0]))
    target = np.column_stack([log[a][idx] for a in AXES])
    rng = target.max(axis=0) - target.min(axis=0)
    use = np.array([rng[0] > 0.1 * rng[2], rng[1] > 0.1 * rng[2], True])
    weight = np.where(use, 1.0 / (np.maximum(rng, 1e-6) * math.sqrt(len(idx))), 0.0)
    grid = ptp.grid_for(traj, shape, h, n_above=pile_layers(traj, h) if pile else 1)
    n_levels = soilfit.n_levels_for(-traj[:, 2].min(), h)
    return LogCase(shape, grid, n_levels, traj[idx].astype(np.float32), dts.astype(np.float32),
                   target.astype(np.float32), weight.astype(np.float32), stride, log)


def fit_stride(traj, h: float) -> int:
    """Rows of a trajectory (T, ≥3) [m] per step of a fit at cell size h [m]: as many as the foot
    needs to move about a quarter cell (its 90th-percentile step), 1 to 10."""
    step = np.abs(np.diff(np.asarray(traj)[:, :3], axis=0)).max(axis=1)
    typical = float(np.percentile(step, 90)) if step.size else h
    return int(np.clip(np.floor(0.25 * h / max(typical, 1e-9)), 1, 10))


def pile_layers(traj, h: float) -> int:
    """Cell layers above the surface for a pile: the deepest sinkage of the trajectory in cells,
    plus two (a deeper heap's excess stays, counted, in the top layer)."""
    return int(math.ceil(max(0.0, -float(np.min(np.asarray(traj)[:, 2]))) / h)) + 2


def ptp_params(p, hz, n_levels) -> ptp.PTPParams:
    """PTPParams of decoded soil parameters, tables quantised to cell height `hz` [m] (Eq 4.27)."""
    return soilfit.ptp_params_of(p, hz, n_levels)


def model_params(p, case: LogCase) -> ptp.PTPParams:
    """PTPParams of decoded soil parameters for a prepared log."""
    return ptp_params(p, case.grid.h[2], case.n_levels)


def forces(params: ptp.PTPParams, case: LogCase, smooth=True, slump_every: int = 1):
    """Predicted (T, 3) forces of a case (with transport the pile slumps every `slump_every`-th
    step, `ptp.simulate`)."""
    st = ptp.init_state(case.grid, pos0=case.traj[0, :3], yaw0=case.traj[0, 3])
    _, out = ptp.simulate(params, st, case.traj, case.dt, grid=case.grid, shape=case.shape, smooth=smooth,
                          slump_every=slump_every)
    return out.force


def _residual(theta, traj, dt, target, weight, shape, grid, n_levels, transport=None):
    """θ → (weighted residual vector, predicted forces (T, 3)) of one log; `transport` (fixed, not
    fitted): the pile share of the model (None: the model without transport)."""
    params = ptp_params({**decode(theta), "transport": transport}, grid.h[2], n_levels)
    st = ptp.init_state(grid, pos0=traj[0, :3], yaw0=traj[0, 3])
    _, out = ptp.simulate(params, st, traj, dt, grid=grid, shape=shape, smooth=True)
    return ((out.force - target) * weight).reshape(-1), out.force


def _with_value(*args):
    r, f = _residual(*args)
    return r, (r, f)


# compiled once per (shape, grid, n_levels, log length): repeated fits reuse it
_jac = jit_full_opt(jax.jacfwd(_with_value, has_aux=True), static_argnums=(5, 6, 7))


def residual_fn(case: LogCase, transport=None):
    """θ → (weighted residual vector, predicted forces (T, 3)) of a prepared log."""
    return lambda theta: _residual(theta, case.traj, case.dt, case.target, case.weight, case.shape, case.grid,
                                   case.n_levels, soilfit.transport_share(transport))


def _jac_fn(case: LogCase, transport=None):
    """θ → (J, (residual, forces)) of a prepared log, forward mode, compiled (and cached)."""
    return lambda theta: _jac(theta, case.traj, case.dt, case.target, case.weight, case.shape, case.grid,
                              case.n_levels, soilfit.transport_share(transport))


def drag_depths(logs: list[dict], min_travel: float = 0.01, tol: float = 0.003) -> list[float]:
    """The distinct depths [m] (> 0, ascending) at which the logs drag the object: depths below the
    surface at which it travels horizontally at least `min_travel` [m] in all, depths within `tol`
    [m] of each other counted as one. A fit needs two to separate shear from the bulldozing parts
    (see soil.soilfit)."""
    travel = {}
    for lg in logs:
        x, y, z = (np.asarray(lg[k], float) for k in ("x", "y", "z"))
        ds = np.hypot(np.diff(x), np.diff(y))
        depth = -0.5 * (z[1:] + z[:-1])
        moving = (depth > 0.001) & (ds > 0)
        for mm, d in zip(np.round(depth[moving] * 1e3).astype(int), ds[moving]):   # 1 mm bins
            travel[mm] = travel.get(mm, 0.0) + float(d)
    found = []
    for mm in sorted(k for k, v in travel.items() if v >= min_travel):
        if not found or mm * 1e-3 - found[-1][0] > tol:
            found.append([mm * 1e-3])
        else:
            found[-1].append(mm * 1e-3)
    return [float(np.mean(g)) for g in found]


def nrmse(pred, target) -> float:
    """RMSE over the reference's range."""
    rng = float(np.max(target) - np.min(target))
    return float(np.sqrt(np.mean((np.asarray(pred) - np.asarray(target)) ** 2)) / max(rng, 1e-9))


@dataclass
class FitResult:
    theta: np.ndarray
    params: dict           # physical parameters (floats)
    errors: dict           # per log: {axis: NRMSE}
    history: list          # cost per iteration
    seconds: float
    method: str
    times: list | None = None  # elapsed seconds at each history entry


def initial_theta(cases: list[LogCase]) -> np.ndarray:
    """Start from a curve fit of the first penetration log's loading branch (Eq 4.27 input)."""
    p_ref, n = 2e4, 1.0
    for c in cases:
        try:
            cf = lookup.fit_curve(c.shape, c.log["z"], c.log["fz"])
            p_ref, n = cf["p_ref"], cf["n"]
            break
        except ValueError:
            continue
    return encode(p_ref, 0.0, n, 1e3, math.tan(math.radians(30)), 0.01, 5e4, 3e7)


def fit(logs: list[dict], shape: Shape | list[Shape], *, h: float = 0.004, method: str = "lm",
        iters: int = 30, theta0=None, progress=None, stride: int | None = None, tol: float = 1e-4,
        transport: float | None = None) -> FitResult:
    """Fit the soil parameters to one or several logs jointly (see module docstring).

    `transport` in [0, 1]: fit the model with particle transport (the pile share, held fixed; see
    soil.ptp), None the model without it (that of the /1 and /2 fit files).

    LM stops after `iters` iterations, when no damped step lowers the cost, or when an accepted step
    lowers it by less than the fraction `tol`. FitResult.times holds the elapsed seconds at each
    entry of FitResult.history.
    """
    shapes = shape if isinstance(shape, list) else [shape] * len(logs)
    if transport is not None and not 0.0 <= float(transport) <= 1.0:
        raise ValueError(f"transport must be in [0, 1], got {transport}")
    cases = [prepare(lg, s, h, stride, pile=transport is not None) for lg, s in zip(logs, shapes)]
    theta = np.asarray(initial_theta(cases) if theta0 is None else theta0, np.float32)
    t0 = time.perf_counter()
    if method == "lm":
        jac_fns = [_jac_fn(c, transport) for c in cases]

        def evaluate_at(th):
            # the compiled per-log function does all the JAX work; the 8×8 algebra is numpy float64
            outs = [tuple(np.asarray(a, np.float64) for a in (J, r, f))
                    for J, (r, f) in (jf(jnp.asarray(th, jnp.float32)) for jf in jac_fns)]
            cost = float(sum(np.sum(r**2) for _, r, _ in outs))
            return (cost if np.isfinite(cost) else np.inf), outs

        theta = np.asarray(theta, np.float64)
        cur, outs = evaluate_at(theta)
        history, times = [cur], [time.perf_counter() - t0]
        mu = 1e-2
        for it in range(iters):
            JtJ = sum(J.T @ J for J, _, _ in outs)
            Jtr = sum(J.T @ r for J, r, _ in outs)
            improved = False
            for _ in range(8):
                A = JtJ + mu * (np.diag(np.diag(JtJ)) + 1e-9 * np.eye(JtJ.shape[0]))
                cand = theta + np.nan_to_num(np.linalg.solve(A, -Jtr))
                cc, cand_outs = evaluate_at(cand)
                if cc < history[-1]:
                    theta, outs, mu, improved = cand, cand_outs, max(mu / 3, 1e-7), True
                    history.append(cc)
                    times.append(time.perf_counter() - t0)
                    break
                mu *= 4
            if progress:
                progress(it + 1, iters, history[-1])
            if not improved or (len(history) > 2 and history[-2] - history[-1] < tol * history[-2]):
                break
        preds = [f for _, _, f in outs]
    elif method == "adam":
        opt = optax.adam(0.03)
        state = opt.init(theta)
        fns = [residual_fn(c, transport) for c in cases]
        vg = jit_full_opt(jax.value_and_grad(lambda th: sum(jnp.sum(f(th)[0] ** 2) for f in fns)))
        history, times = [], []
        for it in range(iters):
            v, g = vg(theta)
            upd, state = opt.update(jnp.nan_to_num(g), state)
            theta = optax.apply_updates(theta, upd)
            history.append(float(v))
            times.append(time.perf_counter() - t0)
            if progress:
                progress(it + 1, iters, float(v))
        preds = [np.asarray(jax.jit(lambda th, f=f: f(th)[1])(theta)) for f in fns]
    else:
        raise ValueError(f"unknown fit method {method!r} (lm, adam)")
    seconds = time.perf_counter() - t0
    p = {k: float(v) for k, v in decode(jnp.asarray(theta, jnp.float32)).items()}
    if transport is not None:
        p["transport"] = float(transport)
    errors = {c.log.get("path", "log"): _errors(f, c) for f, c in zip(preds, cases)}
    return FitResult(np.asarray(theta), p, errors, history, seconds, method, times)


def _table_from_increments(q):
    """Monotone λ table from log-increments q (L − 2,): λ_0 = λ_1 = 0, λ_N = Σ_{2..N} e^{q}."""
    return jnp.concatenate([jnp.zeros(2, q.dtype), jnp.cumsum(jnp.exp(q))])


def _table_loss(q, theta, cases_data, statics):
    table = _table_from_increments(q)
    p = decode(theta)
    total = 0.0
    preds = []
    for (traj, dt, target, weight), (shape, grid) in zip(cases_data, statics):
        params = ptp.PTPParams(table=table, c=p["c"], tan_phi=p["tan_phi"], K=p["K"], B=p["B"], k_e=p["k_e"],
                               B_c=soilfit.rankine_Bc(p["c"], p["tan_phi"]))
        st = ptp.init_state(grid, pos0=traj[0, :3], yaw0=traj[0, 3])
        _, out = ptp.simulate(params, st, traj, dt, grid=grid, shape=shape, smooth=True)
        total = total + jnp.sum(((out.force - target) * weight) ** 2)
        preds.append(out.force)
    return total, preds


_table_value_and_grad = jit_full_opt(jax.value_and_grad(_table_loss, argnums=(0, 1), has_aux=True), static_argnums=(3,))


def fit_table(logs: list[dict], shape: Shape, *, h: float = 0.004, iters: int = 150, lr: float = 0.03,
              start: FitResult | None = None, progress=None):
    """Fit the lookup-table values themselves (monotone, λ_0 = λ_1 = 0) together with c, tan φ, K, B
    and k_e, by optax Adam, starting from a soil-law fit (`start`, or one run here). The table has
    no patch-size term: it belongs to this object. Returns (FitResult, table (L,) [Pa])."""
    start = start or fit(logs, shape, h=h)
    if start.params.get("transport") is not None:
        raise ValueError("a table fit uses the model without particle transport: start it from a fit without one")
    cases = [prepare(lg, shape, h) for lg in logs]
    L = max(c.n_levels for c in cases)
    p0 = {k: jnp.asarray(v, jnp.float32) for k, v in start.params.items()}
    tab0, tabc0 = soil_table(p0, h, L)
    tab0 = np.asarray(tab0 + tabc0 / shape.width)
    q = jnp.asarray(np.log(np.maximum(np.diff(tab0[1:]), 1e-3 * max(tab0[-1], 1.0))), jnp.float32)
    theta = jnp.asarray(start.theta, jnp.float32)
    data = tuple((jnp.asarray(c.traj), jnp.asarray(c.dt), jnp.asarray(c.target), jnp.asarray(c.weight)) for c in cases)
    statics = tuple((c.shape, c.grid) for c in cases)
    opt = optax.adam(lr)
    state = opt.init((q, theta))
    t0 = time.perf_counter()
    history, best = [], (np.inf, q, theta)
    for it in range(iters):
        (v, _), g = _table_value_and_grad(q, theta, data, statics)
        v = float(v)
        history.append(v)
        if v < best[0]:
            best = (v, q, theta)
        g = jax.tree_util.tree_map(jnp.nan_to_num, g)
        upd, state = opt.update(g, state)
        q, theta = optax.apply_updates((q, theta), upd)
        if progress:
            progress(it + 1, iters, v)
    _, q, theta = best
    (_, preds), _ = _table_value_and_grad(q, theta, data, statics)
    table = np.asarray(_table_from_increments(q))
    p = {k: float(v) for k, v in decode(theta).items()}
    errors = {c.log.get("path", "log"): _errors(np.asarray(f), c) for f, c in zip(preds, cases)}
    return FitResult(np.asarray(theta), p, errors, history, time.perf_counter() - t0, "table"), table


def _errors(pred, case: LogCase) -> dict:
    """NRMSE of predicted forces (T, 3) per axis: fz and fx always, fy where it is fitted."""
    return {a: nrmse(pred[:, i], case.target[:, i]) for i, a in enumerate(AXES)
            if a in ("fx", "fz") or case.weight[i] > 0}


def evaluate(p: dict, cases: list[LogCase], smooth: bool = True) -> dict:
    """NRMSE per log and fitted axis (always fz and fx) of parameters `p` on prepared cases."""
    out = {}
    pj = {k: jnp.asarray(v) for k, v in p.items()}
    for c in cases:
        out[c.log.get("path", "log")] = _errors(np.asarray(forces(model_params(pj, c), c, smooth=smooth)), c)
    return out


def prediction_cell(sf: soilfit.SoilFit, log: dict, min_cell: float = 0.002) -> float:
    """Cell size [m] for predicting `log` with the fit `sf`: the fit's own, refined for logs
    shallower than three fit cells (never below `min_cell`) when the fit carries its pressure law."""
    h = float(sf.h[2])
    if sf.law is None:
        return h
    depth = max(0.0, -float(np.min(log["z"])))
    return float(np.clip(depth / 3.0, min(min_cell, h), h))


def predict(sf: soilfit.SoilFit, log: dict, *, cell: float | None = None, smooth: bool | None = None,
            shape: Shape | None = None):
    """Replay a log's trajectory through a fitted soil (soilfit.SoilFit, e.g. soilfit.read_fit).

    With the fit's pressure law the tables are re-quantised (Eq 4.27) to `cell` [m] (default
    `prediction_cell`); a table fit predicts with its stored tables at its own cell size only
    (ValueError for another `cell`). `shape`: the object that made the log (default the fit's): the
    soil carries over — the law's k_c/b term takes b from the other object's contact patch, shear
    and bulldozing act on its own footprint and front — but a table fit's λ belongs to its object
    (ValueError). Every row is replayed; with transport the pile slumps once per `fit_stride` rows,
    as often per distance travelled as in a fit at the default stride (`fit(stride=None)`, the
    CLI's), whose logs are sub-sampled by that stride: a slump pass is one per step, and slumping
    at every replayed row relaxed the pile up to 10× faster than in the fit (fx NRMSE 0.16 against
    the fit's own 0.03 on its drag). Returns (forces (T, 3) [N], dict(cell=…, form=…)).
    """
    smooth = (sf.form == "smooth") if smooth is None else smooth
    if shape is not None and shape != sf.shape and sf.law is None:
        raise ValueError("a table fit's λ(N) belongs to the object it was fitted with; predicting another object "
                         "needs a fit with a pressure law (method lm or adam)")
    shape = sf.shape if shape is None else shape
    if sf.law is None:
        h = float(sf.h[2])
        if cell is not None and abs(float(cell) - h) > 1e-12:
            raise ValueError(f"a table fit predicts at its own cell size {h * 1e3:g} mm only (asked for "
                             f"{float(cell) * 1e3:g} mm)")
        params = sf.ptp_params()
        case = prepare(log, shape, h, stride=1, pile=sf.params.get("transport") is not None)
        case = LogCase(shape, case.grid, int(params.table.shape[0]), case.traj, case.dt, case.target, case.weight,
                       1, log)
    else:
        h = float(cell or prediction_cell(sf, log))
        case = prepare(log, shape, h, stride=1, pile=sf.params.get("transport") is not None)
        params = sf.ptp_params(h, case.n_levels)
    # the stride of the log's own trajectory, as `prepare` takes it in a fit (not the float32 copy)
    every = fit_stride(trajectory_of(log)[0], h) if params.transport is not None else 1
    return (np.asarray(forces(params, case, smooth=smooth, slump_every=every)),
            dict(cell=h, form="smooth" if smooth else "discrete"))
