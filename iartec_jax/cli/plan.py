"""`iartec plan solve|follow`: navigation function + path on a cost grid, and path following."""
from __future__ import annotations

import io
import sys
import time
from pathlib import Path

from iartec_jax.cli.common import CLIError, check_outputs


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="terrain-aware planning: navigation function, path, path following")
    s = p.add_subparsers(dest="plan_cmd", required=True, metavar="{solve,follow}")
    so = s.add_parser("solve", help="navigation function T of a cost grid toward a goal, and a path to it")
    so.add_argument("cost", nargs="?", metavar="COST.npy",
                    help="J per cell [1/m] (inf = obstacle; row = y, column = x; metres = index·H)")
    so.add_argument("--classes", metavar="MAP.png", help="instead of COST: class-index map (255 = unknown)")
    so.add_argument("--mtcn", metavar="MTCN.json", help="with --classes: Λ per class name (class index = order in the file)")
    so.add_argument("--goal", required=True, metavar="X,Y", help="goal point [m]")
    so.add_argument("--cell", type=float, default=1.0, metavar="H", help="cell size [m] (default 1)")
    so.add_argument("--out", required=True, metavar="T.npy", help="navigation function (inf = unreachable)")
    so.add_argument("--path-from", metavar="X,Y", help="also extract a path from this start [m]")
    so.add_argument("--path-out", metavar="P.csv", help="path CSV (x,y [m]); needs --path-from")
    so.add_argument("--plain", action="store_true", help="plain E* update (no factoring at the goal)")
    so.add_argument("--order", type=int, default=1, choices=(1, 2),
                    help="1: E*'s first-order update (default, fastest); 2: second-order update (several times "
                         "more accurate; about 2.5–4× order 1's time on smooth costs, 3–7× on maps of cost patches; "
                         "see benchmarks/plan.py)")
    so.add_argument("--plot", metavar="PNG", help="figure of T, obstacles and the path")
    so.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    so.set_defaults(func=cmd_solve)
    fo = s.add_parser("follow", help="simulate a unicycle following a path CSV")
    fo.add_argument("path", metavar="P.csv", help="CSV with header x,y [m]")
    fo.add_argument("--start", required=True, metavar="X,Y,THETA", help="start pose [m, m, rad]")
    fo.add_argument("--controller", default="input-scaling", choices=("input-scaling", "pi", "pure-pursuit", "stanley"))
    fo.add_argument("--speed", type=float, default=0.2, help="forward speed command [m/s] (default 0.2)")
    fo.add_argument("--k2", type=float, default=1.0, help="input-scaling gain k2 [1/m²]")
    fo.add_argument("--k3", type=float, default=2.0, help="input-scaling gain k3 [1/m]")
    fo.add_argument("--dt", type=float, default=0.02, help="time step [s]")
    fo.add_argument("--smooth", type=int, default=5,
                    help="average path points over ±N neighbours after resampling (default 5; 0 = as given)")
    fo.add_argument("--plot", metavar="PNG", help="trajectory figure")
    fo.add_argument("--json", action="store_true")
    fo.set_defaults(func=cmd_follow)


def _xy(text, what, n=2):
    try:
        v = [float(a) for a in text.split(",")]
    except (ValueError, AttributeError):
        v = []
    if len(v) != n or not all(map(lambda a: a == a and abs(a) != float("inf"), v)):
        raise CLIError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return v


def _cost(args):
    import numpy as np

    from iartec_jax.plan import eikonal, mtcn

    if args.classes:
        if args.cost or not args.mtcn:
            raise CLIError("--classes needs --mtcn and no COST.npy")
        import cv2

        if not Path(args.classes).is_file():        # before OpenCV, which would print its own warning
            raise CLIError(f"{args.classes}: no such class-map file")
        m = cv2.imread(args.classes, cv2.IMREAD_UNCHANGED)
        if m is None or m.ndim != 2:
            raise CLIError(f"{args.classes}: not a readable single-channel PNG")
        try:
            spec = mtcn.load(args.mtcn)
        except mtcn.MTCNError as e:
            raise CLIError(str(e)) from None
        names = list(spec["classes"])
        cls = np.where(m == 255, mtcn.UNKNOWN, m.astype(np.int64))
        bad = np.setdiff1d(np.unique(cls), np.r_[mtcn.UNKNOWN, np.arange(len(names))])
        if bad.size:
            raise CLIError(f"{args.classes}: class index {int(bad[0])} has no entry in {args.mtcn} ({len(names)} classes)")
        return np.asarray(mtcn.class_cost(cls, list(spec["classes"].values()), None, spec["unknown"],
                                          spec["footprint"], args.cell))
    if not args.cost:
        raise CLIError("give COST.npy or --classes MAP.png --mtcn MTCN.json")
    try:
        c = np.load(args.cost, allow_pickle=False)
    except OSError as e:
        raise CLIError(f"{args.cost}: cannot read ({e.strerror or e})") from None
    except ValueError:            # numpy's own text here is about pickles, not the user's file
        raise CLIError(f"{args.cost}: not a NumPy .npy array file (write one with numpy.save)") from None
    if not isinstance(c, np.ndarray):
        raise CLIError(f"{args.cost}: not a NumPy .npy array file (an .npz archive?)")
    try:
        return eikonal.validate_cost(c, args.cost)
    except ValueError as e:
        raise CLIError(str(e)) from None


def _save_npy(path, arr) -> None:
    import numpy as np

    from iartec_jax.io import atomic_write_bytes

    buf = io.BytesIO()
    np.save(buf, arr)
    atomic_write_bytes(path, buf.getvalue())


