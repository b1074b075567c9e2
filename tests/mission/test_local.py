import numpy as np
import pytest

from iartec_jax.mission import local
from iartec_jax.mission.grid import NavGrid
from iartec_jax.sim import sensors


def _log(S=200, rate=50.0):
    """A body walking along +x at 0.2 m/s; foot 0 planted at x = 0.1 m for the first second, foot
    1 planted at x = 0.6 m from 2 s on; the rest in the air."""
    t = np.arange(1, S + 1) / rate
    fp = np.zeros((S, 6, 3))
    fp[:, :, 0] = 0.2 * t[:, None]
    fp[:, :, 1] = 0.1
    contact = np.zeros((S, 6))
    contact[t <= 1.0, 0] = 1
    fp[t <= 1.0, 0, 0] = 0.1
    contact[t >= 2.0, 1] = 1
    fp[t >= 2.0, 1, 0] = 0.6
    ch = np.zeros((S, len(sensors.channel_names())))
    rng = np.random.default_rng(0)
    acc = rng.normal(0, 1.0, (S, 3))
    for k, a in enumerate("xyz"):
        ch[:, sensors.channel_names().index(f"body_acc_{a}")] = acc[:, k] + 9.81 * (a == "z")
    fac = rng.normal(0, 3.0, (S, 3))                          # foot 0's accelerometer
    for k, a in enumerate("xyz"):
        ch[:, sensors.channel_names().index(f"lf_foot_acc_{a}")] = fac[:, k]
    return dict(t=t, foot_pos=fp, contact=contact, sinkage=contact * 0.01, channels=ch,
                body_pos=np.c_[0.2 * t, np.zeros(S), np.full(S, 0.25)], energy=np.full(S, 0.5)), (acc, fac)


def test_cells_close_after_the_feet_leave():
    lg, _ = _log()
    g = NavGrid(origin=(0.0, 0.0), cell=0.25, shape=(4, 8))
    tr = local.Tracker()
    half = {k: v[:100] for k, v in lg.items()}                 # up to t = 2 s
    closed = local.update(tr, g, half, close_after=0.5)
    assert [c for c, _ in closed] == [(0, 0)]                  # foot 0 left cell (0, 0) at 1 s
    closed = local.update(tr, g, lg, close_after=0.5)
    assert closed == []                                        # foot 1 still on cell (2, 0)
    closed = local.update(tr, g, lg, close_after=0.5, final=True)
    assert [c for c, _ in closed] == [(2, 0)]
    assert tr.touches == {} and tr.closed == {(0, 0), (2, 0)}


def test_cell_metrics_against_hand_computation():
    lg, (acc, fac) = _log()
    g = NavGrid(origin=(0.0, 0.0), cell=0.25, shape=(4, 8))
    (cell, touches), = local.update(local.Tracker(), g, {k: v[:100] for k, v in lg.items()}, 0.5)
    m, t0, t1 = local.cell_metrics(lg, touches)
    assert (t0, t1) == pytest.approx((0.02, 1.0))
    span = slice(0, 50)
    a = acc[span] - acc[span].mean(0)
    assert m["vibration"] == pytest.approx(np.sqrt(np.mean(np.sum(a ** 2, 1))), rel=1e-9)
    f = fac[span] - fac[span].mean(0)                         # foot 0 touched the cell in samples 0–49
    assert m["foot_vibration"] == pytest.approx(np.sqrt(np.mean(np.sum(f ** 2, 1))), rel=1e-9)
    assert m["sinkage"] == pytest.approx(0.01)
    assert m["slip"] == pytest.approx(0.0, abs=1e-9)           # a planted foot does not slip
    assert m["energy_per_m"] == pytest.approx(49 * 0.5 / (0.2 * 0.98), rel=1e-6)
    assert m["time_in_cell"] == pytest.approx(0.98)


def test_short_spans_are_not_classified():
    lg, _ = _log()

    class FakeModel:
        spec = {"source": {"window": 1.7}}
        classes = ["tile"]

    assert local.classify_spans(FakeModel(), lg, [(0.0, 1.0)]) == [(-1, 0.0)]


def _signal(kind, t, rng):
    """body_acc_x, body_acc_y of a terrain: a (3 Hz, level 1), b (9 Hz, 1.5), new (18 Hz, 6)."""
    f, a = {"a": (3.0, 1.0), "b": (9.0, 1.5), "new": (18.0, 6.0)}[kind]
    x = a * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) + 0.2 * rng.standard_normal(len(t))
    return np.c_[x, 0.5 * a + 0.1 * rng.standard_normal(len(t))]


def test_the_reject_option_marks_cells_of_unknown_terrain():
    """A whole-body model with a reject option: the span of a terrain it was trained on is labelled
    and kept, the span of a new terrain is flagged unknown (CellObs.unknown), and the loop turns
    such cells' Λ into NaN, the unknown-terrain strategy's input."""
    from iartec_jax.classify import chain, datasets, spec as S
    from iartec_jax.mission import loop

    sp = S.parse_spec({"source": {"window": 1.0, "stride": 0.5},
                       "node_chain": ["NaN2Number", {"ChannelNameSelector": {"include": ["body_acc_x", "body_acc_y"]}},
                                      {"Statistical_Features": {"order": 2, "bands": 4}}, "GaussianFeatureNormalization",
                                      {"SVM": {"C": [1.0]}}, {"DecisionSmoothing": {"windows": 1}}]})
    rng = np.random.default_rng(1)
    t = np.arange(400) / 50.0
    runs = [datasets.Run(c, f"{c}{r}", ["synthetic"], t, _signal(c, t, rng), ["body_acc_x", "body_acc_y"])
            for c in ("a", "b") for r in range(4)]
    data = chain.extract(sp, runs, ["a", "b"])
    model = chain.with_reject(chain.fit(sp, data), data, 0.95)
    lg, _ = _log(S=400)
    names = sensors.channel_names()
    lg["channels"][:200, [names.index("body_acc_x"), names.index("body_acc_y")]] = _signal("b", t[:200], rng)
    lg["channels"][200:, [names.index("body_acc_x"), names.index("body_acc_y")]] = _signal("new", t[200:], rng)
    spans = [(lg["t"][0], lg["t"][199]), (lg["t"][200], lg["t"][399])]
    (k0, p0, u0), (_, _, u1) = local.classify_spans(model, lg, spans, with_unknown=True)
    assert model.classes[k0] == "b" and p0 > 0.5 and not u0 and u1
    assert [len(x) for x in local.classify_spans(model, lg, spans)] == [2, 2]       # pairs without the flag
    lc = loop.felt_unknown_lambda(np.ones((3, 4)), {(2, 1)})
    assert np.isnan(lc[1, 2]) and np.isfinite(np.delete(lc.ravel(), 1 * 4 + 2)).all()
