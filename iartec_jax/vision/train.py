"""Training the visual classifier on a folder of photographs in bounded memory (`iartec classify
visual train`): two streaming passes over the photos, one photo's pixels and one block of views
held at a time, so memory does not grow with the number of photographs and time grows linearly.

1. Vocabulary pass: `vocab_views` augmented views per photo; their descriptors are reservoir-
   sampled (spec.vocab_sample per grid scale, uniformly over the stream) and a bounded pool of
   views per class is kept (the other side of the boundary views).
2. k-means vocabularies of the samples.
3. Feature pass: per photo its `n_views` augmented views and `boundary` boundary views (a fresh
   view of the photo straddled with a pool view of another class, `views.straddle`); each block
   of views becomes feature rows (word histograms, colour and descriptor statistics) and the
   pixels are dropped.
4. C chosen by CV grouped by photo, the final SVM (`terrain.fit_features`).

Every photo's views come from a generator seeded by (seed, pass, the photo's position), so a
training run is reproducible. Views are RGB float32
in [0, 1]; sizes in pixels.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from iartec_jax.vision import terrain, views

#: the stages of `fit_photos`, in order (its progress callback receives (stage, name, done, total))
STAGES = ("vocabulary views", "vocabularies", "features", "choosing C", "final SVM")


class TrainInfo(NamedTuple):
    """What a streamed training saw: views used for the classifier (plain + boundary), plain views,
    photos, the training accuracy on the plain views, the views cut for the vocabulary, and why no
    reject option was fitted where one was asked for ("" otherwise)."""

    n_views: int
    n_plain: int
    n_photos: int
    training_accuracy: float
    n_vocab_views: int
    reject_note: str = ""


class Reservoir:
    """A uniform sample of at most `k` rows of a stream of row blocks (Vitter's algorithm R,
    vectorised per block), with its own generator."""

    def __init__(self, k: int, rng):
        self.k, self.rng, self.rows, self.seen = k, rng, None, 0

    def add(self, X) -> None:
        X = np.asarray(X)
        if self.rows is None:
            self.rows = np.empty((0,) + X.shape[1:], X.dtype)
        take = min(len(X), max(self.k - len(self.rows), 0))
        self.rows = np.concatenate([self.rows, X[:take]])
        idx = self.seen + take + np.arange(len(X) - take)            # stream positions of the rest
        self.seen += len(X)
        if take < len(X):
            j = (self.rng.random(len(idx)) * (idx + 1)).astype(np.int64)    # uniform in [0, idx]
            hit = j < self.k
            self.rows[j[hit]] = X[take:][hit]                       # later rows overwrite earlier ones


def _rng(seed: int, stage: int, i: int):
    return np.random.default_rng([seed, stage, i])


def vocabulary_pass(spec: terrain.VisualSpec, photos, classes, seed: int = 0, vocab_views: int = 2, pool: int = 12,
                    block: int = 64, progress=None):
    """Passes 1–2 of the module docstring: (vocabularies, per-class pools of views (Reservoir),
    number of views cut). `progress(i, n)` before each photo."""
    step = progress or (lambda *a: None)
    size = spec.size
    samples = [Reservoir(spec.vocab_sample, _rng(seed, 9, s)) for s in range(len(spec.scales))]
    pools = {c: Reservoir(pool, _rng(seed, 8, k)) for k, c in enumerate(classes)}
    n_vocab = 0
    for i, ph in enumerate(photos):
        step(i, len(photos))
        img, rng = ph.image, _rng(seed, 0, i)
        V = np.stack([views.random_view(img, size, rng) for _ in range(vocab_views)])
        for r, D in zip(samples, terrain.descriptors_of(spec, V, batch=block)):
            r.add(D.reshape(-1, D.shape[-1]))
        pools[ph.label].add(V)
        n_vocab += len(V)
    return terrain.vocabularies_of_samples(spec, [r.rows for r in samples], seed), pools, n_vocab


def feature_pass(spec: terrain.VisualSpec, vocabs, photos, classes, n_views: int, boundary: int = 0, pools=None,
                 seed: int = 0, block: int = 64, progress=None):
    """Pass 3 of the module docstring: (F (n, D) feature rows, y (n,) class indices in `classes`,
    groups (n,) the photo's position, plain (n,) False for boundary views) of each photo's
    `n_views` augmented views and `boundary` boundary views (with a view from `pools` of another
    class; none without pools). `progress(i, n)` before each photo."""
    step = progress or (lambda *a: None)
    cls = {c: k for k, c in enumerate(classes)}
    rows, meta, buf = [], [], []

    def flush():
        if buf:
            rows.append(terrain.features(spec, vocabs, np.concatenate(buf)))
            buf.clear()

    for i, ph in enumerate(photos):
        step(i, len(photos))
        img, rng = ph.image, _rng(seed, 1, i)
        V = [views.random_view(img, spec.size, rng) for _ in range(n_views)]
        others = [v for c, r in (pools or {}).items() if c != ph.label and r.rows is not None for v in r.rows]
        nb = boundary if others else 0
        for _ in range(nb):
            V.append(views.straddle(views.random_view(img, spec.size, rng), others[int(rng.integers(len(others)))], rng))
        buf.append(np.stack(V))
        meta += [(cls[ph.label], i, k < n_views) for k in range(len(V))]
        if sum(len(b) for b in buf) >= block:
            flush()
    flush()
    y, g, plain = (np.asarray(c) for c in zip(*meta))
    return np.concatenate(rows), y, g, plain.astype(bool)


def fit_photos(spec: terrain.VisualSpec, photos, classes, n_views: int, boundary: int = 0, seed: int = 0,
               vocab_views: int = 2, pool: int = 12, block: int = 64, progress=None, reject: float | None = None):
    """Train the visual classifier on photos (views.Photo, labels in `classes`) in bounded memory
    (see the module docstring). With `reject` = q, the model also carries a reject option
    (`classify.novelty` on the plain views' features, its threshold the q-quantile of
    out-of-photo scores; `vision.unknown`), or none where the photos cannot calibrate one (a class
    with a single photograph). Returns (VisualModel, TrainInfo). `progress(stage, name, done,
    total)`: per photo in the two passes, once as each later stage starts."""
    step = progress or (lambda *a: None)
    vocabs, pools, n_vocab = vocabulary_pass(spec, photos, classes, seed, vocab_views, pool, block,
                                             lambda i, n: step(0, STAGES[0], i, n))
    step(1, STAGES[1], 0, 1)
    F, y, g, plain = feature_pass(spec, vocabs, photos, classes, n_views, boundary, pools, seed, block,
                                  lambda i, n: step(2, STAGES[2], i, n))
    model = terrain.fit_features(spec, F, y, classes, vocabs, seed, g, lambda k, name: step(k, name, 0, 1))
    note = ""
    if reject is not None:
        from iartec_jax.classify import novelty

        try:
            model = dataclasses.replace(model, novelty=novelty.fit(F, y, g, reject, mask=plain))
        except ValueError as e:
            note = str(e)
    acc = float(np.mean(terrain.predict_features(model, F[plain]) == y[plain]))
    return model, TrainInfo(len(y), int(plain.sum()), len(photos), acc, n_vocab, note)