def cmd_solve(args) -> dict:
    import numpy as np

    from iartec_jax.plan import eikonal, navfn, path

    if not args.cell > 0:
        raise CLIError(f"--cell must be a positive size [m], got {args.cell}")
    J = _cost(args)
    goal = _xy(args.goal, "--goal")
    if args.path_out and not args.path_from:
        raise CLIError("--path-out needs --path-from X,Y")
    check_outputs(out=args.out, path_out=args.path_out, plot=args.plot)
    start = _xy(args.path_from, "--path-from") if args.path_from else None
    if not np.isfinite(J).any():
        raise CLIError("every cell is an obstacle: nothing to plan on")
    try:
        navfn.check_goal(J, goal, args.cell)
    except navfn.PlanError as e:
        raise CLIError(str(e)) from None
    print(f"solving {J.shape[1]}×{J.shape[0]} cells of {args.cell:g} m toward ({goal[0]:g}, {goal[1]:g}) m…", file=sys.stderr)
    t0 = time.perf_counter()
    T = np.asarray(navfn.navigation(J, goal, args.cell, factored=not args.plain, order=args.order))
    t = time.perf_counter() - t0
    reach = float(np.isfinite(T[np.isfinite(J)]).mean())
    out = dict(out=args.out, seconds=t, reachable=reach, shape=list(J.shape), order=args.order)
    P = None
    if start is not None:     # the path first: an unreachable start writes nothing
        try:
            P = path.extract(T, start, goal, args.cell)
        except ValueError as e:
            raise CLIError(str(e)) from None
        i, j = eikonal.cell_of(start, T.shape, args.cell, "start")
        out.update(T_start=float(T[i, j]), path_length=path.length(P), path_points=len(P))
    _save_npy(args.out, T)
    if P is not None:
        if args.path_out:
            path.write_path_csv(args.path_out, P)
            out["path_out"] = args.path_out
    if args.plot:
        _plot_solve(args.plot, J, T, P, goal, args.cell)
    msg = f"T written to {args.out} ({t:.2f} s, {100 * reach:.1f} % of free cells reach the goal)"
    if P is not None:
        msg += f"; path {out['path_length']:.3f} m, cost {out['T_start']:.4g}"
    print(msg)
    return out


def _plot_solve(png, J, T, P, goal, h):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from iartec_jax.io import atomic_savefig

    fig, ax = plt.subplots(figsize=(6, 5))
    ext = (-0.5 * h, (J.shape[1] - 0.5) * h, -0.5 * h, (J.shape[0] - 0.5) * h)
    im = ax.imshow(np.where(np.isfinite(T), T, np.nan), origin="lower", extent=ext, cmap="viridis")
    ax.imshow(np.where(np.isfinite(J), np.nan, 1.0), origin="lower", extent=ext, cmap="gray_r", vmin=0, vmax=1)
    ax.contour(np.where(np.isfinite(T), T, np.nan), 15, colors="w", linewidths=0.4, origin="lower", extent=ext)
    if P is not None:
        ax.plot(P[:, 0], P[:, 1], "r-", lw=1.5, label="path")
    ax.plot(*goal, "r*", ms=12, label="goal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    fig.colorbar(im, ax=ax, label="T (travel cost)")
    ax.legend(loc="upper right")
    atomic_savefig(fig, png)
    plt.close(fig)


def cmd_follow(args) -> dict:
    check_outputs(plot=args.plot)
    from iartec_jax.plan import follow, path

    try:
        pts = path.read_path_csv(args.path)
    except path.PathFileError as e:
        raise CLIError(str(e)) from None
    start = _xy(args.start, "--start", 3)
    if not args.speed > 0 or not args.dt > 0:
        raise CLIError("--speed and --dt must be positive")
    g = follow.Gains(k2=args.k2, k3=args.k3, v=args.speed, v_max=max(args.speed, 0.5))
    if args.controller in ("input-scaling", "pi") and not follow.stable_gains(g, args.controller == "pi"):
        raise CLIError(f"gains k2={args.k2}, k3={args.k3} violate the stability condition (Eq 7.28: k2, k3 > 0)")
    print(f"{args.controller}: {len(pts)} path points, {path.length(pts):.2f} m…", file=sys.stderr)
    try:
        res, m, _ = follow.follow_polyline(args.controller, g, pts, start, args.dt, args.smooth)
    except ValueError as e:
        raise CLIError(f"{args.path}: {e}") from None
    if args.plot:
        _plot_follow(args.plot, pts, res, args.controller)
    conv = "never" if m["converged_after"] is None else f"after {m['converged_after']:.2f} m"
    print(f"final |d| {100 * m['final_d']:.2f} cm, max |d| {100 * m['max_d']:.1f} cm, |d| < 1 cm {conv}; "
          f"max v {m['max_v']:.2f} m/s, max ω {m['max_omega']:.2f} rad/s")
    return dict(controller=args.controller, **m)


def _plot_follow(png, pts, res, name):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from iartec_jax.io import atomic_savefig

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    a.plot(pts[:, 0], pts[:, 1], "k--", lw=1, label="path")
    a.plot(res["x"], res["y"], "tab:red", lw=1.2, label=name)
    a.set_aspect("equal")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend()
    b.plot(res["t"], res["d"] * 100, "tab:red")
    b.set_xlabel("t [s]")
    b.set_ylabel("lateral error d [cm]")
    atomic_savefig(fig, png)
    plt.close(fig)
