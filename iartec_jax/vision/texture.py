"""Spectral texture of ground views: how a view's grey-level variance splits over scales and
orientations, measured by a bank of log-Gabor filters on its power spectrum (beyond the thesis,
whose features are U-SURF words; issue 15: features that carry to photographs of other materials
of a class).

The grey view is divided by its own mean (a brighter or dimmer exposure of the same ground gives
the same features) and its mean removed. By Parseval's theorem the mean squared response of a
linear filter with transfer function G is Σ_k |X_k|² |G_k|² / N⁴ for an N × N image with DFT X,
so the energies of every filter of the bank are one matrix product of the power spectrum with
the bank's squared transfer functions, with no inverse transform and no convolution.

Per scale (wavelength λ [px of the view]) the features are
- log of the scale's share of the total energy (its orientations' energies summed, ÷ total): the
  texture's spectrum, independent of its contrast;
- |c_1|, |c_2|, |c_3| ÷ |c_0| of the DFT c of the energies over the orientations: how directional
  the texture is at that scale, unchanged by rotating the view (a rotation shifts the energies
  over the orientations, which changes only the phases of c);
and, once, the log of the total energy (the contrast of the normalised view).
Pure JAX (jit/vmap-able); the bank is a numpy constant per view size.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from iartec_jax.batching import in_chunks

#: filter wavelengths [px of the view], one octave apart
WAVELENGTHS = (3.0, 6.0, 12.0, 24.0, 48.0, 96.0)
N_ORIENTATIONS = 6
#: radial bandwidth: the σ of log(f / f0) (0.55: about an octave at half height, so neighbouring
#: scales overlap)
RADIAL_SIGMA = 0.55
#: angular σ [rad] of each orientation's Gaussian (neighbouring orientations π/6 apart overlap)
ANGULAR_SIGMA = np.pi / N_ORIENTATIONS / 1.2


def n_features(wavelengths=WAVELENGTHS) -> int:
    """Number of texture features: 4 per scale and the total energy."""
    return 4 * len(wavelengths) + 1


def feature_names(wavelengths=WAVELENGTHS) -> list[str]:
    out = [f"texture:share_{lam:g}px" for lam in wavelengths]
    out += [f"texture:orient{k}_{lam:g}px" for lam in wavelengths for k in (1, 2, 3)]
    return out + ["texture:log_energy"]


def log_gabor(fy, fx, wavelengths=WAVELENGTHS, n_orient: int = N_ORIENTATIONS) -> np.ndarray:
    """Log-Gabor transfer functions (Hy, Wx, S · O) (scale-major) at the frequencies fy (Hy, 1),
    fx (1, Wx) [cycles/px] (a DFT grid, full or rfft). DC is left out, and so are the Nyquist row
    and column of an even size (±f fall in one bin there, so an oblique filter's response to it
    depends on which sign one takes)."""
    f = np.sqrt(fx * fx + fy * fy)
    th = np.arctan2(fy, fx)
    out = []
    for lam in wavelengths:
        rad = np.exp(-np.log(np.maximum(f, 1e-12) * lam) ** 2 / (2 * RADIAL_SIGMA ** 2))
        rad[0, 0] = 0.0
        rad[np.abs(fy[:, 0]) == 0.5, :] = 0.0
        rad[:, np.abs(fx[0]) == 0.5] = 0.0
        for o in range(n_orient):
            d = np.angle(np.exp(2j * (th - o * np.pi / n_orient))) / 2   # orientation difference mod π
            out.append(rad * np.exp(-d * d / (2 * ANGULAR_SIGMA ** 2)))
    return np.stack(out, -1)


@functools.lru_cache(maxsize=8)
def bank(H: int, W: int, wavelengths=WAVELENGTHS, n_orient: int = N_ORIENTATIONS) -> np.ndarray:
    """Squared `log_gabor` transfer functions on the rfft2 grid of an (H, W) image, as a matrix
    (H · (W//2 + 1), S · O), with the interior rfft columns counted twice (each stands for itself
    and its mirror), so that P.ravel() @ bank = Σ over the full spectrum."""
    fx = np.fft.rfftfreq(W)[None, :]
    B = log_gabor(np.fft.fftfreq(H)[:, None], fx, wavelengths, n_orient) ** 2
    mult = np.full(fx.shape[1], 2.0)
    mult[0] = 1.0                                                # (the Nyquist column is zero)
    return (B * mult[None, :, None]).reshape(H * fx.shape[1], -1).astype(np.float32)


def normalised_grey(views):
    """Grey views (N, H, W) [0, 1] divided by their mean and with it removed: zero mean,
    unchanged by a scaling of the brightness."""
    g = jnp.asarray(views, jnp.float32)
    m = jnp.mean(g, axis=(1, 2), keepdims=True)
    return g / jnp.maximum(m, 1e-6) - jnp.where(m > 1e-6, 1.0, 0.0)


def _energies(g, B, n_scales: int, n_orient: int):
    N, H, W = g.shape
    P = jnp.abs(jnp.fft.rfft2(g)) ** 2 / float(H * W) ** 2
    return (P.reshape(N, -1) @ B).reshape(N, n_scales, n_orient)


def _features(E):
    E = E + 1e-12
    tot = jnp.sum(E, axis=(1, 2))
    share = jnp.log(jnp.sum(E, 2) / tot[:, None])
    c = jnp.abs(jnp.fft.fft(E, axis=2))
    harm = (c[:, :, 1:4] / c[:, :, :1]).reshape(len(E), -1)
    return jnp.concatenate([share, harm, jnp.log(tot)[:, None]], 1)


def energies(views, wavelengths=WAVELENGTHS, n_orient: int = N_ORIENTATIONS):
    """Mean squared filter responses (N, S, O) of the normalised grey views (N, H, W) for
    each scale and orientation of the bank (Parseval: from the power spectrum)."""
    g = normalised_grey(views)
    B = jnp.asarray(bank(g.shape[1], g.shape[2], tuple(wavelengths), n_orient))
    return _energies(g, B, len(wavelengths), n_orient)


def spectral_texture(views, wavelengths=WAVELENGTHS, n_orient: int = N_ORIENTATIONS):
    """Texture features (N, 4·S + 1) of grey views (N, H, W) in [0, 1] (module docstring):
    per scale the log energy share, then per scale the three orientation harmonics, then the log
    total energy. A flat view (no variance) gives finite values (energies floored at 1e-12)."""
    if n_orient < 4:
        raise ValueError(f"n_orient must be ≥ 4 (three orientation harmonics), got {n_orient}")
    return _features(energies(views, wavelengths, n_orient))


@functools.lru_cache(maxsize=8)
def _compiled(H: int, W: int):
    B = jnp.asarray(bank(H, W))                  # an argument of the program, not a constant in it
    f = jax.jit(lambda v, B: _features(_energies(normalised_grey(v), B, len(WAVELENGTHS), N_ORIENTATIONS)))
    return lambda v: f(v, B)


def texture_features(views, batch: int = 16) -> np.ndarray:
    """`spectral_texture` of grey views (N, H, W) with the default bank, jitted, in chunks of
    `batch` views (the last one padded: one compilation per view size, whatever the number of
    views)."""
    v = np.asarray(views, np.float32)
    if not len(v):
        return np.zeros((0, n_features()), np.float32)
    return np.asarray(in_chunks(_compiled(v.shape[1], v.shape[2]), v, batch), np.float32)
