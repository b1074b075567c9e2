"""Unknown terrain felt by the mission's classifiers (issue: terrain classifiers that hold on data they
have never seen — novelty): the reject options of per-leg models trained with one
(`train_mission_models.py --reject Q`, `chain.with_reject`) on fresh closed-loop practice walks
(`mission.practice`, seeds the models never saw) over the terrains they were trained on and over
terrains they were not. Per terrain the share of windows each leg's model (and the whole-body
model, where it has a reject option) calls unknown: on known terrain it should stay near 1 − the calibration quantile, on new
terrain it should be high where the terrain feels different. Writes felt_unknown.json and
felt_unknown.png; prints the table.
Usage: python experiments/felt_unknown.py --feet DIR/feet [--new snow,dry_sand,sandy_loam,clayey_soil]
       [--walks 4] [--seconds 20] [--seed 100] [--turn RAD] [--out DIR] [--json]
       (the shipped per-leg models carry a reject option: --feet iartec_jax/data/models/feet)
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text
import expargs


def _shares(m, runs):
    """Share of the windows of `runs` that model m's reject option calls unknown (None: no window)."""
    from iartec_jax.classify import chain, datasets, novelty

    runs = [dataclasses.replace(r, label=m.classes[0]) for r in runs]        # the label is not used
    try:
        d = chain.extract(m.spec, runs, m.classes, channels=m.channels, rate=m.rate)
    except datasets.DatasetError:
        return None, 0
    return float(np.mean(np.asarray(novelty.is_unknown(m.novelty, d.F)))), int(len(d.F))


def main(argv=None):
    from iartec_jax.mission import feet, models, practice
    from iartec_jax.sim import world
    from iartec_jax.sim.crex import LEG_NAMES

    ap = expargs.parser(__doc__)
    ap.add_argument("--new", default="snow,dry_sand,sandy_loam,clayey_soil",
                    help="terrains the models were not trained on (built-in sim terrains)")
    ap.add_argument("--walks", type=int, default=4, help="practice walks per terrain (known: per set)")
    ap.add_argument("--seconds", type=float, default=20.0, help="length of each walk [s]")
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--turn", type=float, default=None,
                    help="heading step of the practice paths per waypoint [rad] (default: the models' own, "
                         "recorded as 'turn' in their files, else 0.5)")
    ap.add_argument("--feet", required=True,
                    help="a folder of per-leg models with a reject option "
                         "(train_mission_models.py --reject Q --out DIR: DIR/feet)")

    def check(a):
        bad = [t for t in a.new.split(",") if t.strip() not in world.TERRAINS]
        if bad or not a.new.strip():
            return f"--new: unknown terrain(s) {', '.join(bad) or '(none)'} (built-in: {', '.join(world.TERRAINS)})"
        if not (Path(a.feet) / "lf.json").is_file():
            return f"--feet {a.feet}: no per-leg model files (lf.json …) there"
        try:
            legs = feet.load(a.feet).legs
        except Exception as e:                       # the model reader's error names the file
            return f"--feet {a.feet}: {e}"
        if any(c.novelty is None for c in legs):
            return f"--feet {a.feet}: the per-leg models carry no reject option (train them with --reject Q)"
        if a.walks < 1 or not a.seconds >= 2.0:
            return "--walks must be ≥ 1 and --seconds ≥ 2"
        if a.turn is not None and not (0.0 <= a.turn < 3.2):
            return f"--turn must be within [0, 3.2) rad, got {a.turn:g}"
        return None

    a, out = expargs.parse(ap, argv, "experiments/results/felt_unknown", check)
    m = models.load_models(feet=a.feet)
    if a.turn is None:                               # walks like the ones the models were trained on
        a.turn = float(json.loads((Path(a.feet) / "lf.json").read_text()).get("turn", 0.5))
    known = tuple(m.feet.classes)
    new = [t.strip() for t in a.new.split(",") if t.strip()]
    sets = [("known (" + ", ".join(known) + ")", known)] + [(t, (t,)) for t in new]
    rows, t0 = [], time.perf_counter()
    for k, (name, terrains) in enumerate(sets):
        walks = practice.practice_walks(terrains, walks=a.walks * (len(terrains) if len(terrains) > 1 else 1),
                                        seconds=a.seconds, turn=a.turn, seed=a.seed + 1000 * k)
        legs = {}
        for i, leg in enumerate(LEG_NAMES):
            share, n = _shares(m.feet.legs[i], practice.leg_runs(walks, i, feet.WINDOW))
            legs[leg] = dict(unknown_share=share, windows=n)
        body, nb = (_shares(m.proprio, practice.body_runs(walks, m.proprio.spec["source"]["window"]))
                    if m.proprio.novelty is not None else (None, 0))        # the shipped whole-body one has none
        vals = [v["unknown_share"] for v in legs.values() if v["unknown_share"] is not None]
        rows.append(dict(terrain=name, new=len(terrains) == 1 and terrains[0] not in known, legs=legs,
                         quantile=float(m.feet.legs[0].novelty.quantile),
                         legs_mean=float(np.mean(vals)) if vals else None, body=body, body_windows=nb))
        per_leg = ", ".join(f"{leg} {100 * v['unknown_share']:.0f}" for leg, v in legs.items() if v["unknown_share"] is not None)
        print(f"{name:>45}: legs {100 * rows[-1]['legs_mean']:5.1f} % of windows unknown ({per_leg} %)"
              + (f"; whole body {100 * body:5.1f} % of {nb}" if body is not None else ""), flush=True)
    quant = {c.novelty.quantile for c in m.feet.legs}
    res = dict(known=list(known), quantile=sorted(quant), walks=a.walks, seconds=a.seconds, seed=a.seed, turn=a.turn, rows=rows,
               wall_s=time.perf_counter() - t0)
    atomic_write_text(out / "felt_unknown.json", json.dumps(res, indent=1))
    _figure(rows, out / "felt_unknown.png")
    if a.json:
        print(json.dumps({k: v for k, v in res.items() if k != "rows"} | dict(
            legs_mean={r["terrain"]: r["legs_mean"] for r in rows}), separators=(",", ":")))
    return res


def _figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 3.8))
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [100 * (r["legs_mean"] or 0) for r in rows], 0.4, label="per-leg models (mean of 6 legs)")
    if any(r["body"] is not None for r in rows):
        ax.bar(x + 0.2, [100 * (r["body"] or 0) for r in rows], 0.4, label="whole-body model")
    ax.set_xticks(x, [r["terrain"].split(" (")[0] for r in rows])
    ax.set_ylabel("windows called unknown [%]")
    ax.set_ylim(0, 105)
    ax.set_title("Reject option of the per-leg classifiers on fresh practice walks")
    ax.axhline(100 * (1 - rows[0].get("quantile", 0.95)), color="k", ls="--", lw=0.8,
               label="calibrated share on known terrain (1 − quantile)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)


if __name__ == "__main__":
    main()
