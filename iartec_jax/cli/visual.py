"""`iartec classify visual …`: the visual terrain classifier (parse, call, print, plot); the camera
commands are `cli.camera`'s."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from iartec_jax.cli.common import CLIError, Progress, check_output_folders, plural, write_png

#: the pipelines `vision.terrain.VisualSpec.named` builds (named here: importing vision takes seconds)
PIPELINES = ("fused", "thesis", "texture")


def add_classify_parser(s) -> None:
    """`classify visual` under the `classify` sub-command group `s`."""
    v = s.add_parser("visual", help="classify terrain in camera images (dataset: DATA/<class>/<images>)")
    c = v.add_subparsers(dest="visual_cmd", required=True, metavar="{train,eval,segment,eval-seg,mosaic,novelty}")
    tr = c.add_parser("train", help="train on augmented views of the photographs → MODEL.npz + MODEL.json")
    tr.add_argument("data", metavar="DATA", help="folder of <class>/<image files>")
    tr.add_argument("--out", required=True, metavar="MODEL", help="model path (MODEL.npz and MODEL.json)")
    tr.add_argument("--pipeline", choices=PIPELINES, default="fused",
                    help="fused (words at two scales + colour + descriptor statistics; default), thesis (U-SURF "
                         "words) or texture (fused with spectral texture instead of descriptor statistics: better "
                         "on materials not trained on, worse across terrain boundaries)")
    tr.add_argument("--views", type=int, default=40, help="augmented views per photograph (default 40)")
    tr.add_argument("--size", type=int, default=448, help="view size [px] (default 448, as the thesis)")
    tr.add_argument("--boundary", type=int, default=None,
                    help="extra views per photograph that straddle a boundary with another class, labelled by "
                         "their centre (sharper mixed-terrain segmentation; default views/4, 0 = none)")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--reject", type=float, default=0.95, metavar="Q",
                    help="store a reject option for unknown terrain accepting a share Q in (0, 1) of known views of "
                         "new photographs (default 0.95; 0: none; `novelty` measures it)")
    tr.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    tr.set_defaults(func=cmd_train)
    ev = c.add_parser("eval", help="classify the tiles of every image of a dataset folder: accuracy, recall, confusion")
    ev.add_argument("model", metavar="MODEL")
    ev.add_argument("data", metavar="DATA", help="folder of <class>/<image files> (classes must be the model's)")
    ev.add_argument("--confusion", metavar="PNG", help="write the confusion matrix figure")
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(func=cmd_eval)
    sg = c.add_parser("segment", help="label every pixel of a mixed-terrain image (sliding windows, per-pixel votes)")
    sg.add_argument("model", metavar="MODEL")
    sg.add_argument("image", metavar="IMAGE")
    sg.add_argument("--out", required=True, metavar="LABELS.png", help="single-channel PNG of class indices")
    sg.add_argument("--overlay", metavar="PNG", help="also write the image with the labels as colours")
    sg.add_argument("--stride", type=int, help="classification-point spacing [px] (default: window/4)")
    sg.add_argument("--no-refine", action="store_true", help="plain window votes, no boundary refinement")
    sg.add_argument("--json", action="store_true")
    sg.set_defaults(func=cmd_segment)
    es = c.add_parser("eval-seg", help="score segmentations against masks (class index per pixel, 255 unlabelled)")
    es.add_argument("model", metavar="MODEL")
    es.add_argument("images", metavar="IMAGES", help="folder of images")
    es.add_argument("masks", metavar="MASKS", help="folder of single-channel PNG masks with the images' file stems")
    es.add_argument("--stride", type=int)
    es.add_argument("--no-refine", action="store_true", help="plain window votes, no boundary refinement")
    es.add_argument("--json", action="store_true")
    es.set_defaults(func=cmd_eval_seg)
    mo = c.add_parser("mosaic", help="mixed-terrain test images with exact masks from a photo folder")
    mo.add_argument("data", metavar="PHOTOS")
    mo.add_argument("--n", type=int, default=5, help="number of mosaics (default 5)")
    mo.add_argument("--size", type=int, default=1792, help="mosaic side [px] (default 1792)")
    mo.add_argument("--regions", type=int, default=5, help="terrain regions per mosaic (default 5)")
    mo.add_argument("--view-size", type=int, default=448, help="training view size whose pixel scale to match")
    mo.add_argument("--seed", type=int, default=0)
    mo.add_argument("--out", required=True, help="folder: images/NNN.png and masks/NNN.png")
    mo.add_argument("--json", action="store_true")
    mo.set_defaults(func=cmd_mosaic)
    nv = c.add_parser("novelty", help="unknown-terrain detection, measured: each class left out of the vocabularies "
                                      "and the training in turn (photo-grouped folds): its views rejected vs known ones")
    nv.add_argument("data", metavar="DATA", help="folder of <class>/<image files> (at least 3 classes)")
    nv.add_argument("--pipeline", choices=PIPELINES, default="fused", help="features (default fused)")
    nv.add_argument("--views", type=int, default=12, help="augmented views per photograph (default 12)")
    nv.add_argument("--size", type=int, default=448, help="view size [px] (default 448)")
    nv.add_argument("--quantile", type=float, default=0.95,
                    help="share of known views of new photographs to accept, in (0, 1) (default 0.95)")
    nv.add_argument("--folds", type=int, default=5, help="photo-grouped folds (default 5)")
    nv.add_argument("--seed", type=int, default=0)
    nv.add_argument("--json", action="store_true")
    nv.set_defaults(func=cmd_novelty)


def _photos(data):
    from iartec_jax.vision import views

    try:
        return views.load_folder(data)
    except views.ImageError as e:
        raise CLIError(str(e)) from None


def cmd_train(args) -> dict:
    from iartec_jax.vision import model, terrain, train, views

    for flag, v, lo in (("--views", args.views, 1), ("--size", args.size, 48), ("--boundary", args.boundary, 0)):
        if v is not None and v < lo:
            raise CLIError(f"{flag} must be ≥ {lo}{' px' if flag == '--size' else ''} (got {v})")
    if args.boundary is None:
        args.boundary = args.views // 4
    if not 0.0 <= args.reject < 1.0:                        # NaN fails too
        raise CLIError(f"--reject must be 0 (none) or within (0, 1), got {args.reject:g}")
    photos, classes = _photos(args.data)
    if len(classes) < 2:
        raise CLIError(f"{args.data}: need at least 2 class folders, found {len(classes)}")
    out = Path(args.out)
    if not out.parent.exists():
        raise CLIError(f"{out.parent}: output folder does not exist")
    spec = terrain.VisualSpec.named(args.pipeline, size=args.size)
    print(f"{plural(len(photos), 'photograph')}, {len(classes)} classes → {plural(args.views, 'view')} each of "
          f"{args.size} px…", file=sys.stderr)
    t0 = time.perf_counter()
    n = len(photos)
    prog = Progress("visual train", 2 * n + 3)
    at = {0: 0, 1: n, 2: n + 1, 3: 2 * n + 1, 4: 2 * n + 2}

    def report(stage, name, done, total):
        prog.update(at[stage] + done, f"{name} ({done}/{total} photos)" if stage in (0, 2) else name)

    try:
        m, info = train.fit_photos(spec, photos, classes, args.views, args.boundary, args.seed, progress=report,
                                   reject=args.reject or None)
    except (ValueError, views.ImageError) as e:
        raise CLIError(str(e)) from None
    finally:
        prog.close()
    t = time.perf_counter() - t0
    acc = info.training_accuracy
    npz, js = model.save(m, out, dict(trained_on=str(args.data), n_views=info.n_views, n_photos=info.n_photos,
                                      n_boundary_views=info.n_views - info.n_plain,
                                      train_time_s=t, training_accuracy=acc))
    print(f"classes {', '.join(classes)}; {args.pipeline} pipeline; C {m.params['C']}; training accuracy "
          f"{100 * acc:.1f} % ({t:.1f} s) → {npz}, {js}")
    if m.novelty is not None:
        print(f"reject option: novelty score threshold {m.novelty.threshold:.4g} (rejects ≈ "
              f"{100 * (1 - m.novelty.quantile):.0f} % of known views of new photographs; `eval` reports the unknown share)")
    elif info.reject_note:
        print(f"no reject option: {info.reject_note}", file=sys.stderr)
    reject = None if m.novelty is None else dict(threshold=m.novelty.threshold, quantile=m.novelty.quantile)
    return dict(model=str(js), classes=classes, params=m.params, training_accuracy=acc, n_views=info.n_views,
                train_time_s=t, reject=reject)


def cmd_eval(args) -> dict:

    from iartec_jax.classify import report
    from iartec_jax.vision import model, terrain, unknown

    try:
        m = model.load(args.model)
    except model.ModelError as e:
        raise CLIError(str(e)) from None
    photos, classes = _photos(args.data)
    new = [c for c in classes if c not in m.classes]
    if new and m.novelty is None:
        raise CLIError(f"{args.data}: class folder(s) {', '.join(new)} unknown to the model "
                       f"(model classes: {', '.join(m.classes)}; a model with a reject option scores them as new "
                       f"terrain)")
    known = [ph for ph in photos if ph.label in m.classes]
    if not known:
        raise CLIError(f"{args.data}: no class folder of the model's ({', '.join(m.classes)})")
    prog = Progress("images", len(photos))
    met = terrain.evaluate_photos(m, known, progress=lambda i, n: prog.update(i))
    new_share = None
    if new:
        new_share = unknown.unknown_share(m, [ph for ph in photos if ph.label not in m.classes],
                                          progress=lambda i, n: prog.update(len(known) + i))
    prog.close()
    n_tiles = met["n_tiles"]
    if args.confusion:
        report.confusion_png(args.confusion, met["confusion"], met["classes"],
                             f"{Path(args.data).name}: accuracy {100 * met['accuracy']:.1f} %")
    print(report.summary_text(met))
    print(f"{plural(n_tiles, 'tile')} of {m.spec.size} px from {plural(len(known), 'image')} of its classes, "
          f"{met['ms_per_tile']:.1f} ms per tile")
    if new:
        print(f"new terrain ({', '.join(new)}): {100 * new_share:.1f} % of its tiles called unknown")
    keys = ("accuracy", "balanced_accuracy", "recall", "precision", "confusion", "classes", "n_windows", "n_images",
            "ms_per_tile", "unknown_share", "unknown_share_per_class")
    return {k: met[k] for k in keys if k in met} | (dict(new_classes=new, new_unknown_share=new_share) if new else {})


def _model(path):
    from iartec_jax.vision import model

    try:
        return model.load(path)
    except model.ModelError as e:
        raise CLIError(str(e)) from None


def cmd_segment(args) -> dict:
    import numpy as np

    from iartec_jax.vision import segment, views

    m = _model(args.model)
    try:
        img = views.read_image(args.image)
    except views.ImageError as e:
        raise CLIError(str(e)) from None
    t0 = time.perf_counter()
    labels, _ = segment.segment(m, img, args.stride, refine=not args.no_refine)
    t = time.perf_counter() - t0
    write_png(args.out, labels)
    if args.overlay:
        write_png(args.overlay, segment.overlay(img, labels, m.classes))
    share = {c: float(np.mean(labels == i)) for i, c in enumerate(m.classes)}
    print(", ".join(f"{c} {100 * v:.1f} %" for c, v in share.items()) + f" ({t:.1f} s) → {args.out}")
    return dict(out=args.out, share=share, seconds=t, classes=m.classes)


def cmd_eval_seg(args) -> dict:
    import numpy as np

    from iartec_jax.vision import segment, views

    m = _model(args.model)
    imgs = sorted(p for p in Path(args.images).iterdir() if p.suffix.lower() in views.EXTS) \
        if Path(args.images).is_dir() else []
    if not imgs:
        raise CLIError(f"{args.images}: no images")
    pred_all, mask_all = [], []
    prog = Progress("images", len(imgs))
    for i, p in enumerate(imgs):
        mp = Path(args.masks) / (p.stem + ".png")
        if not mp.is_file():          # before OpenCV, which would print its own warning first
            raise CLIError(f"{mp}: missing mask for {p.name}")
        try:
            img = views.read_image(p)
            import cv2

            mask = cv2.imread(str(mp), cv2.IMREAD_UNCHANGED)
        except views.ImageError as e:
            raise CLIError(str(e)) from None
        if mask is None:
            raise CLIError(f"{mp}: missing or unreadable mask for {p.name}")
        if mask.ndim != 2 or mask.shape != img.shape[:2]:
            raise CLIError(f"{mp}: mask must be single-channel {img.shape[1]}×{img.shape[0]}, got shape {mask.shape}")
        bad = np.setdiff1d(np.unique(mask), np.r_[np.arange(len(m.classes)), 255])
        if bad.size:
            raise CLIError(f"{mp}: pixel value(s) {bad[:5].tolist()} are not class indices 0–{len(m.classes) - 1} or 255")
        labels, _ = segment.segment(m, img, args.stride, refine=not args.no_refine)
        pred_all.append(labels.ravel())
        mask_all.append(mask.ravel())
        prog.update(i + 1)
    prog.close()
    s = segment.scores(np.concatenate(pred_all), np.concatenate(mask_all), len(m.classes), m.classes)
    for c in m.classes:
        pr, rc = s["precision"][c], s["recall"][c]
        print(f"{c:<14} precision {'    n/a' if pr is None else f'{100 * pr:5.1f} %'}   recall "
              f"{'    n/a' if rc is None else f'{100 * rc:5.1f} %'}")
    print(f"pixel accuracy {100 * s['accuracy']:.1f} % over {s['n_pixels']} labelled pixels of {plural(len(imgs), 'image')}")
    return s


def cmd_mosaic(args) -> dict:
    import numpy as np

    from iartec_jax.vision import segment

    if args.n < 1 or args.size < 32 or args.regions < 1:
        raise CLIError("--n, --regions must be ≥ 1 and --size ≥ 32")
    check_output_folders(out=args.out)
    photos, classes = _photos(args.data)
    out = Path(args.out)
    for k in range(args.n):
        img, mask = segment.mosaic(photos, classes, (args.size, args.size), args.regions, args.seed + k, args.view_size)
        write_png(out / "images" / f"{k:03d}.png", (img[..., ::-1] * 255).round().astype(np.uint8))
        write_png(out / "masks" / f"{k:03d}.png", mask)
    print(f"{plural(args.n, 'mosaic')} of {', '.join(classes)} → {out}/images, {out}/masks (pixel value = class index)")
    return dict(n=args.n, classes=classes, out=str(out))


def cmd_novelty(args) -> dict:
    from iartec_jax.vision import terrain, unknown, views

    if not 0.0 < args.quantile < 1.0:                       # NaN fails too
        raise CLIError(f"--quantile must be within (0, 1), got {args.quantile:g}")
    for flag, v, lo in (("--views", args.views, 1), ("--size", args.size, 48), ("--folds", args.folds, 2)):
        if v < lo:
            raise CLIError(f"{flag} must be ≥ {lo}{' px' if flag == '--size' else ''} (got {v})")
    photos, classes = _photos(args.data)
    if len(classes) < 3:
        raise CLIError(f"{args.data}: leaving a class out needs at least 3 class folders, found {len(classes)}")
    spec = terrain.VisualSpec.named(args.pipeline, size=args.size)
    prog = Progress("photos (2 passes per class left out)", 2 * len(photos) * len(classes))
    t0 = time.perf_counter()
    try:
        r = unknown.leave_class_out(spec, photos, classes, args.views, args.quantile, args.folds, args.seed,
                                    progress=lambda i, n: prog.update(i))
    except (ValueError, views.ImageError) as e:
        raise CLIError(str(e)) from None
    finally:
        prog.close()
    print(f"unknown terrain (score above the {args.quantile:g} quantile of known views of unseen photographs), each "
          f"class left out of the vocabularies and the training in turn, {args.folds} photo-grouped folds, "
          f"{args.pipeline} pipeline, {plural(args.views, 'view')} per photograph:")
    print(f"{'left out':14s} {'its views rejected':>20s} {'known views rejected':>22s} {'AUROC':>7s}")
    for name, v in r["per_class"].items():
        print(f"{name:14s} {100 * v['true_unknown']:19.1f} % {100 * v['false_unknown']:21.1f} % {v['auroc']:7.3f}")
    print(f"{'mean':14s} {100 * r['mean_true_unknown']:19.1f} % {100 * r['mean_false_unknown']:21.1f} % "
          f"{r['mean_auroc']:7.3f}")
    print("(AUROC: the chance that a view of the left-out class scores above a known one; 0.5 = chance)")
    return dict(r, classes=list(classes), n_photos=len(photos), n_views=len(photos) * args.views,
                pipeline=args.pipeline, time_s=time.perf_counter() - t0)
