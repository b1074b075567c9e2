"""The CNN node: log spectrograms against scipy.signal, the network's forward pass against a plain
numpy/scipy implementation, its loss gradient against central differences, training on runs it
has not seen (early-stopped on an inner run-grouped split, seeded), the chain and the model files
with the built-in "cnn" spec, and clear errors."""
import copy

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import signal

from iartec_jax.classify import chain, cnn, datasets, features, model, spec as S
from tests.classify.helpers import write_dataset
from tests.conftest import enable_x64

SMALL = dict(c1=4, c2=8, hidden=16, epochs=40, batch=32, patience=6)


def test_log_spectrogram_matches_scipy():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 170, 2)).astype(np.float32)
    rate = 100.0
    got = np.asarray(features.log_spectrogram(x, rate, 0.32, 0.08))
    nper, step, n_f, n_t = features.spectrogram_layout(170, rate, 0.32, 0.08)
    assert got.shape == (3, 2, n_f, n_t) == (3, 2, 17, 18)
    win = np.hanning(nper + 2)[1:-1]
    f, t, Z = signal.stft(x.astype(np.float64), rate, window=win, nperseg=nper, noverlap=nper - step, boundary=None,
                          padded=False, detrend=False, axis=1, scaling="spectrum")
    ref = np.log10(np.abs(Z) ** 2 * win.sum() ** 2 / nper + 1e-10)       # scipy scales by 1/Σw
    np.testing.assert_allclose(got, np.moveaxis(ref, 1, 2)[:, :, :n_f, :n_t], atol=2e-4)
    # f_max keeps the bins up to it
    assert features.spectrogram_layout(170, rate, 0.32, 0.08, f_max=20.0)[2] == int(np.sum(f <= 20.0))
    with pytest.raises(ValueError, match="longer than"):
        features.spectrogram_layout(20, rate, 0.32, 0.08)


def _numpy_forward(p, arch, X):
    """The network in numpy/scipy: 'same' cross-correlation, 2×2 max-pool, time mean, dense."""
    x = X.reshape(-1, arch.C, arch.F, arch.T).astype(np.float64)

    def conv(x, w, b):
        out = np.zeros((x.shape[0], w.shape[0], x.shape[2], x.shape[3]))
        for n in range(x.shape[0]):
            for o in range(w.shape[0]):
                out[n, o] = b[o] + sum(signal.correlate2d(x[n, i], w[o, i], mode="same") for i in range(w.shape[1]))
        return out

    h = np.maximum(conv(x, np.asarray(p.conv1_w), np.asarray(p.conv1_b)), 0)
    F2, T2 = -(-h.shape[2] // 2), -(-h.shape[3] // 2)
    hp = np.full(h.shape[:2] + (2 * F2, 2 * T2), -np.inf)
    hp[:, :, :h.shape[2], :h.shape[3]] = h
    h = hp.reshape(h.shape[0], h.shape[1], F2, 2, T2, 2).max((3, 5))
    h = np.maximum(conv(h, np.asarray(p.conv2_w), np.asarray(p.conv2_b)), 0).mean(3).reshape(h.shape[0], -1)
    h = np.maximum(h @ np.asarray(p.dense_w) + np.asarray(p.dense_b), 0)
    return h @ np.asarray(p.out_w) + np.asarray(p.out_b)


def test_forward_matches_a_numpy_network_and_the_gradient_finite_differences():
    arch = cnn.Arch(C=2, F=5, T=7, c1=3, c2=4, hidden=6, n_classes=3, dropout=0.0)
    p = cnn.init(jax.random.PRNGKey(1), arch)
    p = p._replace(conv1_b=p.conv1_b + 0.1, conv2_b=p.conv2_b - 0.05, dense_b=p.dense_b + 0.02)
    X = np.random.default_rng(2).standard_normal((4, 2 * 5 * 7)).astype(np.float32)
    np.testing.assert_allclose(np.asarray(cnn.forward(p, arch, X)), _numpy_forward(p, arch, X), rtol=1e-4, atol=1e-5)
    with enable_x64():
        p64 = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64), p)
        X64, y, w = jnp.asarray(X, jnp.float64), jnp.array([0, 1, 2, 1]), jnp.array([1.0, 0.5, 2.0, 1.0])
        f = lambda q: cnn.loss(q, arch, X64, y, w)                            # noqa: E731
        g = jax.grad(f)(p64)
        rng = np.random.default_rng(3)
        for name in ("conv1_w", "conv2_b", "dense_w", "out_w"):
            a = getattr(p64, name)
            i = tuple(int(rng.integers(0, s)) for s in a.shape)
            e = 1e-6
            fd = (f(p64._replace(**{name: a.at[i].add(e)})) - f(p64._replace(**{name: a.at[i].add(-e)}))) / (2 * e)
            assert abs(float(getattr(g, name)[i]) - float(fd)) <= 1e-6 + 1e-5 * abs(float(fd)), name


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    root = write_dataset(tmp_path_factory.mktemp("cnn"), n_runs=4, seconds=8.0)
    sp = S.load_spec("cnn")
    sp["nodes"]["CNN"].update(SMALL)
    runs, classes = datasets.load_dataset(root, min_seconds=sp["source"]["min_seconds"])
    return sp, chain.extract(sp, runs, classes)


