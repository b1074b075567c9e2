"""JAX L1-SVMs against scikit-learn (LinearSVC hinge, SVC), margin conditions, gradients, estimator API."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads
from sklearn.datasets import make_blobs, make_classification
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC, LinearSVC

from iartec_jax.classify import svm


@pytest.fixture(scope="module")
def data():
    X, y = make_classification(900, 20, n_informative=8, n_classes=3, n_clusters_per_class=2, random_state=1)
    X = StandardScaler().fit_transform(X).astype(np.float32)
    return X[:600], X[600:], y[:600], y[600:]


@pytest.mark.parametrize("mc", ["ovr", "ovo"])
def test_linear_accuracy_matches_liblinear(data, mc):
    Xtr, Xte, ytr, yte = data
    ours = svm.LinearSVM(C=0.5, multi_class=mc).fit(Xtr, ytr).score(Xte, yte)
    # one-vs-rest: liblinear's LinearSVC (hinge); one-vs-one: libsvm's SVC with a linear kernel
    ref = (LinearSVC(C=0.5, loss="hinge", dual=True, max_iter=50000) if mc == "ovr"
           else SVC(C=0.5, kernel="linear")).fit(Xtr, ytr).score(Xte, yte)
    assert abs(ours - ref) <= 0.01 + 1e-9


def test_linear_weights_match_liblinear_one_vs_rest(data):
    Xtr, _, ytr, _ = data
    ours = svm.LinearSVM(C=0.1, tol=1e-4, max_epochs=2000).fit(Xtr, ytr)
    ref = LinearSVC(C=0.1, loss="hinge", dual=True, tol=1e-6, max_iter=200000).fit(Xtr, ytr)   # same problem
    np.testing.assert_allclose(ours.coef_, ref.coef_, atol=0.02 * np.abs(ref.coef_).max())
    np.testing.assert_allclose(ours.intercept_, ref.intercept_, atol=0.02 * np.abs(ref.coef_).max())


@pytest.mark.parametrize("kernel,kw", [("rbf", {}), ("poly", dict(degree=2, coef0=1.0))])
def test_kernel_accuracy_matches_libsvm(data, kernel, kw):
    Xtr, Xte, ytr, yte = data
    ours = svm.KernelSVM(C=1.0, kernel=kernel, **kw).fit(Xtr, ytr).score(Xte, yte)
    ref = SVC(C=1.0, kernel=kernel, **kw).fit(Xtr, ytr).score(Xte, yte)
    assert abs(ours - ref) <= 0.01 + 1e-9


def test_margin_conditions_on_separable_data():
    X, y = make_blobs(200, 2, centers=[[-2, -2], [2, 2]], cluster_std=0.5, random_state=3)
    m = svm.fit_linear(X, y, 2, C=100.0, n_epochs=2000, tol=1e-5)
    f = np.asarray(svm.decision_linear(m, X))[:, 0]
    yy = np.where(y == 1, 1.0, -1.0)
    margin = yy * f
    assert margin.min() >= 1 - 1e-2                      # hard margin: every point outside the margin
    assert np.sort(margin)[:2].max() == pytest.approx(1.0, abs=2e-2)   # support vectors sit on it


def test_decision_function_is_differentiable_in_the_inputs(data):
    Xtr, Xte, ytr, _ = data
    k = svm.KernelSVM(C=1.0).fit(Xtr[:200], ytr[:200])
    lin = svm.LinearSVM().fit(Xtr, ytr)
    f = lambda x: svm.decision_kernel(k.model_, x[None])[0, 0]   # noqa: E731
    check_grads(f, (jnp.asarray(Xte[0]),), order=1, modes=["rev"], atol=5e-2, rtol=5e-2, eps=1e-2)
    g = jax.grad(lambda x: svm.decision_linear(lin.model_, x[None])[0, 1])(jnp.asarray(Xte[0]))
    np.testing.assert_allclose(np.asarray(g), lin.coef_[1], rtol=1e-6)


def test_works_inside_sklearn_pipeline_and_grid_search(data):
    Xtr, Xte, ytr, yte = data
    pipe = make_pipeline(StandardScaler(), svm.LinearSVM())
    gs = GridSearchCV(pipe, {"linearsvm__C": [0.01, 1.0]}, cv=3).fit(Xtr, ytr)
    assert gs.best_params_["linearsvm__C"] in (0.01, 1.0) and gs.score(Xte, yte) > 0.5
    m = svm.LinearSVM(C=2.0)
    assert m.get_params()["C"] == 2.0 and m.set_params(C=3.0).C == 3.0
    with pytest.raises(ValueError, match="NaN"):
        svm.LinearSVM().fit(np.full((4, 2), np.nan), [0, 1, 0, 1])
    with pytest.raises(ValueError, match="at least 2 classes"):
        svm.LinearSVM().fit(np.zeros((4, 2)), [0, 0, 0, 0])
