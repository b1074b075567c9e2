"""`iartec classify proprio …`: the proprioceptive terrain classifier (parse, call, print, plot)."""
from __future__ import annotations

import time
from pathlib import Path

from iartec_jax.cli.common import (CLIError, Progress, add_cluster_args, check_output_folders, check_outputs, join_cluster,
                                   plural)


def add_parser(sub) -> None:
    from iartec_jax.cli import visual

    p = sub.add_parser("classify", help="terrain classifiers: proprioceptive (node chain + SVM) and visual")
    s = p.add_subparsers(dest="classify_cmd", required=True, metavar="{proprio,visual}")
    visual.add_classify_parser(s)
    pr = s.add_parser("proprio", help="classify terrain from proprioceptive time series (dataset: DATA/<class>/*.csv)")
    c = pr.add_subparsers(dest="proprio_cmd", required=True, metavar="{cv,train,eval,select,novelty,spec}")

    def common(q, data=True):
        if data:
            q.add_argument("data", metavar="DATA", help="dataset folder: one sub-folder per class, CSV runs inside")
        q.add_argument("--spec", help="node-chain YAML, or a built-in chain: default, cnn (default: default; "
                                         "see `… proprio spec`)")
        q.add_argument("--json", action="store_true", help="print a one-line JSON summary last")

    cv = c.add_parser("cv", help="run-grouped cross-validation: metrics, confusion-matrix PNG")
    common(cv)
    cv.add_argument("--protocol", choices=("runs", "borealtc"), default="runs",
                    help="runs (default): whole runs per fold, the honest test of new places; borealtc: the "
                         "publication's pooled 5 s partitions, StratifiedKFold(5, shuffle, seed 21), for its table")
    cv.add_argument("--out", default="iartec-proprio-cv", help="folder for metrics.json and confusion.png")
    add_cluster_args(cv)
    cv.set_defaults(func=cmd_cv)

    tr = c.add_parser("train", help="train on all runs (grid search inside) → MODEL.npz + MODEL.json")
    common(tr)
    tr.add_argument("--out", required=True, metavar="MODEL", help="model path (MODEL.npz and MODEL.json are written)")
    tr.add_argument("--reject", type=float, default=0.95, metavar="Q",
                    help="reject option stored with the model: accept the share Q of known windows of new runs, "
                         "flag the rest unknown (default 0.95; 0: none)")
    tr.set_defaults(func=cmd_train)

    ev = c.add_parser("eval", help="evaluate a trained model on a dataset (same layout; class folders the model "
                                   "does not know are scored by its reject option)")
    ev.add_argument("model", metavar="MODEL", help="model written by `train` (.npz, .json or their stem)")
    ev.add_argument("data", metavar="DATA", help="dataset folder")
    ev.add_argument("--confusion", metavar="PNG", help="write the confusion matrix figure")
    ev.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    ev.set_defaults(func=cmd_eval)

    se = c.add_parser("select", help="backward sensor elimination and window-length curve (Fig 8.31: PNG + CSV)")
    common(se)
    se.add_argument("--group", default="prefix",
                    help="sensor groups: prefix (name without its last _part; default), channel, or a regex with one group")
    se.add_argument("--method", default="auto", choices=("auto", "wrapper", "rfe"),
                    help="elimination rule (auto: wrapper up to 12 groups, else SVM-RFE)")
    se.add_argument("--windows", default="0.5,1.0,1.7,2.5,3.5",
                    help="window lengths [s] for the window curve (comma-separated; empty: skip)")
    se.add_argument("--tolerance", type=float, default=0.01, help="accuracy tolerance of the selected set (default 0.01)")
    se.add_argument("--out", default="iartec-proprio-select", help="output folder")
    se.set_defaults(func=cmd_select)

    nv = c.add_parser("novelty", help="unknown-terrain detection, measured: each class left out of training in "
                                      "turn (run-grouped folds): its windows rejected vs known windows rejected")
    common(nv)
    nv.add_argument("--quantile", type=float, default=0.95,
                    help="share of the known classes' windows of new runs to accept, in (0, 1) (default 0.95)")
    nv.set_defaults(func=cmd_novelty)

    sp = c.add_parser("spec", help="print a built-in node-chain spec (YAML) to start your own from")
    sp.add_argument("name", nargs="?", default="default", choices=("default", "cnn"),
                    help="which built-in chain (default: default; cnn: log spectrograms and the CNN node)")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=cmd_spec)


