"""What the experiment scripts share: an argument parser described by the script's docstring (its
first paragraph), the output folder every script writes its recorded results to, and the `iartec`
command's persistent compilation cache (`iartec_jax.compile_cache`: a rerun reads back the programs
an earlier run compiled; wall times recorded by a rerun are then shorter, results the same)."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

# as the `iartec` command (cli/main.py): XLA's C++ log lines on cache hits hidden — effective for the
# scripts that import this module before jax
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")


def parser(doc: str) -> argparse.ArgumentParser:
    """An ArgumentParser whose description is the first paragraph of `doc`, as one line."""
    return argparse.ArgumentParser(description=" ".join(doc.split("\n\n")[0].split()))


def parse(ap: argparse.ArgumentParser, argv, out_default: str, check=None):
    """Add --out (default `out_default`) and --json, parse argv, create the output folder; returns
    (args, out folder). An --out that names a file is an error before any work, as is what
    `check(args)` returns (an error message, or None), before the folder is made. Turns the
    compilation cache on (after the checks)."""
    ap.add_argument("--out", default=out_default, help=f"output folder (default {out_default})")
    ap.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    a = ap.parse_args(argv)
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        ap.error(f"--out {out}: is a file (it names a folder)")
    msg = check(a) if check else None
    if msg:
        ap.error(msg)
    from iartec_jax import compile_cache

    compile_cache.enable()
    out.mkdir(parents=True, exist_ok=True)
    return a, out
