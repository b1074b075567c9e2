"""Unknown terrain for the visual classifier: its reject option, measured as a robot meets a
material it was not trained on (`iartec classify visual novelty`).

The reject option is `classify.novelty`'s, on the visual features of views (word histograms,
colour, texture: whatever the pipeline fuses): per known class a mean, one pooled Ledoit–Wolf
covariance, a view's score its smallest Mahalanobis distance to a class mean, and a threshold at
the q-quantile of out-of-photo scores of known views (each photo-grouped fold scored by a density
fitted on the others). `vision.train.fit_photos(reject=q)` stores one with a model; its
vocabularies saw every training photo, so the out-of-photo scores of its threshold are slightly
smaller than a new photograph's (it rejects a little less than 1 − q of them).

`leave_class_out` is the honest measurement: each class in turn is left out of everything —
the vocabularies are rebuilt from the other classes' photos, so no visual word of the left-out
material exists — and every view is featurised with those vocabularies; then, per photo-grouped
fold of the known photos, the reject option is fitted on the other folds and judged on that
fold's views (false unknown) and on every view of the left-out class (true unknown). The
photographs are streamed once per class for the vocabulary and once for the features (one photo's
pixels and one block of views held at a time); the feature rows of all views are held.
"""
from __future__ import annotations

import numpy as np

from iartec_jax.classify import novelty
from iartec_jax.vision import terrain, train, views


def view_labels(photos, classes, n_views: int):
    """(y, groups) of `train.feature_pass`'s plain views of `photos`: each photo's class index in
    `classes` and its position, once per view."""
    y = np.repeat([classes.index(ph.label) for ph in photos], n_views)
    return y, np.repeat(np.arange(len(photos)), n_views)


def leave_class_out(spec: terrain.VisualSpec, photos, classes, n_views: int = 12, quantile: float = 0.95,
                    folds: int = 5, seed: int = 0, progress=None) -> dict:
    """Unknown-terrain detection of the visual classifier with each class of `classes` left out
    of the vocabularies, the density and the threshold in turn (see the module docstring), on
    `n_views` augmented views per photo (views.Photo). Returns `novelty.leave_class_out`'s dict:
    per class its true-unknown rate, the known classes' false-unknown rate, the AUROC, and their
    means. `progress(done, total)` after each photo of each pass. Needs ≥ 3 classes and, per
    known class, photographs in two folds."""
    if len(classes) < 3:
        raise ValueError(f"leaving a class out needs at least 3 classes, found {len(classes)}")
    if n_views < 1:
        raise ValueError(f"n_views must be ≥ 1 (got {n_views})")
    y, groups = view_labels(photos, classes, n_views)
    total = 2 * len(photos) * len(classes)
    done = [0]

    def tick(*_):
        done[0] += 1
        if progress:
            progress(done[0], total)

    def features_of(c):
        known = [ph for ph in photos if ph.label != classes[c]]
        vocabs, _, _ = train.vocabulary_pass(spec, known, classes, seed, progress=tick)
        for _ in range(len(photos) - len(known)):
            tick()
        F, y_c, g_c, _ = train.feature_pass(spec, vocabs, photos, classes, n_views, seed=seed, progress=tick)
        assert np.array_equal(y_c, y) and np.array_equal(g_c, groups)
        return F

    return novelty.leave_class_out(None, y, groups, classes, quantile, folds, seed, features_of=features_of)


def unknown_share(model: terrain.VisualModel, photos, progress=None) -> float:
    """The share of the tiles (of the model's window size) of `photos` that the model's reject
    option calls unknown terrain — photographs of a material the model may not know (their labels
    are not used). One photo's tiles are held at a time. `progress(i, n)` after each photo."""
    if model.novelty is None:
        raise ValueError("the model has no reject option (train it with one: `visual train --reject Q`)")
    flagged, n = 0, 0
    for i, ph in enumerate(photos):
        T = views.tiles(ph.image, model.spec.size)
        flagged += int(np.sum(np.asarray(novelty.is_unknown(model.novelty, terrain.features(model.spec, model.vocabs, T)))))
        n += len(T)
        if progress:
            progress(i + 1, len(photos))
    return flagged / max(n, 1)
