"""Spectral texture features: the Parseval shortcut against filtering in the image plane (numpy
full-plane FFTs, the log-Gabor filters built here from their definition), gratings land in their
scale and orientation, and the invariances the features are built for."""
from __future__ import annotations

import numpy as np
import pytest

from iartec_jax.vision import texture


def _log_gabor_plane(H, W, lam, theta):
    """The filter's transfer function on the full (H, W) frequency plane, from its definition."""
    fy = np.fft.fftfreq(H)[:, None]
    fx = np.fft.fftfreq(W)[None, :]
    f = np.hypot(fx, fy)
    rad = np.zeros_like(f)
    nz = f > 0
    rad[nz] = np.exp(-np.log(f[nz] * lam) ** 2 / (2 * texture.RADIAL_SIGMA ** 2))
    rad[np.abs(fy[:, 0]) == 0.5, :] = 0.0          # the Nyquist row and column of an even size are left out
    rad[:, np.abs(fx[0]) == 0.5] = 0.0
    ang = np.arctan2(fy, fx) - theta
    d = np.arctan2(np.sin(2 * ang), np.cos(2 * ang)) / 2            # orientation difference mod π
    return rad * np.exp(-d ** 2 / (2 * texture.ANGULAR_SIGMA ** 2))


@pytest.mark.parametrize("H,W", [(64, 64), (48, 40), (33, 50)])
def test_energies_equal_mean_squared_responses_filtered_in_the_image_plane(H, W):
    rng = np.random.default_rng(H * W)
    grey = rng.uniform(0.1, 0.9, (2, H, W)).astype(np.float32)
    E = np.asarray(texture.energies(grey))
    g = grey / grey.mean(axis=(1, 2), keepdims=True) - 1.0
    for n in range(2):
        X = np.fft.fft2(g[n].astype(np.float64))
        for s, lam in enumerate(texture.WAVELENGTHS):
            for o in range(texture.N_ORIENTATIONS):
                G = _log_gabor_plane(H, W, lam, o * np.pi / texture.N_ORIENTATIONS)
                r = np.fft.ifft2(X * G)                  # complex (the filter is one-sided in frequency)
                ref = np.mean(np.abs(r) ** 2)
                assert E[n, s, o] == pytest.approx(ref, rel=2e-4, abs=1e-9), (lam, o)


@pytest.mark.parametrize("lam_i,orient", [(2, 1), (3, 4), (1, 2)])
def test_a_grating_lands_in_its_scale_and_orientation(lam_i, orient):
    lam = texture.WAVELENGTHS[lam_i]
    a = orient * np.pi / texture.N_ORIENTATIONS
    yy, xx = np.mgrid[0:128, 0:128].astype(np.float64)
    g = 0.5 + 0.3 * np.cos(2 * np.pi * (xx * np.cos(a) + yy * np.sin(a)) / lam)
    E = np.asarray(texture.energies(g[None].astype(np.float32)))[0]
    s, o = np.unravel_index(np.argmax(E), E.shape)
    assert (s, o) == (lam_i, orient)
    F = np.asarray(texture.spectral_texture(g[None].astype(np.float32)))[0]
    S = len(texture.WAVELENGTHS)
    assert np.argmax(F[:S]) == lam_i                       # the largest energy share
    assert F[S + 3 * lam_i] > 0.5                          # strongly directional at its scale


def test_brightness_rotation_and_contrast():
    rng = np.random.default_rng(3)
    base = rng.uniform(0.2, 0.8, (96, 96))
    import cv2
    base = cv2.GaussianBlur(base, (0, 0), 1.5) + 0.05 * rng.normal(size=(96, 96))
    v = base[None].astype(np.float32)
    F = np.asarray(texture.spectral_texture(v))[0]
    # a dimmer exposure of the same ground: the same features
    np.testing.assert_allclose(np.asarray(texture.spectral_texture(0.4 * v))[0], F, rtol=1e-4, atol=1e-5)
    # the view turned by 90°: the orientation energies shift by three places; shares and harmonics stay
    Fr = np.asarray(texture.spectral_texture(np.ascontiguousarray(np.rot90(v, axes=(1, 2)))))[0]
    np.testing.assert_allclose(Fr, F, rtol=2e-3, atol=2e-3)
    # twice the contrast about the mean: only the log energy changes, by log 4
    m = base.mean()
    v2 = (m + 2 * (base - m))[None].astype(np.float32)
    F2 = np.asarray(texture.spectral_texture(v2))[0]
    np.testing.assert_allclose(F2[:-1], F[:-1], rtol=1e-4, atol=1e-4)
    assert F2[-1] - F[-1] == pytest.approx(np.log(4.0), abs=1e-4)


def test_flat_and_black_views_give_finite_features():
    v = np.stack([np.full((40, 40), 0.5), np.zeros((40, 40))]).astype(np.float32)
    F = texture.texture_features(v)
    assert F.shape == (2, texture.n_features()) and np.all(np.isfinite(F))
    assert len(texture.feature_names()) == texture.n_features()
    assert texture.texture_features(np.zeros((0, 40, 40), np.float32)).shape == (0, texture.n_features())
