"""The iARTEC loop end to end on a small mission world, through the CLI: walk without and with
iARTEC, the store, the --json line, the HTML report opened in headless Chromium, and the error paths.
One mission run (one MJX compile) serves every test of this module."""
import dataclasses
import json
import shutil
import sqlite3
import subprocess

import numpy as np
import pytest

from iartec_jax.cli.main import main


# 4 m × 2.5 m: tile, a grass band over y ∈ [0.5, 1.5) m; start (0, 0) heading +x, goal 1.6 m ahead;
# in the row y ∈ [-1, -0.5) m ahead a stretch of "carpet" (tile's soil), a material the visual model
# never saw (tests.mission.test_remote.new_material, written beside the world file)
CARPET = dict(name="carpet", like="tile", texture="carpet.png")
WORLD = dict(terrains=["tile", "grass", CARPET], map=[[0] * 4 + [2] * 4, [0] * 8, [0] * 8, [1] * 8, [1] * 8], cell=0.5,
             origin=[-1.0, -1.0],
             start=[0.0, 0.0, 0.0], goal=[1.6, 0.0], mtcn={"grass": 1.0, "tile": 0.5, "sand": 0.5, "pavement": 0.5,
                                                          "gravel": 0.5}, seed=1)


def write_world(d, world) -> None:
    """world.json and its carpet texture in folder d."""
    import cv2

    from tests.mission.test_remote import new_material

    (d / "world.json").write_text(json.dumps(world))
    cv2.imwrite(str(d / "carpet.png"), (255 * new_material()[..., ::-1]).astype(np.uint8))


@pytest.fixture(scope="module")
def mission_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("mission")
    write_world(d, WORLD)
    import io
    import contextlib

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = main(["mission", "--world", str(d / "world.json"), "--runs", "1", "--max-time", "16", "--store",
                   str(d / "store.sqlite"), "--report", str(d / "report"), "--json"])
    return d, rc, out.getvalue()


@pytest.mark.slow
def test_json_line_and_runs(mission_run):
    d, rc, out = mission_run
    assert rc == 0
    s = json.loads(out.strip().splitlines()[-1])
    for k in ("decision", "alpha", "beta", "map_accuracy", "runs"):
        assert k in s
    assert len(s["runs"]) == 2 and [r["iartec"] for r in s["runs"]] == [False, True]
    for r in s["runs"]:
        assert r["reached_goal"], r
        assert set(r["fraction_on"]) == {"tile", "grass", "carpet"} and abs(sum(r["fraction_on"].values()) - 1) < 1e-6
        assert r["path_length_m"] >= 1.2 and r["wall_s"] > 0
    for r in s["runs"][:1]:                           # uniform map: the straight line over tile
        assert r["fraction_on"]["tile"] >= 0.9 and r["route"] == "direct"
    # α = 2, D = 1.6 m, a = 0.5 m → β = 3.2, α* = 2.28: the condition says direct
    assert s["alpha"] == pytest.approx(2.0) and s["beta"] == pytest.approx(3.2, rel=0.02)
    assert s["condition"] == "direct"
    assert 0.0 <= s["map_accuracy"] <= 1.0
    # the carpet the visual model never saw is seen unknown (its reject option), the rest rarely
    assert s["runs"][0]["cells_seen_unknown"] == 0 and s["runs"][1]["cells_seen_unknown"] >= 2


