"""Time-series nodes against independent references: NaN2Number/Int2Float invariants, channel
selection, the Kaiser FIR design vs scipy.signal.firwin, decimation passband/stopband and
alignment vs scipy.signal.upfirdn, feature normalisation invariants."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import signal

from iartec_jax.classify import nodes

floats = hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=2, max_side=20),
                    elements=st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                                       st.sampled_from([np.nan, np.inf, -np.inf])))


@settings(max_examples=60, deadline=None)
@given(floats, st.floats(-10, 10, width=32))
def test_nan_to_number_replaces_only_non_finite(x, value):
    y = np.asarray(nodes.nan_to_number(x, value))
    assert np.all(np.isfinite(y))
    fin = np.isfinite(x)
    np.testing.assert_array_equal(y[fin], x[fin])
    np.testing.assert_allclose(y[~fin], value, rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(jax.jit(nodes.nan_to_number)(x, value)), y)


def test_int_to_float():
    y = nodes.int_to_float(np.arange(5, dtype=np.int64))
    assert y.dtype == jnp.float32 and np.asarray(y).tolist() == [0, 1, 2, 3, 4]


def test_channel_selector_patterns_and_errors():
    names = ["imu_wx", "imu_ax", "pro_curL", "pro_velL"]
    assert nodes.select_channels(names, ["imu_*"]) == [0, 1]
    assert nodes.select_channels(names, ["*"], ["*_vel*"]) == [0, 1, 2]
    assert nodes.select_channels(names, ["pro_curL", "imu_wx"]) == [0, 2]          # original order kept
    with pytest.raises(ValueError, match="'gps_x' matches no channel"):
        nodes.select_channels(names, ["gps_x"])
    with pytest.raises(ValueError, match="keeps no channel"):
        nodes.select_channels(names, ["imu_*"], ["imu_*"])


@pytest.mark.parametrize("rate,fp,fs,A", [(100, 8, 10, 70), (500, 40, 60, 60), (1000, 20, 50, 80)])
def test_kaiser_design_matches_scipy_firwin(rate, fp, fs, A):
    h = nodes.kaiser_lowpass(rate, fp, fs, A)
    n, beta = signal.kaiserord(A, 2 * (fs - fp) / rate)
    ref = signal.firwin(len(h), 0.5 * (fp + fs), window=("kaiser", signal.kaiser_beta(A)), fs=rate)
    assert abs(len(h) - n) <= 2                                         # same length rule (odd)
    np.testing.assert_allclose(h, ref / ref.sum(), atol=1e-9)
    w, H = signal.freqz(h, worN=4096, fs=rate)
    assert np.max(np.abs(np.abs(H[w <= fp]) - 1)) < 10 ** (-A / 20) * 3    # passband ripple
    assert 20 * np.log10(np.max(np.abs(H[w >= fs]))) < -A + 2             # stopband (Kaiser rule ±1.5 dB)


@settings(max_examples=12, deadline=None)
@given(st.sampled_from([(100, 20), (100, 50), (100, 10), (500, 25), (400, 50), (1000, 40)]),
       st.floats(0.02, 0.98), st.floats(0.0, 6.28))
def test_decimation_passband_and_stopband(rates, frac, phase):
    rate, target = rates
    stages = nodes.design_decimation(rate, target)
    q = int(round(rate / target))
    assert np.prod([s.q for s in stages]) == q
    t = np.arange(int(rate * 12)) / rate
    f_pass = frac * 0.8 * target / 2                                   # in the passband
    x = np.sin(2 * np.pi * f_pass * t + phase)[:, None]
    y = np.asarray(nodes.decimate(x, stages))[:, 0]
    assert len(y) == -(-len(t) // q)
    ts = t[::q]
    mid = slice(len(y) // 4, 3 * len(y) // 4)
    np.testing.assert_allclose(y[mid], np.sin(2 * np.pi * f_pass * ts + phase)[mid], atol=2e-3)   # gain 1, no delay
    f_stop = target / 2 + frac * (rate / 2 - target / 2)               # above the new Nyquist frequency
    z = np.asarray(nodes.decimate(np.sin(2 * np.pi * f_stop * t + phase)[:, None], stages))[:, 0]
    assert np.max(np.abs(z[mid])) < 10 ** (-60 / 20)                   # aliasing ≥ 60 dB down


def test_decimation_matches_upfirdn_single_stage():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((700, 3))
    st_, = nodes.design_decimation(100, 50)
    y = np.asarray(nodes.decimate(x, [st_]))
    pad = (len(st_.h) - 1) // 2
    xp = np.concatenate([np.repeat(x[:1], pad, 0), x, np.repeat(x[-1:], pad, 0)])
    ref = signal.upfirdn(st_.h, xp, down=1, axis=0)[2 * pad: 2 * pad + len(x)][::2]
    np.testing.assert_allclose(y, ref, atol=1e-5)


def test_decimation_rejects_non_integer_factor():
    with pytest.raises(ValueError, match="not an integer"):
        nodes.design_decimation(100, 30)


@settings(max_examples=15, deadline=None)          # each shape is a new compilation
@given(hnp.arrays(np.float64, st.tuples(st.integers(3, 40), st.integers(1, 6)), elements=st.floats(-1e3, 1e3)))
def test_normalization_invariants(F):
    F = F.astype(np.float32)
    n = nodes.fit_normalization(F)
    Z = np.asarray(nodes.normalize(n, F))
    assert np.all(np.isfinite(Z))
    sd = F.std(0)
    big = sd > 1e-2 * (1 + np.abs(F.mean(0)))
    np.testing.assert_allclose(Z.mean(0), 0, atol=1e-3 * (1 + np.abs(F).max() / np.maximum(sd, 1e-6)).max())
    np.testing.assert_allclose(Z[:, big].std(0), 1, rtol=1e-3)
    # affine invariance: normalised features do not depend on the units
    n2 = nodes.fit_normalization(3 * F[:, big] - 7)
    np.testing.assert_allclose(np.asarray(nodes.normalize(n2, 3 * F[:, big] - 7)), Z[:, big], atol=2e-3)
    np.testing.assert_allclose(np.asarray(jax.jit(nodes.normalize)(n, F)), Z, atol=1e-6)
