"""`iartec classify visual …` and `iartec camera …`: the visual terrain classifier and camera
calibration (parse, call, print, plot)."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from iartec_jax.cli.common import CLIError, Progress, check_output_folders, check_outputs, plural


def add_classify_parser(s) -> None:
    """`classify visual` under the `classify` sub-command group `s`."""
    v = s.add_parser("visual", help="classify terrain in camera images (dataset: DATA/<class>/<images>)")
    c = v.add_subparsers(dest="visual_cmd", required=True, metavar="{train,eval,segment,eval-seg,mosaic}")
    tr = c.add_parser("train", help="train on augmented views of the photographs → MODEL.npz + MODEL.json")
    tr.add_argument("data", metavar="DATA", help="folder of <class>/<image files>")
    tr.add_argument("--out", required=True, metavar="MODEL", help="model path (MODEL.npz and MODEL.json)")
    tr.add_argument("--pipeline", choices=("fused", "thesis", "texture"), default="fused",
                    help="fused (words at two scales + colour + descriptor statistics; default), thesis (U-SURF "
                         "words) or texture (fused with spectral texture instead of descriptor statistics: better "
                         "on materials not trained on, worse across terrain boundaries)")
    tr.add_argument("--views", type=int, default=40, help="augmented views per photograph (default 40)")
    tr.add_argument("--size", type=int, default=448, help="view size [px] (default 448, as the thesis)")
    tr.add_argument("--boundary", type=int, default=None,
                    help="extra views per photograph that straddle a boundary with another class, labelled by "
                         "their centre (sharper mixed-terrain segmentation; default views/4, 0 = none)")
    tr.add_argument("--seed", type=int, default=0)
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


def add_camera_parser(sub) -> None:
    p = sub.add_parser("camera", help="camera model: a checkerboard to print, calibration from its photographs")
    s = p.add_subparsers(dest="camera_cmd", required=True, metavar="{board,calibrate}")
    b = s.add_parser("board", help="write a printable checkerboard PNG (and optionally rendered photographs of it)")
    b.add_argument("--out", required=True, metavar="PNG", help="the board image to print")
    b.add_argument("--pattern", default="9x6", help="board size in squares, COLSxROWS (default 9x6: 8x5 inner corners)")
    b.add_argument("--px", type=int, default=80, help="pixels per square (default 80)")
    b.add_argument("--views", metavar="DIR", help="also render photographs of the board into DIR (created), taken "
                   "by a 640×480 camera with fx = fy = 600 px, cx = 320, cy = 240 px: a dry run of calibrate")
    b.add_argument("--n", type=int, default=12, help="number of rendered photographs (default 12)")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=cmd_board)
    c = s.add_parser("calibrate", help="intrinsics and distortion from checkerboard images (OpenCV) → JSON")
    c.add_argument("images", nargs="+", metavar="IMAGE", help="image files, or one folder of them")
    c.add_argument("--out", required=True, metavar="JSON", help="the calibration (format iartec-camera/1: K, dist, "
                   "image size, board, reprojection errors)")
    c.add_argument("--pattern", default="9x6", help="board size in squares, COLSxROWS (default 9x6: 8x5 inner corners)")
    c.add_argument("--square", type=float, default=0.035, help="square side [m] (default 0.035)")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_calibrate)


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
    photos, classes = _photos(args.data)
    if len(classes) < 2:
        raise CLIError(f"{args.data}: need at least 2 class folders, found {len(classes)}")
    out = Path(args.out)
    if not out.parent.exists():
        raise CLIError(f"{out.parent}: output folder does not exist")
    spec = dict(thesis=terrain.VisualSpec.thesis, texture=terrain.VisualSpec.textured,
                fused=terrain.VisualSpec)[args.pipeline](size=args.size)
    print(f"{plural(len(photos), 'photograph')}, {len(classes)} classes → {plural(args.views, 'view')} each of "
          f"{args.size} px…", file=sys.stderr)
    t0 = time.perf_counter()
    n = len(photos)
    prog = Progress("visual train", 2 * n + 3)
    at = {0: 0, 1: n, 2: n + 1, 3: 2 * n + 1, 4: 2 * n + 2}

    def report(stage, name, done, total):
        prog.update(at[stage] + done, f"{name} ({done}/{total} photos)" if stage in (0, 2) else name)

    try:
        m, info = train.fit_photos(spec, photos, classes, args.views, args.boundary, args.seed, progress=report)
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
    return dict(model=str(js), classes=classes, params=m.params, training_accuracy=acc, n_views=info.n_views,
                train_time_s=t)


def cmd_eval(args) -> dict:

    from iartec_jax.classify import report
    from iartec_jax.vision import model, terrain

    try:
        m = model.load(args.model)
    except model.ModelError as e:
        raise CLIError(str(e)) from None
    photos, classes = _photos(args.data)
    unknown = [c for c in classes if c not in m.classes]
    if unknown:
        raise CLIError(f"{args.data}: class folder(s) {', '.join(unknown)} unknown to the model "
                       f"(model classes: {', '.join(m.classes)})")
    prog = Progress("images", len(photos))
    met = terrain.evaluate_photos(m, photos, progress=lambda i, n: prog.update(i))
    prog.close()
    n_tiles = met["n_tiles"]
    if args.confusion:
        report.confusion_png(args.confusion, met["confusion"], met["classes"],
                             f"{Path(args.data).name}: accuracy {100 * met['accuracy']:.1f} %")
    print(report.summary_text(met))
    print(f"{plural(n_tiles, 'tile')} of {m.spec.size} px from {plural(len(photos), 'image')}, "
          f"{met['ms_per_tile']:.1f} ms per tile")
    return {k: met[k] for k in ("accuracy", "balanced_accuracy", "recall", "precision", "confusion", "classes",
                                "n_windows", "n_images", "ms_per_tile")}


def _model(path):
    from iartec_jax.vision import model

    try:
        return model.load(path)
    except model.ModelError as e:
        raise CLIError(str(e)) from None


def _write_png(path, arr) -> None:
    import cv2

    from iartec_jax.io import atomic_write_bytes

    ok, buf = cv2.imencode(".png", arr)
    if not ok:
        raise CLIError(f"{path}: cannot encode PNG")
    atomic_write_bytes(path, buf.tobytes())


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
    _write_png(args.out, labels)
    if args.overlay:
        _write_png(args.overlay, segment.overlay(img, labels, m.classes))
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
        _write_png(out / "images" / f"{k:03d}.png", (img[..., ::-1] * 255).round().astype(np.uint8))
        _write_png(out / "masks" / f"{k:03d}.png", mask)
    print(f"{plural(args.n, 'mosaic')} of {', '.join(classes)} → {out}/images, {out}/masks (pixel value = class index)")
    return dict(n=args.n, classes=classes, out=str(out))


def _pattern(text: str):
    try:
        cols, rows = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise CLIError(f"--pattern: expected COLSxROWS squares such as 9x6, got {text!r}") from None
    if cols < 3 or rows < 3:
        raise CLIError(f"--pattern needs at least 3x3 squares (got {text})")
    return cols, rows


def cmd_board(args) -> dict:
    import numpy as np

    from iartec_jax.vision import calibrate, camera

    cols, rows = _pattern(args.pattern)
    if not 8 <= args.px <= 1000:
        raise CLIError(f"--px must lie in [8, 1000] pixels per square (got {args.px})")
    if args.n < 3:
        raise CLIError(f"--n must be ≥ 3 (calibration needs 3 views; got {args.n})")
    check_outputs(out=args.out)
    if args.views is not None:
        d = Path(args.views)
        if d.exists() and (not d.is_dir() or any(d.iterdir())):
            raise CLIError(f"--views {d}: exists and is not an empty folder")
        if not d.parent.exists():
            raise CLIError(f"--views {d}: folder {d.parent} does not exist")
    img = calibrate.board_image((cols, rows), args.px)
    _write_png(args.out, img)
    out = dict(out=args.out, pattern=[cols, rows], px=args.px)
    print(f"{cols}×{rows}-square board ({cols - 1}×{rows - 1} inner corners), {args.px} px per square → {args.out}: "
          "print it flat and measure a square's side for --square")
    if args.views is not None:
        K = camera.intrinsics(600.0, 600.0, 320.0, 240.0)
        ims, _ = calibrate.render_views(np.asarray(K), n_views=args.n, squares=(cols, rows), seed=0, noise=0.01)
        d = Path(args.views)
        d.mkdir(exist_ok=True)
        for i, im in enumerate(ims):
            _write_png(d / f"view_{i:02d}.png", np.clip(np.round(im * 255), 0, 255).astype(np.uint8))
        print(f"{plural(len(ims), 'rendered photograph')} (fx = fy = 600, cx = 320, cy = 240 px; squares 0.035 m) → {d}/")
        out.update(views=str(d), n_views=len(ims))
    return out


def cmd_calibrate(args) -> dict:
    import numpy as np

    from iartec_jax.vision import calibrate, views

    cols, rows = _pattern(args.pattern)
    if not args.square > 0:
        raise CLIError(f"--square must be a positive size [m] (got {args.square:g})")
    check_outputs(out=args.out)
    files = args.images
    if len(files) == 1 and Path(files[0]).is_dir():
        folder = files[0]
        files = sorted(str(p) for p in Path(folder).iterdir() if p.suffix.lower() in views.EXTS)
        if not files:
            raise CLIError(f"{folder}: no images ({', '.join(views.EXTS)})")
    try:
        imgs = [views.read_image(f).mean(2) for f in files]
        res = calibrate.calibrate(np.stack(imgs) if len({i.shape for i in imgs}) == 1 else imgs, (cols, rows),
                                  args.square, names=files)
    except (views.ImageError, calibrate.CalibrationError) as e:
        raise CLIError(str(e)) from None
    K = res["K"]
    print(f"{len(res['used'])} of {len(files)} images used; mean reprojection error {res['mean_error']:.3f} px "
          f"(RMS {res['rms']:.3f} px)")
    print(f"fx {K[0, 0]:.2f}  fy {K[1, 1]:.2f}  cx {K[0, 2]:.2f}  cy {K[1, 2]:.2f}  skew {K[0, 1]:.3f} px; "
          f"distortion {np.round(res['dist'], 5).tolist()}")
    if res["skipped"]:
        print(f"no board found in: {', '.join(res['skipped'])}")
    calibrate.save_calibration(args.out, res, (imgs[res["used"][0]].shape[1], imgs[res["used"][0]].shape[0]),
                               (cols, rows), args.square, names=files)
    print(f"→ {args.out}")
    return dict(out=args.out, K=K.tolist(), dist=res["dist"].tolist(), mean_error_px=res["mean_error"], rms_px=res["rms"],
                used=[files[i] for i in res["used"]], skipped=res["skipped"])
