"""Practice walks: the loop's own closed-loop walk over patch worlds, reproducible by seed, every
sample labelled with the class under each foot (checked against the world map at the logged foot
positions), the robot walking and turning; the history channels left out of the spec."""
import numpy as np
import pytest

from iartec_jax.classify import chain, spec as cspec
from iartec_jax.mission import loop, practice
from iartec_jax.sim import sensors

pytestmark = pytest.mark.slow

CFG = loop.LoopConfig(image_every=1.0)


@pytest.fixture(scope="module")
def walks():
    return practice.practice_walks(["tile", "sand"], CFG, walks=2, seconds=3.0, patch=0.8, batch=2, seed=3)


def test_walks_are_labelled_logs_of_the_loop(walks):
    names = sensors.channel_names()
    assert [w.walk_id for w in walks] == ["walk0000", "walk0001"]
    for w in walks:
        assert w.names == ("tile", "sand")
        assert w.X.shape == (150, len(names)) and w.foot_class.shape == (150, 6)
        np.testing.assert_allclose(np.diff(w.t), 1 / CFG.rate, rtol=1e-4)
        assert np.isfinite(w.X).all() and set(np.unique(w.foot_class)) <= {0, 1}
        gz = w.X[:, names.index("body_gyro_z")]
        assert np.abs(gz).max() > 0.1                                 # it turns toward its path
        tibia = w.X[:, [names.index(f"{leg}_tibia_vel") for leg in ("lf", "rm")]]
        assert tibia.std(0).min() > 0.05                              # and walks
    assert len({int(c) for w in walks for c in np.unique(w.foot_class)}) == 2     # both classes underfoot


def test_foot_labels_match_what_the_feet_sink(walks):
    # the label says sand where the feet sink as into sand (tens of mm), tile where they do not (a few)
    sk = np.concatenate([w.sinkage for w in walks])
    fc = np.concatenate([w.foot_class for w in walks])
    stance = sk > 1e-4
    tile, sand = np.median(sk[stance & (fc == 0)]), np.median(sk[stance & (fc == 1)])
    assert 0 < tile < 0.006 and sand > 3 * tile, (tile, sand)
    world, cm = practice.patch_world(["tile", "sand"], 3.0, 0.8, 1)
    assert (cm == np.asarray(world.classes)).all() and set(np.unique(cm)) == {0, 1}


def test_same_seed_same_walks(walks):
    again = practice.practice_walks(["tile", "sand"], CFG, walks=2, seconds=3.0, patch=0.8, batch=2, seed=3)
    for a, b in zip(walks, again):
        np.testing.assert_array_equal(a.X, b.X)
        np.testing.assert_array_equal(a.foot_class, b.foot_class)


def test_spec_drops_history_channels(walks):
    spec = practice.practice_spec(cspec.load_spec(None))
    runs = practice.body_runs(walks, 0.5) + practice.leg_runs(walks, 0, 0.5)
    kept = chain.choose_channels(spec, runs)
    assert "body_yaw" not in kept and not any(c.endswith("_temp") for c in kept) and "lf_foot_fz" in kept
    assert cspec.load_spec(None)["nodes"]["ChannelNameSelector"]["exclude"] == []      # a copy: the default unchanged


def test_bad_arguments():
    with pytest.raises(ValueError, match="walks"):
        practice.practice_walks(["tile"], CFG, walks=0, seconds=1.0)
    with pytest.raises(Exception, match="classes\\[0\\]"):
        practice.practice_walks(["nosuch"], CFG, walks=1, seconds=1.0)
