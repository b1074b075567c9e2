import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from iartec_jax.mission import grid as G
from iartec_jax.sim import world as W


@pytest.fixture(scope="module")
def world():
    cm = np.array([[0, 1, 1, 0], [1, 0, 0, 1], [0, 0, 1, 1]])
    return W.make_world(["tile", "grass"], cm, 0.5, origin=(-1.0, -0.5), height_cell=0.1)[0]


def test_grid_covers_world(world):
    g = G.nav_grid(world, 0.25)
    assert g.shape == (6, 8)
    assert g.extent == pytest.approx((-1.0, -0.5, 1.0, 1.0))
    with pytest.raises(G.GridError):
        G.nav_grid(world, -1.0)


def test_true_classes_match_world_cells(world):
    g = G.nav_grid(world, 0.25)
    t = G.true_classes(g, world)
    cm = np.asarray(world.classes)
    assert np.array_equal(t, np.kron(cm, np.ones((2, 2), int)))      # each 0.5 m cell is 2×2 nav cells


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.999, 0.999), st.floats(-0.499, 0.999))
def test_cell_index_and_planner_frame(x, y):
    g = G.NavGrid(origin=(-1.0, -0.5), cell=0.25, shape=(6, 8))
    ix, iy = G.cell_index(g, np.array([x, y]))
    assert g.origin[0] + ix * g.cell - 1e-9 <= x < g.origin[0] + (ix + 1) * g.cell + 1e-9
    assert g.origin[1] + iy * g.cell - 1e-9 <= y < g.origin[1] + (iy + 1) * g.cell + 1e-9
    p = G.to_plan(g, [x, y])
    assert np.allclose(G.from_plan(g, p), [x, y])
    # the planner's cell centre convention: round(p / h) is the same cell
    assert (int(round(p[1] / g.cell)), int(round(p[0] / g.cell))) == (iy, ix) or abs((p / g.cell) % 1 - 0.5).min() < 1e-9


def test_off_grid_points(world):
    g = G.nav_grid(world, 0.25)
    c = G.cell_index(g, np.array([[-1.1, 0.0], [0.5, 1.2], [0.1, 0.1]]))
    assert (c[:2] == -1).all() and (c[2] >= 0).all()
    with pytest.raises(G.GridError, match="start"):
        G.require_inside(g, (5.0, 0.0), "start")
