"""Per-foot classification of felt cells: each cell labelled from the legs that touched it, so two
cells felt at the same time by different feet on different ground get different classes (which a
whole-body classifier cannot give); windows centred on each stance; model files round trip; bad
model folders are one error naming the file."""
import numpy as np
import pytest

from iartec_jax.classify import chain, datasets, model as cmodel, spec as cspec
from iartec_jax.mission import feet, practice
from iartec_jax.sim import sensors
from iartec_jax.sim.crex import LEG_NAMES

RATE = 50.0
NAMES = sensors.channel_names()


def _signal(rng, n, cls):
    """(n,) a leg channel on ground `cls`: 'soft' a slow sway, 'hard' a fast jitter of larger size."""
    t = np.arange(n) / RATE
    if cls == "soft":
        return np.sin(2 * np.pi * 1.0 * t + rng.uniform(0, 6)) + 0.3 * rng.normal(size=n)
    if cls == "new":                                  # a ground no model was trained on: a large slow heave
        return 8.0 + 6.0 * np.sin(2 * np.pi * 0.3 * t + rng.uniform(0, 6)) + 0.3 * rng.normal(size=n)
    return 2.5 * np.sin(2 * np.pi * 9.0 * t + rng.uniform(0, 6)) + 0.3 * rng.normal(size=n)


def _log(rng, n, ground_of_leg):
    """(t, X (n, 215)): each leg's channels carry its ground's signal, history channels drift."""
    X = 0.1 * rng.normal(size=(n, len(NAMES)))
    for j, leg in enumerate(LEG_NAMES):
        for c, name in enumerate(NAMES):
            if name.startswith(f"{leg}_"):
                X[:, c] += _signal(rng, n, ground_of_leg[j])
    X[:, NAMES.index("body_yaw")] = np.linspace(-3, 3, n)
    return np.arange(n) / RATE, X


def _walk(rng, i, n, ground_of_leg):
    t, X = _log(rng, n, ground_of_leg)
    fc = np.tile([CLASSES.index(g) for g in ground_of_leg], (n, 1))
    return practice.PracticeWalk(f"walk{i:04d}", t, X, fc, tuple(CLASSES))


CLASSES = ["hard", "soft"]


@pytest.fixture(scope="module")
def fm():
    rng = np.random.default_rng(0)
    walks = [_walk(rng, i, 300, [c] * 6) for i, c in enumerate(["soft", "hard"] * 3)]
    walks.append(_walk(rng, 6, 300, ["soft"] * 3 + ["hard"] * 3))      # along an edge: each leg labelled by its own foot
    spec = cspec.load_spec(None)
    spec["nodes"]["SVM"]["C"] = [0.1]
    spec["nodes"]["CrossValidationSplitter"]["inner_splits"] = 2
    spec["nodes"]["CrossValidationSplitter"]["splits"] = 3
    model, cv = feet.fit(spec, walks, CLASSES, cross_validate=True)
    assert set(cv) == set(LEG_NAMES) and all(c["window_accuracy"] > 0.9 for c in cv.values())
    return model


def test_leg_and_body_runs_cut_where_the_feet_stay_on_one_class():
    rng = np.random.default_rng(5)
    w = _walk(rng, 0, 200, ["soft"] * 6)
    w.foot_class[120:, 0] = 0                                          # foot 0 steps onto hard ground at 2.4 s
    lr = practice.leg_runs([w], 0, 1.0)
    assert [(r.label, len(r.t)) for r in lr] == [("soft", 120), ("hard", 80)]
    assert [r.run_id.split(":")[0] for r in lr] == ["walk0000"] * 2
    assert [(r.label, len(r.t)) for r in practice.body_runs([w], 1.0)] == [("soft", 120)]   # then mixed
    assert [len(r.t) for r in practice.leg_runs([w], 0, 2.0)] == [120]          # 1.6 s on hard: too short
    folds = practice.walk_folds(lr + practice.leg_runs([_walk(rng, 1, 200, ["hard"] * 6)], 0, 1.0), 2)
    assert sorted(len(te) for _, te in folds) == [1, 2]                 # walk 0's two stretches stay together


def test_each_leg_model_uses_only_its_own_channels_and_no_history(fm):
    assert fm.classes == CLASSES
    for leg, m in zip(LEG_NAMES, fm.legs):
        assert m.channels and all(c.startswith(f"{leg}_") for c in m.channels)
        assert not any(c.endswith("_temp") for c in m.channels)
        assert m.spec["source"]["window"] == feet.WINDOW
    assert "body_yaw" in practice.HISTORY_CHANNELS


def test_cells_felt_by_different_feet_get_their_own_ground(fm):
    rng = np.random.default_rng(1)
    # left feet on soft ground, right feet on hard ground, at the same time
    t, X = _log(rng, 400, ["soft"] * 3 + ["hard"] * 3)
    log = dict(t=t, channels=X)
    left = [(s, f) for s in range(100, 130) for f in (0, 1)] + [(s, 0) for s in range(200, 225)]
    right = [(s, f) for s in range(100, 130) for f in (3, 5)]
    both = [(s, 2) for s in range(150, 170)] + [(s, 4) for s in range(150, 170)]
    (kl, cl), (kr, cr), (kb, cb) = feet.classify_cells(fm, log, [left, right, both])
    assert fm.classes[kl] == "soft" and fm.classes[kr] == "hard"
    assert cl > 0.8 and cr > 0.8                                  # separable: confident
    assert 0.0 < cb < 0.9                                         # a cell felt by one soft and one hard foot: split
    # a whole-body view of the same span hears both grounds: it cannot give the two cells two classes
    # (the same window for both); the per-foot labels differ
    assert kl != kr


