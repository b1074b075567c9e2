"""Boundary refinement: box filters against scipy / brute force, and the refinement moving a
misplaced boundary back onto the image's colour edge."""
import hypothesis.strategies as st
import numpy as np
import scipy.ndimage as ndi
from hypothesis import given, settings

from iartec_jax.vision import refine


@settings(max_examples=30, deadline=None)
@given(h=st.integers(5, 40), w=st.integers(5, 40), r=st.integers(0, 4), seed=st.integers(0, 10 ** 6))
def test_box_mean_matches_scipy_uniform_filter(h, w, r, seed):
    a = np.random.default_rng(seed).normal(50.0, 30.0, (h, w, 2)).astype(np.float32)
    r = min(r, h - 1, w - 1)
    got = np.asarray(refine.box_mean(a, r))
    ref = ndi.uniform_filter(a.astype(np.float64), size=(2 * r + 1, 2 * r + 1, 1), mode="mirror")
    np.testing.assert_allclose(got, ref, atol=2e-3)


@settings(max_examples=10, deadline=None)      # few distinct shapes: each one is a compile
@given(h=st.sampled_from([4, 19]), w=st.sampled_from([5, 23]), r=st.integers(1, 3), seed=st.integers(0, 10 ** 6))
def test_box_count_is_exact(h, w, r, seed):
    r = min(r, h - 1, w - 1)
    lab = np.random.default_rng(seed).integers(0, 3, (h, w))
    got = np.asarray(refine.box_count(lab, 3, r))
    p = np.pad(lab, r, mode="reflect")
    for i in range(h):
        for j in range(w):
            win = p[i: i + 2 * r + 1, j: j + 2 * r + 1]
            np.testing.assert_array_equal(got[i, j], [(win == c).sum() for c in range(3)])


def test_local_statistics_of_a_constant_and_a_ramp():
    lab = np.zeros((30, 40, 3), np.float32)
    lab[..., 0] = np.arange(40) * 2.0                   # L ramps by 2 per column
    lab[..., 1], lab[..., 2] = 10.0, -5.0
    F = np.asarray(refine.local_statistics(lab, 5))
    np.testing.assert_allclose(F[10, 10], [20.0, 10.0, -5.0, np.sqrt(8.0), 2.0, 0.0], atol=1e-3)


def _two_textures(n=160, edge=80, seed=0):
    """RGB image: left of `edge` noisy reddish sand, right noisy green grass (fine texture)."""
    rng = np.random.default_rng(seed)
    img = np.empty((n, n, 3), np.float32)
    img[:, :edge] = [0.75, 0.55, 0.35]
    img[:, edge:] = [0.25, 0.55, 0.2]
    img += rng.normal(0, 0.06, img.shape).astype(np.float32)
    return np.clip(img, 0, 1)


def test_refinement_moves_a_blurred_boundary_to_the_colour_edge():
    n, edge, shift = 160, 80, 24
    img = _two_textures(n, edge)
    x = np.arange(n)
    share = 1 / (1 + np.exp(-(x - (edge + shift)) / 6.0))        # votes put the boundary 24 px right
    votes = np.broadcast_to(np.stack([1 - share, share], -1), (n, n, 2)).astype(np.float32)
    coarse = votes.argmax(2)
    assert abs(int(np.argmax(coarse[0])) - (edge + shift)) <= 1
    out = refine.refine(img, votes, window=96, box=9)
    truth = (x >= edge)[None].repeat(n, 0)
    assert np.mean(out == truth) > 0.99                     # coarse: 1 − 24/160 = 85 %
    assert np.mean(coarse == truth) < 0.86


def test_single_label_and_far_pixels_are_kept():
    img = _two_textures()
    votes = np.zeros((160, 160, 3), np.float32)
    votes[..., 1] = 1.0
    np.testing.assert_array_equal(refine.refine(img, votes, window=64), 1)
    votes = np.zeros((160, 160, 2), np.float32)             # left 40 columns class 0, rest class 1
    votes[:, :40, 0] = 1.0
    votes[:, 40:, 1] = 1.0
    out = refine.refine(img, votes, window=40)
    np.testing.assert_array_equal(out[:, 100:], 1)          # beyond the reach (20 px) nothing changes
