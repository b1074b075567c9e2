"""Path following: the chained form's linear behaviour in distance, convergence from the region of
(7.28), baselines, saturation, vmap over starts."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from iartec_jax.plan import follow as F

LINE = F.make_path(np.c_[np.linspace(0, 30, 301), np.zeros(301)])


def test_input_scaling_is_the_linear_law_in_distance():
    """On a straight line z2'' + k3 z2' + k2 z2 = 0 in s: compare d(s) with the closed form."""
    g = F.Gains(k2=1.0, k3=2.5, v=0.3, w_max=50.0)
    r = F.simulate("input-scaling", g, LINE, (0.0, 0.3, 0.2), 0.005, 3000)
    s, d = np.asarray(r["s"]), np.asarray(r["d"])
    lam = np.roots([1.0, g.k3, g.k2])
    a = np.linalg.solve(np.array([[1, 1], lam]), [0.3, np.tan(0.2)])
    ref = np.real(a[0] * np.exp(lam[0] * s) + a[1] * np.exp(lam[1] * s))
    assert np.max(np.abs(d - ref)) < 2e-3


@pytest.mark.parametrize("speed", [0.1, 0.4])
def test_convergence_from_the_region_of_attraction(speed):
    g = F.Gains(v=speed, w_max=20.0)
    th = np.linspace(0, 1.2 * np.pi, 600)
    circle = F.make_path(np.c_[4 * np.cos(th), 4 * np.sin(th)])
    rng = np.random.default_rng(0)
    starts = []
    while len(starts) < 64:
        d0, te0 = rng.uniform(-0.8, 0.8), rng.uniform(-1.3, 1.3)
        if F.in_region(d0, te0, g, 0.25):
            starts.append((4 - d0, 0.0, np.pi / 2 + te0))      # left of the path = inside the circle
    sim = jax.jit(jax.vmap(lambda s0: F.simulate("input-scaling", g, circle, s0, 0.02, int(20 / speed / 0.02))["d"]))
    d = np.asarray(sim(jnp.asarray(starts, jnp.float32)))
    travelled = np.arange(d.shape[1]) * 0.02 * speed
    conv = [travelled[np.nonzero(np.abs(row) >= 0.01)[0][-1] + 1] for row in d]
    assert np.all(np.abs(d[:, -1]) < 0.01)
    assert max(conv) < 10.0                                # metres travelled, at either speed


def test_region_and_stability_conditions():
    g = F.Gains(k2=1.0, k3=2.0)
    assert F.stable_gains(g) and not F.stable_gains(g._replace(k3=-1.0))
    assert F.stable_gains(g._replace(k1=0.5), integral=True)
    assert not F.stable_gains(g._replace(k1=3.0), integral=True)      # k2 k3 = 2 < k1
    assert F.in_region(0.1, 0.2, g, 0.5) and not F.in_region(0.1, 1.7, g, 0.5)
    assert not F.in_region(1.9, 0.0, g, 0.6)                          # |d| c ≥ 1


@pytest.mark.parametrize("name", F.CONTROLLERS)
def test_every_controller_follows_a_wiggly_path_with_bounded_commands(name):
    x = np.linspace(0, 20, 400)
    P = F.make_path(np.c_[x, 0.8 * np.sin(0.4 * x) + 0.3 * np.sin(1.1 * x)])
    g = F.Gains(v=0.25, w_max=1.0)
    r = F.simulate(name, g, P, (0.0, 0.3, 0.0), 0.02, 5000)
    m = F.metrics(r)
    assert m["max_omega"] <= 1.0 + 1e-6 and m["max_v"] <= 0.25 + 1e-6
    assert m["final_d"] < 0.03
    assert np.isfinite(np.asarray(r["x"])).all()


def test_path_helpers():
    P = F.make_path([[0, 0], [1, 0], [1, 0], [2, 1]])
    assert P.pts.shape == (3, 2)
    s, d, th, c, _ = F.project(P, jnp.array([0.5, 0.2]))
    assert float(s) == pytest.approx(0.5) and float(d) == pytest.approx(0.2) and float(th) == pytest.approx(0.0)
    q = F.resample(np.c_[np.linspace(0, 1, 5), np.zeros(5)], 0.1, smooth=2)
    assert len(q) == 11 and np.allclose(q[:, 1], 0)
    with pytest.raises(ValueError, match="at least 2"):
        F.make_path([[0, 0]])
