"""Run-grouped folds never leak a run and follow the class mix; PerformanceSink metrics against
scikit-learn; grid search by inner grouped CV."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.metrics import accuracy_score, balanced_accuracy_score, confusion_matrix, precision_score, recall_score

from iartec_jax.classify import validate


@st.composite
def runs(draw):
    n_classes = draw(st.integers(2, 5))
    sizes, labels = [], []
    for c in range(n_classes):
        for _ in range(draw(st.integers(1, 7))):
            sizes.append(draw(st.integers(1, 40)))
            labels.append(c)
    y = np.repeat(labels, sizes)
    groups = np.repeat(np.arange(len(sizes)) * 7 + 3, sizes)             # arbitrary run ids
    return y, groups


@settings(max_examples=80, deadline=None)
@given(runs(), st.integers(2, 6), st.integers(0, 10))
def test_grouped_folds_never_leak_and_cover(data, k, seed):
    y, g = data
    folds = validate.grouped_folds(y, g, k, seed)
    seen = np.zeros(len(y), int)
    for tr, te in folds:
        assert not set(g[tr]) & set(g[te])                               # no run on both sides
        assert len(np.intersect1d(tr, te)) == 0 and len(tr) + len(te) == len(y)
        seen[te] += 1
    assert np.all(seen == 1)                                             # every window tested once
    assert validate.grouped_folds(y, g, k, seed)[0][1].tolist() == folds[0][1].tolist()   # seeded


def test_grouped_folds_are_stratified():
    rng = np.random.default_rng(0)
    sizes = rng.integers(20, 30, 50)
    labels = np.arange(50) % 2
    y, g = np.repeat(labels, sizes), np.repeat(np.arange(50), sizes)
    for tr, te in validate.grouped_folds(y, g, 5, 0):
        frac = y[te].mean()
        assert abs(frac - y.mean()) < 0.1


def test_grouped_folds_reject_mixed_runs():
    with pytest.raises(ValueError, match="several classes"):
        validate.grouped_folds(np.array([0, 1, 1]), np.array([5, 5, 6]), 2)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3)), min_size=1, max_size=60))
def test_metrics_match_sklearn(pairs):
    yt, yp = map(np.array, zip(*pairs))
    m = validate.metrics(yt, yp, 4)
    assert m["accuracy"] == pytest.approx(accuracy_score(yt, yp))
    np.testing.assert_array_equal(m["confusion"], confusion_matrix(yt, yp, labels=range(4)))
    present = np.unique(yt)
    rec = recall_score(yt, yp, labels=present, average=None, zero_division=0)
    for c, r in zip(present, rec):
        assert m["recall"][str(c)] == pytest.approx(r)
    if len(present) > 1 or True:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert m["balanced_accuracy"] == pytest.approx(balanced_accuracy_score(yt, yp))
    for c in range(4):
        if (yp == c).any():
            assert m["precision"][str(c)] == pytest.approx(precision_score(yt == c, yp == c))
        neg = yt != c
        if neg.any():
            assert m["tnr"][str(c)] == pytest.approx(np.mean(yp[neg] != c))
    assert 0 <= m["weighted_accuracy"] <= 1


def test_grid_search_picks_the_best_and_breaks_ties_to_the_first():
    y = np.repeat([0, 1], 30)
    g = np.repeat(np.arange(12), 5)
    best, table = validate.grid_search(lambda p, tr, te: 1.0 - abs(p["C"] - 0.3), y, g, {"C": [0.01, 0.3, 1.0]})
    assert best == {"C": 0.3} and len(table) == 3
    best, _ = validate.grid_search(lambda p, tr, te: 0.5, y, g, {"C": [0.01, 0.3]})
    assert best == {"C": 0.01}
    with pytest.raises(ValueError, match="non-empty list"):
        validate.grid({"C": []})


def test_channel_curve_ticks_only_whole_channel_counts(monkeypatch, tmp_path):
    from iartec_jax.classify import report

    seen = {}

    def keep(fig, path, **kw):
        fig.canvas.draw()
        seen["ticks"] = [t for t in fig.axes[0].get_xticks() if 6 <= t <= 8]
    monkeypatch.setattr(report, "atomic_savefig", keep)
    report.curve_png(tmp_path / "c.png", [8, 7, 6], {"a": [0.5, 0.6, 0.7]}, "channels kept", integer_x=True)
    assert seen["ticks"] and all(float(t).is_integer() for t in seen["ticks"])
    report.curve_png(tmp_path / "c.png", [8, 7, 6], {"a": [0.5, 0.6, 0.7]}, "channels kept")
    assert not all(float(t).is_integer() for t in seen["ticks"])          # the default locator: halves
