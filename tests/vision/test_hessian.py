"""Fast-Hessian: box responses against explicit kernels (scipy.ndimage), blob centres and scales,
and the threshold adjuster reaching a target count."""
import cv2
import numpy as np
import pytest
from scipy import ndimage

from iartec_jax.vision import hessian, surf


def kernels(L):
    l = L // 3
    w = 2 * l - 1
    kyy = np.zeros((L, w))
    kyy[:l], kyy[l:2 * l], kyy[2 * l:] = 1, -2, 1
    kxy = np.zeros((2 * l + 1, 2 * l + 1))
    kxy[:l, :l], kxy[l + 1:, l + 1:], kxy[:l, l + 1:], kxy[l + 1:, :l] = 1, 1, -1, -1
    return kyy.T, kyy, kxy


@pytest.mark.parametrize("L", [9, 15, 21])
def test_box_responses_match_explicit_kernels(L):
    rng = np.random.default_rng(L)
    img = cv2.GaussianBlur(rng.random((80, 90)).astype(np.float32), (0, 0), 1.5)
    dxx, dyy, dxy = (np.asarray(a) for a in hessian.responses(surf.integral_image(img), L))
    kxx, kyy, kxy = kernels(L)
    m = L
    for got, k in ((dxx, kxx), (dyy, kyy), (dxy, kxy)):
        ref = ndimage.correlate(img.astype(np.float64), k, mode="constant") / L ** 2
        np.testing.assert_allclose(got[m:-m, m:-m], ref[m:-m, m:-m], atol=5e-5)   # float32 integral image


@pytest.mark.parametrize("sigma", [2.4, 4.2])
def test_blobs_are_found_at_their_centre_and_scale(sigma):
    yy, xx = np.mgrid[0:128, 0:128]
    img = np.exp(-((xx - 61.0) ** 2 + (yy - 66.0) ** 2) / (2 * sigma ** 2)).astype(np.float32)
    kp = hessian.detect(img, 1e-4)
    assert len(kp) >= 1
    x, y, s = kp[0]
    assert abs(x - 61) <= 1 and abs(y - 66) <= 1
    assert sigma / 1.6 <= s <= sigma * 1.6


def test_threshold_reaches_the_target_count():
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.random((320, 320)).astype(np.float32), (0, 0), 2.0)
    t = hessian.threshold_for_count(img, 250)
    assert len(hessian.detect(img, t)) == 250
    kp, t2, it = hessian.detect_count(img, 250, threshold=1e-6)
    assert abs(len(kp) - 250) <= 0.05 * 250 and it <= 20
    assert hessian.adjust_threshold(1.0, 500, 250) == 2.0 and hessian.adjust_threshold(1.0, 0, 250) == 0.5
