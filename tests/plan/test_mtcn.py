"""MTCN: class → Λ → J = 1/(τΛ), unknown-terrain strategies, the MTCN file, Fig 8.49 choice."""
import json

import numpy as np
import pytest

from iartec_jax.plan import mtcn, navfn, path


def test_cost_is_inverse_metric_and_zero_is_impassable():
    lam = np.array([[1.0, 0.5], [0.0, 0.25]])
    tau = np.array([[1, 0], [1, 1]])
    J = np.asarray(mtcn.cost(lam, tau))
    assert J[0, 0] == 1.0 and np.isinf(J[0, 1]) and np.isinf(J[1, 0]) and J[1, 1] == 4.0


def test_unknown_strategies():
    cls = np.zeros((12, 12), int)
    cls[:, 6:] = 1
    cls[2, 2] = mtcn.UNKNOWN                       # one unknown cell (1 m²) inside class 0
    cls[6:12, 0:6] = mtcn.UNKNOWN                  # a large unknown patch (36 m²)
    metric = [0.8, 0.4]
    ex = mtcn.lambda_map(cls, metric, "explore", h=1.0)
    av = mtcn.lambda_map(cls, metric, "avoid", h=1.0)
    im = mtcn.lambda_map(cls, metric, "intermediate", footprint=4.0, h=1.0)
    assert ex[2, 2] == 1.0 and ex[8, 2] == 1.0
    assert av[2, 2] == 0.0 and av[8, 2] == 0.0
    assert im[2, 2] == pytest.approx(0.8)          # ≤ half the footprint: mean of its neighbours
    assert im[8, 2] == 0.0                          # larger: avoided
    edge = np.zeros((6, 6), int)
    edge[:, 3:] = 1
    edge[2, 3] = mtcn.UNKNOWN                       # on a class boundary: mean of both sides
    v = mtcn.lambda_map(edge, metric, "intermediate", footprint=4.0, h=1.0)[2, 3]
    assert 0.4 < v < 0.8


def test_mtcn_file(tmp_path):
    p = tmp_path / "m.json"
    p.write_text(json.dumps({"classes": {"grass": 1.0, "tile": 0.25}, "unknown": "avoid", "footprint": 0.3}))
    d = mtcn.load(p)
    assert d == dict(classes={"grass": 1.0, "tile": 0.25}, unknown="avoid", footprint=0.3)
    p.write_text(json.dumps({"classes": {"grass": 1.5}}))
    with pytest.raises(mtcn.MTCNError, match=r"classes.grass: Λ must be a number in \[0, 1\]"):
        mtcn.load(p)
    p.write_text(json.dumps({"classes": {"grass": 1.0}, "unknown": "maybe"}))
    with pytest.raises(mtcn.MTCNError, match="unknown"):
        mtcn.load(p)
    p.write_text("{")
    with pytest.raises(mtcn.MTCNError, match="cannot read"):
        mtcn.load(p)


def test_fig_8_49_the_robot_takes_the_grass():
    """Direct route over tile, a detour ~1.3× longer over grass: with FIG_8_49 the planner takes
    the grass, as the thesis reports; with the text's values swapped it takes the tile."""
    names = list(mtcn.FIG_8_49)
    g, t = names.index("grass"), names.index("tile")
    cls = np.full((30, 40), g)
    cls[8:22, 5:35] = t                              # a tile block on the direct line
    start, goal = (2.0, 15.0), (37.0, 15.0)
    routes = {}
    for label, metric in (("fig", [mtcn.FIG_8_49[n] for n in names]), ("text", [0.25 if n == "grass" else 1.0 for n in names])):
        T = navfn.navigation(mtcn.class_cost(cls, metric), goal, 1.0)
        P = path.extract(T, start, goal, 1.0)
        on_tile = cls[np.round(P[:, 1]).astype(int), np.round(P[:, 0]).astype(int)] == t
        routes[label] = on_tile.mean()
    assert routes["fig"] < 0.05 and routes["text"] > 0.5


def test_alpha_beta_rule_closed_form():
    from iartec_jax.plan import alpha_beta as AB

    be = np.array([1.0, 2.0, 3.0, 10.0])
    th = AB.threshold(be)
    assert np.isinf(th[:2]).all() and th[2] == pytest.approx(13 / 5) and th[3] == pytest.approx(104 / 96)
    # at the threshold the two routes cost the same
    for b in (2.5, 4.0, 7.0):
        a_star = float(AB.threshold(b))
        D, a = 10.0, 10.0 / b
        assert AB.direct_cost(a_star, D) == pytest.approx(float(AB.alternative_cost(a_star, D, a)), rel=1e-9)


def test_alpha_beta_rule_agrees_with_the_planner():
    from iartec_jax.plan import alpha_beta as AB

    rng = np.random.default_rng(7)
    agree = n = 0
    while n < 40:
        al, be = rng.uniform(1.05, 5.0), rng.uniform(1.8, 8.0)
        th = AB.threshold(be)
        if np.isfinite(th) and abs(al / th - 1) < 0.05:
            continue                                          # outside the ±5 % band only
        agree += (AB.planner_route(al, be) == "alternative") == bool(AB.prefers_alternative(al, be))
        n += 1
    assert agree / n >= 0.95
