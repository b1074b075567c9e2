"""The `iartec` command: one sub-command group per subsystem."""
from __future__ import annotations

import argparse
import os
import sys

# XLA's C++ log lines would clutter every run's stderr: per program read back from the compilation
# cache a warning ("Assume version compatibility …") and, on CPUs whose XLA target carries tuning
# features (+prefer-no-gather, +prefer-no-scatter: seen on AVX-512/AMX machines), two ERROR lines
# that the program was compiled for features the host "does not support" — the same machine's own
# tuning flags, not CPU features (the programs run). Level 3 hides XLA's C++ errors as well; what
# fails still raises a Python exception with its message. Set before jax loads; a
# TF_CPP_MIN_LOG_LEVEL of the user's own wins.
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from iartec_jax import compile_cache  # noqa: E402
from iartec_jax.cli import camera, classify, mission, plan, sim, soil, tune  # noqa: E402
from iartec_jax.cli.common import CLIError, Progress, emit_json  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    from importlib.metadata import PackageNotFoundError, version

    p = argparse.ArgumentParser(prog="iartec", description="iartec-jax: terrain-aware legged locomotion in JAX")
    try:
        v = version("iartec-jax")
    except PackageNotFoundError:          # run from a source tree that is not installed
        v = "unknown (not installed)"
    p.add_argument("--version", action="version", version=f"iartec {v}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{demo,mission,soil,sim,classify,camera,plan,tune}")
    mission.add_parsers(sub)
    soil.add_parser(sub)
    sim.add_parser(sub)
    classify.add_parser(sub)
    camera.add_camera_parser(sub)
    plan.add_parser(sub)
    tune.add_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    compile_cache.enable()          # programs compiled by earlier runs are read back (iartec_jax.compile_cache)
    try:
        summary = args.func(args)
    except CLIError as e:
        print(f"iartec: error: {e}", file=sys.stderr)
        return 2
    finally:
        Progress.close_all()
    if getattr(args, "json", False):
        emit_json(summary or {})
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
