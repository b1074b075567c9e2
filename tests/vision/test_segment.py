"""The segmentation overlay: half image, half class colour, and a key naming every class."""
import numpy as np

from iartec_jax.vision import segment


def test_overlay_blends_and_keys_every_class():
    rng = np.random.default_rng(0)
    img = rng.random((120, 300, 3))
    labels = np.zeros((120, 300), int)
    labels[:, 150:] = 2
    out = segment.overlay(img, labels, ["grass", "sand", "tile"])
    assert out.dtype == np.uint8 and out.shape[1] == 300 and out.shape[0] > 120
    want = np.clip(0.5 * img + 0.5 * segment.PALETTE[labels], 0, 1)[..., ::-1] * 255
    assert np.max(np.abs(out[:120].astype(float) - want)) <= 1.0               # the blend, BGR
    key = out[120:].reshape(-1, 3)
    for i in range(3):                                                           # a swatch per class
        bgr = np.round(segment.PALETTE[i][::-1] * 255).astype(np.uint8)
        assert np.any(np.all(key == bgr, 1)), i
    assert not np.any(np.all(key == np.round(segment.PALETTE[3][::-1] * 255).astype(np.uint8), 1))
