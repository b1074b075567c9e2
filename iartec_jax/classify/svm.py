"""Soft-margin L1 support vector machines in JAX (thesis Eq 5.4–5.6, Table 5.1, §5.2.2).

Primal: min_w ½‖w‖² + C Σ max(0, 1 − y_i f(x_i)), f(x) = w·φ(x) + b. Solved in the dual,
0 ≤ α_i ≤ C: linear machines by default by accelerated projected gradient (FISTA on the box,
solver "pg"), or by coordinate descent with a random order per epoch (solver "cd", the method of
liblinear); kernel machines by default by greedy coordinate descent with second-order working-set
selection on the kernel matrix (solver "wss", libsvm's selection rule; "cd" and "pg" there too).
The bias is an extra constant input feature (regularised with w, as liblinear does), or a constant
added to the kernel.

Multi-class: one-vs-rest (a binary machine per class, argmax of the decision values) or one-vs-one
(a machine per class pair, majority vote, ties broken by the summed decision values). Linear
machines of a problem are solved at once with `vmap`, kernel machines in turn (`lax.map`), each
on its own samples. Pure functions on pytrees (`fit_linear`,
`fit_kernel`, `decision_*`), jit-able, decision functions differentiable with respect to the
inputs; `LinearSVM` and `KernelSVM` wrap them as scikit-learn estimators (Pipeline, GridSearchCV).
"""
from __future__ import annotations

import functools
import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin

from iartec_jax.classify import dual


class LinearModel(NamedTuple):
    """w (M, D) weights and b (M,) biases of M binary machines: for one-vs-rest machine m separates
    class m from the rest; for one-vs-one the machines follow the class pairs in
    itertools.combinations order (the pairs are not stored: they follow from the class count)."""

    w: jax.Array
    b: jax.Array


class KernelModel(NamedTuple):
    """Support data X (n, D), dual coefficients alpha·y (M, n), biases b (M,), kernel parameters
    (gamma, degree, coef0) and the constant `bias_k` added to the kernel."""

    X: jax.Array
    coef: jax.Array
    b: jax.Array
    gamma: jax.Array
    coef0: jax.Array
    degree: int
    kernel: str
    bias_k: float


def _binary_targets(y, n_classes, multi_class):
    """Per machine: labels ±1 (M, n), sample mask (M, n), pairs (M, 2)."""
    if multi_class == "ovr":
        Y = jnp.where(y[None, :] == jnp.arange(n_classes)[:, None], 1.0, -1.0)
        return Y, jnp.ones_like(Y), np.stack([np.arange(n_classes), -np.ones(n_classes, int)], 1)
    if multi_class != "ovo":
        raise ValueError(f"multi_class must be 'ovr' or 'ovo', got {multi_class!r}")
    pairs = np.array(list(itertools.combinations(range(n_classes), 2)), int).reshape(-1, 2)
    P = jnp.asarray(pairs)
    Y = jnp.where(y[None, :] == P[:, :1], 1.0, -1.0)
    mask = ((y[None, :] == P[:, :1]) | (y[None, :] == P[:, 1:])).astype(jnp.float32)
    return Y, mask, pairs


def _machines(y, n_classes, C, multi_class, class_weight, seed, sample_weight=None):
    """Per binary machine: labels ±1 (M, n), per-sample C (M, n) (0 outside a pair or where the
    sample weight is 0), PRNG keys (M,)."""
    if n_classes == 2 and multi_class == "ovr":
        Y, mask = jnp.where(y == 1, 1.0, -1.0)[None], jnp.ones((1, y.shape[0]))
    else:
        Y, mask, _ = _binary_targets(y, n_classes, multi_class)
    cw = jnp.ones(n_classes) if class_weight is None else jnp.asarray(class_weight, jnp.float32)
    sw = 1.0 if sample_weight is None else jnp.asarray(sample_weight, jnp.float32)[None, :]
    return Y, C * mask * cw[y][None, :] * sw, jax.random.split(jax.random.PRNGKey(seed), Y.shape[0])


