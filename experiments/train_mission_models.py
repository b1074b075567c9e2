"""Train the two classifiers the mission ships with (iartec_jax/data/models/), with provenance.

- visual.{npz,json}: the fused visual pipeline (`vision.terrain`) on the head camera's own
  inverse-perspective cell patches (`mission.remote.cell_patches`), rendered from every ground
  photograph of a folder `<class>/<image>` (default ../shared/data/textures) laid on flat ground at
  random poses, pans, texture scales, lighting, blur and noise; accuracy on photographs held out
  (half of each class's photographs) is measured first and recorded, then the model is refitted on all.
  With --visual-reject Q (default 0.95; 0: none) it carries a reject option (`classify.novelty` on
  the patches' features, threshold the Q-quantile of photo-grouped out-of-photo scores), so the
  loop's remote map marks cells of a material it was not trained on ("seen unknown"); its rates on
  held-out photographs and with each class left out in turn are measured first and recorded.
- proprio.{npz,json} and feet/<leg>.{npz,json}: the default node chain (`classify.chain`), without
  the heading and temperature channels (`mission.practice.HISTORY_CHANNELS`), on the whole body's
  channels, and one per leg on that leg's channels in one-gait-cycle windows (`mission.feet`),
  trained on closed-loop practice walks (`mission.practice`: the loop's path follower on random
  paths over worlds of patches of the classes, at the loop's rate and speed); walk-grouped
  cross-validation accuracy per window recorded. With --reject Q the per-leg models carry the
  reject option (`chain.with_reject`, calibrated on walks the model has not seen), so the loop
  marks cells of terrain none of them was trained on ("felt unknown"); its rates with each class
  left out of training in turn are then measured and recorded (`felt_unknown.py` measures it on
  terrains outside the training set). The shipped per-leg models carry one and come from
  `--skip-visual --reject 0.95 --turn 1.2` (README: trained on paths turning 0.5 rad, the option
  rejected a third of the known cells on the mission's own walks, which turn more); the shipped
  visual and whole-body models from the defaults. The whole-body model never carries one (its
  density over 3800 features would be a 58 MB matrix).
Usage: python experiments/train_mission_models.py [--photos DIR] [--out DIR] [--walks-per-class 12] [--seconds 30]
       [--views-per-photo 8] [--visual-reject 0.95] [--reject Q] [--turn 0.5] [--skip-visual] [--skip-proprio] [--json]
"""
from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from iartec_jax.mission import remote, textures
from iartec_jax.mission.grid import NavGrid
from iartec_jax.vision import terrain, views
import expargs

ROOT = Path(__file__).resolve().parent.parent
PATCH = 40
VISUAL_SPEC = terrain.VisualSpec(pipeline="fused", size=PATCH, scales=(1.0, 1.5), n_features=(16, 4), words=(32, 16),
                                 kmeans_iter=30, vocab_sample=20000, C=(0.01, 0.1, 1.0))
MISSION_TERRAINS = ("tile", "pavement", "grass", "sand", "gravel")
MISSION_RATE = 50.0
FEET_C = (0.003, 0.03)


def photo_patches(photo, n_views: int, rng, head=remote.HeadCamera(), cell: float = 0.25, per_view: int = 40,
                  survey_share: float = 0.25):
    """Cell patches (n, PATCH, PATCH, 3) of one photograph laid on flat ground, seen by the head
    camera from random poses (height, heading, pan; the survey tilt in `survey_share` of the views,
    the normal tilt in the others), texture sizes 0.7–1.5 m. Per view `per_view` of the visible
    cells are drawn with probability ∝ their confidence + 0.05: the near, well-resolved cells that
    weigh most in the remote map are not outnumbered by the many far ones."""
    side = 8.0
    flat = SimpleNamespace(classes=np.zeros((16, 16), int), cell=side / 16, origin=(-side / 2, -side / 2))
    grid = NavGrid(origin=(-side / 2, -side / 2), cell=cell, shape=(int(side / cell),) * 2)
    out = []
    for _ in range(n_views):
        ground, ext = textures.ground_image(flat, [photo], [rng.uniform(0.7, 1.5)], seed=int(rng.integers(1 << 30)))
        pose = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.2, 0.3))
        tilt = head.survey_tilt if rng.random() < survey_share else head.tilt
        cam = remote.head_camera(head, pose, rng.uniform(-np.pi, np.pi), float(rng.choice(head.pans)), tilt)
        img = remote.render(cam, ground, ext, head.size, rng)
        P = remote.cell_patches(cam, img, grid, PATCH)
        if len(P.cells):
            w = P.confidence + 0.05
            k = rng.choice(len(P.cells), min(per_view, len(P.cells)), replace=False, p=w / w.sum())
            out.append(P.patches[k])
    return np.concatenate(out) if out else np.zeros((0, PATCH, PATCH, 3), np.float32)


