"""Novelty — "unknown terrain" — for the proprioceptive chain: a density model of the known
classes' window features and a reject threshold calibrated on runs the model has not seen.

Model (on the chain's features, z-scored with the training windows' mean and deviation): per
known class k its mean μ_k, and one pooled within-class covariance Σ shrunk towards a multiple of
the identity by the Ledoit–Wolf (2004) optimal weight, so that it stays well conditioned with
fewer windows than features. A window's novelty score is its smallest squared Mahalanobis
distance to a class mean,

    s(x) = min_k (x − μ_k)ᵀ Σ⁻¹ (x − μ_k)      [dimensionless],

and a window is *unknown* when s(x) exceeds the threshold. The threshold is the q-quantile
(default 0.95) of out-of-run scores of known windows — each run-grouped fold's windows scored by
a model fitted on the other folds — so that about 1 − q of the known-class windows of a new run
are rejected. (Scores of the training windows themselves are smaller: a threshold taken from them
rejects far more than 1 − q of new runs' windows.)

`leave_class_out` measures the reject option as a robot meets a new terrain: each class in turn is
left out of training; the model is fitted on the other classes' runs of each run-grouped fold and
judged on that fold's held-out known runs (false unknown: known windows rejected) and on every
window of the left-out class (true unknown: its windows rejected).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.classify import nodes, validate


class Density(NamedTuple):
    """Class means (K, D) and the shared precision Σ⁻¹ (D, D) of z-scored features, the z-scoring
    (`nodes.Normalization`), which classes had training windows (K,) (the others never match), and
    the Ledoit–Wolf shrinkage weight used, in [0, 1]."""

    norm: nodes.Normalization
    means: jax.Array
    present: jax.Array
    precision: jax.Array
    shrinkage: jax.Array


class Novelty(NamedTuple):
    """A fitted reject option: the density of the known classes, the score threshold, and the
    quantile q of out-of-run known scores it was taken at."""

    density: Density
    threshold: float
    quantile: float


def ledoit_wolf(X, w=None):
    """Shrunk covariance of rows X (n, D) taken as centred, with optional row weights w (n,) ≥ 0:
    (1 − s)·S + s·m·I with S = Σ w_i x_i x_iᵀ / Σ w_i, m = tr(S)/D and the Ledoit–Wolf weight
    s = min(b², d²)/d², d² = ‖S − mI‖²_F/D, b² = (Σ w_i ‖x_i‖⁴/Σ w_i − ‖S‖²_F)/(Σ w_i · D) (the
    estimated error of S). Returns (covariance, s)."""
    X = jnp.asarray(X)
    D = X.shape[1]
    w = jnp.ones(X.shape[0], X.dtype) if w is None else jnp.asarray(w, X.dtype)
    n = jnp.sum(w)
    S = X.T @ (w[:, None] * X) / n
    m = jnp.trace(S) / D
    S2 = jnp.sum(S * S)
    d2 = (S2 - 2.0 * m * jnp.trace(S) + D * m * m) / D           # ‖S − mI‖²_F / D
    b2 = (jnp.sum(w * jnp.sum(X * X, axis=1) ** 2) / n - S2) / (n * D)
    s = jnp.where(d2 > 0, jnp.clip(b2, 0.0, d2) / jnp.where(d2 > 0, d2, 1.0), 1.0)
    return (1.0 - s) * S + s * m * jnp.eye(D, dtype=X.dtype), s


@functools.partial(jax.jit, static_argnames="n_classes")
def fit_density(F, y, n_classes: int, w=None) -> Density:
    """The density of windows F (n, D) with labels y (n,) in [0, n_classes), using the windows of
    weight w > 0 (default all; a 0/1 mask selects a training subset without changing shapes):
    z-scoring, class means and the shrunk pooled within-class covariance."""
    F = jnp.asarray(F, jnp.float32)
    w = jnp.ones(F.shape[0], F.dtype) if w is None else jnp.asarray(w, F.dtype)
    n = jnp.sum(w)
    mu = w @ F / n
    sd = jnp.sqrt(w @ (F - mu) ** 2 / n)
    norm = nodes.Normalization(mu, jnp.where(sd > 1e-12 * (1 + jnp.abs(mu)), sd, 1.0))   # as fit_normalization
    Z = nodes.normalize(norm, F)
    onehot = jax.nn.one_hot(y, n_classes, dtype=Z.dtype) * w[:, None]    # (n, K)
    counts = jnp.sum(onehot, axis=0)
    means = (onehot.T @ Z) / jnp.maximum(counts, 1e-12)[:, None]
    cov, s = ledoit_wolf(Z - means[y], w)
    return Density(norm, means, counts > 0, jnp.linalg.inv(cov), s)


@jax.jit
def score(density: Density, F):
    """Novelty scores (n,) of windows F (n, D): the smallest squared Mahalanobis distance to the
    mean of a class with training windows (0 at a mean; larger is stranger)."""
    Z = nodes.normalize(density.norm, F)
    P, M = density.precision, density.means
    ZP = Z @ P
    d2 = jnp.sum(ZP * Z, axis=1)[:, None] - 2.0 * ZP @ M.T + jnp.sum((M @ P) * M, axis=1)[None, :]
    return jnp.maximum(jnp.min(jnp.where(density.present[None, :], d2, jnp.inf), axis=1), 0.0)


def is_unknown(nov: Novelty, F):
    """Whether each window of F (n, D) is rejected as unknown terrain (score above the threshold)."""
    return score(nov.density, F) > nov.threshold


def fit(F, y, groups, quantile: float = 0.95, folds: int = 5, seed: int = 0, mask=None, fold_list=None) -> Novelty:
    """The reject option of windows F (n, D) with labels y (n,) (ints ≥ 0) and run ids groups (n,),
    using the windows where `mask` (n,) is true (default all): their density, and as threshold the
    `quantile` of their out-of-run scores (each run-grouped fold scored by a density of the
    others; a fold that holds every run of a class is skipped). `fold_list` [(train, test)
    window indices] replaces the run-grouped folds (e.g. folds by the walk several runs were cut
    from; without a mask)."""
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must be within (0, 1), got {quantile}")
    if fold_list is not None and mask is not None:
        raise ValueError("novelty: give a mask or fold_list, not both")
    y, groups = np.asarray(y), np.asarray(groups)
    idx = np.arange(len(y)) if mask is None else np.flatnonzero(mask)
    bad = ~np.isfinite(np.asarray(F, np.float32)[idx]).all(axis=1)
    if bad.any():
        raise ValueError(f"novelty: window {int(idx[np.argmax(bad)])} has a NaN or infinite feature")
    F = jnp.asarray(F, jnp.float32)
    K = int(y.max()) + 1
    n_present = len(np.unique(y[idx]))
    held = []
    split = validate.grouped_folds(y[idx], groups[idx], folds, seed) if fold_list is None else fold_list
    for tr, te in split:
        if len(np.unique(y[idx[tr]])) < n_present:
            continue
        w = np.zeros(len(y), np.float32)
        w[idx[tr]] = 1.0
        held.append(np.asarray(score(fit_density(F, y, K, w), F))[idx[te]])
    if not held:
        raise ValueError("novelty: every class needs runs (photographs) in at least two folds to calibrate the threshold")
    w = np.zeros(len(y), np.float32)
    w[idx] = 1.0
    return Novelty(fit_density(F, y, K, w), float(np.quantile(np.concatenate(held), quantile)), float(quantile))


def auroc(new_scores, known_scores) -> float:
    """Area under the ROC curve of telling `new_scores` (positives) from `known_scores` by
    thresholding: the probability that a random new window scores above a random known one (ties
    count a half; Mann–Whitney U / (n₁n₀)). 0.5 = no better than chance, 1 = a threshold separates
    them."""
    a, b = np.asarray(new_scores, np.float64), np.asarray(known_scores, np.float64)
    if not (len(a) and len(b)):
        raise ValueError("auroc needs scores of both new and known windows")
    allv = np.concatenate([a, b])
    order = np.argsort(allv, kind="mergesort")
    ranks = np.empty(len(allv))
    sv = allv[order]
    # mid-ranks of ties
    starts = np.r_[0, np.flatnonzero(np.diff(sv)) + 1]
    ends = np.r_[starts[1:], len(sv)]
    for s0, e0 in zip(starts, ends):
        ranks[order[s0:e0]] = 0.5 * (s0 + e0 - 1) + 1.0
    u = np.sum(ranks[: len(a)]) - len(a) * (len(a) + 1) / 2.0
    return float(u / (len(a) * len(b)))


def leave_class_out(F, y, groups, classes, quantile: float = 0.95, folds: int = 5, seed: int = 0,
                    progress=None, features_of=None) -> dict:
    """Each class of `classes` (names, indexed by y) left out of training in turn (see the module
    docstring): per class its true-unknown rate (share of its windows rejected), the false-unknown
    rate of the known classes' held-out runs, the AUROC of its scores against theirs (how well any
    threshold could do), and the means over the classes. Needs ≥ 3 classes.
    progress(done, total) is called after each class. `features_of(c)`, where features depend on
    the training data (a visual vocabulary): the features (n, D) of every window as the training
    without class c computes them (F is then unused and may be None)."""
    y, groups = np.asarray(y), np.asarray(groups)
    if len(classes) < 3:
        raise ValueError(f"leaving a class out needs at least 3 classes, found {len(classes)}")
    per = {}
    for c, name in enumerate(classes):
        known = np.where(y != c)[0]
        new = np.where(y == c)[0]
        if len(new) == 0:
            continue
        F = np.asarray(F if features_of is None else features_of(c), np.float32)
        tu, fu, au = [], [], []
        for tr, te in validate.grouped_folds(y[known], groups[known], folds, seed):
            train = np.zeros(len(y), bool)
            train[known[tr]] = True
            nov = fit(F, y, groups, quantile, folds, seed, mask=train)
            s_all = np.asarray(score(nov.density, F))
            s_known, s_new = s_all[known[te]], s_all[new]
            fu.append(s_known > nov.threshold)
            tu.append(float(np.mean(s_new > nov.threshold)))
            au.append(auroc(s_new, s_known))
        per[name] = dict(true_unknown=float(np.mean(tu)), false_unknown=float(np.mean(np.concatenate(fu))),
                         auroc=float(np.mean(au)), n_windows=int(len(new)))
        if progress:
            progress(c + 1, len(classes))
    mean = lambda k: float(np.mean([v[k] for v in per.values()]))   # noqa: E731
    return dict(per_class=per, quantile=float(quantile), mean_true_unknown=mean("true_unknown"),
                mean_false_unknown=mean("false_unknown"), mean_auroc=mean("auroc"))