@functools.partial(jax.jit, static_argnames=("n_classes", "multi_class", "n_epochs", "tol", "solver"))
def fit_linear(X, y, n_classes: int, C=1.0, *, multi_class: str = "ovr", class_weight=None, n_epochs: int = 200,
               tol: float = 1e-3, seed: int = 0, solver: str = "pg", sample_weight=None) -> LinearModel:
    """Linear L1-SVMs on X (n, D) [features], labels y (n,) ints in [0, n_classes).

    class_weight: None or (n_classes,) multipliers of C per class (e.g. balanced); sample_weight:
    None or (n,) multipliers of C per sample (0 drops a sample: used to pad to a compiled size).
    solver: "cd" (dual coordinate descent, n_epochs epochs) or "pg" (accelerated projected
    gradient, 50·n_epochs iterations); see `dual`.
    Returns LinearModel with M = n_classes machines (ovr; M = 1 when n_classes = 2) or one per pair (ovo).
    """
    X = jnp.asarray(X, jnp.float32)
    y = jnp.asarray(y, jnp.int32)
    Xb = jnp.concatenate([X, jnp.ones((X.shape[0], 1), X.dtype)], 1)      # bias as a feature
    Y, Cs, keys = _machines(y, n_classes, C, multi_class, class_weight, seed, sample_weight)
    if solver == "pg":
        A, _ = dual.projected_gradient(lambda A: Y * (((Y * A) @ Xb) @ Xb.T), Cs, 50 * n_epochs, tol)
        W = (Y * A) @ Xb
    elif solver == "cd":
        diag = jnp.sum(Xb * Xb, 1)

        def one(yy, Ci, key):
            Z = Xb * yy[:, None]
            grad = lambda i, w: jnp.dot(Z[i], w)                    # noqa: E731  (Qα)_i = z_i·w
            update = lambda i, d, w: w + d * Z[i]                   # noqa: E731
            alpha, _ = dual.coordinate_descent(grad, update, jnp.zeros(Xb.shape[1], X.dtype), diag, Ci,
                                               n_epochs, tol, key, q_alpha=lambda w: Z @ w)
            return Z.T @ alpha

        W = jax.vmap(one)(Y, Cs, keys)
    else:
        raise ValueError(f"solver must be 'cd' or 'pg', got {solver!r}")
    return LinearModel(w=W[:, :-1], b=W[:, -1])


def decision_linear(model: LinearModel, X):
    """Decision values (n, M) = X wᵀ + b; differentiable in X."""
    return jnp.asarray(X, model.w.dtype) @ model.w.T + model.b


def kernel_matrix(A, B, kernel: str = "rbf", gamma=1.0, degree: int = 3, coef0=0.0):
    """Kernel (Table 5.1) between rows of A (n, D) and B (m, D): linear, rbf exp(−γ‖a−b‖²),
    poly (γ a·b + coef0)^degree, sigmoid tanh(γ a·b + coef0)."""
    if kernel == "linear":
        return A @ B.T
    if kernel == "rbf":
        d2 = jnp.sum(A * A, 1)[:, None] + jnp.sum(B * B, 1)[None, :] - 2 * A @ B.T
        return jnp.exp(-gamma * jnp.maximum(d2, 0.0))
    if kernel == "poly":
        return (gamma * A @ B.T + coef0) ** degree
    if kernel == "sigmoid":
        return jnp.tanh(gamma * A @ B.T + coef0)
    raise ValueError(f"unknown kernel {kernel!r} (linear, rbf, poly, sigmoid)")


@functools.partial(jax.jit, static_argnames=("n_classes", "kernel", "degree", "multi_class", "n_epochs", "tol",
                                             "bias_k", "solver", "n_active"))