def _spec(args):
    from iartec_jax.classify.spec import SpecError, load_spec

    try:
        return load_spec(getattr(args, "spec", None))
    except SpecError as e:
        raise CLIError(str(e)) from None


def _load(data, spec, **kw):
    from iartec_jax.classify import chain, datasets

    src = spec["source"]
    try:
        runs, classes = datasets.load_dataset(data, min_seconds=src["min_seconds"], too_short=src["too_short"],
                                              channels=src["channels"])
        prog = Progress("features", len(runs))
        d = chain.extract(spec, runs, kw.pop("classes", classes), progress=lambda i, n: prog.update(i), **kw)
        prog.close()
        return d
    except (datasets.DatasetError, ValueError) as e:
        raise CLIError(str(e)) from None


def _summary(m, extra=None) -> dict:
    keys = ("accuracy", "balanced_accuracy", "weighted_accuracy", "window_accuracy", "recall", "tnr", "precision",
            "confusion", "classes", "n_windows", "n_runs", "unknown_share", "unknown_share_per_class")
    return {k: m[k] for k in keys if k in m} | (extra or {})


def cmd_cv(args) -> dict:
    node = join_cluster(args)                  # before any JAX computation
    from iartec_jax.classify import protocol, report
    from iartec_jax.io import atomic_write_json

    check_output_folders(out=args.out)
    spec = _spec(args)
    data = _load(args.data, spec)
    if len(data.classes) < 2:
        raise CLIError(f"{args.data}: need at least 2 classes, found {len(data.classes)}")
    n_folds = spec["nodes"]["CrossValidationSplitter"]["splits"]
    prog = Progress("folds" if node.processes == 1 else f"folds of process {node.process_id}",
                    -(-n_folds // node.processes))
    try:
        m = protocol.cross_validate(spec, data, args.protocol, progress=lambda i, n: prog.update(i))
    except ValueError as e:
        raise CLIError(str(e)) from None
    finally:
        prog.close()
    out = Path(args.out)
    m.pop("prediction")
    what = "run-grouped CV" if args.protocol == "runs" else "BorealTC protocol (pooled 5 s partitions)"
    if node.writer:
        atomic_write_json(out / "metrics.json", m)
        report.confusion_png(out / "confusion.png", m["confusion"], m["classes"],
                             f"{Path(args.data).name}: {what}, accuracy {100 * m['accuracy']:.1f} %")
    print(report.summary_text(m))
    if args.protocol == "borealtc":
        print(f"{what}: {plural(m['n_partitions'], 'partition')}; partitions of one run lie on both sides of a "
              "split, so this rewards recognising runs already seen (the run-grouped default does not)")
    print(f"chosen parameters per fold: {m['params']}")
    print(f"→ {out}/metrics.json, {out}/confusion.png" + ("" if node.writer else " (process 0 wrote them)"))
    return _summary(m, dict(protocol=args.protocol, fold_accuracy=m["fold_accuracy"], train_time_s=m["train_time_s"],
                            predict_time_s=m["predict_time_s"], out=str(out), processes=node.processes,
                            process_id=node.process_id))


def cmd_train(args) -> dict:
    from iartec_jax.classify import chain, model

    spec = _spec(args)
    check_outputs(out=args.out)
    out = Path(args.out)
    if not (args.reject == 0 or 0.0 < args.reject < 1.0):                  # NaN fails too
        raise CLIError(f"--reject must be 0 (none) or within (0, 1), got {args.reject:g}")
    data = _load(args.data, spec)
    if len(data.classes) < 2:
        raise CLIError(f"{args.data}: need at least 2 classes, found {len(data.classes)}")
    t0 = time.perf_counter()
    cnn = spec["nodes"].get("CNN")
    prog = Progress("training the CNN (epochs; early stopping may end it sooner)" if cnn else "training",
                    cnn["epochs"] if cnn else 1)
    prog.update(0, f"{plural(len(data.y), 'window')} of {plural(len(data.runs), 'run')}, {data.F.shape[1]} features "
                   + ("" if cnn else "(parameter search, final fit)"))
    try:
        mdl = chain.fit(spec, data, progress=(lambda i, n: prog.update(i)) if cnn else None)
    except ValueError as e:
        raise CLIError(str(e)) from None
    finally:
        prog.close()
    reject_note = None
    if args.reject:
        try:
            mdl = chain.with_reject(mdl, data, args.reject)
        except ValueError as e:
            reject_note = f"no reject option stored ({e})"
    t = time.perf_counter() - t0
    acc = float((chain.predict(mdl, data.F, data.groups, data.order) == data.y).mean())
    npz, js = model.save(mdl, out, dict(trained_on=str(args.data), n_windows=int(len(data.y)), n_runs=len(data.runs),
                                        train_time_s=t, training_accuracy=acc))
    print(f"classes {', '.join(data.classes)}; {len(data.channels)} channels; chosen {mdl.params}; training accuracy "
          f"{100 * acc:.1f} % ({t:.1f} s) → {npz}, {js}")
    if mdl.novelty is not None:
        print(f"reject option: novelty score threshold {mdl.novelty.threshold:.4g} (rejects ≈ "
              f"{100 * (1 - mdl.novelty.quantile):.0f} % of known windows of new runs; `eval` reports the unknown share)")
    elif reject_note:
        print(reject_note)
    reject = None if mdl.novelty is None else dict(threshold=mdl.novelty.threshold, quantile=mdl.novelty.quantile)
    return dict(model=str(js), classes=data.classes, params=mdl.params, training_accuracy=acc, reject=reject,
                n_windows=int(len(data.y)), n_runs=len(data.runs), train_time_s=t)


def cmd_eval(args) -> dict:
    from iartec_jax.classify import chain, datasets, model, report

    check_outputs(confusion=args.confusion)
    try:
        mdl = model.load(args.model)
    except model.ModelError as e:
        raise CLIError(str(e)) from None
    spec = mdl.spec
    src = spec["source"]
    try:
        runs, classes = datasets.load_dataset(args.data, min_seconds=src["min_seconds"], too_short=src["too_short"])
        new = [c for c in classes if c not in mdl.classes]
        if new and mdl.novelty is None:
            raise CLIError(f"{args.data}: class folder(s) {', '.join(new)} unknown to the model "
                           f"(model classes: {', '.join(mdl.classes)}), and the model has no reject option "
                           "to test them with (train it with --reject)")
        known_runs = [r for r in runs if r.label in mdl.classes]
        new_runs = [r for r in runs if r.label in new]
        prog = Progress("features", len(runs))
        data = (chain.extract(spec, known_runs, mdl.classes, channels=mdl.channels, rate=mdl.rate,
                              progress=lambda i, n: prog.update(i)) if known_runs else None)
        data_new = (chain.extract(spec, new_runs, new, channels=mdl.channels, rate=mdl.rate,
                                  progress=lambda i, n: prog.update(len(known_runs) + i)) if new_runs else None)
        prog.close()
    except datasets.DatasetError as e:
        raise CLIError(str(e)) from None
    out = {}
    if data is not None:
        m = chain.evaluate(mdl, data)
        if args.confusion:
            report.confusion_png(args.confusion, m["confusion"], m["classes"], f"{Path(args.data).name}: accuracy "
                                 f"{100 * m['accuracy']:.1f} %")
        print(report.summary_text(m))
        out = _summary(m, dict(predict_time_s=m["predict_time_s"]))
    if data_new is not None:                       # terrain the model was not trained on: the reject option
        share, per = chain.unknown_shares(mdl, data_new)
        print(f"new terrain (not among the model's classes): {100 * share:.1f} % of {len(data_new.y)} windows "
              f"rejected as unknown ({', '.join(f'{c} {100 * v:.1f} %' for c, v in per.items() if v is not None)})")
        out.update(new_classes=new, new_unknown_share=share, new_unknown_share_per_class=per,
                   new_n_windows=int(len(data_new.y)))
    return out


def cmd_novelty(args) -> dict:
    import numpy as np

    from iartec_jax.classify import novelty

    if not 0.0 < args.quantile < 1.0:                       # NaN fails too
        raise CLIError(f"--quantile must be within (0, 1), got {args.quantile:g}")
    spec = _spec(args)
    data = _load(args.data, spec)
    if len(data.classes) < 3:
        raise CLIError(f"{args.data}: leaving a class out needs at least 3 classes, found {len(data.classes)}")
    cv = spec["nodes"]["CrossValidationSplitter"]
    prog = Progress("classes left out", len(data.classes))
    try:
        r = novelty.leave_class_out(data.F, data.y, data.groups, data.classes, args.quantile, cv["splits"], cv["seed"],
                                    progress=lambda i, n: prog.update(i))
    except ValueError as e:
        raise CLIError(str(e)) from None
    finally:
        prog.close()
    print(f"unknown terrain (score above the {args.quantile:g} quantile of known windows of unseen runs), each "
          f"class left out of training in turn, {cv['splits']} run-grouped folds:")
    print(f"{'left out':14s} {'its windows rejected':>22s} {'known windows rejected':>24s} {'AUROC':>7s}")
    for name, v in r["per_class"].items():
        print(f"{name:14s} {100 * v['true_unknown']:21.1f} % {100 * v['false_unknown']:23.1f} % {v['auroc']:7.3f}")
    print(f"{'mean':14s} {100 * r['mean_true_unknown']:21.1f} % {100 * r['mean_false_unknown']:23.1f} % "
          f"{r['mean_auroc']:7.3f}")
    print("(AUROC: the chance that a window of the left-out class scores above a known one; 0.5 = chance)")
    return dict(r, classes=list(data.classes), n_windows=int(len(data.y)), n_runs=int(len(np.unique(data.groups))))


def cmd_select(args) -> dict:
    import numpy as np

    from iartec_jax.classify import datasets, report, select

    check_output_folders(out=args.out)
    spec = _spec(args)
    try:
        select.check_spec(spec)
    except ValueError as e:
        raise CLIError(str(e)) from None
    try:
        lengths = [float(v) for v in args.windows.split(",") if v.strip()]
    except ValueError:
        raise CLIError(f"--windows: expected comma-separated seconds, got {args.windows!r}") from None
    if any(not np.isfinite(v) or v <= 0 for v in lengths):
        raise CLIError(f"--windows: lengths must be positive, got {args.windows!r}")
    data = _load(args.data, spec)
    groups = select.sensor_groups(data.channels, args.group)
    out = Path(args.out)
    prog = Progress(f"eliminating {plural(len(groups), 'group')}", len(groups) - 1)
    try:
        res = select.backward_elimination(spec, data, groups, args.method, args.tolerance,
                                          progress=lambda i, n: prog.update(i))
    except ValueError as e:
        raise CLIError(str(e)) from None
    prog.close()
    curve = res["curve"]
    report.write_csv(out / "channels.csv", curve, ["n_groups", "n_channels", "accuracy", "window_accuracy", "removed",
                                                   "kept"])
    report.curve_png(out / "channels.png", [c["n_channels"] for c in curve],
                     {"smoothed": [c["accuracy"] for c in curve], "per window": [c["window_accuracy"] for c in curve]},
                     "channels kept", f"backward elimination ({res['method']})", mark=res["selected"]["n_channels"],
                     integer_x=True)
    wc = []
    if lengths:
        try:
            runs, _ = datasets.load_dataset(args.data, min_seconds=min(lengths), too_short="skip")
            prog = Progress("window lengths", len(lengths))
            wc = select.window_curve(spec, runs, data.classes, lengths, progress=lambda i, n: prog.update(i))
            prog.close()
        except (datasets.DatasetError, ValueError) as e:
            raise CLIError(str(e)) from None
        report.write_csv(out / "windows.csv", wc, ["window_s", "stride_s", "accuracy", "window_accuracy", "n_windows",
                                                   "n_runs"])
        report.curve_png(out / "windows.png", [w["window_s"] for w in wc],
                         {"smoothed": [w["accuracy"] for w in wc], "per window": [w["window_accuracy"] for w in wc]},
                         "window length [s]", "accuracy vs window length")
    sel = res["selected"]
    best_n = min(c["n_channels"] for c in curve if c["accuracy"] == res["best"])    # the best curve point
    print(f"best accuracy {100 * res['best']:.1f} % with {plural(best_n, 'channel')}; "
          f"{plural(sel['n_channels'], 'channel')} ({plural(len(sel['kept']), 'group')}: {', '.join(sel['kept'])}) keep "
          f"{100 * sel['accuracy']:.1f} %")
    for w in wc:
        print(f"window {w['window_s']:.2f} s: accuracy {100 * w['accuracy']:.1f} % "
              f"(per window {100 * w['window_accuracy']:.1f} %)")
    print(f"→ {out}/channels.csv, channels.png" + (", windows.csv, windows.png" if wc else ""))
    return dict(best_accuracy=res["best"], selected_channels=sel["channels"], selected_accuracy=sel["accuracy"],
                n_channels=curve[0]["n_channels"], best_n_channels=best_n,
                curve=[(c["n_channels"], c["accuracy"]) for c in curve],
                window_curve=[(w["window_s"], w["accuracy"]) for w in wc], out=str(out))


def cmd_spec(args) -> dict:
    import yaml

    from iartec_jax.classify.spec import BUILTIN

    doc = BUILTIN[args.name]
    print(yaml.safe_dump(doc, sort_keys=False), end="")
    return dict(name=args.name, nodes=[n["node"] for n in doc["node_chain"]])
