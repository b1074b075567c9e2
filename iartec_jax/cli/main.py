"""The `iartec` command: one sub-command group per subsystem."""
from __future__ import annotations

import argparse
import sys

from iartec_jax.cli import classify, plan, sim, soil, visual
from iartec_jax.cli.common import CLIError, emit_json


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="iartec", description="iartec-jax: terrain-aware legged locomotion in JAX")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{demo,soil,sim,classify,camera,plan}")
    d = sub.add_parser("demo", help="the main job on built-in defaults: experiments, a fit, predictions + figures")
    d.add_argument("--out", default="iartec-demo", help="output folder (default ./iartec-demo)")
    d.add_argument("--soil", default="dry_sand", help="reference soil (default dry_sand)")
    d.add_argument("--json", action="store_true", help="print a one-line JSON summary last")
    d.set_defaults(func=soil.main_demo)
    soil.add_parser(sub)
    sim.add_parser(sub)
    classify.add_parser(sub)
    visual.add_camera_parser(sub)
    plan.add_parser(sub)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        summary = args.func(args)
    except CLIError as e:
        print(f"iartec: error: {e}", file=sys.stderr)
        return 2
    if getattr(args, "json", False):
        emit_json(summary or {})
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
