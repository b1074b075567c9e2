"""Soft-margin L1 support vector machines in JAX (thesis Eq 5.4–5.6, Table 5.1, §5.2.2).

Primal: min_w ½‖w‖² + C Σ max(0, 1 − y_i f(x_i)), f(x) = w·φ(x) + b. Solved in the dual,
0 ≤ α_i ≤ C, by coordinate descent with a random order per epoch (the method of liblinear for the
linear case; the same update on a kernel matrix for kernels). The bias is an extra constant input
feature (regularised with w, as liblinear does), or a constant added to the kernel.

Multi-class: one-vs-rest (a binary machine per class, argmax of the decision values) or one-vs-one
(a machine per class pair, majority vote, ties broken by the summed decision values). All machines
of a problem are solved at once with `vmap`. Pure functions on pytrees (`fit_linear`,
`fit_kernel`, `decision_*`), jit-able, decision functions differentiable with respect to the
inputs; `LinearSVM` and `KernelSVM` wrap them as scikit-learn estimators (Pipeline, GridSearchCV).
"""
from __future__ import annotations

import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin


class LinearModel(NamedTuple):
    """w (M, D) weights and b (M,) biases of M binary machines; pairs (M, 2) class indices (−1 for
    one-vs-rest, where machine m separates class m from the rest)."""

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


def _dual_cd(Q_col, diag, y, C, n_epochs, tol, key):
    """Dual coordinate descent for min ½αᵀQα − Σα, 0 ≤ α ≤ C (C (n,) per sample; 0 masks a sample).

    Q_col = (grad, update, state0): grad(i, state) = (Qα)_i and update(i, δ, state) applies α_i += δ
    to the state that represents Qα (w for the linear machine, Kα for kernels); diag (n,) = Q_ii.
    Epochs visit the samples in a random order until the largest projected gradient is below tol or
    n_epochs is reached. Returns α (n,)."""
    grad_i, update, state0 = Q_col
    n = y.shape[0]

    def epoch(carry):
        alpha, state, k, _, ep = carry
        k, sub = jax.random.split(k)
        order = jax.random.permutation(sub, n)

        def step(j, c):
            alpha, state, viol = c
            i = order[j]
            g = grad_i(i, state) - 1.0
            a = alpha[i]
            pg = jnp.where(a <= 0, jnp.minimum(g, 0.0), jnp.where(a >= C[i], jnp.maximum(g, 0.0), g))
            new = jnp.clip(a - g / jnp.maximum(diag[i], 1e-12), 0.0, C[i])
            delta = jnp.where(C[i] > 0, new - a, 0.0)
            return alpha.at[i].add(delta), update(i, delta, state), jnp.maximum(viol, jnp.abs(pg) * (C[i] > 0))

        alpha, state, viol = jax.lax.fori_loop(0, n, step, (alpha, state, jnp.zeros((), alpha.dtype)))
        return alpha, state, k, viol, ep + 1

    def cond(carry):
        _, _, _, viol, ep = carry
        return (ep < n_epochs) & (viol > tol)

    alpha0 = jnp.zeros(n, diag.dtype)
    alpha, *_ = jax.lax.while_loop(cond, epoch, (alpha0, state0, key, jnp.asarray(jnp.inf, diag.dtype), 0))
    return alpha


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


def _machines(y, n_classes, C, multi_class, class_weight, seed):
    """Per binary machine: labels ±1 (M, n), per-sample C (M, n) (0 outside a pair), PRNG keys (M,)."""
    if n_classes == 2 and multi_class == "ovr":
        Y, mask = jnp.where(y == 1, 1.0, -1.0)[None], jnp.ones((1, y.shape[0]))
    else:
        Y, mask, _ = _binary_targets(y, n_classes, multi_class)
    cw = jnp.ones(n_classes) if class_weight is None else jnp.asarray(class_weight, jnp.float32)
    return Y, C * mask * cw[y][None, :], jax.random.split(jax.random.PRNGKey(seed), Y.shape[0])


def fit_linear(X, y, n_classes: int, C=1.0, *, multi_class: str = "ovr", class_weight=None, n_epochs: int = 200,
               tol: float = 1e-3, seed: int = 0) -> LinearModel:
    """Linear L1-SVMs on X (n, D) [features], labels y (n,) ints in [0, n_classes).

    class_weight: None or (n_classes,) multipliers of C per class (e.g. balanced).
    Returns LinearModel with M = n_classes machines (ovr; M = 1 when n_classes = 2) or one per pair (ovo).
    """
    X = jnp.asarray(X, jnp.float32)
    y = jnp.asarray(y, jnp.int32)
    Xb = jnp.concatenate([X, jnp.ones((X.shape[0], 1), X.dtype)], 1)      # bias as a feature
    diag = jnp.sum(Xb * Xb, 1)
    Y, Cs, keys = _machines(y, n_classes, C, multi_class, class_weight, seed)

    def one(yy, Ci, key):
        Z = Xb * yy[:, None]
        grad = lambda i, w: jnp.dot(Z[i], w)                        # noqa: E731  (Qα)_i = z_i·w
        update = lambda i, d, w: w + d * Z[i]                       # noqa: E731
        alpha = _dual_cd((grad, update, jnp.zeros(Xb.shape[1], X.dtype)), diag, yy, Ci, n_epochs, tol, key)
        return Z.T @ alpha

    W = jax.vmap(one)(Y, Cs, keys)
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


