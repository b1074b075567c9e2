"""The rollout API: walking on terrain worlds, batched; sensor channels; the per-walk CSV."""
import csv

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.sim.helpers import sim, uniform
from iartec_jax.sim import rollout, sensors

# one worker runs this module, so its module fixture (a batched walk and its compile) runs once
pytestmark = pytest.mark.slow

N_STEPS = 2000                       # 4 s at 500 Hz, logged at 100 Hz
# (terrain, forward speed [m/s], noise, key): walks 5–7 stand on tile, two with key 1 (the same
# noise), one with key 2 and one without noise under key 2 (the noise test's four walks)
CASES = [("tile", 0.1, 1.0, 0), ("sand", 0.1, 1.0, 0), ("grass", 0.1, 1.0, 0), ("gravel", 0.1, 1.0, 0),
         ("tile", 0.0, 0.0, 0), ("tile", 0.0, 1.0, 1), ("tile", 0.0, 1.0, 1), ("tile", 0.0, 1.0, 2),
         ("tile", 0.0, 0.0, 2)]


@pytest.fixture(scope="module")
def walks():
    s = sim()
    worlds = rollout.stack([uniform(t) for t, _, _, _ in CASES])
    params = rollout.stack([rollout.sim_params(noise=n) for _, _, n, _ in CASES])
    cmds = jnp.array([[v, 0.0, 0.0] for _, v, _, _ in CASES])
    split = jax.random.split(jax.random.PRNGKey(0), len(CASES))
    keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(0), k) if k else split[i] for i, (*_, k) in enumerate(CASES)])
    state, log = rollout.rollout_batch(s, params, worlds, cmds, keys, N_STEPS)
    return s, state, jax.tree_util.tree_map(np.asarray, log)


def _speed(log, i):
    x = log.body_pos[i]
    return (x[-1, 0] - x[-200, 0]) / 2.0          # over the last 2 s


def test_walks_forward_on_tile_with_the_default_gait(walks):
    _, _, log = walks
    assert _speed(log, 0) >= 0.05
    assert abs(log.body_pos[0, -1, 1]) < 0.15 and log.up_z[0].min() > 0.99
    for i in range(4):
        assert _speed(log, i) > 0.04, CASES[i]
        assert np.all(np.isfinite(log.channels[i])), CASES[i]


def test_sinks_deeper_in_sand_than_on_tile(walks):
    s, _, log = walks
    m = [rollout.metrics(s, jax.tree_util.tree_map(lambda v: v[i], log)) for i in range(4)]
    sink = [float(x["mean_sinkage_m"]) for x in m]
    assert sink[1] > 3 * sink[0] and sink[0] < 0.006 < sink[1]
    assert all(0 < float(x["cost_of_transport"]) < 100 for x in m)
    assert float(m[0]["distance_m"]) == pytest.approx(np.linalg.norm(log.body_pos[0, -1, :2]), rel=1e-4)


def test_channels_named_and_physical_at_rest(walks):
    _, _, log = walks
    names = sensors.channel_names()
    assert len(names) == len(set(names)) == log.channels.shape[-1] >= 150
    rest = log.channels[4, -50:]                  # stepping in place on tile, noiseless
    col = {n: rest[:, i] for i, n in enumerate(names)}
    mount_fz = sum(col[f"{leg}_foot_fz"] for leg in ("lf", "lm", "lr", "rf", "rm", "rr"))
    # the legs carry the body and head: total weight minus the legs' own
    assert mount_fz.mean() == pytest.approx((27.0 - 6 * 2.6 + 0.0) * 9.81, rel=0.08)
    four = np.stack([col[f"lm_foot_{p}"] for p in ("p_front", "p_left", "p_rear", "p_right")])
    loaded = np.all(four > 0, axis=0)             # no sensor clipped at zero: they share the normal force
    assert loaded.sum() > 5
    np.testing.assert_allclose(four.sum(0)[loaded], log.foot_force[4, -50:, 1, 2][loaded], rtol=0.05)
    i_acc, i_gyro, i_roll = (names.index(n) for n in ("body_acc_z", "body_gyro_x", "body_roll"))
    assert log.channels[4, 100:, i_acc].mean() == pytest.approx(9.81, rel=0.03)   # specific force: +g on average
    assert abs(log.channels[4, 100:, i_gyro].mean()) < 0.05 and np.abs(log.channels[4, 100:, i_roll]).max() < 0.1
    i_pitch = names.index("body_pitch")
    np.testing.assert_allclose(np.cos(log.channels[4, :, i_roll]) * np.cos(log.channels[4, :, i_pitch]), log.up_z[4],
                               atol=1e-5)                 # R_zz = cos(roll) cos(pitch)
    assert np.all(col["body_voltage"] < sensors.V_BAT) and np.all(col["body_current"] > sensors.I_ELEC)
    assert np.all(col["lm_femur_temp"] > sensors.T_AMB)
    i_fa = names.index("lm_foot_acc_z")
    assert log.channels[4, 100:, i_fa].mean() == pytest.approx(9.81, rel=0.1)  # a foot accelerometer reads +g on average
    spring = col["lm_foot_spring"].mean()
    assert spring == pytest.approx(log.foot_force[4, -50:, 1, 2].mean() / 4000.0, rel=0.25)  # k = 4000 N/m (dynamic)


