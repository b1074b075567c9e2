"""The reject option ("unknown terrain"): the shrunk covariance against scikit-learn's
LedoitWolf, the scores against a plain numpy Mahalanobis distance, the AUROC against
scikit-learn's roc_auc_score, the calibration (about 1 − q of new runs' known windows rejected)
and a left-out class that lies away from the known ones being rejected."""
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from sklearn.covariance import LedoitWolf
from sklearn.metrics import roc_auc_score

from iartec_jax.classify import novelty


@pytest.mark.parametrize("n,D", [(200, 12), (15, 40)])
def test_ledoit_wolf_matches_sklearn(n, D):
    rng = np.random.default_rng(n)
    X = rng.standard_normal((n, D)) @ rng.standard_normal((D, D)) * 0.3
    cov, s = novelty.ledoit_wolf(X.astype(np.float32))
    ref = LedoitWolf(assume_centered=True).fit(X)
    assert abs(float(s) - ref.shrinkage_) < 1e-4
    np.testing.assert_allclose(np.asarray(cov), ref.covariance_, rtol=2e-4, atol=1e-5 * np.abs(ref.covariance_).max())


def test_weights_select_a_subset():
    rng = np.random.default_rng(1)
    F = rng.standard_normal((60, 5)).astype(np.float32)
    y = np.repeat([0, 1, 2], 20)
    w = (rng.random(60) < 0.6).astype(np.float32)
    w[[0, 20, 40]] = 1.0
    sub = novelty.fit_density(F[w > 0], y[w > 0], 3)
    masked = novelty.fit_density(F, y, 3, w)
    for a, b in zip((sub.means, sub.precision, sub.norm.mean, sub.norm.scale), (masked.means, masked.precision,
                                                                             masked.norm.mean, masked.norm.scale)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-5)


def test_score_is_the_smallest_mahalanobis_distance_to_a_present_class():
    rng = np.random.default_rng(2)
    F = np.concatenate([rng.standard_normal((40, 4)) + 3 * k for k in range(3)]).astype(np.float32)
    y = np.repeat([0, 1, 2], 40)
    w = (y != 1).astype(np.float32)                     # class 1 has no training windows
    d = novelty.fit_density(F, y, 3, w)
    X = rng.standard_normal((25, 4)).astype(np.float32) * 4 + 3
    got = np.asarray(novelty.score(d, X))
    Z = (X - np.asarray(d.norm.mean)) / np.asarray(d.norm.scale)
    P, M = np.asarray(d.precision, np.float64), np.asarray(d.means, np.float64)
    ref = np.min([np.einsum("ij,jk,ik->i", Z - M[k], P, Z - M[k]) for k in (0, 2)], axis=0)
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=1e-3)
    assert not bool(d.present[1]) and np.all(np.isfinite(got))


@given(st.lists(st.integers(0, 6), min_size=1, max_size=30), st.lists(st.integers(0, 6), min_size=1, max_size=30))
def test_auroc_matches_sklearn(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    labels = np.r_[np.ones(len(a)), np.zeros(len(b))]
    assert abs(novelty.auroc(a, b) - roc_auc_score(labels, np.r_[a, b])) < 1e-12


def _runs(rng, centres, runs_per_class=6, per_run=40, spread=1.0, run_shift=0.5):
    """Windows of runs: per class a centre, per run a shifted centre (runs differ, as real ones do)."""
    F, y, g = [], [], []
    for k, c in enumerate(centres):
        for r in range(runs_per_class):
            mu = c + run_shift * rng.standard_normal(len(c))
            F.append(mu + spread * rng.standard_normal((per_run, len(c))))
            y += [k] * per_run
            g += [k * 100 + r] * per_run
    return np.concatenate(F).astype(np.float32), np.asarray(y), np.asarray(g)


def test_calibrated_on_unseen_runs_and_a_distant_class_is_rejected():
    rng = np.random.default_rng(3)
    D = 10
    centres = [np.eye(D)[k] * 6 for k in range(4)] + [np.full(D, -5.0)]        # the last class lies away
    F, y, g = _runs(rng, centres)
    known = y < 4
    nov = novelty.fit(F, y, g, quantile=0.95, mask=known)
    F2, y2, _ = _runs(np.random.default_rng(4), centres)                        # new runs of every class
    rejected = np.asarray(novelty.is_unknown(nov, F2))
    assert 0.0 < rejected[y2 < 4].mean() < 0.15                                 # about 1 − q of known windows
    assert rejected[y2 == 4].mean() > 0.95
    # the same folds given explicitly (as the mission's per-leg models give folds by walk): the same threshold
    from iartec_jax.classify import validate

    folds = validate.grouped_folds(y[known], g[known], 5, 0)
    nov2 = novelty.fit(F[known], y[known], g[known], quantile=0.95, fold_list=folds)
    assert nov2.threshold == pytest.approx(nov.threshold, rel=1e-6)
    with pytest.raises(ValueError, match="mask or fold_list"):
        novelty.fit(F, y, g, mask=known, fold_list=folds)
    r = novelty.leave_class_out(F, y, g, ["a", "b", "c", "d", "far"])
    assert r["per_class"]["far"]["true_unknown"] > 0.95 and r["per_class"]["far"]["auroc"] > 0.99
    assert r["mean_false_unknown"] < 0.15 and set(r["per_class"]) == {"a", "b", "c", "d", "far"}


def test_bad_arguments():
    F = np.zeros((10, 2), np.float32)
    with pytest.raises(ValueError, match="quantile"):
        novelty.fit(F, np.zeros(10, int), np.arange(10), quantile=1.0)
    with pytest.raises(ValueError, match="at least 3 classes"):
        novelty.leave_class_out(F, np.r_[np.zeros(5, int), np.ones(5, int)], np.arange(10), ["a", "b"])
    G = np.random.default_rng(0).standard_normal((30, 2)).astype(np.float32)
    G[7, 1] = np.nan
    with pytest.raises(ValueError, match="window 7 has a NaN"):
        novelty.fit(G, np.repeat([0, 1, 2], 10), np.arange(30))
    with pytest.raises(ValueError, match="both"):
        novelty.auroc([], [1.0])