@pytest.mark.slow
def test_store_holds_runs_cells_and_associations(mission_run):
    d, _, _ = mission_run
    c = sqlite3.connect(d / "store.sqlite")
    assert c.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    runs = c.execute("SELECT iartec, status, reached_goal FROM runs ORDER BY id").fetchall()
    assert runs == [(0, "complete", 1), (1, "complete", 1)]
    n_remote = c.execute("SELECT COUNT(*) FROM remote_obs r JOIN runs u ON u.id = r.run_id WHERE u.iartec = 1").fetchone()[0]
    assert n_remote > 50
    assert c.execute("SELECT COUNT(*) FROM remote_obs r JOIN runs u ON u.id = r.run_id WHERE u.iartec = 0").fetchone()[0] == 0
    n_local, n_assoc = (c.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0] for t in ("local_obs", "associations"))
    assert n_local == n_assoc > 10
    # the felt cells lie along the walk (start to goal, within the robot's half-width)
    xy = np.asarray(c.execute("SELECT c.x, c.y FROM local_obs l JOIN cells c ON c.id = l.cell_id").fetchall())
    assert xy[:, 0].min() > -0.9 and xy[:, 0].max() < 2.5 and np.abs(xy[:, 1]).max() < 0.8
    # views the visual reject option called a new material: most of the carpet's, few of the
    # rest (the row of cells along the carpet left out: a sliver of its stripes in their patches)
    rej = dict(c.execute("SELECT c.true_class = 'carpet', AVG(r.unknown) FROM remote_obs r JOIN cells c ON c.id = r.cell_id "
                         "WHERE c.true_class = 'carpet' OR c.y > -0.25 GROUP BY c.true_class = 'carpet'").fetchall())
    assert rej[1] > 0.6 and rej[0] < 0.1, rej
    # the felt cells are associated with what the camera made of them; none of them lies on the carpet
    assert c.execute("SELECT COUNT(*) FROM associations WHERE remote_unknown IS NULL").fetchone()[0] == 0
    m = c.execute("SELECT AVG(vibration), AVG(sinkage), MIN(time_in_cell) FROM local_obs").fetchone()
    assert m[0] > 0.5 and 0 < m[1] < 0.05 and m[2] >= 0
    # the proprioceptive classifier labels closed cells of the tile walk mostly as tile
    lab = c.execute("SELECT l.class FROM local_obs l JOIN runs u ON u.id = l.run_id "
                    "WHERE u.iartec = 0 AND l.class IS NOT NULL").fetchall()
    assert len(lab) > 5 and np.mean([x[0] == "tile" for x in lab]) > 0.6


@pytest.mark.slow
def test_report_opens_in_chromium(mission_run, tmp_path):
    d, _, out = mission_run
    page = d / "report" / "report.html"
    assert page.is_file() and {p.name for p in (d / "report").iterdir()} >= {"report.html", "summary.json",
                                                                               "trajectories.png", "maps.png"}
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed (.ci/run installs it)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}"]
    # the DOM after load: every image decoded (naturalWidth > 0) and the table's cells
    probe = tmp_path / "probe.html"
    html = page.read_text().replace("</body>", """<script>
window.addEventListener('load', () => {
  const imgs = [...document.images];
  document.title = JSON.stringify({imgs: imgs.length, ok: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
    cells: [...document.querySelectorAll('#results td')].map(td => [td.dataset.run, td.dataset.key, td.textContent])});
});</script></body>""")
    probe.write_text(html)
    r = subprocess.run([browser, *flags, "--dump-dom", probe.as_uri()], capture_output=True, text=True, timeout=120)
    title = r.stdout.split("<title>", 1)[1].split("</title>", 1)[0]
    import html as H

    info = json.loads(H.unescape(title))
    assert info["imgs"] >= 3 and info["ok"] == info["imgs"]
    s = json.loads(out.strip().splitlines()[-1])
    cells = {(int(a), b): c for a, b, c in info["cells"]}
    for i, run in enumerate(s["runs"]):
        assert float(cells[(i, "path_length_m")]) == pytest.approx(run["path_length_m"], abs=1e-3)
        assert float(cells[(i, "on_grass")]) == pytest.approx(run["fraction_on"]["grass"], abs=1e-3)
        assert cells[(i, "iartec")] == ("yes" if run["iartec"] else "no")
        assert cells[(i, "reached_goal")] == ("yes" if run["reached_goal"] else "no")
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, f"--screenshot={shot}", "--window-size=1200,1600", page.as_uri()],
                   capture_output=True, timeout=120)
    assert shot.is_file() and shot.stat().st_size > 10000


