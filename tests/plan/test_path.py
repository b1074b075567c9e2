"""Path extraction: straight lines in uniform cost, never through obstacles, robust at saddles and
next to walls, ending at the goal; length against the navigation function."""
import numpy as np
import pytest

from iartec_jax.plan import navfn, path


def _dense(P, k=20):
    return np.concatenate([np.linspace(a, b, k) for a, b in zip(P[:-1], P[1:])])


def test_uniform_cost_gives_the_straight_line():
    h = 0.1
    T = navfn.navigation(np.ones((100, 100)), (5.0, 5.0), h)
    P = path.extract(T, (0.5, 1.0), (5.0, 5.0), h)
    assert np.allclose(P[0], [0.5, 1.0]) and np.allclose(P[-1], [5.0, 5.0])
    u = np.array([4.5, 4.0]) / np.hypot(4.5, 4.0)
    dev = np.abs((P[:, 0] - 0.5) * u[1] - (P[:, 1] - 1.0) * u[0])
    assert dev.max() < 0.01
    assert abs(path.length(P) - np.hypot(4.5, 4.0)) < 0.01


@pytest.mark.parametrize("start", [(5.0, 1.0), (0.5, 4.0), (8.9, 3.85), (0.0, 0.0), (9.9, 9.9), (5.0, 4.3)])
def test_paths_go_around_a_wall_without_touching_it(start):
    h = 0.1
    J = np.ones((100, 100))
    J[40:42, 10:90] = np.inf
    T = navfn.navigation(J, (5.0, 8.0), h)
    P = path.extract(T, start, (5.0, 8.0), h)
    Q = _dense(P)
    ii, jj = np.round(Q[:, 1] / h).astype(int), np.round(Q[:, 0] / h).astype(int)
    assert not np.isinf(J[ii, jj]).any()
    assert np.allclose(P[-1], [5.0, 8.0])
    Ts = float(np.asarray(T)[int(round(start[1] / h)), int(round(start[0] / h))])
    assert path.length(P) <= Ts * 1.02 + 2 * h                 # no detours beyond the navigation cost


def test_saddle_between_two_goals_and_a_narrow_gap():
    h = 1.0
    J = np.ones((41, 41))
    J[20, :] = np.inf
    J[20, 30] = 1.0                                              # a one-cell gap in a wall
    goals = [(5.0, 35.0), (35.0, 35.0)]
    T = navfn.navigation(J, goals, h)
    P = path.extract(T, (30.0, 2.0), goals, h)                   # must thread the gap
    Q = _dense(P)
    assert not np.isinf(J[np.round(Q[:, 1]).astype(int), np.round(Q[:, 0]).astype(int)]).any()
    assert any(np.allclose(P[-1], g) for g in goals)
    # exactly on the saddle line between two goals in open space: still ends at a goal
    T2 = navfn.navigation(np.ones((41, 41)), [(10.0, 20.0), (30.0, 20.0)], h)
    P2 = path.extract(T2, (20.0, 5.0), [(10.0, 20.0), (30.0, 20.0)], h)
    assert min(np.hypot(*(P2[-1] - g)) for g in [(10.0, 20.0), (30.0, 20.0)]) < 1e-6


def test_bad_starts_are_refused():
    J = np.ones((20, 20))
    J[:, 10] = np.inf
    T = navfn.navigation(J, (2.0, 2.0), 1.0)
    with pytest.raises(ValueError, match="obstacle or cannot reach"):
        path.extract(T, (15.0, 5.0), (2.0, 2.0), 1.0)
    with pytest.raises(ValueError, match="outside"):
        path.extract(T, (50.0, 5.0), (2.0, 2.0), 1.0)


def test_path_csv_round_trip_and_errors(tmp_path):
    P = np.array([[0.0, 0.0], [0.5, 0.25], [1.0, 1.0 / 3.0]])
    f = tmp_path / "p.csv"
    path.write_path_csv(f, P)
    np.testing.assert_allclose(path.read_path_csv(f), P, atol=1e-6)
    for text, msg in (("a,b\n1,2\n", "line 1: expected the header x,y"), ("x,y\n1,2\n1,z\n", "line 3"),
                      ("x,y\n1,2\n", "at least 2 points"), ("x,y\n1,2\nnan,3\n", "line 3: non-finite")):
        f.write_text(text)
        with pytest.raises(path.PathFileError, match=msg):
            path.read_path_csv(f)
    with pytest.raises(path.PathFileError, match=r"cannot read \(No such file or directory\)"):
        path.read_path_csv(tmp_path / "none.csv")
    f.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(path.PathFileError, match="not a text file"):
        path.read_path_csv(f)