def fit_kernel(X, y, n_classes: int, C=1.0, *, kernel: str = "rbf", gamma=1.0, degree: int = 3, coef0=0.0,
               multi_class: str = "ovo", class_weight=None, n_epochs: int = 200, tol: float = 1e-3,
               seed: int = 0, bias_k: float = 1.0) -> KernelModel:
    """Kernel L1-SVMs (dual coordinate descent on the kernel matrix, bias through K + bias_k)."""
    X = jnp.asarray(X, jnp.float32)
    y = jnp.asarray(y, jnp.int32)
    K = kernel_matrix(X, X, kernel, gamma, degree, coef0) + bias_k
    diag = jnp.diag(K)
    Y, Cs, keys = _machines(y, n_classes, C, multi_class, class_weight, seed)

    def one(yy, Ci, key):
        # state: Qα = y ∘ (K (α∘y)); keep v = K (α∘y)
        grad = lambda i, v: yy[i] * v[i]                             # noqa: E731
        update = lambda i, d, v: v + d * yy[i] * K[:, i]             # noqa: E731
        alpha = _dual_cd((grad, update, jnp.zeros(X.shape[0], X.dtype)), diag, yy, Ci, n_epochs, tol, key)
        return alpha * yy

    coef = jax.vmap(one)(Y, Cs, keys)
    return KernelModel(X=X, coef=coef, b=bias_k * coef.sum(1), gamma=jnp.asarray(gamma, jnp.float32),
                       coef0=jnp.asarray(coef0, jnp.float32), degree=degree, kernel=kernel, bias_k=bias_k)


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


class _Base(ClassifierMixin, BaseEstimator):
    """scikit-learn estimator plumbing shared by LinearSVM and KernelSVM."""

    def _encode(self, X, y):
        X = np.asarray(X, np.float32)
        if X.ndim != 2:
            raise ValueError(f"X must be 2-D (samples, features), got shape {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains NaN or infinite values (use a NaN2Number node first)")
        self.classes_, yi = np.unique(np.asarray(y), return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError(f"need at least 2 classes, got {len(self.classes_)}")
        self.n_features_in_ = X.shape[1]
        cw = None
        if self.class_weight == "balanced":
            counts = np.bincount(yi, minlength=len(self.classes_))
            cw = len(yi) / (len(self.classes_) * counts)
        return X, yi, cw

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

    def __init__(self, C=1.0, multi_class="ovr", class_weight=None, max_epochs=200, tol=1e-3, random_state=0):
        self.C, self.multi_class, self.class_weight = C, multi_class, class_weight
        self.max_epochs, self.tol, self.random_state = max_epochs, tol, random_state

    def fit(self, X, y):
        X, yi, cw = self._encode(X, y)
        self.model_ = fit_linear(X, yi, len(self.classes_), float(self.C), multi_class=self.multi_class,
                                 class_weight=cw, n_epochs=self.max_epochs, tol=self.tol, seed=self.random_state)
        self.coef_, self.intercept_ = np.asarray(self.model_.w), np.asarray(self.model_.b)
        return self

    def _decision(self, X):
        return decision_linear(self.model_, X)


class KernelSVM(_Base):
    """Kernel L1 soft-margin SVM (rbf, poly, sigmoid, linear; Table 5.1), fitted in JAX."""

    def __init__(self, C=1.0, kernel="rbf", gamma="scale", degree=3, coef0=0.0, multi_class="ovo",
                 class_weight=None, max_epochs=200, tol=1e-3, random_state=0):
        self.C, self.kernel, self.gamma, self.degree, self.coef0 = C, kernel, gamma, degree, coef0
        self.multi_class, self.class_weight = multi_class, class_weight
        self.max_epochs, self.tol, self.random_state = max_epochs, tol, random_state

    def fit(self, X, y):
        X, yi, cw = self._encode(X, y)
        g = self.gamma
        if g == "scale":
            g = 1.0 / (X.shape[1] * max(float(X.var()), 1e-12))
        elif g == "auto":
            g = 1.0 / X.shape[1]
        self.gamma_ = float(g)
        self.model_ = fit_kernel(X, yi, len(self.classes_), float(self.C), kernel=self.kernel, gamma=self.gamma_,
                                 degree=int(self.degree), coef0=float(self.coef0), multi_class=self.multi_class,
                                 class_weight=cw, n_epochs=self.max_epochs, tol=self.tol, seed=self.random_state)
        return self

    def _decision(self, X):
        return decision_kernel(self.model_, X)
