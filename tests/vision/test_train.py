"""Streamed visual training (vision.train): the reservoir draws a uniform sample; a folder of
photographs trains with memory that does not grow with the number of photographs (measured with
tracemalloc: 4× the photos, about the same peak, while holding all views would take 4×), and the
streamed model separates the textures on photos it did not train on."""
import tracemalloc

import cv2
import numpy as np

from iartec_jax.vision import terrain, train, views

SPEC = terrain.VisualSpec(size=64, scales=(1.5,), n_features=(48,), words=(16,), C=(0.1,), kmeans_iter=10,
                          vocab_sample=2000)
CLASSES = ["grass", "sand", "tile"]


def _texture(c, rng, side=192):
    blur, tint = [(1.0, (0.3, 0.6, 0.2)), (4.0, (0.6, 0.55, 0.4)), (2.0, (0.5, 0.5, 0.5))][c]
    g = cv2.GaussianBlur(rng.random((side, side)).astype(np.float32), (0, 0), blur)
    g = (g - g.min()) / (g.max() - g.min())
    if c == 2:
        g = 0.5 * g + 0.5 * (np.sin(np.arange(side) / 3.0)[None, :] > 0)
    return (g[..., None] * np.array(tint) * 255).astype(np.uint8)


def _folder(root, per_class, seed=0):
    rng = np.random.default_rng(seed)
    for c, name in enumerate(CLASSES):
        (root / name).mkdir(parents=True)
        for k in range(per_class):
            cv2.imwrite(str(root / name / f"p{k}.png"), _texture(c, rng)[..., ::-1])
    return root


def test_reservoir_is_uniform():
    n, k, trials = 200, 20, 600
    counts = np.zeros(n)
    for t in range(trials):
        r = train.Reservoir(k, np.random.default_rng(t))
        for a in range(0, n, 7):                                     # blocks of 7 rows
            r.add(np.arange(a, min(a + 7, n))[:, None])
        assert r.rows.shape == (k, 1) and len(set(r.rows[:, 0])) == k
        counts[r.rows[:, 0]] += 1
    p = k / n
    sd = np.sqrt(trials * p * (1 - p))
    assert np.all(np.abs(counts - trials * p) < 5 * sd), counts     # every row drawn with probability k/n
    assert abs(counts[:n // 2].sum() - counts[n // 2:].sum()) < 0.1 * counts.sum()


def _peak(root):
    photos, classes = views.load_folder(root)
    tracemalloc.start()
    try:
        m, info = train.fit_photos(SPEC, photos, classes, n_views=10, boundary=2, seed=0, block=32, pool=4)
        return tracemalloc.get_traced_memory()[1], m, info
    finally:
        tracemalloc.stop()


def test_memory_does_not_grow_with_the_photos_and_the_model_generalises(tmp_path):
    _peak(_folder(tmp_path / "w", 1, seed=2))                       # first calls: compiles, caches
    small, _, _ = _peak(_folder(tmp_path / "a", 2))                # its pools (4 views per class) full
    big, m, info = _peak(_folder(tmp_path / "b", 8, seed=1))
    all_views = info.n_views * SPEC.size ** 2 * 3 * 4               # bytes the 24 photos' views take at once
    assert info.n_photos == 24 and info.n_views == 24 * 12 and info.n_plain == 240
    assert big < 1.25 * small, (small, big)
    assert big < 0.75 * all_views, (big, all_views)
    test, _ = views.load_folder(_folder(tmp_path / "t", 2, seed=5))
    V, lab, _ = views.make_views(test, 6, SPEC.size, seed=3)
    pred = terrain.predict(m, V)
    assert np.mean(pred == np.array([CLASSES.index(v) for v in lab])) >= 0.8
    assert info.training_accuracy >= 0.8
