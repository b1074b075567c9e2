"""The SVM dual solvers (coordinate descent, projected gradient, working set) against each other and
against scipy's bounded quadratic programme:
same optimum, non-negative duality gap, shrinking and pair-only visits leave the solution unchanged,
a sample of weight 0 is the same as no sample."""
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import minimize
from sklearn.datasets import make_classification

from iartec_jax.classify import dual, svm


@pytest.fixture(scope="module")
def problem():
    X, y = make_classification(120, 6, n_informative=4, random_state=3)
    X = X.astype(np.float32)
    K = np.asarray(svm.kernel_matrix(jnp.asarray(X), jnp.asarray(X), "rbf", 0.2)) + 1.0
    yy = np.where(y == 1, 1.0, -1.0)
    return X, y, K, yy


def dual_objective(a, Q):
    return 0.5 * a @ Q @ a - a.sum()


def reference(Q, C):
    n = len(Q)
    r = minimize(lambda a: dual_objective(a, Q), np.zeros(n), jac=lambda a: Q @ a - 1, method="L-BFGS-B",
                 bounds=[(0, c) for c in C], options=dict(maxiter=20000, ftol=1e-14, gtol=1e-10))
    return r.x


def test_solvers_reach_scipys_optimum(problem):
    X, y, K, yy = problem
    Q = yy[:, None] * K * yy[None, :]
    C = np.full(len(y), 2.0)
    ref = reference(Q, C)
    yj, Kj = jnp.asarray(yy, jnp.float32), jnp.asarray(K, jnp.float32)
    cd_, _ = dual.coordinate_descent(lambda i, v: yj[i] * v[i], lambda i, d, v: v + d * yj[i] * Kj[i],
                                     jnp.zeros(len(y)), jnp.asarray(np.diag(Q)), jnp.asarray(C), 2000, 1e-6,
                                     __import__("jax").random.PRNGKey(0))
    pg, gap = dual.projected_gradient(lambda A: A @ jnp.asarray(Q, jnp.float32), jnp.asarray(C[None], jnp.float32),
                                      50000, 1e-6)
    Qj = jnp.asarray(Q, jnp.float32)
    ws, viol, steps = dual.working_set(lambda i: Qj[i], jnp.diag(Qj), jnp.asarray(C, jnp.float32), 100000, 1e-5)
    assert float(viol) <= 1e-5 and int(steps) < 100000
    f_ref = dual_objective(ref, Q)
    for a in (np.asarray(cd_), np.asarray(pg)[0], np.asarray(ws)):
        assert a.min() >= 0 and a.max() <= 2.0 + 1e-6
        assert dual_objective(a, Q) == pytest.approx(f_ref, rel=1e-4, abs=1e-4)
    assert 0 <= float(gap[0]) <= 1e-5


def test_duality_gap_is_nonnegative_and_zero_at_the_optimum(problem):
    _, y, K, yy = problem
    Q = yy[:, None] * K * yy[None, :]
    C = np.full(len(y), 1.0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(0, 1, len(y))
        assert float(dual.duality_gap(jnp.asarray(a), jnp.asarray(Q @ a), jnp.asarray(C))) >= -1e-6
    a = reference(Q, C)
    assert float(dual.duality_gap(jnp.asarray(a), jnp.asarray(Q @ a), jnp.asarray(C))) < 1e-4


@pytest.mark.parametrize("cls", [svm.LinearSVM, svm.KernelSVM])
def test_zero_weight_equals_removal(problem, cls):
    X, y, _, _ = problem
    X3 = np.concatenate([X, X[:30] + 0.1]).astype(np.float32)
    y3 = np.concatenate([y, 1 - y[:30]])                             # flipped labels, weight 0
    w = np.r_[np.ones(len(y)), np.zeros(30)]
    a = cls(C=1.0, tol=1e-5, max_epochs=2000).fit(X3, y3, sample_weight=w)
    b = cls(C=1.0, tol=1e-5, max_epochs=2000).fit(X3[:len(y)], y3[:len(y)])
    np.testing.assert_allclose(a.decision_function(X), b.decision_function(X), atol=2e-2)


def test_one_vs_one_pair_visits_match_full_visits(problem):
    X, y, _, _ = problem
    y3 = (np.arange(len(y)) % 3)
    X3 = X + y3[:, None].astype(np.float32)
    m1 = svm.fit_kernel(X3, y3, 3, 1.0, gamma=0.2, tol=1e-5, n_epochs=2000)
    m2 = svm.fit_kernel(X3, y3, 3, 1.0, gamma=0.2, tol=1e-5, n_epochs=2000, n_active=80)
    np.testing.assert_allclose(np.asarray(svm.decision_kernel(m1, X3)), np.asarray(svm.decision_kernel(m2, X3)),
                               atol=2e-2)


def test_working_set_masks_samples_and_kernel_solvers_agree(problem):
    """A sample with C = 0 stays at 0 and leaves the others' optimum as without it; the working-set,
    coordinate-descent and projected-gradient kernel fits give the same decision values."""
    X, y, K, yy = problem
    Q = yy[:, None] * K * yy[None, :]
    C = np.full(len(y), 1.0)
    C[:20] = 0.0
    Qj = jnp.asarray(Q, jnp.float32)
    a, _, _ = dual.working_set(lambda i: Qj[i], jnp.diag(Qj), jnp.asarray(C, jnp.float32), 100000, 1e-6)
    a = np.asarray(a)
    assert np.all(a[:20] == 0)
    ref = reference(Q[20:, 20:], C[20:])
    assert dual_objective(a[20:], Q[20:, 20:]) == pytest.approx(dual_objective(ref, Q[20:, 20:]), rel=1e-4, abs=1e-4)
    y3 = (np.arange(len(y)) % 3)
    X3 = X + y3[:, None].astype(np.float32)
    dec = [np.asarray(svm.decision_kernel(svm.fit_kernel(X3, y3, 3, 1.0, gamma=0.2, tol=1e-5, n_epochs=2000, solver=s),
                                          X3)) for s in ("wss", "cd", "pg")]
    np.testing.assert_allclose(dec[0], dec[1], atol=2e-2)
    np.testing.assert_allclose(dec[0], dec[2], atol=2e-2)