def visual_data(photos, classes, n_views, seed):
    rng = np.random.default_rng(seed)
    X, y, g = [], [], []
    for i, ph in enumerate(photos):
        P = photo_patches(ph.image, n_views, rng)
        X.append(P)
        y += [classes.index(ph.label)] * len(P)
        g += [i] * len(P)
        print(f"  {ph.label}/{Path(ph.path).name}: {len(P)} patches", file=sys.stderr, flush=True)
    return np.concatenate(X), np.asarray(y), np.asarray(g)


def train_visual(photo_dir, out, n_views, seed=0, reject=0.95) -> dict:
    from iartec_jax.classify import novelty
    from iartec_jax.vision import model as vmodel

    photos, classes = views.load_folder(photo_dir)
    photos = [views.Photo(p.label, p.path, _shrink(p.image)) for p in photos]
    X, y, g = visual_data(photos, classes, n_views, seed)
    # held-out photographs: every other photograph of each class (sorted by name) is tested
    held = np.zeros(len(photos), bool)
    for c in classes:
        idx = [i for i, p in enumerate(photos) if p.label == c]
        held[idx[1::2]] = True
    te = held[g]
    t0 = time.perf_counter()
    descs = terrain.descriptors_of(VISUAL_SPEC, X)            # once: every fit and feature pass below reads them
    m = terrain.fit(VISUAL_SPEC, X[~te], y[~te], classes, seed, groups=g[~te], descs=[D[~te] for D in descs])
    pred = terrain.predict_features(m, terrain.features(m.spec, m.vocabs, X[te], [D[te] for D in descs]))
    acc = float(np.mean(pred == y[te]))
    per = {c: float(np.mean(pred[y[te] == k] == k)) for k, c in enumerate(classes) if np.any(te & (y == k))}
    print(f"visual: held-out photographs, patch accuracy {100 * acc:.1f} % "
          f"({', '.join(f'{c} {100 * v:.0f} %' for c, v in per.items())}), {time.perf_counter() - t0:.0f} s", flush=True)
    extra = {}
    if reject:
        extra = visual_reject(m, X, y, g, te, descs, classes, reject, seed)
    m = terrain.fit(VISUAL_SPEC, X, y, classes, seed, groups=g, descs=descs)
    if reject:
        F = terrain.features(m.spec, m.vocabs, X, descs)
        m = dataclasses.replace(m, novelty=novelty.fit(F, y, g, reject, seed=seed))
    top = Path(photo_dir).resolve().parent
    prov = dict(trained_by="experiments/train_mission_models.py",
                photos=[str(Path(p.path).relative_to(top) if Path(p.path).is_absolute() else p.path) for p in photos],
                photo_licences="CC0 ground photographs; sources in the photo folder's README", n_patches=int(len(y)),
                views_per_photo=n_views, seed=seed, held_out_accuracy=acc, held_out_per_class=per,
                patch=PATCH, head=dataclasses.asdict(remote.HeadCamera()), **extra)
    vmodel.save(m, out / "visual", prov)
    return prov


def visual_reject(m_half, X, y, g, te, descs, classes, reject, seed) -> dict:
    """The visual reject option measured on the head camera's cell patches, printed and returned:
    (1) new photographs of known classes: the held-out model `m_half` (trained without the
    patches `te`) with a reject option fitted on its training patches (threshold calibrated on
    photo-grouped folds) — the share of the held-out photographs' patches it calls unknown;
    (2) new materials: each class left out of the vocabularies, the density and the threshold in
    turn (`novelty.leave_class_out`, photo-grouped) — the share of its patches called unknown and
    that of the known classes' held-out photographs. descs: the patches' `terrain.descriptors_of`."""
    from iartec_jax.classify import novelty

    t0 = time.perf_counter()
    half = lambda sel: terrain.features(m_half.spec, m_half.vocabs, X[sel], [D[sel] for D in descs])   # noqa: E731
    nov = novelty.fit(half(~te), y[~te], g[~te], reject, seed=seed)
    unk = np.asarray(novelty.is_unknown(nov, half(te)))
    yt = y[te]
    new_photo = {c: float(np.mean(unk[yt == k])) for k, c in enumerate(classes) if np.any(yt == k)}
    print(f"visual: held-out photographs of known classes called unknown {100 * np.mean(unk):.1f} % "
          f"({', '.join(f'{c} {100 * v:.0f}' for c, v in new_photo.items())} %)", flush=True)

    def features_of(c):
        vocabs = terrain.vocabularies(VISUAL_SPEC, [D[y != c] for D in descs], seed)
        return terrain.features(VISUAL_SPEC, vocabs, X, descs)

    r = novelty.leave_class_out(None, y, g, list(classes), reject, seed=seed, features_of=features_of)
    print(f"visual: held-out material called unknown {100 * r['mean_true_unknown']:.1f} % ("
          + ", ".join(f"{c} {100 * v['true_unknown']:.0f}" for c, v in r["per_class"].items())
          + f" %), known classes' held-out photographs {100 * r['mean_false_unknown']:.1f} %, AUROC {r['mean_auroc']:.3f}, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    return dict(reject_quantile=reject, held_out_photos_unknown=float(np.mean(unk)),
                held_out_photos_unknown_per_class=new_photo,
                held_out_material=dict(true_unknown=r["mean_true_unknown"], false_unknown=r["mean_false_unknown"],
                                       auroc=r["mean_auroc"],
                                       per_class={c: v["true_unknown"] for c, v in r["per_class"].items()}))


