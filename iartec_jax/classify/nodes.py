"""Time-series nodes of the proprioceptive node chain (thesis §8.3.2), applied to a run's
continuous stream X (T, C) [recording units] before it is cut into windows, so that filters see no
window edges: NaN2Number, Int2Float, ChannelNameSelector, Decimation (multi-stage FIR low-pass,
then downsampling), and the feature-space GaussianFeatureNormalization.

The numeric nodes are pure jnp functions; `Decimation` designs its filters in numpy once (Kaiser
windowed sinc) and filters in JAX. Lengths are padded to buckets so runs of different lengths share
compiled code.
"""
from __future__ import annotations

import fnmatch
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


def nan_to_number(x, value: float = 0.0):
    """NaN2Number: NaN and ±inf entries of x replaced by `value`; finite entries unchanged."""
    x = jnp.asarray(x)
    return jnp.where(jnp.isfinite(x), x, jnp.asarray(value, x.dtype))


def int_to_float(x):
    """Int2Float: x as float32 (integer counts, booleans, float64 logs)."""
    return jnp.asarray(x, jnp.float32)


def select_channels(names, include=("*",), exclude=(), *, strict: bool = True) -> list[int]:
    """ChannelNameSelector: indices of the channels whose names match any `include` pattern
    (exact names or shell patterns, `imu_*`) and no `exclude` pattern, in the original order.
    strict: an include entry that matches no channel raises ValueError naming it."""
    names = list(names)
    for pat in include:
        if strict and not fnmatch.filter(names, pat):
            raise ValueError(f"channel {pat!r} matches no channel (have {', '.join(names[:8])}"
                             f"{', …' if len(names) > 8 else ''})")
    keep = [i for i, n in enumerate(names)
            if any(fnmatch.fnmatchcase(n, p) for p in include) and not any(fnmatch.fnmatchcase(n, p) for p in exclude)]
    if not keep:
        raise ValueError("channel selection keeps no channel")
    return keep


# ---- decimation ----------------------------------------------------------------------------------

class Stage(NamedTuple):
    """One decimation stage: FIR taps h (odd length, linear phase) and the downsampling factor q."""

    h: np.ndarray
    q: int


def _factor(q: int, max_stage: int = 8) -> list[int]:
    """Split the factor q into stage factors ≤ max_stage (largest first, as multi-stage designs do)."""
    primes, n, p = [], q, 2
    while n > 1:
        while n % p == 0:
            primes.append(p)
            n //= p
        p += 1
    stages = []
    for f in sorted(primes, reverse=True):
        for i, s in enumerate(stages):
            if s * f <= max_stage:
                stages[i] = s * f
                break
        else:
            stages.append(f)
    return sorted(stages, reverse=True) or [1]


def kaiser_lowpass(rate: float, f_pass: float, f_stop: float, atten_db: float = 70.0) -> np.ndarray:
    """Linear-phase low-pass FIR taps (odd length, unit DC gain) by the Kaiser window method:
    passband to f_pass [Hz], stopband from f_stop [Hz] with `atten_db` attenuation, at `rate` [Hz]."""
    if not 0 < f_pass < f_stop <= rate / 2 + 1e-9:
        raise ValueError(f"need 0 < f_pass ({f_pass}) < f_stop ({f_stop}) ≤ rate/2 ({rate / 2})")
    A = atten_db
    beta = 0.1102 * (A - 8.7) if A > 50 else (0.5842 * (A - 21) ** 0.4 + 0.07886 * (A - 21) if A > 21 else 0.0)
    width = 2 * math.pi * (f_stop - f_pass) / rate
    n = int(math.ceil((A - 7.95) / (2.285 * width))) + 1
    n += 1 - n % 2                                             # odd: an integer group delay
    fc = 0.5 * (f_pass + f_stop) / rate                          # cycles per sample
    k = np.arange(n) - (n - 1) / 2
    h = 2 * fc * np.sinc(2 * fc * k) * np.kaiser(n, beta)
    return h / h.sum()


def design_decimation(rate: float, target_rate: float, passband: float = 0.8, atten_db: float = 70.0) -> list[Stage]:
    """Stages that take `rate` [Hz] down to `target_rate` [Hz] (rate/target_rate must be an integer).

    The final passband is [0, passband · target_rate/2]; every stage removes what would alias into
    it: stage s with output rate f_s has its stopband from f_s − f_pass (f_s/2 for the last stage),
    so nothing above the final Nyquist frequency survives `atten_db` dB down."""
    ratio = rate / target_rate
    q = int(round(ratio))
    if q < 1 or abs(ratio - q) > 1e-6 * ratio:
        raise ValueError(f"Decimation: rate {rate:g} Hz / target_rate {target_rate:g} Hz = {ratio:.6g} is not an integer")
    f_pass = passband * target_rate / 2
    stages, f_in = [], rate
    factors = _factor(q)
    for i, qs in enumerate(factors):
        if qs == 1:
            break
        f_out = f_in / qs
        f_stop = f_out / 2 if i == len(factors) - 1 else f_out - f_pass
        stages.append(Stage(kaiser_lowpass(f_in, f_pass, f_stop, atten_db), qs))
        f_in = f_out
    return stages


def _bucket(n: int) -> int:
    return max(256, 1 << (n - 1).bit_length())


@functools.partial(jax.jit, static_argnames=("q",))
def _fir_down(x, h, q: int):
    """'same'-aligned linear-phase filtering of x (T, C) along time, then every q-th sample."""
    pad = (h.shape[0] - 1) // 2
    xp = jnp.concatenate([jnp.repeat(x[:1], pad, 0), x, jnp.repeat(x[-1:], pad, 0)], 0)   # edge hold
    y = jax.vmap(lambda c: jnp.convolve(c, h[::-1], mode="valid"), in_axes=1, out_axes=1)(xp)
    return y[::q]


def decimate(x, stages: list[Stage]):
    """Decimation of a stream x (T, C) by the designed stages; returns (ceil(T/q), C), sample 0 kept
    (output sample k is input sample k·q, filtered)."""
    x = jnp.asarray(x, jnp.float32)
    for st in stages:
        T = x.shape[0]
        Tb = _bucket(T)
        xb = jnp.concatenate([x, jnp.repeat(x[-1:], Tb - T, 0)], 0) if Tb > T else x
        x = _fir_down(xb, jnp.asarray(st.h, jnp.float32), st.q)[: -(-T // st.q)]
    return x


# ---- feature normalisation ------------------------------------------------------------------------

class Normalization(NamedTuple):
    """GaussianFeatureNormalization: per-feature mean (F,) and scale (F,) from the training data."""

    mean: jax.Array
    scale: jax.Array


def fit_normalization(F) -> Normalization:
    """Mean and standard deviation of training features F (n, F); a constant feature gets scale 1."""
    F = jnp.asarray(F, jnp.float32)
    sd = jnp.std(F, 0)
    return Normalization(jnp.mean(F, 0), jnp.where(sd > 1e-12 * (1 + jnp.abs(jnp.mean(F, 0))), sd, 1.0))


def normalize(norm: Normalization, F):
    """(F − mean) / scale."""
    return (jnp.asarray(F, jnp.float32) - norm.mean) / norm.scale