def test_the_cnn_chain_classifies_runs_it_has_not_seen(synth):
    sp, d = synth
    assert d.feature_shape == (3, 17, 18) and d.F.shape == (len(d.y), 3 * 17 * 18)
    assert all(n.split(":")[0] in d.channels for n in d.feature_names) and len(d.feature_names) == d.F.shape[1]
    m = chain.cross_validate(sp, d)                       # run-grouped: test runs unseen in training
    assert m["window_accuracy"] >= 0.9, m["window_accuracy"]


def test_training_is_seeded_early_stopped_and_the_model_files_round_trip(synth, tmp_path):
    sp, d = synth
    mdl = chain.fit(sp, d)
    hist = mdl.estimator.history_
    assert all(np.isfinite(h["val_loss"]) for h in hist)             # an inner run-grouped split was held out
    best = int(np.argmin([h["val_loss"] for h in hist]))
    assert len(hist) == SMALL["epochs"] or len(hist) - 1 - best == SMALL["patience"]
    assert mdl.params["best_epoch"] == best + 1 and mdl.params["epochs_run"] == len(hist)
    again = chain.fit(sp, d)
    np.testing.assert_array_equal(chain.decision(mdl, d.F), chain.decision(again, d.F))
    model.save(mdl, tmp_path / "m")
    back = model.load(tmp_path / "m")
    np.testing.assert_array_equal(chain.decision(back, d.F), chain.decision(mdl, d.F))
    assert back.spec["nodes"]["CNN"] == sp["nodes"]["CNN"]
    np.testing.assert_array_equal(chain.predict(back, d.F), np.argmax(chain.decision(mdl, d.F), 1))


def test_spec_and_input_errors(synth):
    doc = copy.deepcopy(S.CNN_CHAIN)
    doc["node_chain"] = [n for n in doc["node_chain"] if n["node"] != "Spectrogram_Features"]
    doc["node_chain"].insert(4, dict(node="Statistical_Features"))
    with pytest.raises(S.SpecError, match="CNN node needs a Spectrogram_Features"):
        S.parse_spec(doc)
    doc = copy.deepcopy(S.CNN_CHAIN)
    doc["node_chain"].insert(4, dict(node="Statistical_Features"))
    with pytest.raises(S.SpecError, match="exactly one of the nodes Statistical_Features or Spectrogram_Features"):
        S.parse_spec(doc)
    doc = copy.deepcopy(S.CNN_CHAIN)
    next(n for n in doc["node_chain"] if n["node"] == "CNN")["parameters"]["lr"] = -1
    with pytest.raises(S.SpecError, match=r"node 9 \(CNN\): 'lr'"):
        S.parse_spec(doc)
    est = cnn.CNN(shape=(3, 17, 18))
    with pytest.raises(ValueError, match="spectrogram features"):
        est.fit(np.zeros((4, 10)), [0, 1, 0, 1])
    X = np.zeros((4, 3 * 17 * 18))
    X[1, 5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        est.fit(X, [0, 1, 0, 1])