def test_no_window_no_label(fm):
    t, X = _log(np.random.default_rng(2), 30, ["soft"] * 6)          # shorter than one window (50 samples)
    assert feet.classify_cells(fm, dict(t=t, channels=X), [[(5, 0)], []]) == [(-1, 0.0), (-1, 0.0)]


def test_stance_windows_are_centred_and_inside_the_log():
    touches = [(s, 0) for s in range(10, 20)] + [(s, 0) for s in range(40, 50)] + [(1, 3), (2, 3), (98, 4)]
    w = feet.stance_windows(touches, 100, 20)
    assert w == [(0, 5), (0, 35), (3, 0), (4, 80)]               # stances centred at 15 and 45; clipped at both ends
    assert feet.stance_windows(touches, 10, 20) == []


def test_model_folder_round_trip_and_errors(fm, tmp_path):
    feet.save(fm, tmp_path / "f", dict(note="test"))
    back = feet.load(tmp_path / "f")
    rng = np.random.default_rng(3)
    t, X = _log(rng, 60, ["hard"] * 6)
    run = datasets.Run("hard", "r", ["r.csv"], t, X, NAMES)
    for a, b in zip(fm.legs, back.legs):
        da = chain.decision(a, chain.extract(a.spec, [run], a.classes, channels=a.channels, rate=a.rate).F)
        db = chain.decision(b, chain.extract(b.spec, [run], b.classes, channels=b.channels, rate=b.rate).F)
        np.testing.assert_allclose(da, db, rtol=1e-6)
    (tmp_path / "f" / "rm.json").unlink()
    with pytest.raises(cmodel.ModelError, match="rm.json"):
        feet.load(tmp_path / "f")
    feet.save(fm, tmp_path / "g")
    for ext in (".npz", ".json"):                                  # lf's files where rf's should be
        (tmp_path / "g" / f"rf{ext}").write_bytes((tmp_path / "g" / f"lf{ext}").read_bytes())
    with pytest.raises(cmodel.ModelError, match="rf.json.*not the rf leg"):
        feet.load(tmp_path / "g")


def test_reject_option_marks_cells_of_ground_no_leg_was_trained_on(tmp_path):
    rng = np.random.default_rng(4)
    walks = [_walk(rng, i, 300, [c] * 6) for i, c in enumerate(["soft", "hard"] * 4)]
    spec = cspec.load_spec(None)
    spec["nodes"]["SVM"]["C"] = [0.1]
    spec["nodes"]["CrossValidationSplitter"]["inner_splits"] = 2
    spec["nodes"]["CrossValidationSplitter"]["splits"] = 4
    fm, _ = feet.fit(spec, walks, CLASSES, cross_validate=False, reject=0.9)
    assert all(m.novelty is not None and m.novelty.quantile == 0.9 for m in fm.legs)
    feet.save(fm, tmp_path / "f")
    back = feet.load(tmp_path / "f")                               # the reject option travels with the files
    # left feet on new ground, right feet on hard ground, at the same time
    t, X = _log(rng, 400, ["new"] * 3 + ["hard"] * 3)
    left = [(s, f) for s in range(100, 130) for f in (0, 1)]
    right = [(s, f) for s in range(100, 130) for f in (3, 5)]
    for m in (fm, back):
        (_, _, ul), (kr, _, ur) = feet.classify_cells(m, dict(t=t, channels=X), [left, right], with_unknown=True)
        assert ul and not ur and m.classes[kr] == "hard"
    # without with_unknown the pairs of before; a leg model without a reject option never says unknown
    assert len(feet.classify_cells(fm, dict(t=t, channels=X), [left])[0]) == 2
    plain = feet.FeetModel(tuple(m.__class__(**{**m.__dict__, "novelty": None}) for m in fm.legs))
    assert feet.classify_cells(plain, dict(t=t, channels=X), [left], with_unknown=True)[0][2] is False
    assert feet.classify_cells(fm, dict(t=t[:30], channels=X[:30]), [[(5, 0)]], with_unknown=True) == [(-1, 0.0, False)]


def test_class_share_is_the_softmax_or_the_vote():
    from types import SimpleNamespace

    from iartec_jax.mission import local

    ovr = SimpleNamespace(classes=["a", "b", "c"], estimator=SimpleNamespace(multi_class="ovr"))
    d = np.array([0.2, 1.5, -1.0])
    np.testing.assert_allclose(local.class_share(ovr, d), np.exp(d) / np.exp(d).sum(), rtol=1e-12)
    ovo = SimpleNamespace(classes=["a", "b", "c"], estimator=SimpleNamespace(multi_class="ovo"))
    # pairs (a, b), (a, c), (b, c): b beats a, c beats a, b beats c → b
    np.testing.assert_array_equal(local.class_share(ovo, np.array([-1.0, -1.0, 0.5])), [0, 1, 0])
