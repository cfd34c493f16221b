"""``lqrl cosim``: a controller FMU in closed loop with a plant."""

from __future__ import annotations

import argparse
import sys

from lqrl._validation import fail
from lqrl.io.folders import check_output_folder
from lqrl.problems.registry import problem_names


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser("cosim", help="closed-loop co-simulation of a controller FMU and a plant",
                       description="Step a controller FMU (e.g. from 'lqrl export --format "
                       "fmu') and a plant (the problem's linear model, or an FMU) every "
                       "sampling period; writes OUT/trajectory.csv (t, states, inputs, reward) "
                       "and OUT/trajectory.png. Variables are matched by name.")
    p.add_argument("--controller", required=True, metavar="CTRL.fmu")
    p.add_argument("--plant", default="problem",
                   help="'problem' (default: the problem's own plant), 'linear' (its linear "
                   "model), PLANT.fmu or 'fmu:PATH[?name=value&...]' (see docs/fmu.md)")
    p.add_argument("--x0", required=True, metavar="X1,X2,...", help="initial state")
    p.add_argument("--duration", type=float, default=1.5, help="simulated seconds (1.5)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--problem", choices=problem_names(), default=None,
                   help="problem (sampling period, boxes, reward); default the one the "
                   "controller FMU records")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl cosim``."""
    from lqrl.evaluation.plotting import save_figure
    from lqrl.export.cosim import cosimulate, trajectory_figure, write_trajectory

    try:
        x0 = [float(v) for v in args.x0.split(",")]
    except ValueError:
        raise fail("x0", "comma-separated numbers", args.x0) from None
    out = check_output_folder(args.out, ("trajectory.csv",), what="'lqrl cosim'")
    if not out.parent.is_dir():
        raise fail("out", "a folder inside an existing one", str(out))
    tr = cosimulate(args.controller, args.plant, args.problem, x0=x0, duration=args.duration)
    out.mkdir(exist_ok=True)
    csv_path = write_trajectory(tr, out / "trajectory.csv")
    save_figure(trajectory_figure(tr), out / "trajectory", formats=("png",))
    ret = sum(float(r) for r in tr["r"])
    print(f"{len(tr['r'])} steps, undiscounted return {ret:.4g}, final state "
          f"{[round(float(v), 6) for v in tr['x'][-1]]}")
    print(f"wrote {csv_path} and {out / 'trajectory.png'}", file=sys.stderr)
    return 0
