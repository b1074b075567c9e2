"""Statistical features of windowed time series (thesis §8.3.2, Eq 8.1), in JAX.

For windows x (n, L, C): raw moments E[x^k] and central moments E[(x − μ)^k] of orders 1…k, median,
min, max, standard deviation, and spectral band powers: the mean periodogram power of the
de-meaned window in `n_bands` log-spaced bands between `f_lo` and the Nyquist frequency, as log10.
All pure jnp, jit/vmap-able, differentiable (except median/min/max at ties).
"""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

STATS = ("mean", "std", "min", "max", "median")


def moments(x, order: int = 4):
    """Raw moments (n, order, C) of orders 1…order and central moments (n, order − 1, C) of
    orders 2…order over axis 1 of x (n, L, C) (Eq 8.1)."""
    raw = jnp.stack([jnp.mean(x**k, 1) for k in range(1, order + 1)], 1)
    d = x - jnp.mean(x, 1, keepdims=True)
    central = jnp.stack([jnp.mean(d**k, 1) for k in range(2, order + 1)], 1)
    return raw, central


def band_edges(rate: float, n_bands: int, f_lo: float = 0.5) -> np.ndarray:
    """Band edges [Hz] (n_bands + 1,), log-spaced from f_lo to the Nyquist frequency rate/2."""
    return np.geomspace(max(f_lo, 1e-3), rate / 2, n_bands + 1)


def band_powers(x, rate: float, n_bands: int = 6, f_lo: float = 0.5):
    """log10 mean periodogram power (n, n_bands, C) of the de-meaned windows x (n, L, C)."""
    L = x.shape[1]
    d = x - jnp.mean(x, 1, keepdims=True)
    spec = jnp.abs(jnp.fft.rfft(d * jnp.hanning(L)[None, :, None], axis=1)) ** 2 / L
    f = np.fft.rfftfreq(L, 1.0 / rate)
    edges = band_edges(rate, n_bands, f_lo)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (f >= a) & (f < b) if b < edges[-1] else (f >= a) & (f <= b)
        if not m.any():                                # band narrower than the frequency resolution
            m = np.zeros_like(f, bool)
            m[int(np.argmin(np.abs(f - 0.5 * (a + b))))] = True
        out.append(jnp.mean(spec[:, np.where(m)[0], :], 1))
    return jnp.log10(jnp.stack(out, 1) + 1e-12)


def feature_names(names, order: int = 4, n_bands: int = 6, stats=STATS) -> list[str]:
    """Names of the columns `statistical_features` returns, for channel names `names`."""
    out = [f"{c}:{s}" for s in stats for c in names]
    out += [f"{c}:raw{k}" for k in range(1, order + 1) for c in names]
    out += [f"{c}:central{k}" for k in range(2, order + 1) for c in names]
    out += [f"{c}:band{b}" for b in range(n_bands) for c in names]
    return out


def statistical_features(x, rate: float, order: int = 4, n_bands: int = 6, stats=STATS, f_lo: float = 0.5):
    """Feature matrix (n, F) of windows x (n, L, C): the `stats`, raw and central moments up to
    `order`, and `n_bands` band powers per channel (columns as in feature_names)."""
    x = jnp.asarray(x, jnp.float32)
    fns = dict(mean=lambda v: jnp.mean(v, 1), std=lambda v: jnp.std(v, 1), min=lambda v: jnp.min(v, 1),
               max=lambda v: jnp.max(v, 1), median=lambda v: jnp.median(v, 1))
    parts = [fns[s](x) for s in stats]
    raw, central = moments(x, order)
    n = x.shape[0]
    parts += [raw.reshape(n, -1), central.reshape(n, -1)]
    if n_bands:
        parts.append(band_powers(x, rate, n_bands, f_lo).reshape(n, -1))
    return jnp.concatenate([p.reshape(n, -1) for p in parts], 1)


# ---- log spectrograms (the input of the CNN node) --------------------------------------------------

def spectrogram_layout(L: int, rate: float, segment: float = 0.32, hop: float = 0.08, f_max=None) -> tuple:
    """(segment samples, hop samples, frequency bins kept, frames) of the log spectrogram of a
    window of L samples at `rate` [Hz]: segments of `segment` s every `hop` s (at least 4 and 1
    samples), bins from 0 Hz up to f_max [Hz] (None: the Nyquist frequency)."""
    nper = max(4, int(round(segment * rate)))
    step = max(1, int(round(hop * rate)))
    if nper > L:
        raise ValueError(f"a {segment:g} s spectrogram segment ({nper} samples) is longer than the "
                         f"{L}-sample window")
    f = np.fft.rfftfreq(nper, 1.0 / rate)
    n_f = int(np.sum(f <= f_max + 1e-9)) if f_max is not None else len(f)
    return nper, step, max(n_f, 1), (L - nper) // step + 1


def log_spectrogram(x, rate: float, segment: float = 0.32, hop: float = 0.08, f_max=None):
    """Per-channel log10 power spectrogram (n, C, F, T) of windows x (n, L, C) [recording units]:
    Hann-windowed segments (`spectrogram_layout`), |rfft|² / segment length, the DC bin kept (it
    carries each channel's level). Pure jnp; jit/vmap-able and differentiable."""
    x = jnp.asarray(x, jnp.float32)
    nper, step, n_f, n_t = spectrogram_layout(x.shape[1], rate, segment, hop, f_max)
    idx = (np.arange(n_t) * step)[:, None] + np.arange(nper)[None, :]          # (T, nper)
    seg = x[:, idx, :] * jnp.asarray(np.hanning(nper + 2)[1:-1], jnp.float32)[None, None, :, None]
    p = jnp.abs(jnp.fft.rfft(seg, axis=2))[:, :, :n_f, :] ** 2 / nper         # (n, T, F, C)
    return jnp.log10(p + 1e-10).transpose(0, 3, 2, 1)


def spectrogram_names(names, L: int, rate: float, segment: float = 0.32, hop: float = 0.08, f_max=None) -> list[str]:
    """Column names of the flattened spectrogram (channel-major, then bin, then frame)."""
    nper, _, n_f, n_t = spectrogram_layout(L, rate, segment, hop, f_max)
    f = np.fft.rfftfreq(nper, 1.0 / rate)[:n_f]
    return [f"{c}:spec{fk:.3g}Hz_t{t}" for c in names for fk in f for t in range(n_t)]