def _shrink(img, side: int = 256):
    import cv2

    s = min(img.shape[:2])
    img = img[:s, :s]
    return cv2.resize(img, (side, side), interpolation=cv2.INTER_AREA) if s > side else img


def train_proprio(out, walks_per_class, seconds, seed=0, reject=None, turn=0.5) -> dict:
    """Whole-body and per-foot models on closed-loop practice walks over patch worlds (`mission.practice`)."""
    from iartec_jax.classify import chain, model, spec as cspec
    from iartec_jax.mission import feet, practice

    t0 = time.perf_counter()
    n = walks_per_class * len(MISSION_TERRAINS)
    walks = practice.practice_walks(MISSION_TERRAINS, walks=n, seconds=seconds, seed=seed, turn=turn,
                                    progress=lambda i, k: print(f"  practice walks {i}/{k}", file=sys.stderr, flush=True))
    fc = np.concatenate([w.foot_class for w in walks])
    share = {c: float(np.mean(fc == i)) for i, c in enumerate(walks[0].names)}
    print(f"proprio: {n} practice walks of {seconds:g} s simulated in {time.perf_counter() - t0:.0f} s; foot time per class "
          + ", ".join(f"{c} {100 * v:.0f} %" for c, v in share.items())
          + f"; all six feet on one class {100 * np.mean(np.all(fc == fc[:, :1], 1)):.0f} % of the time", flush=True)
    classes = sorted(MISSION_TERRAINS)
    spec = practice.practice_spec(cspec.load_spec(None))
    runs = practice.body_runs(walks, spec["source"]["window"])
    data = chain.extract(spec, runs, classes)
    cvs = spec["nodes"]["CrossValidationSplitter"]
    folds = practice.window_folds(data, practice.walk_folds(runs, cvs["splits"], cvs["seed"]))
    cv = chain.cross_validate(spec, data, folds=folds)
    print(f"proprio (whole body, all feet on one class): walk-grouped CV accuracy per window "
          f"{100 * cv['window_accuracy']:.1f} %, "
          f"smoothed {100 * cv['accuracy']:.1f} % (balanced {100 * cv['balanced_accuracy']:.1f} %)", flush=True)
    # no reject option on the whole-body model: its density over 3800 features would be a 58 MB
    # precision matrix; the mission labels cells with the per-leg models (600 features each)
    mdl = chain.fit(spec, data)
    base = dict(trained_by="experiments/train_mission_models.py", practice_walks=n, seconds=seconds,
                log_rate=MISSION_RATE, terrains=list(MISSION_TERRAINS), seed=seed, turn=turn, foot_time_share=share,
                walks="closed-loop practice walks over patch worlds (iartec_jax.mission.practice), mission LoopConfig defaults")
    prov = dict(base, cv_accuracy=float(cv["accuracy"]), cv_window_accuracy=float(cv["window_accuracy"]),
                cv_balanced_accuracy=float(cv["balanced_accuracy"]))
    model.save(mdl, out / "proprio", prov)

    def leg_done(i, k, leg, c):
        print(f"feet: {leg} walk-grouped CV accuracy per window {100 * c['window_accuracy']:.1f} % "
              f"(balanced {100 * c['balanced_accuracy']:.1f} %)", flush=True)

    fspec = cspec.load_spec(None)
    # a coarser C grid for the six leg chains (each CV is 5 outer folds of a grid search): the
    # whole-body search above is flat from C = 0.003 up
    fspec["nodes"]["SVM"]["C"] = list(FEET_C)
    fspec["nodes"]["CrossValidationSplitter"]["inner_splits"] = 3
    fm, legcv = feet.fit(fspec, walks, classes, progress=leg_done, reject=reject)
    leg_acc = {leg: float(c["window_accuracy"]) for leg, c in legcv.items()}
    extra = dict(cv_window_accuracy=leg_acc)
    if reject is not None:
        extra.update(reject_quantile=reject, held_out_terrain=feet_novelty(fspec, walks, classes, reject))
    feet.save(fm, out / "feet", dict(base, **extra))
    return dict(prov, **{f"feet_{k}": v for k, v in extra.items()})


