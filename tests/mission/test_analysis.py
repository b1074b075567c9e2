import numpy as np
import pytest

from iartec_jax.mission import analysis, scenario
from iartec_jax.plan import alpha_beta


def test_default_mission_alpha_beta_is_the_fig_7_3_layout():
    m = scenario.default_mission()
    ab = analysis.alpha_beta_of(m.world, m.names, m.start, m.goal, m.mtcn, step=0.01)
    assert ab["line"] == "tile" and ab["better"] == "grass"
    assert ab["D"] == pytest.approx(5.0)
    assert ab["a"] == pytest.approx(1.0, abs=0.01)
    assert ab["alpha"] == pytest.approx(4.0)
    assert ab["alpha_star"] == pytest.approx(float(alpha_beta.threshold(ab["beta"])))
    assert ab["condition"] == "alternative"
    ab2 = analysis.alpha_beta_of(m.world, m.names, m.start, m.goal, {"grass": 1.0, "tile": 0.9})
    assert ab2["condition"] == "direct"                      # α = 1.11 < α*(5) = 1.38
    assert analysis.alpha_beta_of(m.world, m.names, m.start, m.goal, {"grass": 0.2, "tile": 1.0})["better"] is None


def test_fraction_on_and_length_of_a_straight_track():
    m = scenario.default_mission()
    xy = np.c_[np.linspace(0, 5, 501), np.r_[np.zeros(250), np.full(251, 2.0)]]
    fr = analysis.fraction_on(m.world, m.names, xy)
    assert fr["grass"] == pytest.approx((2.0 + 2.5) / 7.0, abs=0.01)     # the 2 m jump: midpoint y = 1 m, grass
    assert analysis.path_length(xy) == pytest.approx(7.0, abs=0.02)
    sway = np.c_[np.linspace(0, 5, 501), 0.02 * np.sin(np.arange(501) * 2 * np.pi / 50)]
    assert analysis.path_length(analysis.smooth_track(sway, 50)) == pytest.approx(5.0, abs=0.02)
    assert analysis.route_of({"grass": 0.3}, "grass") == "alternative"
    assert analysis.route_of({"grass": 0.1}, "grass") == "direct"
