import numpy as np
import pytest

from iartec_jax.mission import metric
from iartec_jax.plan import mtcn as M


def _exp(c, vib, epm, n):
    return [(c, dict(foot_vibration=vib * (1 + 0.01 * i), energy_per_m=epm, sinkage=0.0)) for i in range(n)]


def test_learned_ranking_follows_embodied_cost():
    exp = _exp("tile", 6.0, 2000.0, 5) + _exp("grass", 3.0, 1000.0, 5) + _exp("sand", 4.5, 3000.0, 5)
    lam, ec = metric.learned_mtcn(exp, ["tile", "grass", "sand"], present=["tile", "grass", "sand"],
                                  metrics=("foot_vibration", "energy_per_m"))
    assert lam["grass"] == pytest.approx(1.0)
    # geometric mean of the per-metric ratios to the best class (medians)
    assert lam["tile"] == pytest.approx(1 / np.sqrt((6.06 / 3.03) * 2.0), rel=1e-6)
    assert lam["sand"] == pytest.approx(1 / np.sqrt((4.545 / 3.03) * 3.0), rel=1e-6)
    assert sorted(lam, key=lam.get) == ["sand", "tile", "grass"]      # sand: 1.5× the vibration, 3× the energy


def test_optimism_for_unfelt_classes_on_the_map():
    exp = _exp("tile", 6.0, 2000.0, 4)
    lam, _ = metric.learned_mtcn(exp, ["tile", "grass"], present=["tile", "grass"])
    assert lam == {"tile": metric.OPTIMISM, "grass": 1.0}
    lam, _ = metric.learned_mtcn(exp, ["tile", "grass"], present=["tile"])      # grass not on the map: no optimism
    assert lam["tile"] == 1.0
    lam, ec = metric.learned_mtcn(_exp("tile", 6.0, 2000.0, 2), ["tile", "grass"])   # too few cells: nothing learned
    assert lam == {"tile": 1.0, "grass": 1.0} and metric.explore_lambda(lam, ec) == 1.0
    lam, ec = metric.learned_mtcn(exp + _exp("grass", 3.0, 1000.0, 4), ["tile", "grass", "sand"], present=["sand"])
    assert metric.explore_lambda(lam, ec) == pytest.approx(metric.OPTIMISM)     # unseen: as the best felt class


def test_unfelt_classes_not_confidently_seen_count_as_the_best_felt():
    exp = _exp("tile", 6.0, 2000.0, 4) + _exp("grass", 3.0, 1000.0, 4)
    lam, _ = metric.learned_mtcn(exp, ["tile", "grass", "sand", "gravel"], present=["gravel"])
    assert lam == pytest.approx({"tile": 0.25 * 0.5, "grass": 0.25, "sand": 0.25, "gravel": 1.0}, rel=0.03)
    dist = np.zeros((4, 5, 3))
    dist[:2, :, 0] = 0.95                                   # 10 confident class-0 cells
    dist[2:, :, 1], dist[2:, :, 2] = 0.6, 0.4               # 10 ambiguous class-1 cells
    dist[0, 0] = [0.0, 0.0, 0.9]                            # a single confident class-2 cell
    w = np.ones((4, 5))
    assert metric.present_classes(dist, w, ["a", "b", "c"]) == ["a"]
    assert metric.present_classes(dist, w * 0.1, ["a", "b", "c"]) == []          # not seen enough


def test_cell_lambda_soft_assignment():
    dist = np.array([[[0.6, 0.3, 0.1], [0.9, 0.05, 0.05]], [[0.1, 0.1, 0.8], [0.2, 0.2, 0.6]]])
    w = np.array([[1.0, 1.0], [1.0, 0.05]])
    lam = np.array([np.nan, 0.25, 1.0])             # class 0 not valued
    lc = metric.cell_lambda(dist, w, lam, min_weight=0.2, min_known=0.3)
    assert lc[0, 0] == pytest.approx((0.3 * 0.25 + 0.1 * 1.0) / 0.4)
    assert np.isnan(lc[0, 1])                       # 90 % on an unvalued class: unknown
    assert lc[1, 0] == pytest.approx((0.1 * 0.25 + 0.8) / 0.9)
    assert np.isnan(lc[1, 1])                       # not seen enough


@pytest.mark.parametrize("unknown", M.STRATEGIES)
def test_lambda_cost_matches_class_cost(unknown):
    rng = np.random.default_rng(0)
    cls = rng.integers(-1, 3, (9, 11))
    cls[4, 5] = -1
    lam = np.array([0.25, 1.0, 0.5])
    lc = np.where(cls >= 0, lam[np.clip(cls, 0, 2)], np.nan)
    J = metric.lambda_cost(lc, unknown, 0.25, footprint=0.2)
    ref = np.asarray(M.class_cost(cls, lam, unknown=unknown, footprint=0.2, h=0.25))
    assert np.allclose(J, ref, equal_nan=True) and np.array_equal(np.isinf(J), np.isinf(ref))
