"""``lqrl fmu build``: the DC motor FMU, compiled from its committed source."""

from __future__ import annotations

import argparse
import sys

from lqrl.plants.fmu_build import DEFAULT_FMU_NAME, build_fmu, default_source


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("fmu", help="build the DC motor FMU (FMI 2.0 co-simulation) from source",
                       description="'lqrl fmu build' compiles models/dc_motor with the "
                       "machine's C compiler (CMake) into a binary FMU for this platform; learn "
                       "on it with 'lqrl train --plant fmu:PATH'.")
    actions = p.add_subparsers(dest="fmu_command", required=True, parser_class=type(p))
    build = actions.add_parser("build", help="compile the DC motor FMU",
                               description="Compile the source FMU into a binary .fmu.")
    build.add_argument("--out", default=DEFAULT_FMU_NAME,
                       help=f"the .fmu file to write (default ./{DEFAULT_FMU_NAME})")
    build.add_argument("--source", default=None,
                       help=f"source FMU folder (default {default_source()})")
    build.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl fmu build``."""
    path = build_fmu(args.out, args.source)
    print(path)
    print(f"learn on it with: lqrl train --plant fmu:{path}", file=sys.stderr)
    return 0
