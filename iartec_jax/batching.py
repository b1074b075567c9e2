"""Fixed-size chunks: apply a jitted function to a long array in pieces of one shape, so that it
compiles once whatever the array's length and memory stays bounded by the chunk."""
from __future__ import annotations

import numpy as np


def in_chunks(fn, X, chunk: int) -> np.ndarray:
    """fn applied to X along axis 0 in chunks of exactly `chunk` rows (the last padded by repeating
    its final row, the padding dropped), so a jitted fn compiles once for any n. Returns the
    concatenated results as numpy."""
    out = []
    for i in range(0, len(X), chunk):
        x = X[i:i + chunk]
        pad = chunk - len(x)
        if pad:
            x = np.concatenate([x, np.repeat(x[-1:], pad, 0)], 0)
        out.append(np.asarray(fn(x))[: chunk - pad])
    return np.concatenate(out) if out else np.zeros((0, 0), np.float32)
