"""Figures and tables of the classifiers: confusion-matrix PNG, the Fig 8.31 selection curves (PNG
+ CSV), a text summary of the PerformanceSink metrics. All written atomically."""
from __future__ import annotations

import csv
import io

import numpy as np

from iartec_jax.io import atomic_savefig, atomic_write_text


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def confusion_png(path, confusion, classes, title: str = "") -> None:
    """Row-normalised confusion matrix (true rows, predicted columns) with counts."""
    plt = _plt()
    cm = np.asarray(confusion, float)
    rows = cm.sum(1, keepdims=True)
    frac = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
    k = len(classes)
    fig, ax = plt.subplots(figsize=(1.2 * k + 2.5, 1.0 * k + 2))
    im = ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
    for i in range(k):
        for j in range(k):
            ax.text(j, i, f"{frac[i, j]:.2f}\n({int(cm[i, j])})", ha="center", va="center", fontsize=8,
                    color="white" if frac[i, j] > 0.6 else "black")
    ax.set_xticks(range(k), classes, rotation=45, ha="right")
    ax.set_yticks(range(k), classes)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def write_csv(path, rows: list[dict], columns: list[str]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(columns)
    for r in rows:
        w.writerow([";".join(map(str, r[c])) if isinstance(r[c], list) else ("" if r[c] is None else r[c])
                    for c in columns])
    atomic_write_text(path, buf.getvalue())


def curve_png(path, x, ys: dict, xlabel: str, title: str = "", mark=None, integer_x: bool = False) -> None:
    """Accuracy curves (Fig 8.31 style): ys = {label: values}, optional marked x; integer_x: ticks
    only at whole numbers (counts such as channels)."""
    plt = _plt()
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(6.5, 4))
    if integer_x:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    for label, y in ys.items():
        ax.plot(x, np.asarray(y) * 100, "o-", ms=3, label=label)
    if mark is not None:
        ax.axvline(mark, color="grey", ls="--", lw=0.8, label=f"selected ({mark})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("accuracy [%]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def summary_text(m: dict) -> str:
    """Human table of a metrics dict (validate.metrics, plus what cross_validate adds)."""
    lines = [f"windows {m['n_windows']}" + (f", runs {m['n_runs']}" if "n_runs" in m else ""),
             f"accuracy {100 * m['accuracy']:.1f} %   balanced {100 * m['balanced_accuracy']:.1f} %   "
             f"weighted {100 * m['weighted_accuracy']:.1f} %"]
    if "window_accuracy" in m:
        lines.append(f"per-window accuracy (no smoothing) {100 * m['window_accuracy']:.1f} %")
    lines.append(f"{'class':<16}{'TPR':>8}{'TNR':>8}{'prec':>8}")
    pct = lambda v: "   n/a" if v is None else f"{100 * v:6.1f}"     # noqa: E731
    for c in m["classes"]:
        lines.append(f"{c:<16}{pct(m['recall'][c]):>8}{pct(m['tnr'][c]):>8}{pct(m['precision'][c]):>8}")
    if "unknown_share" in m:
        per = ", ".join(f"{c} {pct(v).strip()} %" for c, v in m["unknown_share_per_class"].items() if v is not None)
        lines.append(f"rejected as unknown terrain {100 * m['unknown_share']:.1f} % of windows ({per})")
    if "train_time_s" in m:
        lines.append(f"train {m['train_time_s']:.1f} s, predict {m['predict_time_s']:.2f} s")
    return "\n".join(lines)