@pytest.mark.parametrize("change, msg", [
    (dict(start=[9.0, 0.0, 0.0]), "start"),
    (dict(mtcn={"grass": 0.0, "tile": 0.0}), "obstacle"),
    (dict(goal=[1.6, 1.2], mtcn={"grass": 0.0, "tile": 1.0}), "goal"),
    (dict(terrains=["tile", "mud"]), "mud"),
])
def test_bad_worlds_fail_in_one_line_without_output(tmp_path, capsys, change, msg):
    write_world(tmp_path, dict(WORLD, **change))
    rc = main(["mission", "--world", str(tmp_path / "world.json"), "--runs", "1", "--store", str(tmp_path / "s.sqlite"),
               "--report", str(tmp_path / "rep"), "--json"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err[-1].startswith("iartec: error:") and msg in err[-1]
    assert not (tmp_path / "rep").exists() and not (tmp_path / "s.sqlite").exists()   # checked before any output


def test_bad_arguments(tmp_path, capsys):
    write_world(tmp_path, WORLD)
    (tmp_path / "afile").write_text("x")
    assert main(["mission", "--world", str(tmp_path / "world.json"), "--runs", "0"]) == 2
    assert main(["mission", "--world", str(tmp_path / "world.json"), "--report", str(tmp_path / "afile")]) == 2
    assert main(["mission", "--world", str(tmp_path / "world.json"), "--store", str(tmp_path / "no" / "s.sqlite")]) == 2
    assert main(["mission", "--world", str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("iartec: error:") == 4


def test_cells_seen_unknown_take_the_new_materials_learned_lambda(tmp_path):
    """Near to far for a new material: cells the camera sees as unknown terrain are planned by the
    mission's strategy (Λ NaN) until the feet have felt such cells of this world; then they take
    the Λ learned from what was felt there (here: twice the foot vibration of tile, Λ = 0.5)."""
    from types import SimpleNamespace

    from iartec_jax.mission import grid as G, local, loop, remote, store

    g = G.NavGrid(origin=(0.0, 0.0), cell=0.25, shape=(2, 2))
    rmap = remote.fuse(remote.empty_map(g, 2), [(0, 0), (1, 0), (0, 1)], [[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]],
                       [1.0, 1.0, 1.0], [False, False, True])
    cfg = loop.LoopConfig()
    vis = ["tile", "grass"]
    mission = SimpleNamespace(mtcn=None, source="w.json", grid=g, unknown="avoid")
    with store.open_store(tmp_path / "s.sqlite") as st:
        rid = st.begin_run(loop.world_key(mission), "w.json", True, 0, 0.25, (0.0, 0.0))
        trace = loop.RunTrace(mission, 0, True, rid, rmap)

        def felt(label, vib, n=4, unknown=False):
            return [dict(cell=(i, 0), xy=(0.0, 0.0), true_class=None, local_class=label, remote_class=None if unknown else label,
                         remote_confidence=None if unknown else 1.0, remote_unknown=unknown,
                         obs=local.CellObs(cell=(i, 0), t0=0.0, t1=2.0, n_contacts=10, local_confidence=0.9, local_class=0,
                                           metrics=dict(sinkage=0.01, slip=0.0, vibration=1.0, foot_vibration=vib,
                                                        energy_per_m=1.0, time_in_cell=2.0))) for i in range(n)]

        st.record(rid, loop.world_key(mission), local=felt("tile", 10.0) + felt("grass", 10.0))
        lam, _ = loop._lam_for(trace, st, vis, cfg, ())
        assert store.SEEN_UNKNOWN not in lam
        lc = loop.map_lambda(rmap, lam, vis, cfg)
        assert np.isnan(lc[1, 0]) and lc[0, 0] == pytest.approx(1.0) and lc[0, 1] == pytest.approx(1.0)
        assert np.isnan(lc[1, 1])                                              # unseen
        st.record(rid, loop.world_key(mission), local=felt("tile", 20.0, unknown=True))
        lam, _ = loop._lam_for(trace, st, vis, cfg, ())
        assert lam[store.SEEN_UNKNOWN] == pytest.approx(0.5)
        lc = loop.map_lambda(rmap, lam, vis, cfg)
        assert lc[1, 0] == pytest.approx(0.5) and lc[0, 0] == pytest.approx(1.0) and np.isnan(lc[1, 1])


def test_a_patch_seen_unknown_is_explored_scattered_false_alarms_are_not(tmp_path):
    from types import SimpleNamespace

    from iartec_jax.mission import grid as G, loop, metric, remote, store
    from tests.mission.test_store import _rows

    assert loop.largest_patch([[1, 1, 0], [0, 1, 0], [1, 0, 1]]) == 3 and loop.largest_patch(np.zeros((2, 2))) == 0
    g = G.NavGrid(origin=(0.0, 0.0), cell=0.25, shape=(4, 4))
    cfg, vis = loop.LoopConfig(), ["tile", "grass"]
    for cells, explored in (([(0, 0), (1, 0), (2, 0)], True), ([(0, 0), (2, 0), (1, 2)], False)):
        rmap = remote.fuse(remote.empty_map(g, 2), cells, [[1.0, 0.0]] * 3, [1.0] * 3, [True] * 3)
        for strategy in ("explore", "avoid"):
            mission = SimpleNamespace(mtcn=None, source=f"{strategy}.json", grid=g, unknown=strategy)
            with store.open_store(tmp_path / f"{strategy}{explored}.sqlite") as st:
                rid = st.begin_run(loop.world_key(mission), "w", True, 0, 0.25, (0.0, 0.0))
                st.record(rid, loop.world_key(mission), local=_rows(4)[1])      # tile felt
                lam, _ = loop._lam_for(loop.RunTrace(mission, 0, True, rid, rmap), st, vis, cfg, ["grass"])
            # explored: the new material valued as the unfelt grass the camera sees (Λ 1, tile scaled down)
            assert (lam.get(store.SEEN_UNKNOWN) == 1.0) == (explored and strategy == "explore"), (cells, strategy, lam)
            assert lam["grass"] == 1.0 and lam["tile"] == pytest.approx(metric.OPTIMISM)


def test_a_plan_crosses_unknown_ground_only_when_it_must():
    """Under "avoid" unknown cells are obstacles, and the robot's own cell (under the body, not
    seen by the camera) may be one: the plan then crosses unknown ground, as little as it can.
    A start walled in by known obstacles is still an error, in world coordinates."""
    from types import SimpleNamespace

    from iartec_jax.mission import grid as G, loop, remote

    g = G.NavGrid(origin=(-1.0, -1.0), cell=0.25, shape=(8, 16))
    mission = SimpleNamespace(source="w.json", grid=g, goal=(2.5, -0.1))
    J = np.full(g.shape, 2.0, np.float32)
    unknown = np.zeros(g.shape, bool)
    unknown[:, :6] = True                       # x < 0.5 m unseen, the robot in it at (0, 0)
    unknown[2:, 9:11] = True                    # a wall of unknown ground with a gap at the bottom
    J[unknown] = np.inf
    trace = loop.RunTrace(mission, 0, True, 0, remote.empty_map(g, 2))
    pts = loop._plan(trace, J, (0.0, 0.0), loop.LoopConfig(), unknown)
    assert np.hypot(*(pts[-1] - np.asarray(mission.goal))) < 0.3
    ix = ((pts[:, 0] - g.origin[0]) / g.cell).astype(int)
    iy = ((pts[:, 1] - g.origin[1]) / g.cell).astype(int)
    inside = unknown[iy.clip(0, 7), ix.clip(0, 15)]
    # it leaves the unseen ground straight away and goes round the wall through the gap
    assert inside[: 4].any() and not inside[(pts[:, 0] > 0.6)].any()
    assert np.isfinite(trace.J).all() and trace.J.max() == pytest.approx(loop.UNKNOWN_ESCAPE * 2.0)
    walled = np.full(g.shape, np.inf, np.float32)
    walled[:, 10:] = 1.0
    with pytest.raises(loop.MissionRunError, match=r"from \(0, 0\) m"):
        loop._plan(loop.RunTrace(mission, 0, True, 0, remote.empty_map(g, 2)), walled, (0.0, 0.0), loop.LoopConfig(),
                   np.zeros(g.shape, bool))


def test_the_alpha_beta_lambda_names_the_new_material_by_the_worlds_terrain(tmp_path):
    """With Λ learned, the world's terrain that no visual class names takes the Λ learned for what
    the camera saw as unknown there (twice tile's vibration: 0.5); before it is felt, it has none."""
    from types import SimpleNamespace

    from iartec_jax.mission import grid as G, loop, runner, store
    from tests.mission.test_store import _rows

    g = G.NavGrid(origin=(0.0, 0.0), cell=0.25, shape=(2, 2))
    mission = SimpleNamespace(mtcn=None, source="w.json", grid=g, names=("tile", "wet"))
    vis, cfg = ["tile", "grass"], loop.LoopConfig()
    with store.open_store(tmp_path / "s.sqlite") as st:
        rid = st.begin_run(loop.world_key(mission), "w.json", True, 0, 0.25, (0.0, 0.0))
        st.record(rid, loop.world_key(mission), local=_rows(4)[1])              # tile, vibration 20
        assert "wet" not in runner.mission_lambda(mission, st, [rid], vis, cfg)
        _, wet = _rows(4)
        for o in wet:
            o["remote_class"], o["remote_confidence"], o["remote_unknown"] = None, None, True
            o["obs"] = dataclasses.replace(o["obs"], metrics={**o["obs"].metrics, "foot_vibration": 40.0})
        st.record(rid, loop.world_key(mission), local=wet)
        lam = runner.mission_lambda(mission, st, [rid], vis, cfg)
        assert lam["wet"] == pytest.approx(0.5) and lam["tile"] == pytest.approx(1.0) and store.SEEN_UNKNOWN not in lam
        given = SimpleNamespace(**(mission.__dict__ | dict(mtcn={"tile": 0.3})))
        assert runner.mission_lambda(given, st, [rid], vis, cfg) == {"tile": 0.3}
