"""Fitting: identifiability on logs of the PTP model itself; prediction of unseen reference experiments."""
import math
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

from iartec_jax.soil import fit, objects, ptp, soilfit, soils, testbed


def _log_from(traj, forces, dt=0.01):
    t = np.arange(len(traj)) * dt
    d = dict(t=t, x=traj[:, 0], y=traj[:, 1], z=traj[:, 2], yaw=traj[:, 3],
             fx=forces[:, 0], fy=forces[:, 1], fz=forces[:, 2])
    d.update(path="synthetic", sha256="0" * 64)
    return d


@pytest.mark.parametrize("transport", [None, 1.0])
def test_fit_recovers_known_parameters_from_noise_free_ptp_logs(transport):
    """Logs of the PTP model itself give back the parameters that made them, by a fit of the same
    model; with particle transport (the pile) the fit reproduces its logs."""
    shape = objects.OBJECTS["S60"]
    h = 0.005
    true = dict(kphi_ref=2.0e4, kc_ref=0.0, n=1.05, c=1.2e3, tan_phi=0.55, K=0.008, B=3e5, k_e=1.5e8)
    pen = np.stack([np.zeros(160), np.zeros(160),
                    np.concatenate([np.linspace(0.004, -0.025, 80), np.linspace(-0.025, 0.004, 80)]), np.zeros(160)], 1)
    # drags at two depths: bulldozing is B_c·d + ½B·d² per unit width (B_c = 2c√K_p), and one depth
    # cannot split the linear part from the quadratic one (a fit on one drag trades c for B)
    drag = [np.stack([np.concatenate([np.zeros(60), np.linspace(0, 0.06, 140)]), np.zeros(200),
                      np.concatenate([np.linspace(0.004, -d, 60), np.full(140, -d)]), np.zeros(200)], 1)
            for d in (0.018, 0.008)]
    logs = []
    for tr in (pen, *drag):
        case = fit.prepare(_log_from(tr, np.zeros((len(tr), 3))), shape, h, stride=1, pile=transport is not None)
        p_true = {**{k: jnp.asarray(v) for k, v in true.items()}, "transport": transport}
        f = np.asarray(fit.forces(fit.model_params(p_true, case), case))
        logs.append(_log_from(tr, f))
    start = fit.encode(1.3e4, 0.0, 0.8, 2.5e3, 0.35, 0.015, 1e5, 5e7)
    res = fit.fit(logs, shape, h=h, theta0=start, iters=40 if transport is None else 15, stride=1, transport=transport)
    p = res.params
    assert p.get("transport") == transport
    for errs in res.errors.values():
        assert errs["fz"] < 0.01
    if transport is not None:
        # with the pile the fit refits the logs but does not give the parameters back: φ shapes the
        # heap (it slumps at φ) as well as the shear, and LM stops in a valley (measured here: cost
        # 0.085 → 0.0034, fz 0.4 %, fx 3.4 %, n 1.094 for 1.05, tan φ 0.31 for 0.55, B 6.0e5 for
        # 3e5, with 40 iterations) — an open identifiability question of the transport model, see the
        # issue notes; 15 iterations already refit the logs as asserted here
        assert res.history[-1] < 0.1 * res.history[0]
        assert all(errs["fx"] < 0.05 for errs in res.errors.values())
        return
    assert p["n"] == pytest.approx(true["n"], rel=0.02)
    assert p["kphi_ref"] + p["kc_ref"] / shape.width == pytest.approx(true["kphi_ref"], rel=0.02)
    assert p["tan_phi"] == pytest.approx(true["tan_phi"], rel=0.1) and p["c"] == pytest.approx(true["c"], rel=0.1)
    assert p["K"] == pytest.approx(true["K"], rel=0.1)
    assert p["B"] == pytest.approx(true["B"], rel=0.15)


