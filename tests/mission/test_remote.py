from types import SimpleNamespace

import numpy as np
import pytest

from iartec_jax.mission import remote, textures
from iartec_jax.mission.grid import NavGrid
from iartec_jax.vision import camera


def _two_colour_ground():
    """A 4 m × 4 m ground image: red for x < 1 m, blue beyond (128 px/m)."""
    world = SimpleNamespace(classes=np.array([[0, 0, 0, 0, 1, 1, 1, 1]] * 8), cell=0.5, origin=(-1.0, -2.0))
    red, blue = np.zeros((8, 8, 3), np.float32), np.zeros((8, 8, 3), np.float32)
    red[..., 0], blue[..., 2] = 1.0, 1.0
    return world, textures.ground_image(world, [red, blue], [1.0, 1.0])


def test_ground_image_shows_each_cells_class():
    world, (img, ext) = _two_colour_ground()
    assert img.shape == (512, 512, 3) and ext == pytest.approx((-1.0, -2.0, 3.0, 2.0))
    assert np.allclose(img[:, :256, 0], 1.0) and np.allclose(img[:, 256:, 2], 1.0)


def test_head_camera_pose():
    head = remote.HeadCamera()
    cam = remote.head_camera(head, (1.0, 2.0, 0.25), np.pi / 2, pan=0.0)
    c = np.asarray(camera.centre(cam))
    assert c == pytest.approx([1.0, 2.0 + head.forward, 0.25 + head.up], abs=1e-5)
    # the optical axis points along the heading, pitched down by the tilt
    axis = np.asarray(cam.R)[2]
    assert axis == pytest.approx([0.0, np.cos(head.tilt), -np.sin(head.tilt)], abs=1e-5)


def test_cell_patches_see_the_cells_true_colour():
    world, (ground, ext) = _two_colour_ground()
    head = remote.HeadCamera(pans=(0.0,))
    cam = remote.head_camera(head, (-0.5, 0.0, 0.3), 0.0)
    img = remote.render(cam, ground, ext, head.size, np.random.default_rng(0), remote.Degradation(gain=(1, 1), gamma=(1, 1),
                                                                                                  cast=0.0, blur=0.0, noise=0.0))
    g = NavGrid(origin=(-1.0, -2.0), cell=0.25, shape=(16, 16))
    P = remote.cell_patches(cam, img, g, 24)
    assert len(P.cells) > 20 and np.all((P.confidence > 0) & (P.confidence <= 1))
    x_centre = g.origin[0] + (P.cells[:, 0] + 0.5) * g.cell
    red = P.patches[..., 0].mean((1, 2)) > P.patches[..., 2].mean((1, 2))
    clear = np.abs(x_centre - 1.0) > 0.2                  # cells not next to the colour edge
    assert np.array_equal(red[clear], (x_centre < 1.0)[clear])
    # nearer cells are seen by more pixels: higher confidence
    d = np.hypot(x_centre + 0.5, g.origin[1] + (P.cells[:, 1] + 0.5) * g.cell)
    assert np.corrcoef(d, P.confidence)[0, 1] < -0.5
    # every patched cell lies in front of the camera, within range
    assert np.all(x_centre > -0.5)


def test_fusion_is_the_confidence_weighted_mean():
    g = NavGrid(origin=(0.0, 0.0), cell=1.0, shape=(2, 3))
    m = remote.empty_map(g, 2)
    m = remote.fuse(m, [(1, 0), (1, 0), (2, 1)], [[1.0, 0.0], [0.2, 0.8], [0.0, 1.0]], [0.5, 1.5, 0.1])
    dist = remote.distribution(m)
    assert dist[0, 1] == pytest.approx([(0.5 + 0.3) / 2.0, 1.2 / 2.0])
    assert dist[0, 0] == pytest.approx([0.5, 0.5])                      # unseen: uniform
    cls = remote.map_classes(m, min_weight=0.2)
    assert cls[0, 1] == 1 and cls[1, 2] == remote.UNKNOWN and cls[0, 0] == remote.UNKNOWN


def test_views_rejected_as_unknown_make_a_cell_seen_unknown():
    g = NavGrid(origin=(0.0, 0.0), cell=1.0, shape=(2, 3))
    m = remote.empty_map(g, 2)
    # cell (0, 0): two views, the more confident one rejected (share 0.75); cell (1, 0): one of
    # three equally confident views rejected (share 1/3); cell (2, 1): rejected but barely seen
    m = remote.fuse(m, [(0, 0), (0, 0), (1, 0), (1, 0), (1, 0), (2, 1)],
                    [[1.0, 0.0]] * 6, [0.25, 0.75, 0.5, 0.5, 0.5, 0.1], [False, True, True, False, False, True])
    share = remote.unknown_share(m)
    assert share[0, 0] == pytest.approx(0.75) and share[0, 1] == pytest.approx(1 / 3) and share[1, 1] == 0.0
    su = remote.seen_unknown(m, min_weight=0.2, max_unknown=0.5)
    assert su.tolist() == [[True, False, False], [False, False, False]]
    cls = remote.map_classes(m, min_weight=0.2, max_unknown=0.5)
    assert cls[0, 0] == remote.UNKNOWN and cls[0, 1] == 0 and cls[1, 2] == remote.UNKNOWN
    # the distribution still holds what the classifier made of the rejected views
    assert remote.distribution(m)[0, 0] == pytest.approx([1.0, 0.0])
    # without verdicts nothing is rejected
    m2 = remote.fuse(remote.empty_map(g, 2), [(0, 0)], [[0.3, 0.7]], [1.0])
    assert not remote.seen_unknown(m2).any() and remote.map_classes(m2)[0, 0] == 1


def new_material(side: int = 256, seed: int = 0) -> np.ndarray:
    """A synthetic ground material unlike any photograph (saturated magenta and cyan stripes),
    float32 RGB (side, side, 3) in [0, 1]."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:side, :side]
    return np.stack([0.9 * (np.sin(xx / 3.0) > 0), 0.2 + 0.7 * (np.sin((xx + yy) / 5.0) > 0),
                     0.9 - 0.1 * rng.random((side, side))], -1).astype(np.float32)


def test_shipped_visual_model_rejects_a_material_it_never_saw():
    """The head camera's patches of a built-in photograph (a material the shipped visual model was
    trained on) are rarely rejected; patches of a synthetic material unlike any ground (saturated
    magenta and cyan stripes) mostly are."""
    from iartec_jax.mission import models

    vis = models.load_models().visual
    assert vis.novelty is not None
    rng = np.random.default_rng(0)
    world = SimpleNamespace(classes=np.zeros((16, 16), int), cell=0.5, origin=(-4.0, -4.0))
    stripes = new_material()
    g = NavGrid(origin=(-4.0, -4.0), cell=0.25, shape=(32, 32))
    shares = {}
    for name, tex in (("gravel", textures.load(textures.resolve("gravel"))), ("stripes", stripes)):
        ground = textures.ground_image(world, [tex], [1.0], seed=1)
        cam = remote.head_camera(remote.HeadCamera(), (0.0, 0.0, 0.25), 0.3)
        img = remote.render(cam, *ground, remote.HeadCamera().size, rng)
        P = remote.cell_patches(cam, img, g, vis.spec.size)
        pc = remote.classify_patches(vis, P.patches)
        assert pc.probs.shape == (len(P.cells), len(vis.classes)) and pc.unknown.shape == (len(P.cells),)
        shares[name] = float(np.mean(pc.unknown))
    assert shares["gravel"] < 0.2 and shares["stripes"] > 0.8, shares