def fit_kernel(X, y, n_classes: int, C=1.0, *, kernel: str = "rbf", gamma=1.0, degree: int = 3, coef0=0.0,
               multi_class: str = "ovo", class_weight=None, n_epochs: int = 200, tol: float = 1e-3,
               seed: int = 0, bias_k: float = 1.0, solver: str = "wss", sample_weight=None,
               n_active: int | None = None) -> KernelModel:
    """Kernel L1-SVMs on the kernel matrix K + bias_k (the bias through the constant).

    solver: "wss" (greedy coordinate descent with second-order working-set selection, machines in
    turn, each on its own samples only; n_epochs·n_active steps at most), "cd" (coordinate descent
    in a random order, n_epochs epochs) — for both n_active (static, ≥ the count of samples one
    machine sees, e.g. the largest class pair of one-vs-one) bounds the work per machine — or "pg"
    (accelerated projected gradient, all machines in one product with K per iteration,
    50·n_epochs iterations at most)."""
    X = jnp.asarray(X, jnp.float32)
    y = jnp.asarray(y, jnp.int32)
    K = kernel_matrix(X, X, kernel, gamma, degree, coef0) + bias_k
    Y, Cs, keys = _machines(y, n_classes, C, multi_class, class_weight, seed, sample_weight)
    if solver == "wss":
        na = Y.shape[1] if n_active is None else min(int(n_active), Y.shape[1])
        idx = jnp.argsort(Cs <= 0, axis=1, stable=True)[:, :na]          # each machine's samples first
        Yc, Cc = jnp.take_along_axis(Y, idx, 1), jnp.take_along_axis(Cs, idx, 1)
        dK = jnp.diag(K)

        def one(t):
            ii, yy, Ci = t
            row = lambda i: yy[i] * yy * jnp.take(K[ii[i]], ii)            # noqa: E731  Q's row i
            alpha, _, _ = dual.working_set(row, jnp.take(dK, ii), Ci, n_epochs * na, tol)
            return alpha * yy

        coef = jnp.zeros_like(Cs).at[jnp.arange(Cs.shape[0])[:, None], idx].set(jax.lax.map(one, (idx, Yc, Cc)))
    elif solver == "pg":
        A, _ = dual.projected_gradient(lambda A: Y * ((Y * A) @ K), Cs, 50 * n_epochs, tol)
        coef = A * Y
    elif solver == "cd":
        diag = jnp.diag(K)

        def one(yy, Ci, key):
            # state: Qα = y ∘ (K (α∘y)); keep v = K (α∘y)
            grad = lambda i, v: yy[i] * v[i]                         # noqa: E731
            update = lambda i, d, v: v + d * yy[i] * K[i]            # noqa: E731  (K symmetric: a row)
            alpha, _ = dual.coordinate_descent(grad, update, jnp.zeros(X.shape[0], X.dtype), diag, Ci,
                                               n_epochs, tol, key, n_active, q_alpha=lambda v: yy * v)
            return alpha * yy

        coef = jax.lax.map(lambda a: one(*a), (Y, Cs, keys))     # machines in turn: skipped updates stay skipped
    else:
        raise ValueError(f"solver must be 'wss', 'cd' or 'pg', got {solver!r}")
    return KernelModel(X=X, coef=coef, b=bias_k * coef.sum(1), gamma=jnp.asarray(gamma, jnp.float32),
                       coef0=jnp.asarray(coef0, jnp.float32), degree=degree, kernel=kernel, bias_k=bias_k)


jax.tree_util.register_pytree_node(
    KernelModel, lambda m: ((m.X, m.coef, m.b, m.gamma, m.coef0), (m.degree, m.kernel, m.bias_k)),
    lambda aux, ch: KernelModel(*ch, *aux))


def decision_kernel(model: KernelModel, X):
    """Decision values (n, M) = Σ_j coef_j k(x, x_j) + b; differentiable in X."""
    Kx = kernel_matrix(jnp.asarray(X, jnp.float32), model.X, model.kernel, model.gamma, model.degree, model.coef0)
    return Kx @ model.coef.T + model.b


def vote(dec, n_classes: int, multi_class: str):
    """Class indices (n,) from decision values (n, M)."""
    if multi_class == "ovr" or dec.shape[1] == 1 and n_classes == 2:
        if dec.shape[1] == 1:
            return (dec[:, 0] > 0).astype(jnp.int32)
        return jnp.argmax(dec, 1)
    pairs = jnp.asarray(np.array(list(itertools.combinations(range(n_classes), 2))))
    win = jnp.where(dec > 0, pairs[:, 0][None], pairs[:, 1][None])             # (n, M)
    votes = jax.nn.one_hot(win, n_classes).sum(1)
    conf = (jnp.abs(dec)[..., None] * jax.nn.one_hot(win, n_classes)).sum(1)
    return jnp.argmax(votes + 1e-3 * conf / (1.0 + conf.max(1, keepdims=True)), 1)


