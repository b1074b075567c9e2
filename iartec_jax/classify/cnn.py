"""The CNN node of the proprioceptive chain: a small 2-D convolutional network on per-channel log
spectrograms (`features.log_spectrogram`, flattened by the Spectrogram_Features node), in the
place of the SVM node — the learned counterpart of the statistical features + SVM.

Network (per window, input (C, F, T): channels as image planes, frequency × time):
conv 3×3 (C → c1), ReLU, max-pool 2×2, conv 3×3 (c1 → c2), ReLU, mean over time, flatten
(c2 × ⌈F/2⌉), dense (hidden), ReLU, dropout, dense (classes) → logits, the decision values of the
chain (argmax = the class; the MultiClassLayer is one-vs-rest in effect).

Training (`train`): class-balanced cross-entropy (optax.softmax_cross_entropy, weights
n/(K·n_c)), AdamW, minibatches from a seeded permutation per epoch, one jitted epoch (a scan over
its batches; rows padded to a bucket size with weight 0 so folds of similar size share a
compilation); early stopping on an inner run-grouped split (the runs of one inner fold, never
windows of a training run) with `patience` epochs, keeping the parameters of the best validation
loss. Deterministic for a seed. Parameters are a named pytree (`CNNParams`); the architecture
(`Arch`) is static. Units: inputs are the (normalised) log-power features; no physical units.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from sklearn.base import BaseEstimator, ClassifierMixin

from iartec_jax.batching import in_chunks
from iartec_jax.xla_options import jit_full_opt
from iartec_jax.classify import svm


class Arch(NamedTuple):
    """Static architecture: input planes C, frequency bins F, frames T; conv widths c1, c2; the
    hidden dense width; number of classes; dropout rate."""

    C: int
    F: int
    T: int
    c1: int
    c2: int
    hidden: int
    n_classes: int
    dropout: float = 0.2


class CNNParams(NamedTuple):
    """Weights: conv kernels (out, in, 3, 3) with biases, dense matrices (in, out) with biases."""

    conv1_w: jax.Array
    conv1_b: jax.Array
    conv2_w: jax.Array
    conv2_b: jax.Array
    dense_w: jax.Array
    dense_b: jax.Array
    out_w: jax.Array
    out_b: jax.Array


def init(key, arch: Arch) -> CNNParams:
    """He-normal weights, zero biases (seeded by `key`)."""
    k = jax.random.split(key, 4)
    f_pool = -(-arch.F // 2)
    flat = arch.c2 * f_pool

    def he(kk, shape, fan_in):
        return jax.random.normal(kk, shape, jnp.float32) * jnp.sqrt(2.0 / fan_in)

    return CNNParams(he(k[0], (arch.c1, arch.C, 3, 3), 9 * arch.C), jnp.zeros(arch.c1),
                     he(k[1], (arch.c2, arch.c1, 3, 3), 9 * arch.c1), jnp.zeros(arch.c2),
                     he(k[2], (flat, arch.hidden), flat), jnp.zeros(arch.hidden),
                     he(k[3], (arch.hidden, arch.n_classes), arch.hidden) * 0.5, jnp.zeros(arch.n_classes))


def _conv(x, w, b):
    y = jax.lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=("NCHW", "OIHW", "NCHW"))
    return y + b[None, :, None, None]


def forward(params: CNNParams, arch: Arch, X, key=None):
    """Logits (n, classes) of flattened spectrogram features X (n, C·F·T); with a PRNG `key`,
    dropout is applied (training), without it not (inference)."""
    x = jnp.asarray(X, params.conv1_w.dtype).reshape(-1, arch.C, arch.F, arch.T)
    h = jax.nn.relu(_conv(x, params.conv1_w, params.conv1_b))
    h = jax.lax.reduce_window(h, -jnp.inf, jax.lax.max, (1, 1, 2, 2), (1, 1, 2, 2), "SAME")
    h = jax.nn.relu(_conv(h, params.conv2_w, params.conv2_b))
    h = jnp.mean(h, axis=3).reshape(h.shape[0], -1)                         # mean over time
    h = jax.nn.relu(h @ params.dense_w + params.dense_b)
    if key is not None and arch.dropout > 0:
        keep = jax.random.bernoulli(key, 1.0 - arch.dropout, h.shape)
        h = jnp.where(keep, h / (1.0 - arch.dropout), 0.0)
    return h @ params.out_w + params.out_b


def loss(params: CNNParams, arch: Arch, X, y, w, key=None):
    """Weighted mean cross-entropy of labels y (n,) with row weights w (n,) (0: padding)."""
    logits = forward(params, arch, X, key)
    ce = optax.softmax_cross_entropy_with_integer_labels(logits, y)
    return jnp.sum(w * ce) / jnp.maximum(jnp.sum(w), 1e-12)


class Training(NamedTuple):
    """Optimiser settings (static): minibatch size, learning rate, AdamW weight decay."""

    batch: int
    lr: float
    weight_decay: float


def _optimizer(tr: Training):
    return optax.adamw(tr.lr, weight_decay=tr.weight_decay)


@functools.partial(jax.jit, static_argnums=(0, 1))
def epoch(arch: Arch, tr: Training, params: CNNParams, opt_state, X, y, w, key):
    """One pass over the rows of X (n, D) in minibatches of a seeded permutation (n a multiple of
    the batch). Returns (params, optimiser state, mean batch loss)."""
    opt = _optimizer(tr)
    kp, kd = jax.random.split(key)
    perm = jax.random.permutation(kp, X.shape[0]).reshape(-1, tr.batch)
    dkeys = jax.random.split(kd, perm.shape[0])

    def step(c, xs):
        p, s = c
        idx, k = xs
        val, g = jax.value_and_grad(loss)(p, arch, X[idx], y[idx], w[idx], k)
        upd, s = opt.update(g, s, p)
        return (optax.apply_updates(p, upd), s), val

    (params, opt_state), losses = jax.lax.scan(step, (params, opt_state), (perm, dkeys))
    return params, opt_state, jnp.mean(losses)


# the training loop's call: the outermost jit (compiler options are refused on nested jits), so
# `epoch` itself stays a plain jit that composes
_epoch_top = jit_full_opt(epoch, static_argnums=(0, 1))


def _pad(X, y, w, multiple: int):
    n = len(y)
    m = max(multiple, -(-n // multiple) * multiple)
    return (np.concatenate([X, np.zeros((m - n, X.shape[1]), np.float32)]),
            np.concatenate([y, np.zeros(m - n, y.dtype)]), np.concatenate([w, np.zeros(m - n, np.float32)]))


def balanced_weights(y, n_classes: int) -> np.ndarray:
    """Row weights n/(K·n_c) (class-balanced, `svm.balanced_class_weights`)."""
    return svm.balanced_class_weights(y, n_classes)[y].astype(np.float32)


def train(arch: Arch, tr: Training, X, y, X_val=None, y_val=None, *, epochs: int = 60, patience: int = 8,
          seed: int = 0, progress=None):
    """Fit the network on X (n, D), y (n,); with a validation set, stop when its loss has not
    improved for `patience` epochs and return the best epoch's parameters. Returns (params,
    history: list of {epoch, loss, val_loss}). Deterministic for a seed."""
    X = np.asarray(X, np.float32)
    y = np.asarray(y, np.int32)
    if not np.all(np.isfinite(X)):
        raise ValueError("X contains NaN or infinite values (use a NaN2Number node first)")
    w = balanced_weights(y, arch.n_classes)
    Xp, yp, wp = _pad(X, y, w, 8 * tr.batch)
    Xp, yp, wp = jnp.asarray(Xp), jnp.asarray(yp), jnp.asarray(wp)
    key = jax.random.PRNGKey(seed)
    key, k0 = jax.random.split(key)
    params = init(k0, arch)
    opt_state = _optimizer(tr).init(params)
    have_val = X_val is not None and len(y_val) > 0
    if have_val:
        yv = np.asarray(y_val, np.int32)
        Xv, yv, wv = (jnp.asarray(a) for a in _pad(np.asarray(X_val, np.float32), yv,
                                                    balanced_weights(yv, arch.n_classes), 256))

        def val_loss(p):
            return _loss(arch, p, Xv, yv, wv)
    best, best_loss, since, hist = params, np.inf, 0, []
    for e in range(epochs):
        key, ke = jax.random.split(key)
        params, opt_state, tl = _epoch_top(arch, tr, params, opt_state, Xp, yp, wp, ke)
        vl = float(val_loss(params)) if have_val else float("nan")
        hist.append(dict(epoch=e + 1, loss=float(tl), val_loss=vl))
        if not np.isfinite(float(tl)):
            raise FloatingPointError(f"CNN training diverged at epoch {e + 1} (loss {float(tl)}); lower the learning rate")
        if progress:
            progress(e + 1, epochs)
        if not have_val:
            best = params
            continue
        if vl < best_loss - 1e-6:
            best, best_loss, since = params, vl, 0
        else:
            since += 1
            if since >= patience:
                break
    return best, hist


@jit_full_opt(static_argnums=0)
def _loss(arch: Arch, params: CNNParams, X, y, w):
    return loss(params, arch, X, y, w)


@jit_full_opt(static_argnums=0)
def _logits(arch: Arch, params: CNNParams, X):
    return forward(params, arch, X)


class CNN(ClassifierMixin, BaseEstimator):
    """scikit-learn-style estimator of the CNN node. shape = (C, F, T) of the flattened input.
    `fit(X, y, groups=None)`: with run ids `groups`, the runs of one inner run-grouped fold are the
    early-stopping validation set (`val_splits` folds; none when a class has too few runs)."""

    multi_class = "ovr"

    def __init__(self, shape=(1, 1, 1), c1=16, c2=32, hidden=64, dropout=0.2, epochs=60, batch=64, lr=1e-3,
                 weight_decay=1e-4, patience=8, val_splits=5, seed=0):
        self.shape, self.c1, self.c2, self.hidden, self.dropout = shape, c1, c2, hidden, dropout
        self.epochs, self.batch, self.lr, self.weight_decay = epochs, batch, lr, weight_decay
        self.patience, self.val_splits, self.seed = patience, val_splits, seed

    def arch(self, n_classes: int) -> Arch:
        C, F, T = (int(v) for v in self.shape)
        return Arch(C, F, T, int(self.c1), int(self.c2), int(self.hidden), int(n_classes), float(self.dropout))

    def fit(self, X, y, groups=None, progress=None):
        from iartec_jax.classify import validate

        X = np.asarray(X, np.float32)
        C, F, T = (int(v) for v in self.shape)
        if X.ndim != 2 or X.shape[1] != C * F * T:
            raise ValueError(f"X must be (samples, {C}·{F}·{T} = {C * F * T}) spectrogram features, got {X.shape}")
        self.classes_, yi = np.unique(np.asarray(y), return_inverse=True)
        if len(self.classes_) < 2:
            raise ValueError(f"need at least 2 classes, got {len(self.classes_)}")
        self.n_features_in_ = X.shape[1]
        tr_idx, va_idx = np.arange(len(yi)), np.zeros(0, int)
        if groups is not None and self.val_splits >= 2:
            try:
                folds = validate.grouped_folds(yi, np.asarray(groups), int(self.val_splits), int(self.seed))
            except ValueError:
                folds = []
            if len(folds) >= 2:
                tr_idx, va_idx = folds[0]
        self.arch_ = self.arch(len(self.classes_))
        tr = Training(int(self.batch), float(self.lr), float(self.weight_decay))
        self.params_, self.history_ = train(self.arch_, tr, X[tr_idx], yi[tr_idx], X[va_idx], yi[va_idx],
                                            epochs=int(self.epochs), patience=int(self.patience),
                                            seed=int(self.seed), progress=progress)
        return self

    def summary(self) -> dict:
        """What training chose: epochs run, the epoch kept (best validation loss) and that loss."""
        h = self.history_
        vl = [e["val_loss"] for e in h]
        best = int(np.nanargmin(vl)) if np.isfinite(vl).any() else len(h) - 1
        return dict(epochs_run=len(h), best_epoch=best + 1, val_loss=None if not np.isfinite(vl[best]) else vl[best])

    def decision_function(self, X):
        X = np.asarray(X, np.float32)
        return in_chunks(functools.partial(_logits, self.arch_, self.params_), X, 256)

    def predict(self, X):
        return self.classes_[np.argmax(self.decision_function(X), 1)]

    @classmethod
    def from_params(cls, params: CNNParams, arch: Arch, hyper: dict) -> "CNN":
        """The estimator of saved weights (classify.model)."""
        est = cls(**hyper)
        est.arch_, est.params_ = arch, params
        est.classes_ = np.arange(arch.n_classes)
        est.n_features_in_ = arch.C * arch.F * arch.T
        return est