def feet_novelty(fspec, walks, classes, reject) -> dict:
    """Per leg, each terrain left out of training in turn (`novelty.leave_class_out`, grouped by
    one-class stretch: stretches of one walk may fall on both sides, so the known-terrain rate is
    if anything low): the share of its windows the reject option calls unknown and that of the
    known terrains' windows of unseen stretches; printed and returned."""
    from iartec_jax.classify import chain, novelty
    from iartec_jax.mission import feet, practice
    from iartec_jax.sim.crex import LEG_NAMES

    res = {}
    for i, leg in enumerate(LEG_NAMES):
        sp = feet.leg_spec(fspec, leg)
        data = chain.extract(sp, practice.leg_runs(walks, i, feet.WINDOW), list(classes))
        r = novelty.leave_class_out(data.F, data.y, data.groups, list(classes), reject)
        res[leg] = dict(true_unknown=r["mean_true_unknown"], false_unknown=r["mean_false_unknown"], auroc=r["mean_auroc"],
                        per_class={c: v["true_unknown"] for c, v in r["per_class"].items()})
        print(f"feet: {leg} held-out terrain called unknown {100 * r['mean_true_unknown']:.1f} % "
              f"(" + ", ".join(f"{c} {100 * v['true_unknown']:.0f}" for c, v in r["per_class"].items())
              + f" %), known terrain {100 * r['mean_false_unknown']:.1f} %, AUROC {r['mean_auroc']:.3f}", flush=True)
    return res


def _at_least(lo, kind):
    """argparse type: a finite number of `kind` ≥ lo (checked before the output folder is made)."""
    import argparse
    import math

    def conv(v):
        try:
            x = kind(v)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {v!r}") from None
        if not math.isfinite(x) or x < lo:
            raise argparse.ArgumentTypeError(f"must be at least {lo:g}, got {v}")
        return x

    return conv


def _quantile(v):
    import argparse

    try:
        q = float(v)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {v!r}") from None
    if not 0.0 < q < 1.0:
        raise argparse.ArgumentTypeError(f"must lie strictly between 0 and 1, got {v}")
    return q


def _quantile_or_zero(v):
    """argparse type: 0 (none) or a quantile strictly between 0 and 1."""
    try:
        if float(v) == 0.0:
            return 0.0
    except ValueError:
        pass
    return _quantile(v)


def main(argv=None):
    ap = expargs.parser(__doc__)
    ap.add_argument("--photos", default=str(ROOT.parent / "shared" / "data" / "textures"))
    ap.add_argument("--walks-per-class", type=_at_least(1, int), default=12)
    ap.add_argument("--seconds", type=_at_least(2.0, float), default=30.0, help="length of each practice walk [s] (≥ 2)")
    ap.add_argument("--views-per-photo", type=_at_least(1, int), default=8)
    ap.add_argument("--reject", type=_quantile, default=None,
                    help="give the per-leg models a reject option of this quantile (the share of known-terrain "
                         "windows it accepts, 0 < q < 1); default none (the shipped legs: 0.95, see the README)")
    ap.add_argument("--visual-reject", type=_quantile_or_zero, default=0.95,
                    help="the visual model's reject option: the quantile of known patches it accepts (0 < q < 1; "
                         "0: none; default 0.95)")
    ap.add_argument("--turn", type=_at_least(0.0, float), default=0.5,
                    help="heading step of the practice paths per waypoint [rad] (mission.practice; default 0.5)")
    ap.add_argument("--skip-visual", action="store_true")
    ap.add_argument("--skip-proprio", action="store_true")
    a, out = expargs.parse(ap, argv, str(ROOT / "iartec_jax" / "data" / "models"))
    res = {}
    if not a.skip_visual:
        res["visual"] = train_visual(a.photos, out, a.views_per_photo, reject=a.visual_reject)
    if not a.skip_proprio:
        res["proprio"] = train_proprio(out, a.walks_per_class, a.seconds, reject=a.reject, turn=a.turn)
    if a.json:
        print(json.dumps(res, separators=(",", ":")))
    return res


if __name__ == "__main__":
    main()
