"""Visual terrain classification on synthetic textures: the pipelines learn to tell them apart
from augmented views; features have the documented layout."""
import json

import cv2
import numpy as np
import pytest

from iartec_jax.vision import terrain, texture, views


def photos():
    rng = np.random.default_rng(0)
    out = []
    for c, (blur, tint) in enumerate([(1.0, (0.3, 0.6, 0.2)), (4.0, (0.6, 0.55, 0.4)), (2.0, (0.5, 0.5, 0.5))]):
        for k in range(2):
            g = cv2.GaussianBlur(rng.random((256, 256)).astype(np.float32), (0, 0), blur)
            g = (g - g.min()) / (g.max() - g.min())
            if c == 2:                                                   # stripes: oriented texture
                g = 0.5 * g + 0.5 * (np.sin(np.arange(256) / 3.0)[None, :] > 0)
            out.append(views.Photo(["grass", "sand", "tile"][c], f"p{c}{k}", (g[..., None] * np.array(tint)).astype(np.float32)))
    return out


@pytest.fixture(scope="module")
def data():
    V, lab, src = views.make_views(photos(), 12, 96, seed=1, perspective=0.2)
    y = np.array([["grass", "sand", "tile"].index(v) for v in lab])
    return V, y, src


@pytest.mark.parametrize("spec", [terrain.VisualSpec(scales=(1.5,), n_features=(64,), words=(20,), C=(0.1,)),
                                  terrain.VisualSpec.textured(scales=(1.5,), n_features=(64,), words=(20,), C=(0.1,)),
                                  terrain.VisualSpec.thesis(n_features=(64,), words=(20,), scales=(1.5,), C=(0.1, 1.0))])
def test_pipelines_separate_synthetic_textures(data, spec):
    V, y, src = data
    tr = src % 2 == 0                                                   # leave the second photo of each class out
    m = terrain.fit(spec, V[tr], y[tr], ["grass", "sand", "tile"], groups=src[tr])
    acc = np.mean(terrain.predict(m, V[~tr]) == y[~tr])
    assert acc >= 0.8
    F = terrain.features(spec, m.vocabs, V[:3])
    n = (sum(spec.words) + (22 if spec.colour else 0) + (128 * len(spec.scales) if spec.stats else 0)
         + (texture.n_features() if spec.texture else 0))
    assert F.shape == (3, n) and np.all(np.isfinite(F))
    if not spec.hellinger:
        np.testing.assert_allclose(F[:, :20].sum(1), 1.0, atol=1e-5)     # L1 word histograms


def test_colour_features_follow_the_colour():
    a = np.zeros((1, 32, 32, 3), np.float32) + [0.2, 0.6, 0.2]
    b = np.zeros((1, 32, 32, 3), np.float32) + [0.6, 0.5, 0.3]
    fa, fb = terrain.colour_features(a)[0], terrain.colour_features(b)[0]
    assert fa[2] < fb[2]                                                 # a* (green–red) mean
    assert fa[1] == pytest.approx(0, abs=1e-6)                           # flat image: no spread


def test_model_files_round_trip(data, tmp_path):
    from iartec_jax.vision import model

    V, y, src = data
    spec = terrain.VisualSpec.textured(scales=(1.5,), n_features=(64,), words=(16,), C=(0.1,))
    m = terrain.fit(spec, V, y, ["grass", "sand", "tile"])
    npz, js = model.save(m, tmp_path / "vm")
    m2 = model.load(npz)
    assert m2.spec == spec and m2.classes == m.classes
    np.testing.assert_array_equal(terrain.predict(m2, V[:10]), terrain.predict(m, V[:10]))
    # a file written before the texture block (its spec has no `texture`) reads as a model without it
    old = terrain.VisualSpec(scales=(1.5,), n_features=(64,), words=(16,), C=(0.1,), stats=True, texture=False)
    m_old = terrain.fit(old, V, y, ["grass", "sand", "tile"])
    npz_o, js_o = model.save(m_old, tmp_path / "old")
    meta = json.loads(js_o.read_text())
    del meta["spec"]["texture"]
    js_o.write_text(json.dumps(meta))
    m3 = model.load(npz_o)
    assert m3.spec == old
    np.testing.assert_array_equal(terrain.predict(m3, V[:10]), terrain.predict(m_old, V[:10]))
    js.write_text('{"format": "iartec-proprio-model/1"}')
    with pytest.raises(model.ModelError, match="not a visual model"):
        model.load(js)


def test_mixed_terrain_segmentation_on_a_mosaic(data):
    from iartec_jax.vision import segment

    V, y, src = data
    classes = ["grass", "sand", "tile"]
    spec = terrain.VisualSpec(size=96, scales=(1.5,), n_features=(64,), words=(20,), C=(0.1,))
    m = terrain.fit(spec, V, y, classes)
    img, mask = segment.mosaic(photos(), classes, (192, 192), n_regions=3, seed=2, view_size=96)
    assert set(np.unique(mask)) <= {0, 1, 2} and img.shape == (192, 192, 3)
    labels, votes = segment.segment(m, img, stride=24)
    assert labels.shape == (192, 192) and votes.shape == (192, 192, 3)
    s = segment.scores(labels, mask, 3, classes)
    assert s["accuracy"] >= 0.7 and s["n_pixels"] == 192 * 192
    mask2 = mask.copy()
    mask2[:10] = 255                                                     # unlabelled pixels are ignored
    assert segment.scores(labels, mask2, 3)["n_pixels"] == 192 * 182
    with pytest.raises(ValueError, match="class index 7"):
        segment.scores(labels, np.full_like(mask, 7), 3)
