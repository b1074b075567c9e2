"""Λ tuning by route cost (gradient vs finite differences; Adam lowers the training cost), the
gradient-free baselines on a known function, and the gaits file contract."""
import json

import jax.numpy as jnp
import numpy as np
import pytest

from iartec_jax import tune
from iartec_jax.sim import gait as G
from iartec_jax.tune import gait_tune as GT
from iartec_jax.tune import lambda_tune as LT
from iartec_jax.tune import search

RATES = np.array([6.3, 4.4, 7.5])               # cost per metre of tile, grass, sand (order of TUNE_TERRAINS)
TURNS = np.array([0.2, 0.15, 3.0])              # cost per radian of turning, same order


@pytest.fixture(scope="module")
def problems():
    sim = tune.tune_sim()
    return [tune.problem_of(tune.tune_world(s), sim) for s in range(3)]


@pytest.mark.slow
def test_route_cost_gradient_matches_finite_differences(problems):
    """float64, planner converged to 1e-12: AD (navfn adjoint + relaxed path, with the turning
    term) = central differences. (At steps of 1e-2 in log Λ the route cost is not smooth: upwind
    choices of the planner switch.)"""
    import dataclasses

    from tests.conftest import enable_x64

    with enable_x64():
        pbs = [dataclasses.replace(pb, plan_tol=1e-12) for pb in problems]
        f, vg = LT.mean_route_cost_fn(pbs, RATES, cost_per_rad=TURNS)
        th = jnp.log(jnp.array([0.8, 1.0, 0.6], jnp.float64))
        _, g = vg(th)
        for i in range(3):
            fd = {}
            for eps in (1e-4, 1e-5):
                e = jnp.zeros(3).at[i].set(eps)
                fd[eps] = float((f(th + e) - f(th - e)) / (2 * eps))
            assert abs(fd[1e-4] - fd[1e-5]) <= 1e-4 * abs(fd[1e-5]) + 1e-8, (i, fd)
            assert abs(float(g[i]) - fd[1e-5]) <= 1e-3 * abs(fd[1e-5]) + 1e-8, (i, g, fd)
        assert float(jnp.max(jnp.abs(g))) > 0.05


def test_turning_cost_of_known_paths():
    """The turning term against geometry: a straight path along the start heading turns by ~0; a
    quarter circle (radius 0.6 m) by π/2; a path leaving at 90° to the start heading adds π/2 at
    the start; each radian weighted by its class's cost."""
    import types

    look = lambda x: jnp.tile(jnp.array([[0.0, 1.0, 0.0]]), (x.shape[0], 1))     # noqa: E731  (all grass)
    u = jnp.asarray(TURNS)
    pb = types.SimpleNamespace(path_points=128, start=(0.0, 0.0, 0.0))
    straight = jnp.stack([jnp.linspace(0.0, 2.0, 81), jnp.zeros(81)], 1)
    assert float(LT.turning_cost(straight, pb, u, look)) < 0.01 * TURNS[1]
    a = jnp.linspace(0.0, np.pi / 2, 161)
    arc = jnp.stack([0.6 * jnp.sin(a), 0.6 * (1 - jnp.cos(a))], 1)           # leaves along +x, ends heading +y
    np.testing.assert_allclose(float(LT.turning_cost(arc, pb, u, look)), np.pi / 2 * TURNS[1], rtol=0.03)
    up = types.SimpleNamespace(path_points=128, start=(0.0, 0.0, -np.pi / 2))   # facing −y, the path goes +x
    np.testing.assert_allclose(float(LT.turning_cost(straight, up, u, look)), np.pi / 2 * TURNS[1], rtol=0.02)
    sand = lambda x: jnp.tile(jnp.array([[0.0, 0.0, 1.0]]), (x.shape[0], 1))     # noqa: E731
    np.testing.assert_allclose(float(LT.turning_cost(arc, pb, u, sand)), np.pi / 2 * TURNS[2], rtol=0.03)


@pytest.mark.slow
def test_adam_lowers_the_route_cost(problems):
    f, _ = LT.mean_route_cost_fn(problems, RATES)
    res = LT.tune_lambda(problems, RATES, np.ones(3), iters=15)
    assert float(f(jnp.log(jnp.asarray(res.lam, jnp.float32)))) < float(f(jnp.zeros(3))) - 1e-3
    assert res.lam.max() == 1.0 and res.lam[1] == 1.0          # grass, the cheapest per metre, stays the best


def test_cma_and_random_search_on_a_quadratic():
    f = lambda x: float(np.sum((np.asarray(x) - [0.3, -0.2]) ** 2))    # noqa: E731
    cm = search.cma_es(f, np.zeros(2), 0.5, 400, lo=-1.0, hi=1.0)
    rs = search.random_search(f, -np.ones(2), np.ones(2), 400)
    assert cm.cost < 1e-6 and rs.cost < 1e-2 and cm.history[-1][0] <= 400
    n_cma, n_rs = search.rollouts_to_reach(cm.history, 1e-3), search.rollouts_to_reach(rs.history, 1e-3)
    assert n_cma is not None and (n_rs is None or n_cma < n_rs)


def test_gaits_file_round_trip_and_errors(tmp_path):
    p = tmp_path / "g.json"
    GT.write_gaits(p, {"sand": {"cycle": 0.9, "lift": 0.1, "body_height": 0.24, "duty": 0.6}})
    name, g = GT.read_gaits(p)
    assert name == "tripod" and g["sand"]["lift"] == 0.1
    gp = GT.gait_for(name, g["sand"])
    assert float(gp.duty) == pytest.approx(0.6) and float(gp.cycle) == pytest.approx(0.9)
    x = GT.x_of(gp)
    back = GT.gait_of(x, G.gait_params())
    assert float(back.body_height) == pytest.approx(0.24, abs=1e-5)
    d = json.loads(p.read_text())
    d["classes"]["sand"]["duty"] = 0.95
    p.write_text(json.dumps(d))
    with pytest.raises(GT.GaitError, match="classes.sand.duty"):
        GT.read_gaits(p)
    p.write_text(json.dumps({"format": "other"}))
    with pytest.raises(GT.GaitError, match="format"):
        GT.read_gaits(p)
