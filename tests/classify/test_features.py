"""Statistical features against numpy/scipy: moments (Eq 8.1), order statistics, band powers."""
import jax
import numpy as np
import pytest
import scipy.stats

from iartec_jax.classify import features


@pytest.fixture(scope="module")
def x():
    return np.random.default_rng(0).normal(size=(7, 128, 3)).astype(np.float32) * [1.0, 2.0, 0.5] + [0.0, 1.0, -3.0]


@pytest.mark.parametrize("mode", ["jit", "nojit"])
def test_statistics_and_moments_match_scipy(x, mode):
    f = jax.jit(features.statistical_features, static_argnums=(1, 2, 3)) if mode == "jit" else features.statistical_features
    F = np.asarray(f(x, 100.0, 4, 6))
    names = features.feature_names(["a", "b", "c"], 4, 6)
    assert F.shape == (7, len(names))
    col = {n: F[:, i] for i, n in enumerate(names)}
    np.testing.assert_allclose(col["b:median"], np.median(x[:, :, 1], 1), rtol=1e-5)
    np.testing.assert_allclose(col["c:std"], x[:, :, 2].std(1), rtol=1e-4)
    np.testing.assert_allclose(col["a:max"], x[:, :, 0].max(1), rtol=1e-6)
    np.testing.assert_allclose(col["b:raw3"], np.mean(x[:, :, 1] ** 3, 1), rtol=1e-4)
    for k in (2, 3, 4):
        np.testing.assert_allclose(col[f"c:central{k}"], scipy.stats.moment(x[:, :, 2], k, axis=1), rtol=2e-3, atol=1e-5)


def test_band_power_finds_a_tone():
    rate, L = 100.0, 400
    t = np.arange(L) / rate
    edges = features.band_edges(rate, 6)
    for f0 in (1.3, 7.0, 31.0):
        sig = np.sin(2 * np.pi * f0 * t)[None, :, None].astype(np.float32)
        bp = np.asarray(features.band_powers(sig, rate, 6))[0, :, 0]
        band = int(np.searchsorted(edges, f0) - 1)
        assert int(np.argmax(bp)) == band
        assert bp[band] > bp[(band + 2) % 6] + 3                     # 30 dB above a far band
    # an offset does not change band powers (de-meaned); a gain of 10 adds 2 decades
    base = np.asarray(features.band_powers(sig, rate, 6))
    real = base > -6                                                 # bands above float32 leakage
    np.testing.assert_allclose(np.asarray(features.band_powers(sig + 5.0, rate, 6))[real], base[real], atol=1e-2)
    np.testing.assert_allclose(np.asarray(features.band_powers(10 * sig, rate, 6))[real], base[real] + 2, atol=1e-3)
