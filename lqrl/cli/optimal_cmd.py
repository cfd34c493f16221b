"""``lqrl optimal``: the optimal-control reference of a benchmark problem (value iteration
on a grid), its policy, a headroom report and, for 2 states, heat maps."""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np

from lqrl.problems.registry import DEFAULT_PROBLEM, axis_labels, get_entry, problem_names

#: The files ``lqrl optimal`` writes into ``--out``.
FILES = ("value.npz", "policy.npz", "report.json", "report.md", "solution.png")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register the subcommand."""
    p = sub.add_parser(
        "optimal", help="optimal-control reference (value iteration on a grid) and the "
        "headroom over the saturated LQR",
        description="Value iteration on a grid over the state box (multilinear interpolation, "
        "periodic states wrapped, every transition computed once) to a Bellman residual below "
        "--tol; writes value.npz, the greedy tabulated policy as policy.npz (score, export it "
        "like a learned one), report.json and report.md (the DP score beside u = 0 and the "
        "saturated LQR, with the half-resolution check) and, for 2 states, solution.png.")
    p.add_argument("--problem", choices=problem_names(), default=DEFAULT_PROBLEM,
                   help=f"benchmark problem (default {DEFAULT_PROBLEM})")
    p.add_argument("--plant", default="problem",
                   help="'problem' (the problem's own plant, default), 'linear' (its linear "
                   "model) or 'fmu:PATH[?OPTIONS]' (its transitions in compiled code where "
                   "the FMU allows, see docs/fmu.md)")
    p.add_argument("--grid", type=int, nargs="+", default=None, metavar="N",
                   help="nodes per state: one number for all or one per state (default "
                   "1001, 301, 51 or 15 per state for 1-4 states)")
    p.add_argument("--levels", type=int, nargs="+", default=[41], metavar="L",
                   help="input levels: one number for all inputs or one per input (default 41)")
    p.add_argument("--learner-actions", action="store_true",
                   help="use the problem's discrete actions as the levels instead of --levels")
    p.add_argument("--tol", type=float, default=1e-6,
                   help="Bellman residual at which the iteration stops (default 1e-6)")
    p.add_argument("--no-check", action="store_true",
                   help="skip the solve on the grid of half the resolution")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="processes making the transitions of a plant stepped in Python (an "
                   "FMU integrated by CVode) where they would take more than about 20 s "
                   "(default 1); the same table for any N")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``lqrl optimal``."""
    from lqrl._validation import check_int
    from lqrl.dp.figure import solution_figure
    from lqrl.dp.solve import optimal
    from lqrl.evaluation.plotting import save_figure
    from lqrl.io.atomic import atomic_write_bytes, atomic_write_text
    from lqrl.plants.spec import other_plant

    workers = check_int("workers", args.workers, 1)
    entry = get_entry(args.problem)
    problem = entry.problem()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plant = other_plant(args.plant, problem)
    grid = None if args.grid is None else (args.grid[0] if len(args.grid) == 1 else args.grid)
    levels = args.levels[0] if len(args.levels) == 1 else args.levels
    try:
        result = optimal(problem, plant, grid=grid, levels=levels,
                         actions=problem.actions if args.learner_actions else None,
                         tol=args.tol, check=not args.no_check, progress=None,
                         workers=workers)
    finally:
        if plant is not None:
            plant.close()
    buf = io.BytesIO()
    np.savez(buf, value=result.value, levels=result.levels,
             **{f"axis{d}": a for d, a in enumerate(result.axes)})
    atomic_write_bytes(out / "value.npz", buf.getvalue())
    result.policy.save(out / "policy.npz")
    summary = {"problem": problem.name, "plant": args.plant, **result.summary()}
    atomic_write_text(out / "report.json", json.dumps(summary, indent=2) + "\n")
    assert result.report is not None
    table = result.report.table()
    atomic_write_text(out / "report.md", f"# Optimal-control reference: {entry.title}\n\n"
                      f"{table}\n\n{result.iterations} backups, residual {result.residual:.2e}, "
                      f"table {result.table_bytes / 2**20:.1f} MiB, CPU "
                      f"{result.transition_seconds + result.solve_seconds:.1f} s\n")
    written = ["value.npz", "policy.npz", "report.json", "report.md"]
    if problem.nstates == 2:
        states, inputs = axis_labels(problem)
        save_figure(solution_figure(result, states, inputs[0]), out / "solution",
                    formats=("png",))
        written.append("solution.png")
    print(table)
    print(f"wrote {', '.join(written)} into {out}", file=sys.stderr)
    return 0
