"""Gradients of walk objectives (distance, cost of transport, mean sinkage) with respect to soil and
gait parameters over 1.6 s of walking, float64, against central finite differences."""
import jax
import jax.numpy as jnp
import numpy as np

from tests.conftest import enable_x64
from iartec_jax.sim import rollout, world

N_STEPS = 800                                    # 1.6 s at 500 Hz: a 0.5 s ramp, then 1.1 s at full speed
OBJECTIVES = ("forward_m", "cost_of_transport", "mean_sinkage_m")
PARAMS = ("gait.lift", "gait.cycle", "gait.body_height", "soil.k_phi", "soil.phi")


def _f64(tree):
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64) if jnp.issubdtype(jnp.asarray(v).dtype, jnp.floating)
                                  else v, tree)


def test_walk_gradients_match_finite_differences():
    with enable_x64():
        sim = rollout.make_sim(ramp_time=0.5)
        # a generic point: at cycle = 1 s or 0.97 s a phase switch falls exactly on a step time (a kink)
        p0 = _f64(rollout.sim_params(noise=0.0, cycle=0.9713, lift=0.085))
        w0 = _f64(world.uniform_world("sand", seed=0)[0])
        th0 = jnp.array([0.085, 0.9713, 0.23, 1.0, 1.0])

        def objectives(th):
            p = p0.replace(gait=p0.gait.replace(lift=th[0], cycle=th[1], body_height=th[2]))
            w = w0.replace(soil=w0.soil.replace(k_phi=w0.soil.k_phi * th[3], phi=w0.soil.phi * th[4]))
            _, log = rollout.rollout(sim, p, w, jnp.array([0.1, 0.0, 0.0]), jax.random.PRNGKey(0), N_STEPS)
            m = rollout.metrics(sim, log)
            return jnp.stack([m[k] for k in OBJECTIVES])

        jac = np.asarray(jax.jit(jax.jacrev(objectives))(th0))
        f = jax.jit(objectives)
        assert np.all(np.isfinite(jac))
        for i, name in enumerate(PARAMS):
            fd = {}
            for eps in (1e-6, 1e-7):
                e = jnp.zeros(5).at[i].set(eps * th0[i])
                fd[eps] = np.asarray((f(th0 + e) - f(th0 - e)) / (2 * eps * th0[i]))
            # the two step sizes agree (no contact event inside ±eps): AD must match them
            np.testing.assert_allclose(fd[1e-6], fd[1e-7], rtol=1e-4, err_msg=name)
            np.testing.assert_allclose(jac[:, i], fd[1e-7], rtol=1e-3, atol=1e-9, err_msg=name)
        assert abs(jac[0, 0]) > 0.1 and abs(jac[2, 3]) > 1e-3     # lift moves the robot, k_phi its sinkage