def _bucket(n: int) -> int:
    """Sizes compiled for: multiples of 256 up to 2048, then of 1024."""
    step = 256 if n <= 2048 else 1024
    return -(-n // step) * step


def balanced_class_weights(y, n_classes: int) -> np.ndarray:
    """Per-class weights n/(K·n_c) of labels y (n,) in [0, K) (scikit-learn's "balanced"; a class
    without samples gets 0). Shared by the SVMs (C per class) and the CNN (loss weight per row)."""
    counts = np.bincount(y, minlength=n_classes).astype(np.float64)
    return np.where(counts > 0, len(y) / (n_classes * np.maximum(counts, 1)), 0.0)


class _Base(ClassifierMixin, BaseEstimator):
    """scikit-learn estimator plumbing shared by LinearSVM and KernelSVM."""

    def _encode(self, X, y, sample_weight=None):
        X = np.asarray(X, np.float32)
        if X.ndim != 2:
            raise ValueError(f"X must be 2-D (samples, features), got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains NaN or infinite values (use a NaN2Number node first)")
        self.classes_, yi = np.unique(np.asarray(y), return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError(f"need at least 2 classes, got {len(self.classes_)}")
        self.n_features_in_ = X.shape[1]
        cw = balanced_class_weights(yi, len(self.classes_)) if self.class_weight == "balanced" else None
        sw = np.ones(len(yi), np.float32) if sample_weight is None else np.asarray(sample_weight, np.float32)
        if sw.shape != yi.shape or not np.all(np.isfinite(sw)) or np.any(sw < 0):
            raise ValueError("sample_weight must be (n,) finite and ≥ 0")
        n = len(yi)
        nb = _bucket(n)                                     # pad to a compiled size; padded samples weigh 0
        X = np.concatenate([X, np.zeros((nb - n, X.shape[1]), X.dtype)])
        yi = np.concatenate([yi, np.zeros(nb - n, yi.dtype)])
        return X, yi, cw, np.concatenate([sw, np.zeros(nb - n, np.float32)]), n

    def predict(self, X):
        dec = np.asarray(self._decision(np.asarray(X, np.float32)))
        return self.classes_[np.asarray(vote(jnp.asarray(dec), len(self.classes_), self._mc()))]

    def decision_function(self, X):
        dec = np.asarray(self._decision(np.asarray(X, np.float32)))
        return dec[:, 0] if dec.shape[1] == 1 else dec

    def _mc(self):
        return "ovr" if len(self.classes_) == 2 and self.multi_class == "ovr" else self.multi_class


class LinearSVM(_Base):
    """Linear L1 soft-margin SVM (Eq 5.5–5.6), one-vs-rest or one-vs-one, fitted in JAX."""

    def __init__(self, C=1.0, multi_class="ovr", class_weight=None, max_epochs=200, tol=1e-3, random_state=0,
                 solver="pg"):
        self.C, self.multi_class, self.class_weight = C, multi_class, class_weight
        self.max_epochs, self.tol, self.random_state, self.solver = max_epochs, tol, random_state, solver

    def fit(self, X, y, sample_weight=None):
        X, yi, cw, sw, _ = self._encode(X, y, sample_weight)
        self.model_ = fit_linear(X, yi, len(self.classes_), float(self.C), multi_class=self.multi_class,
                                 class_weight=cw, n_epochs=self.max_epochs, tol=self.tol, seed=self.random_state,
                                 solver=self.solver, sample_weight=sw)
        self.coef_, self.intercept_ = np.asarray(self.model_.w), np.asarray(self.model_.b)
        return self

    def _decision(self, X):
        return decision_linear(self.model_, X)

    @classmethod
    def from_weights(cls, w, b, n_classes: int, multi_class: str = "ovr", C: float = 1.0) -> "LinearSVM":
        """A fitted estimator from stored weights w (M, D) and biases b (M,); classes 0…n_classes−1."""
        est = cls(C=C, multi_class=multi_class)
        est.model_ = LinearModel(jnp.asarray(w, jnp.float32), jnp.asarray(b, jnp.float32))
        est.coef_, est.intercept_ = np.asarray(w), np.asarray(b)
        est.classes_ = np.arange(n_classes)
        est.n_features_in_ = int(np.asarray(w).shape[1])
        return est


class KernelSVM(_Base):
    """Kernel L1 soft-margin SVM (rbf, poly, sigmoid, linear; Table 5.1), fitted in JAX."""

    def __init__(self, C=1.0, kernel="rbf", gamma="scale", degree=3, coef0=0.0, multi_class="ovo",
                 class_weight=None, max_epochs=200, tol=1e-3, random_state=0, solver="wss"):
        self.C, self.kernel, self.gamma, self.degree, self.coef0 = C, kernel, gamma, degree, coef0
        self.multi_class, self.class_weight = multi_class, class_weight
        self.max_epochs, self.tol, self.random_state, self.solver = max_epochs, tol, random_state, solver

    def fit(self, X, y, sample_weight=None):
        X, yi, cw, sw, n = self._encode(X, y, sample_weight)
        g = self.gamma
        if g == "scale":
            g = 1.0 / (X.shape[1] * max(float(X[:n].var()), 1e-12))
        elif g == "auto":
            g = 1.0 / X.shape[1]
        self.gamma_ = float(g)
        counts = np.bincount(yi[:n], minlength=len(self.classes_))
        top = np.sort(counts)[-2:].sum() if self._mc() == "ovo" else n
        self.model_ = fit_kernel(X, yi, len(self.classes_), float(self.C), kernel=self.kernel, gamma=self.gamma_,
                                 degree=int(self.degree), coef0=float(self.coef0), multi_class=self.multi_class,
                                 class_weight=cw, n_epochs=self.max_epochs, tol=self.tol, seed=self.random_state,
                                 solver=self.solver, sample_weight=sw, n_active=_bucket(int(top)))
        keep = np.asarray(jnp.any(self.model_.coef != 0, 0))                # support vectors only
        self.model_ = self.model_._replace(X=self.model_.X[keep], coef=self.model_.coef[:, keep])
        return self

    def _decision(self, X):
        return decision_kernel(self.model_, X)
