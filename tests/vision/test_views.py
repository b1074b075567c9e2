"""Image folders and training views: clear errors for bad files, reproducible views, and the
ground-plane homography against the camera renderer (two independent paths to the same image)."""
import cv2
import numpy as np
import pytest

from iartec_jax.vision import camera, views


def write_folder(root, classes=("grass", "tile"), n=2, size=64):
    rng = np.random.default_rng(0)
    for c in classes:
        (root / c).mkdir(parents=True)
        for i in range(n):
            img = (rng.random((size, size + 8, 3)) * 255).astype(np.uint8)
            cv2.imwrite(str(root / c / f"p{i}.png"), img)
    return root


def test_load_folder_and_errors(tmp_path):
    root = write_folder(tmp_path / "ds")
    photos, classes = views.load_folder(root)
    assert classes == ["grass", "tile"] and len(photos) == 4
    assert photos[0].image.shape == (64, 72, 3) and photos[0].image.dtype == np.float32
    assert 0 <= photos[0].image.min() and photos[0].image.max() <= 1
    grey = tmp_path / "g.png"
    cv2.imwrite(str(grey), np.full((40, 40), 128, np.uint8))
    assert views.read_image(grey).shape == (40, 40, 3)
    (tmp_path / "bad.jpg").write_bytes(b"not an image")
    with pytest.raises(views.ImageError, match="bad.jpg: not a readable image"):
        views.read_image(tmp_path / "bad.jpg")
    cv2.imwrite(str(tmp_path / "tiny.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(views.ImageError, match="too small"):
        views.read_image(tmp_path / "tiny.png")
    with pytest.raises(views.ImageError, match="no class sub-folders"):
        views.load_folder(tmp_path / "ds" / "grass")


def test_views_are_reproducible_and_in_range(tmp_path):
    photos, _ = views.load_folder(write_folder(tmp_path / "ds", size=128))
    a, la, sa = views.make_views(photos, 3, 48, seed=4)
    b, _, _ = views.make_views(photos, 3, 48, seed=4)
    assert a.shape == (12, 48, 48, 3) and np.array_equal(a, b)
    assert list(la[:3]) == ["grass"] * 3 and list(sa[:3]) == [0, 0, 0]
    assert a.min() >= 0 and a.max() <= 1


def test_homography_matches_the_camera_renderer():
    rng = np.random.default_rng(1)
    tex = cv2.GaussianBlur(rng.random((120, 160)).astype(np.float32), (0, 0), 3)
    ext = (-0.4, -0.3, 0.4, 0.3)
    K = camera.intrinsics(150.0, 150.0, 79.5, 59.5)
    cam = camera.look_from(K, [-0.3, 0.0, 0.4], pitch=np.radians(55))
    H = views.ground_homography(cam, ext, tex.shape)
    warped = cv2.warpPerspective(tex, H, (160, 120), flags=cv2.INTER_LINEAR, borderValue=-1)
    ref = np.asarray(camera.render_ground(cam, tex, ext, (120, 160), background=-1))
    ok = cv2.erode(((warped >= 0) & (ref >= 0)).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0   # off the texture edge
    assert ok.mean() > 0.5
    np.testing.assert_allclose(warped[ok], ref[ok], atol=0.02)


def test_boundary_views_keep_the_centre_class():
    from iartec_jax.vision import views as V

    red = np.zeros((300, 300, 3), np.float32)
    red[..., 0] = 1.0
    blue = np.zeros((300, 300, 3), np.float32)
    blue[..., 2] = 1.0
    photos = [V.Photo("r", "r.png", red), V.Photo("b", "b.png", blue)]
    X, lab, src = V.boundary_views(photos, 6, 64, seed=3, photometric=False)
    assert X.shape == (12, 64, 64, 3) and list(lab[:6]) == ["r"] * 6 and list(src[6:]) == [1] * 6
    for x, l in zip(X, lab):
        c = x[28:36, 28:36].mean((0, 1))
        assert (c[0] > c[2]) == (l == "r")                   # the centre shows the labelled photo
        share = np.mean(x[..., 0] > x[..., 2]) if l == "r" else np.mean(x[..., 2] > x[..., 0])
        assert 0.5 < share < 0.99                            # and the other class is in view
