"""U-SURF against a plain-numpy reference (direct pixel sums, no integral image), and its
invariances: brightness offset, contrast scale, unit norm, robustness to ±15° rotation."""
import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from iartec_jax.vision import surf


def texture(seed=0, size=160, blur=2.0):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), blur)
    return (img - img.min()) / (img.max() - img.min())


def ref_descriptor(img, x, y, s):
    """Plain numpy: boxes summed pixel by pixel (clipped to the image), same sampling rules (sample
    positions in float32, as the JAX code computes them, so pixel rounding agrees)."""
    H, W = img.shape
    x, y = np.float32(x), np.float32(y)
    off = (np.arange(20, dtype=np.float32) - np.float32(9.5)) * np.float32(s)
    size = max(2, 2 * int(round(s)))
    h = size // 2
    sig = 3.3 * s

    def box(r0, c0, r1, c1):
        r0, r1, c0, c1 = max(r0, 0), min(r1, H), max(c0, 0), min(c1, W)
        return float(img[r0:r1, c0:c1].sum()) if r1 > r0 and c1 > c0 else 0.0

    d = np.zeros((4, 4, 4))
    for i, oy in enumerate(off):
        for j, ox in enumerate(off):
            px, py = int(np.round(np.float32(x + ox))), int(np.round(np.float32(y + oy)))
            dx = box(py - h, px, py + h, px + h) - box(py - h, px - h, py + h, px)
            dy = box(py, px - h, py + h, px + h) - box(py - h, px - h, py, px + h)
            wgt = np.exp(-(float(ox) ** 2 + float(oy) ** 2) / (2 * sig ** 2))
            dx, dy = dx * wgt, dy * wgt
            d[i // 5, j // 5] += [dx, dy, abs(dx), abs(dy)]
    d = d.reshape(64)
    return d / np.linalg.norm(d)


@settings(max_examples=15, deadline=None)
@given(st.floats(10, 150), st.floats(10, 150), st.sampled_from([1.0, 1.6, 2.0, 3.0]), st.integers(0, 3))
@example(10.0, 10.999999999999972, 1.0, 0)                             # float32 rounding of the position
def test_matches_numpy_reference(x, y, s, seed):
    img = texture(seed)
    got = np.asarray(surf.descriptors(img[None], np.array([[x, y]], np.float32), s))[0, 0]
    np.testing.assert_allclose(got, ref_descriptor(img - img.mean(), x, y, s), atol=2e-4)   # descriptors removes the mean


def test_integral_image_and_box_sum():
    img = texture(1, 40)
    ii = surf.integral_image(img)
    np.testing.assert_allclose(float(surf.box_sum(ii, 3, 5, 17, 30)), img[3:17, 5:30].sum(), rtol=1e-5)
    assert float(surf.box_sum(ii, -5, -5, 2, 3)) == pytest.approx(img[:2, :3].sum(), rel=1e-5)
    assert float(surf.box_sum(ii, 10, 10, 5, 12)) == 0.0


def test_offset_contrast_invariance_and_unit_norm():
    img = texture(2)
    kp = surf.grid_keypoints(img.shape, 25, 2.0)
    d0 = np.asarray(surf.descriptors(img[None], kp, 2.0))[0]
    d1 = np.asarray(surf.descriptors((2.5 * img + 0.3)[None], kp, 2.0))[0]
    np.testing.assert_allclose(np.linalg.norm(d0, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(d1, d0, atol=2e-4)


@pytest.mark.parametrize("angle", [-15.0, 15.0])
def test_robust_to_small_rotations(angle):
    img = texture(3, 240, blur=3.0)
    c = (119.5, 119.5)
    M = cv2.getRotationMatrix2D(c, angle, 1.0)
    rot = cv2.warpAffine(img, M, (240, 240), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    kp = surf.grid_keypoints((240, 240), 16, 2.5, margin=80)
    kp_rot = (np.c_[kp, np.ones(len(kp))] @ M.T).astype(np.float32)
    a = np.asarray(surf.descriptors(img[None], kp, 2.5))[0]
    b = np.asarray(surf.descriptors(rot[None], kp_rot, 2.5))[0]
    same = np.sum(a * b, 1)                                            # cosine similarity, matched
    other = a @ b.T
    np.fill_diagonal(other, -1)
    assert np.median(same) > 0.8
    # nearest-neighbour matching recovers most correspondences
    assert np.mean(np.argmax(a @ b.T, 1) == np.arange(len(a))) >= 0.8


def test_batched_jit_and_grad():
    imgs = np.stack([texture(4, 96), texture(5, 96)])
    kp = surf.grid_keypoints((96, 96), 9, 1.5)
    f = jax.jit(surf.descriptors, static_argnums=2)
    np.testing.assert_allclose(np.asarray(f(imgs, kp, 1.5)), np.asarray(surf.descriptors(imgs, kp, 1.5)), atol=1e-6)
    np.testing.assert_allclose(np.asarray(f(imgs, kp, 1.5))[1], np.asarray(surf.descriptors(imgs[1:], kp, 1.5))[0],
                               atol=1e-6)
    g = jax.grad(lambda im: surf.descriptors(im[None], kp, 1.5)[0, 0, 0])(jnp.asarray(imgs[0]))
    assert np.all(np.isfinite(np.asarray(g))) and float(jnp.abs(g).sum()) > 0


def test_grey_conversion_and_small_images():
    rgb = (np.random.default_rng(0).random((8, 9, 3)) * 255).astype(np.uint8)
    g = surf.to_grey(rgb)
    assert g.shape == (8, 9) and g.max() <= 1.0
    np.testing.assert_allclose(g, cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) / 255.0, atol=1 / 255 + 1e-6)
    with pytest.raises(ValueError, match="too small"):
        surf.grid_keypoints((30, 30), 10, 2.0)
