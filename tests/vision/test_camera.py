"""Pinhole camera against OpenCV's projectPoints and plain numpy, image↔ground round trips,
rendering a known ground pattern, and calibration from rendered checkerboard views."""
import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from iartec_jax.vision import calibrate, camera

K0 = camera.intrinsics(500.0, 480.0, 320.0, 240.0)


def test_project_matches_opencv():
    cam = camera.look_from(K0, [0.0, 0.0, 0.6], pitch=np.radians(35), yaw=0.3)
    X = np.random.default_rng(0).uniform([0.5, -1, 0], [3, 1, 0.2], (50, 3)).astype(np.float32)
    uv, z = camera.project(cam, X)
    rvec, _ = cv2.Rodrigues(np.asarray(cam.R, np.float64))
    ref, _ = cv2.projectPoints(X.astype(np.float64), rvec, np.asarray(cam.T, np.float64), np.asarray(K0, np.float64), None)
    np.testing.assert_allclose(np.asarray(uv), ref.reshape(-1, 2), atol=2e-3)
    assert np.all(np.asarray(z) > 0)


def test_skew_and_plain_numpy():
    K = camera.intrinsics(400.0, 410.0, 100.0, 90.0, skew=3.0)
    cam = camera.look_from(K, [1.0, 2.0, 0.5], pitch=0.4, yaw=-1.0, roll=0.1)
    X = np.array([[2.0, 1.0, 0.0], [3.0, 2.5, 0.1]], np.float32)
    Xc = X @ np.asarray(cam.R).T + np.asarray(cam.T)
    p = Xc @ np.asarray(K).T
    np.testing.assert_allclose(np.asarray(camera.project(cam, X)[0]), p[:, :2] / p[:, 2:], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(cam.R) @ np.asarray(cam.R).T, np.eye(3), atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.2, 1.5), st.floats(0.2, 1.3), st.floats(-3, 3), st.floats(-0.3, 0.3), st.floats(0, 5))
def test_image_to_ground_round_trip(h, pitch, yaw, roll, skew):
    K = camera.intrinsics(300.0, 300.0, 160.0, 120.0, skew)
    cam = camera.look_from(K, [0.3, -0.2, h], roll=roll, pitch=pitch, yaw=yaw)
    uv = jnp.asarray(camera.pixel_grid((240, 320))[::997])
    P, ok = camera.to_ground(cam, uv)
    assert np.all(np.isfinite(np.asarray(P)))
    if np.asarray(ok).any():
        back, z = camera.project(cam, P[ok])
        np.testing.assert_allclose(np.asarray(back), np.asarray(uv)[np.asarray(ok)], atol=5e-2)
        np.testing.assert_allclose(np.asarray(P)[np.asarray(ok), 2], 0.0, atol=1e-4)
        assert np.all(np.asarray(z) > 0)


def test_looking_straight_down_sees_the_point_below():
    cam = camera.look_from(K0, [1.0, 2.0, 0.8], pitch=np.pi / 2)
    P, ok = camera.to_ground(cam, jnp.array([[320.0, 240.0], [320.0, 0.0]]))
    np.testing.assert_allclose(np.asarray(P)[0], [1.0, 2.0, 0.0], atol=1e-5)
    assert bool(ok[0]) and np.asarray(P)[1, 0] > 1.0                  # image top = forward (+x)


def test_render_ground_reproduces_a_known_pattern():
    tex, ext = calibrate.board_texture((4, 4), 0.1, px=16, margin=0)
    cam = camera.look_from(K0, [0.0, 0.0, 1.0], pitch=np.pi / 2)
    img = np.asarray(camera.render_ground(cam, tex, ext, (480, 640)))
    # the board (0.4 m wide) spans 0.4 · 500 / 1.0 = 200 px around the centre
    uv = np.asarray(camera.project(cam, np.array([[0.05, 0.05, 0], [0.15, 0.05, 0], [-0.05, 0.05, 0]]))[0])
    vals = [img[int(round(v)), int(round(u))] for u, v in uv]
    assert vals[0] != vals[1] and vals[0] != vals[2] and vals[1] == vals[2]
    assert img[5, 5] == 0.0                                            # outside the texture: background
    g = jax.grad(lambda t: camera.render_ground(cam, t, ext, (48, 64)).sum())(jnp.asarray(tex))
    assert np.isfinite(np.asarray(g)).all()


def test_calibration_from_rendered_views():
    K = camera.intrinsics(520.0, 515.0, 318.0, 243.0)
    imgs, cams = calibrate.render_views(K, (480, 640), n_views=8, seed=1, supersample=3)
    res = calibrate.calibrate(imgs)
    assert res["mean_error"] <= 0.15 and not res["skipped"]
    np.testing.assert_allclose(res["K"][[0, 1, 0, 1], [0, 1, 2, 2]], [520, 515, 318, 243], rtol=0.01)
    with pytest.raises(calibrate.CalibrationError, match="need 3"):
        calibrate.calibrate(np.full((3, 120, 160), 0.5, np.float32))
