"""k-means++ and k-means against scikit-learn; word assignment and histograms."""
import jax
import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.datasets import make_blobs

from iartec_jax.vision import bow


@pytest.mark.parametrize("k", [3, 8, 20])
def test_kmeans_inertia_matches_sklearn(k):
    X, _ = make_blobs(1500, 16, centers=k, cluster_std=2.0, random_state=k)
    X = X.astype(np.float32)
    ours = [float(bow.kmeans(jax.random.PRNGKey(s), X, k).inertia) for s in range(5)]
    ref = [KMeans(k, n_init=1, random_state=s).fit(X).inertia_ for s in range(5)]
    assert np.median(ours) <= np.median(ref) * 1.02
    m = bow.kmeans(jax.random.PRNGKey(0), X, k)
    lab = np.asarray(bow.assign(m.centres, X))
    inertia = sum(np.sum((X[lab == j] - np.asarray(m.centres)[j]) ** 2) for j in range(k))
    assert inertia == pytest.approx(float(m.inertia), rel=1e-3)
    # a fixed point: every centre is the mean of its cluster
    for j in range(k):
        if (lab == j).any():
            np.testing.assert_allclose(np.asarray(m.centres)[j], X[lab == j].mean(0), atol=1e-2)


@pytest.mark.parametrize("trials", [1, None])
def test_kmeans_pp_seeds_are_distinct_data_points_spread_by_d2(trials):
    X, y = make_blobs(600, 2, centers=[[-50, 0], [50, 0], [0, 80]], cluster_std=1.0, random_state=0)
    for s in range(10):
        C = np.asarray(bow.kmeans_pp(jax.random.PRNGKey(s), X, 3, trials))
        assert all(np.any(np.all(np.isclose(X, c, atol=1e-4), 1)) for c in C)
        lab = np.argmin(((C[:, None] - np.array([[-50, 0], [50, 0], [0, 80]])[None]) ** 2).sum(-1), 1)
        assert sorted(lab) == [0, 1, 2]                                 # one seed per far-apart blob


def test_histograms():
    words = np.array([[0, 1, 1, 3], [2, 2, 2, 2]])
    h = np.asarray(bow.histograms(words, 4))
    np.testing.assert_allclose(h, [[0.25, 0.5, 0, 0.25], [0, 0, 1, 0]])
    np.testing.assert_allclose(np.asarray(bow.histograms(words, 4, normalize=False)).sum(1), 4)