def test_noise_is_seeded_and_scaled(walks):
    _, _, log = walks
    a, b, c, q = (log.channels[i] for i in (5, 6, 7, 8))
    np.testing.assert_array_equal(a, b)                                          # one key, one noise
    assert np.abs(a - c).max() > 0                                               # another key, another
    dev = (c - q)[:250]                                                          # noise 1 vs none, key 2
    assert np.all(np.abs(dev).std(axis=0) > 0)
    z = dev / sensors.SIGMAS
    assert z.std() == pytest.approx(1.0, rel=0.05) and abs(z.mean()) < 0.02     # pooled: unit Gaussian
    np.testing.assert_allclose(z.std(axis=0), 1.0, rtol=0.6)                     # 250 samples per channel


def test_csv_log(walks, tmp_path):
    _, _, log = walks
    names = ("tile", "sand")
    labels = [names[0]] * len(log.t[0])
    p = tmp_path / "walk.csv"
    sensors.write_csv(p, log.t[0], log.channels[0], labels, log.cell[0])
    rows = list(csv.reader(p.open()))
    assert rows[0][0] == "t" and rows[0][-3:] == ["terrain", "cell_x", "cell_y"]
    assert len(rows) == len(log.t[0]) + 1 and len(rows[1]) == 215 + 4
    assert float(rows[1][0]) == pytest.approx(0.01) and rows[-1][-3] == "tile"
    x, y = log.body_pos[0, -1, :2]
    assert (int(rows[-1][-2]), int(rows[-1][-1])) == (int((x + 2.0) // 0.5), int((y + 2.0) // 0.5))   # cell under the body
    np.testing.assert_allclose(np.array(rows[50][1:-3], float), log.channels[0, 49], rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="do not match"):
        sensors.write_csv(tmp_path / "bad.csv", log.t[0], log.channels[0, :, :10], labels, log.cell[0])
    assert not (tmp_path / "bad.csv").exists()


def test_bad_arguments(walks):
    s = walks[0]
    w = uniform("tile")
    with pytest.raises(ValueError, match="multiple of 5"):
        rollout.rollout(s, rollout.sim_params(), w, jnp.zeros(3), jax.random.PRNGKey(0), 7)
    with pytest.raises(ValueError, match="positive multiple"):
        rollout.rollout(s, rollout.sim_params(), w, jnp.zeros(3), jax.random.PRNGKey(0), 0)
    with pytest.raises(ValueError, match="command must be"):
        rollout.rollout(s, rollout.sim_params(), w, jnp.zeros((3, 3)), jax.random.PRNGKey(0), 50)
    with pytest.raises(ValueError, match="leading batch axis"):
        rollout.rollout_batch(s, rollout.sim_params(), rollout.stack([w, w]), jnp.zeros((2, 3)),
                              jax.random.split(jax.random.PRNGKey(0), 2), 50)
    with pytest.raises(ValueError, match="divide the physics rate"):
        rollout.make_sim(rate=300.0)


def test_stance_on_tile_is_smooth(walks):
    """No chatter on a rigid floor: each foot touches down once per stance and its sinkage changes
    smoothly while it stands (before the soil force was taken where the feet are now, tile feet
    bounced 6–20 times per gait cycle, their sinkage jumping by millimetres between samples)."""
    s, _, log = walks
    keep = log.t[0] > s.ramp_time + 0.5
    c, z = log.contact[0][keep] > 0, log.sinkage[0][keep]
    cycles = (log.t[0][keep][-1] - log.t[0][keep][0]) / float(rollout.sim_params().gait.cycle)
    touchdowns = np.sum(~c[:-1] & c[1:], 0) / cycles
    assert touchdowns.max() <= 1.5, touchdowns
    steady = c[2:] & c[1:-1] & c[:-2]                       # samples inside a stance
    jerk = np.abs(z[2:] - 2 * z[1:-1] + z[:-2])[steady]      # second difference [m]
    assert np.percentile(jerk, 95) < 1e-3 and z[c].mean() < 0.006, (np.percentile(jerk, 95), z[c].mean())
