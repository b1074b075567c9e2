"""The differentiable mission cost: every partial against central finite differences in float64 on a
short mission (Λ, soil, controller gains, gait per class), and the relaxed cost → the exact one as
the temperatures fall (the soft path → plan.path.descend's path)."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.conftest import enable_x64
from iartec_jax import tune
from iartec_jax.mission import scenario
from iartec_jax.plan import path as ppath


# (name, getter, setter) of the checked parameters
NAMES = ("lam.grass", "lam.sand", "soil.k_phi.sand", "soil.phi.grass", "gains.k2", "gains.k3", "gains.v",
         "gait.lift.grass", "gait.body_height.sand", "gait.cycle.grass", "gait.duty.sand")


def _f64(tree):
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64) if jnp.issubdtype(jnp.asarray(v).dtype, jnp.floating)
                                  else v, tree)


def _mission():
    cm = np.zeros((6, 8), int)
    cm[:, 4:] = 1                                      # grass for x < 1 m, sand beyond
    return scenario.build(["grass", "sand"], cm, 0.25, (0.0, 0.0), (0.45, 0.7, 0.15), (1.75, 0.95),
                          mtcn={"grass": 1.0, "sand": 0.4}, where="test mission")


def _with(p, th):
    s, g = p.soil, p.gait
    return p.replace(lam=jnp.stack([th[0], th[1]]),
                     soil=s.replace(k_phi=s.k_phi.at[1].multiply(th[2]), phi=s.phi.at[0].set(th[3])),
                     gains=p.gains.replace(k2=th[4], k3=th[5], v=th[6]),
                     gait=g.replace(lift=g.lift.at[0].set(th[7]), body_height=g.body_height.at[1].set(th[8]),
                                    cycle=g.cycle.at[0].set(th[9]), duty=g.duty.at[1].set(th[10])))


def _partials(g, p0):
    """∂cost/∂θ (θ of `_with`) from the gradient g (TuneParams) at p0, by the chain rule."""
    return np.array([g.lam[0], g.lam[1], g.soil.k_phi[1] * p0.soil.k_phi[1], g.soil.phi[0], g.gains.k2, g.gains.k3,
                     g.gains.v, g.gait.lift[0], g.gait.body_height[1], g.gait.cycle[0], g.gait.duty[1]], float)


@pytest.fixture(scope="module")
def short_mission():
    """A 1.2 s mission in float64 shared by the two walking tests (one compiled relaxed cost)."""
    with enable_x64():
        pb = dataclasses.replace(tune.problem_of(_mission(), tune.tune_sim(), speed=0.15), n_samples=60,
                                 plan_tol=1e-11)                  # 1.2 s at 50 Hz
        return pb, _f64(tune.default_params(pb, [1.0, 0.4], gains=(1.0, 2.0, 0.15)))


RELAXED = tune.Temps(path=0.3, cls=0.4, edges=0.4, arrive=0.05)


@pytest.mark.slow
def test_mission_cost_partials_match_finite_differences(short_mission):
    pb, p_default = short_mission
    with enable_x64():
        # a generic point: within ±1e-6 of cycle 0.9713 a kink, of 1.0371 a jump (a touchdown crossing a
        # physics step: the damping force starts with the contact) make the walk non-smooth
        th0 = jnp.array([1.0, 0.4, 1.0, float(p_default.soil.phi[0]), 1.0, 2.0, 0.15, 0.09, 0.23, 0.9431, 0.5])
        p0 = _with(p_default, th0)
        f = tune.cost_fn(pb, RELAXED)
        _, grads = tune.cost_fn(pb, RELAXED, grad=True)(p0)
        g = _partials(grads, p0)
        assert np.all(np.isfinite(g))
        eps = 1e-7
        for i, name in enumerate(NAMES):
            e = jnp.zeros(len(th0)).at[i].set(eps * abs(float(th0[i])))
            fd = float((f(_with(p_default, th0 + e)) - f(_with(p_default, th0 - e))) / (2 * eps * abs(float(th0[i]))))
            # AD must match the central difference to 1e-3 (the planner sweeps in float32 internally:
            # FD noise ~1e-4). A contact event inside ±eps would show as a mismatch, never hide one;
            # at this point steps of 1e-6 and 1e-7 agreed to 5e-4 for every parameter (measured)
            scale = max(abs(fd), 1e-6)
            assert abs(g[i] - fd) <= 1e-3 * scale + 1e-6, (name, g[i], fd)   # 1e-6: FD round-off
        assert abs(g[0]) > 1e-4 and abs(g[6]) > 1e-3          # Λ moves the path, v the robot


@pytest.mark.slow
def test_relaxed_mission_cost_converges_to_the_exact_one(short_mission):
    pb, p = short_mission
    with enable_x64():
        exact = float(tune.cost_fn(pb, tune.Temps())(p))
        # the relaxed temperatures are traced: both evaluations reuse the compilation of the test above
        gaps = [abs(float(tune.cost_fn(pb, tune.Temps(path=t, cls=t, edges=t, arrive=0.1 * t))(p)) - exact)
                for t in (0.4, 0.02)]
    assert gaps[1] < gaps[0] and gaps[1] <= 0.02 * abs(exact), (exact, gaps)


def test_exact_soft_path_is_the_descent_of_plan_path():
    m = _mission()
    pb = tune.problem_of(m, tune.tune_sim())
    p = tune.default_params(pb, [1.0, 0.4])
    T, pts, reached = tune.plan_path(p.lam, pb, tune.Temps())
    o = np.asarray(pb.origin) + pb.h / 2
    ref = ppath.extract(np.asarray(T), np.asarray(pb.start[:2]) - o, np.asarray(pb.goal) - o, pb.h)
    n = len(ref)
    assert bool(reached)
    np.testing.assert_allclose(np.asarray(pts[:n]) - o, ref, atol=1e-5)
    # relaxed paths approach it as the ring radius falls
    errs = [float(np.max(np.abs(np.asarray(tune.plan_path(p.lam, pb, tune.Temps(path=t))[1][:n]) - o - ref)))
            for t in (0.4, 0.1, 1e-3)]
    assert errs[2] < errs[0] and errs[2] < 1e-4, errs


def test_sharpen_and_soft_lookup_limits():
    p = jnp.array([[0.2, 0.5, 0.3]])
    np.testing.assert_allclose(tune.sharpen(p, 1.0), p, rtol=1e-6)
    np.testing.assert_allclose(tune.sharpen(p, 0.02), [[0, 1, 0]], atol=1e-6)
    np.testing.assert_allclose(tune.sharpen(p, 0.0), [[0, 1, 0]])
    P = jax.nn.one_hot(jnp.array([[0, 1], [2, 0]]), 3)
    xy = jnp.array([0.7, 0.2])                         # in cell (row 0, column 1) of 0.5 m cells
    np.testing.assert_allclose(tune.soft_lookup(P, (0.0, 0.0), 0.5, xy, 0.0), [0, 1, 0])
    np.testing.assert_allclose(tune.soft_lookup(P, (0.0, 0.0), 0.5, xy, 0.05), [0, 1, 0], atol=1e-6)
    w = tune.soft_lookup(P, (0.0, 0.0), 0.5, xy, 0.6)
    assert abs(float(w.sum()) - 1) < 1e-6 and float(w[1]) < 1 and float(w[0]) > 0
