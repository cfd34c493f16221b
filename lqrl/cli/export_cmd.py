"""``lqrl export``: a learned policy as C source, a controller FMU or a CasADi function."""

from __future__ import annotations

import argparse
import sys

from lqrl.export import FORMATS, export_policy
from lqrl.problems.registry import problem_names


def _names(text: str | None) -> list[str] | None:
    return None if text is None else [s.strip() for s in text.split(",")]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("export", help="export a policy: C99 source, FMI 2.0 controller FMU, "
                       "CasADi function",
                       description="Export a learned policy (a policy.npz or a 'lqrl train' "
                       "output folder) as dependency-free C99 (--format c: OUT is a folder "
                       "receiving lqrl_policy.c and lqrl_policy.h), an FMI 2.0 co-simulation "
                       "FMU of the controller (--format fmu: OUT.fmu, compiled with CMake and "
                       "the machine's C compiler) or a serialized casadi.Function (--format "
                       "casadi: OUT.casadi). See docs/export.md.")
    p.add_argument("policy", metavar="POLICY", help="policy.npz, or a 'lqrl train' folder")
    p.add_argument("--format", required=True, choices=FORMATS)
    p.add_argument("--out", required=True, help="output folder (c) or file (fmu, casadi)")
    p.add_argument("--problem", choices=problem_names(), default=None,
                   help="problem the policy controls (names, units, boxes, step size); "
                   "default the one in the train folder's run.json, else none")
    p.add_argument("--state-names", default=None, metavar="A,B,...",
                   help="state names (default the problem's, else x1..xn)")
    p.add_argument("--input-names", default=None, metavar="U,...",
                   help="input names (default the problem's, else u1..um)")
    p.add_argument("--model-identifier", default="lqrl_controller",
                   help="FMU model identifier (default lqrl_controller)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl export``."""
    files = export_policy(args.policy, args.format, args.out, problem=args.problem,
                          state_names=_names(args.state_names),
                          input_names=_names(args.input_names),
                          model_identifier=args.model_identifier)
    for path in files:
        print(path)
    if args.format == "fmu":
        print(f"simulate it with: lqrl cosim --controller {files[0]} --plant linear "
              "--x0=X1,X2,... --duration S --out DIR", file=sys.stderr)
    return 0
