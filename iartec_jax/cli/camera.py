"""`iartec camera …`: a checkerboard to print and camera calibration from its photographs (parse,
call, print)."""
from __future__ import annotations

from pathlib import Path

from iartec_jax.cli.common import CLIError, check_outputs, plural, write_png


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
    write_png(args.out, img)
    out = dict(out=args.out, pattern=[cols, rows], px=args.px)
    print(f"{cols}×{rows}-square board ({cols - 1}×{rows - 1} inner corners), {args.px} px per square → {args.out}: "
          "print it flat and measure a square's side for --square")
    if args.views is not None:
        K = camera.intrinsics(600.0, 600.0, 320.0, 240.0)
        ims, _ = calibrate.render_views(np.asarray(K), n_views=args.n, squares=(cols, rows), seed=0, noise=0.01)
        d = Path(args.views)
        d.mkdir(exist_ok=True)
        for i, im in enumerate(ims):
            write_png(d / f"view_{i:02d}.png", np.clip(np.round(im * 255), 0, 255).astype(np.uint8))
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
