"""Homogeneous visual terrain classification (thesis §6.5–6.6, §8.4): U-SURF words on a grid, a
k-means++ vocabulary, word histograms, the linear SVM shared with the proprioceptive classifier.

Three pipelines, all selectable:
- "thesis": one grid scale (250 features), 150 words, L1 word histograms, linear SVM;
- "fused" (default): words at two grid scales with the Hellinger map (√h, for which a linear SVM
  acts as a Hellinger kernel), plus colour statistics (CIE Lab means and spreads, a 4 × 4 a–b
  chroma histogram) and the mean and spread of the descriptors — where the thesis pipeline falls
  short on real ground photographs;
- "texture": "fused" with the spectral texture of `vision.texture` (log-Gabor energy shares per
  scale and their orientation harmonics) in place of the descriptor statistics. It carries better
  to photographs of materials the model has not seen, and worse to windows that straddle two
  terrains (measured in the README, visual classifier), so it is an option, not the default.
Views are RGB float32 (N, H, W, 3) in [0, 1]; everything numeric is JAX except the colour
conversion (OpenCV).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.classify import nodes, svm
from iartec_jax.batching import in_chunks
from iartec_jax.vision import bow, surf, texture

LUMA = np.array([0.299, 0.587, 0.114], np.float32)


@dataclass(frozen=True)
class VisualSpec:
    """Pipeline settings: view size [px], per grid scale s [px] the number of features and words,
    k-means iterations, descriptors sampled for the vocabulary, SVM C values (grid-searched when
    several), and whether colour, descriptor statistics and spectral texture are fused in (a model
    file without `texture` predates it: read as False)."""

    pipeline: str = "fused"
    size: int = 448
    scales: tuple = (2.0, 4.0)
    n_features: tuple = (250, 150)
    words: tuple = (150, 100)
    kmeans_iter: int = 50
    vocab_sample: int = 20000
    C: tuple = (0.01, 0.1, 1.0)
    colour: bool = True
    stats: bool = True
    hellinger: bool = True
    texture: bool = False

    @staticmethod
    def thesis(**kw) -> "VisualSpec":
        """The thesis pipeline: 250 U-SURF features at one scale, 150 words, L1 histograms."""
        base = dict(pipeline="thesis", scales=(2.0,), n_features=(250,), words=(150,), colour=False, stats=False,
                    hellinger=False, texture=False)
        return VisualSpec(**(base | kw))

    @staticmethod
    def textured(**kw) -> "VisualSpec":
        """The "texture" pipeline: "fused" with the spectral texture instead of the descriptor
        statistics."""
        return VisualSpec(**(dict(pipeline="texture", stats=False, texture=True) | kw))

    @staticmethod
    def named(pipeline: str, **kw) -> "VisualSpec":
        """The spec of a pipeline by name ("fused", the default; "thesis"; "texture"), with the
        fields `kw` changed."""
        make = {"fused": VisualSpec, "thesis": VisualSpec.thesis, "texture": VisualSpec.textured}
        if pipeline not in make:
            raise ValueError(f"unknown visual pipeline {pipeline!r} (known: {', '.join(make)})")
        return make[pipeline](**kw)


def colour_features(views) -> np.ndarray:
    """Colour statistics (N, 22): Lab L/a/b means and standard deviations (scaled to about unit
    range) and the square-rooted 4 × 4 histogram of the (a, b) chroma."""
    import cv2

    out = []
    for v in np.asarray(views, np.float32):
        lab = cv2.cvtColor(v, cv2.COLOR_RGB2Lab)
        L, a, b = lab[..., 0] / 100, lab[..., 1] / 128, lab[..., 2] / 128
        h, _, _ = np.histogram2d(a.ravel(), b.ravel(), bins=4, range=[[-0.3, 0.3], [-0.3, 0.5]])
        out.append(np.r_[L.mean(), L.std(), a.mean(), a.std(), b.mean(), b.std(), np.sqrt(h.ravel() / max(h.sum(), 1))])
    return np.asarray(out, np.float32).reshape(-1, 22)


def grey(views) -> np.ndarray:
    v = np.asarray(views, np.float32)
    return v @ LUMA if v.ndim == 4 else v


@functools.lru_cache(maxsize=32)
def _descriptor_fn(H: int, W: int, n: int, s: float):
    """Jitted U-SURF of a batch of (H, W) grey images at n grid keypoints of scale s (cached, so
    every call with the same image size reuses one compile)."""
    kp = surf.grid_keypoints((H, W), n, s)
    return jax.jit(lambda x: surf.descriptors(x, kp, s))


def descriptors_of(spec: VisualSpec, views, batch: int = 64) -> list[np.ndarray]:
    """Per grid scale, descriptors (N, K_s, 64) of the views."""
    g = grey(views)
    H, W = g.shape[1:3]
    b = min(batch, 1 << max(len(g) - 1, 0).bit_length())          # few distinct chunk sizes: few compiles
    return [in_chunks(_descriptor_fn(H, W, int(n), float(s)), g, b) for s, n in zip(spec.scales, spec.n_features)]


def vocabularies(spec: VisualSpec, descs, seed: int = 0) -> list[np.ndarray]:
    """One k-means++ / k-means vocabulary (k, 64) per scale from training descriptors: up to
    spec.vocab_sample of them drawn at random per scale."""
    rng = np.random.default_rng(seed)
    samples = []
    for D in descs:
        flat = D.reshape(-1, D.shape[-1])
        samples.append(flat[rng.choice(len(flat), min(spec.vocab_sample, len(flat)), replace=False)])
    return vocabularies_of_samples(spec, samples, seed)


def vocabularies_of_samples(spec: VisualSpec, samples, seed: int = 0) -> list[np.ndarray]:
    """k-means++ / k-means vocabularies (k, 64), one per scale, of descriptor samples (n_s, 64)."""
    out = []
    for S, k in zip(samples, spec.words):
        if len(S) < k:
            raise ValueError(f"{len(S)} training descriptors are fewer than the {k} words asked for")
        out.append(np.asarray(bow.kmeans(jax.random.PRNGKey(seed), S, k, spec.kmeans_iter).centres))
    return out


def features(spec: VisualSpec, vocabs, views, descs=None) -> np.ndarray:
    """Feature matrix (N, F) of views: word histograms per scale (√ when hellinger), then colour,
    descriptor statistics and spectral texture as the spec asks."""
    descs = descriptors_of(spec, views) if descs is None else descs
    parts = []
    for D, C in zip(descs, vocabs):
        w = jax.vmap(lambda d: bow.assign(jnp.asarray(C), d))(jnp.asarray(D))
        h = np.asarray(bow.histograms(w, C.shape[0]))
        parts.append(np.sqrt(h) if spec.hellinger else h)
    if spec.colour:
        parts.append(colour_features(views))
    if spec.stats:
        parts += [np.c_[D.mean(1), D.std(1)] for D in descs]
    if spec.texture:
        parts.append(texture.texture_features(grey(views)))
    return np.concatenate(parts, 1).astype(np.float32)


@dataclass
class VisualModel:
    """A trained visual classifier: spec, class names, vocabularies, normalisation, linear SVM, and
    optionally a reject option for unknown terrain (`vision.unknown`)."""

    spec: VisualSpec
    classes: list
    vocabs: list
    norm: nodes.Normalization
    estimator: svm.LinearSVM
    params: dict = field(default_factory=dict)
    novelty: object = None                  # the reject option (classify.novelty.Novelty) or None


#: the stages of `fit`, in order (its progress callback receives each name as it starts)
FIT_STAGES = ("descriptors", "vocabularies", "features", "choosing C", "final SVM")


def fit(spec: VisualSpec, views, labels, classes, seed: int = 0, groups=None, progress=None, descs=None) -> VisualModel:
    """Train on views (N, H, W, 3) with class indices `labels` (N,). Several C values are chosen by
    3-fold CV over `groups` (e.g. source photo; default: every view its own group). `progress`:
    called with (stage index, stage name) as each of FIT_STAGES starts. `descs`: the views'
    `descriptors_of`, where the caller has them already. Holds all views: a folder of photographs
    trains in bounded memory through `vision.train.fit_photos`."""
    step = progress or (lambda i, name: None)
    y = np.asarray(labels)
    step(0, FIT_STAGES[0])
    descs = descriptors_of(spec, views) if descs is None else descs
    step(1, FIT_STAGES[1])
    vocabs = vocabularies(spec, descs, seed)
    step(2, FIT_STAGES[2])
    F = features(spec, vocabs, views, descs)
    return fit_features(spec, F, y, classes, vocabs, seed, groups, step)


def fit_features(spec: VisualSpec, F, y, classes, vocabs, seed: int = 0, groups=None, step=None) -> VisualModel:
    """The classifier's last stages on a feature matrix F (N, F) of `features`: C chosen by 3-fold
    CV over `groups` when the spec gives several, then the normalisation and the final SVM."""
    from iartec_jax.classify import validate

    step = step or (lambda i, name: None)
    y = np.asarray(y)
    best = {"C": spec.C[0]}
    if len(spec.C) > 1:
        step(3, FIT_STAGES[3])
        g = np.arange(len(y)) if groups is None else np.asarray(groups)

        def score(p, tr, te):
            n = nodes.fit_normalization(F[tr])
            m = svm.LinearSVM(C=p["C"]).fit(np.asarray(nodes.normalize(n, F[tr])), y[tr])
            return float(np.mean(m.predict(np.asarray(nodes.normalize(n, F[te]))) == y[te]))

        best, _ = validate.grid_search(score, y, g, {"C": list(spec.C)}, 3, seed)
    step(4, FIT_STAGES[4])
    norm = nodes.fit_normalization(F)
    est = svm.LinearSVM(C=best["C"]).fit(np.asarray(nodes.normalize(norm, F)), y)
    return VisualModel(spec, list(classes), vocabs, norm, est, best)


def predict_features(model: VisualModel, F) -> np.ndarray:
    """Class indices (N,) of a feature matrix of `features`."""
    return np.asarray(model.estimator.predict(np.asarray(nodes.normalize(model.norm, F))))


def predict(model: VisualModel, views) -> np.ndarray:
    """Class indices (N,) of views."""
    return predict_features(model, features(model.spec, model.vocabs, views))


def evaluate_photos(model: VisualModel, photos, progress=None) -> dict:
    """Classify every photo (views.Photo with a label the model knows) cut into tiles of the
    model's window size; returns validate.metrics of the tiles plus n_tiles, n_images,
    ms_per_tile (classification time only), and with a reject option unknown_share and
    unknown_share_per_class (the share of tiles it calls unknown terrain, all and per class).
    `progress(i, n)` after each photo. One photo's tiles are held at a time."""
    import time

    from iartec_jax.classify import novelty, validate
    from iartec_jax.vision import views

    y, pred, unknown, t_cls, n_tiles = [], [], [], 0.0, 0
    for i, ph in enumerate(photos):
        T = views.tiles(ph.image, model.spec.size)
        t0 = time.perf_counter()
        F = features(model.spec, model.vocabs, T)
        pred += list(predict_features(model, F))
        t_cls += time.perf_counter() - t0
        if model.novelty is not None:
            unknown += list(np.asarray(novelty.is_unknown(model.novelty, F)))
        n_tiles += len(T)
        y += [model.classes.index(ph.label)] * len(T)
        if progress:
            progress(i + 1, len(photos))
    met = validate.metrics(np.array(y), np.array(pred), len(model.classes), model.classes)
    met.update(n_tiles=n_tiles, n_images=len(photos), ms_per_tile=1e3 * t_cls / max(n_tiles, 1))
    if model.novelty is not None:
        unknown, y = np.asarray(unknown, bool), np.asarray(y)
        met["unknown_share"] = float(np.mean(unknown)) if n_tiles else 0.0
        met["unknown_share_per_class"] = {c: float(np.mean(unknown[y == k])) if np.any(y == k) else None
                                          for k, c in enumerate(model.classes)}
    return met