@pytest.mark.slow
def test_fit_on_reference_predicts_unseen_experiment():
    """Acceptance in miniature: fit penetration + drag of one soil, predict another experiment."""
    soil = soils.get_soil("sandy_loam")
    logs = {}
    for i, name in enumerate(("RE44", "RE24", "S60_steps")):
        cols = testbed.run_experiment(testbed.get_profile(name), soil, noise=0.2, seed=i)
        cols.update(path=name, sha256="0" * 64)
        logs[name] = cols
    shape = objects.OBJECTS["S60"]
    res = fit.fit([logs["RE44"], logs["RE24"]], shape, h=0.005, iters=25)
    errs = fit.evaluate(res.params, [fit.prepare(logs["S60_steps"], shape, 0.005, stride=1)])["S60_steps"]
    assert errs["fz"] <= 0.10
    assert errs["fx"] <= 0.20


def test_soil_table_quantisation_eq_4_27():
    p = dict(kphi_ref=jnp.asarray(1e4), kc_ref=jnp.asarray(0.0), n=jnp.asarray(1.0))
    tab = np.asarray(fit.soil_table(p, 0.005, 6)[0])
    np.testing.assert_allclose(tab, [0, 0, 1e4 * 0.25, 1e4 * 0.5, 1e4 * 0.75, 1e4], rtol=1e-5)
    assert math.isclose(float(ptp.table_lookup(jnp.asarray(tab), jnp.asarray(7.0))), 1e4 * 1.5, rel_tol=1e-5)


def test_drag_depths_of_logs():
    """The depths a set of logs drags at: none for penetrations, each drag's depth once (drags at
    depths within 3 mm counted as one), a drag shorter than 10 mm not counted."""
    def log(depth, travel, n=200):
        z = np.concatenate([np.linspace(0.003, -depth, n // 2), np.full(n - n // 2, -depth)])
        x = np.concatenate([np.zeros(n // 2), np.linspace(0.0, travel, n - n // 2)])
        return dict(x=x, y=np.zeros(n), z=z)

    assert fit.drag_depths([log(0.02, 0.0)]) == []
    assert fit.drag_depths([log(0.012, 0.05), log(0.0125, 0.05)]) == [pytest.approx(0.012, abs=1e-3)]
    assert fit.drag_depths([log(0.010, 0.05), log(0.015, 0.05), log(0.025, 0.005)]) == \
        [pytest.approx(0.010, abs=1e-3), pytest.approx(0.015, abs=1e-3)]


def test_predict_slumps_a_transport_fit_as_often_per_distance_as_its_fit_did():
    """A fit sub-samples its logs (`fit.fit_stride` rows per step) and the pile slumps once per
    step, so `predict`, which replays every row, slumps once per stride: on the fit's own log it
    gives the forces the fit saw. Slumping at every row relaxed the pile up to 10× faster per
    distance (here fx 0.077 off, and 0.16 on a CLI fit's own drag)."""
    shape, h, n = objects.OBJECTS["S60"], 0.004, 400
    tr = np.stack([np.concatenate([np.zeros(100), np.linspace(0, 0.03, 300)]), np.zeros(n),
                   np.concatenate([np.linspace(0.004, -0.015, 100), np.full(300, -0.015)]), np.zeros(n)], 1)
    log = _log_from(tr, np.zeros((n, 3)))
    params = dict(kphi_ref=2.0e4, kc_ref=0.0, n=1.05, c=1.2e3, tan_phi=0.55, K=0.008, B=3e5, k_e=1.5e8, transport=1.0)
    sf = soilfit.from_result(SimpleNamespace(params=params, errors={}, method="lm"), shape, (h, h, h), [log])
    case = fit.prepare(log, shape, h, pile=True)             # the log as a fit steps through it
    assert case.stride == fit.fit_stride(tr, h) > 1
    seen = np.asarray(fit.forces(sf.ptp_params(h, case.n_levels), case))
    pred, _ = fit.predict(sf, log)
    rows = np.arange(0, n, case.stride)
    assert fit.nrmse(pred[rows, 0], seen[:, 0]) < 0.04
    assert fit.nrmse(pred[rows, 2], seen[:, 2]) < 0.01
