"""The visual reject option (vision.unknown, train.fit_photos(reject=…)): a material left out of
the vocabularies and the training is rejected while known ones mostly are not; the left-out
class's vocabularies are rebuilt without it; a stored reject option survives the model files and
`evaluate_photos` reports its unknown share; `iartec classify visual novelty` end to end."""
import json

import cv2
import numpy as np
import pytest

from iartec_jax.cli.main import main
from iartec_jax.vision import model, terrain, train, unknown, views
from tests.vision.test_train import SPEC, _texture

CLASSES = ["grass", "sand", "snow", "tile"]


def _snow(rng, side=192):
    """A fourth material unlike the three of test_train: bright, bluish, coarse and faint."""
    g = cv2.GaussianBlur(rng.random((side, side)).astype(np.float32), (0, 0), 8.0)
    g = 0.85 + 0.15 * (g - g.min()) / (g.max() - g.min())
    return (g[..., None] * np.array((0.85, 0.9, 1.0)) * 255).astype(np.uint8)


def _folder(root, per_class, seed=0):
    rng = np.random.default_rng(seed)
    for name in CLASSES:
        (root / name).mkdir(parents=True)
        for k in range(per_class):
            img = _snow(rng) if name == "snow" else _texture(["grass", "sand", "tile"].index(name), rng)
            cv2.imwrite(str(root / name / f"p{k}.png"), img[..., ::-1])
    return root


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    return views.load_folder(_folder(tmp_path_factory.mktemp("unk") / "data", 4))


def test_a_material_left_out_is_rejected_and_known_ones_are_not(photos):
    ph, classes = photos
    r = unknown.leave_class_out(SPEC, ph, classes, n_views=4, quantile=0.9, folds=2, seed=0)
    per = r["per_class"]
    assert set(per) == set(CLASSES) and all(v["n_windows"] == 16 for v in per.values())
    # every left-out class scores above the known ones more often than not (0.5 = chance) …
    assert all(v["auroc"] > 0.6 for v in per.values()), per
    # … the one unlike the rest far more, and half of its views are rejected at the threshold that
    # rejects few known views of unseen photographs (grass and sand, blurred noise of near tints,
    # are mistaken for each other: measured 0.0–0.3 of their views rejected, AUROC 0.68–0.96)
    assert per["snow"]["auroc"] > 0.95 and per["snow"]["true_unknown"] > 0.4, per
    assert r["mean_false_unknown"] < 0.2, r


def test_the_left_out_class_has_no_words_in_the_vocabularies(photos):
    ph, classes = photos
    known = [p for p in ph if p.label != "snow"]
    vocabs, _, _ = train.vocabulary_pass(SPEC, known, classes, seed=0)
    with_all, _, _ = train.vocabulary_pass(SPEC, ph, classes, seed=0)
    F_known, y, g, plain = train.feature_pass(SPEC, vocabs, ph, classes, 3, seed=0)
    F_all, *_ = train.feature_pass(SPEC, with_all, ph, classes, 3, seed=0)
    assert plain.all() and np.array_equal(y, unknown.view_labels(ph, classes, 3)[0])
    assert np.array_equal(g, np.repeat(np.arange(len(ph)), 3))
    assert not np.allclose(F_known, F_all)                   # the vocabularies differ …
    # … and views of the left-out material fall on words of the others: nearer to them than to the
    # words a vocabulary with it learned
    V = views.make_views([p for p in ph if p.label == "snow"], 2, SPEC.size, seed=1)[0]
    D = terrain.descriptors_of(SPEC, V)[0].reshape(-1, 64)
    near = lambda C: np.min(((D[:, None, :] - np.asarray(C)[None]) ** 2).sum(-1), 1).mean()   # noqa: E731
    assert near(vocabs[0]) > near(with_all[0])


def test_a_stored_reject_option_round_trips_and_flags_a_new_material(photos, tmp_path):
    ph, classes = photos
    known = [p for p in ph if p.label != "snow"]
    m, info = train.fit_photos(SPEC, known, [c for c in classes if c != "snow"], n_views=6, seed=0, reject=0.9)
    assert m.novelty is not None and info.reject_note == "" and m.novelty.quantile == 0.9
    model.save(m, tmp_path / "vm")
    back = model.load(tmp_path / "vm")
    assert back.novelty.threshold == m.novelty.threshold
    np.testing.assert_array_equal(np.asarray(back.novelty.density.precision), np.asarray(m.novelty.density.precision))
    new = views.load_folder(_folder(tmp_path / "new", 2, seed=7))[0]
    known_new = terrain.evaluate_photos(back, [p for p in new if p.label != "snow"])
    snow = [views.Photo("grass", p.path) for p in new if p.label == "snow"]   # a label the model knows
    # tiles of a material the model never saw are flagged; of new photographs of known ones far fewer
    # (measured 0.54 here, trained on 4 photographs per class: few photographs make every new one
    # look new, see vision.unknown)
    unk_snow = terrain.evaluate_photos(back, snow)["unknown_share"]
    assert unk_snow > 0.9 and known_new["unknown_share"] < unk_snow - 0.3, (unk_snow, known_new["unknown_share"])
    # one photograph per class cannot calibrate a threshold: trained without one, and told why
    single = [next(p for p in known if p.label == c) for c in ("grass", "sand")]
    m1, info1 = train.fit_photos(SPEC, single, ["grass", "sand"], n_views=4, seed=0, reject=0.9)
    assert m1.novelty is None and "two folds" in info1.reject_note
    assert "unknown_share" not in terrain.evaluate_photos(m1, single)


def test_visual_novelty_cli(photos, tmp_path, capsys):
    data = _folder(tmp_path / "d", 4)          # 4 photos per class: 2 to calibrate on in each of 2 folds
    argv = ["classify", "visual", "novelty", str(data), "--views", "2", "--size", "96", "--folds", "2", "--pipeline", "thesis"]
    assert main([*argv, "--quantile", "1.5"]) == 2
    assert "--quantile must be within (0, 1)" in capsys.readouterr().err
    assert main([*argv, "--views", "0"]) == 2
    assert "--views must be ≥ 1" in capsys.readouterr().err
    two = tmp_path / "two"
    for c in ("grass", "sand"):
        (two / c).mkdir(parents=True)
        cv2.imwrite(str(two / c / "p.png"), np.full((80, 80, 3), 100, np.uint8))
    assert main(["classify", "visual", "novelty", str(two)]) == 2
    assert "at least 3 class folders" in capsys.readouterr().err
    assert main([*argv, "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    s = json.loads(out[-1])
    assert set(s["per_class"]) == set(CLASSES) and s["n_photos"] == 16 and s["n_views"] == 32 and s["pipeline"] == "thesis"
    assert 0.0 <= s["mean_false_unknown"] <= 1.0 and any(line.startswith("mean") for line in out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "two"]          # nothing written
