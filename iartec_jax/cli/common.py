"""Shared CLI helpers: errors, progress, JSON summary line, figures."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np


class CLIError(Exception):
    """A user-facing error: printed as one line, exit status 2, nothing written."""


def check_outputs(**flags) -> None:
    """Check output files before any work (flag name → path, None skipped): a path that is an
    existing folder, or whose folder does not exist, is a CLIError naming the flag."""
    for flag, path in flags.items():
        if path is None:
            continue
        p, name = Path(path), "--" + flag.replace("_", "-")
        if p.is_dir():
            raise CLIError(f"{name} {p}: is a folder (it names a file)")
        if not p.parent.exists():
            raise CLIError(f"{name} {p}: output folder {p.parent} does not exist")


class Progress:
    """A one-line progress indicator on stderr (only when stderr is a terminal, else sparse lines)."""

    def __init__(self, label: str, total: int):
        self.label, self.total = label, max(total, 1)
        self.tty = sys.stderr.isatty()

    def update(self, i: int, extra: str = "") -> None:
        msg = f"{self.label}: {i}/{self.total} {extra}"
        if self.tty:
            sys.stderr.write("\r" + msg[:100].ljust(100))
        else:
            sys.stderr.write(msg + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def _default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def emit_json(summary: dict) -> None:
    """Print the one-line machine-readable summary (always the last line of stdout)."""
    print(json.dumps(summary, default=_default, separators=(",", ":")))


def plot_force_log(path, log: dict, pred: dict | None, title: str = "") -> None:
    """Force vs depth (Fig 8.15/8.23 style) and force vs time (Fig 8.25 style) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from iartec_jax.io import atomic_savefig

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    depth = -np.asarray(log["z"]) * 1e3
    a.plot(depth, log["fz"], "k", lw=0.8, label="fz log")
    b.plot(log["t"], log["fz"], "k", lw=0.8, label="fz log")
    b.plot(log["t"], log["fx"], "tab:red", lw=0.8, label="fx log")
    if pred is not None:
        a.plot(depth, pred["fz"], "tab:blue", lw=1.2, label="fz predicted")
        b.plot(pred["t"], pred["fz"], "tab:blue", lw=1.2, label="fz predicted")
        b.plot(pred["t"], pred["fx"], "tab:orange", lw=1.2, label="fx predicted")
    a.set_xlabel("depth of lowest point [mm]")
    a.set_ylabel("force [N]")
    b.set_xlabel("time [s]")
    b.set_ylabel("force [N]")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=100)
    plt.close(fig)
