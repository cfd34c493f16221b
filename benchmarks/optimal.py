"""How long the optimal-control reference takes: 301², 41 levels, to a residual of 1e-6.

For the paper's DC motor (its linear model) and the pendulum swing-up (its
nonlinear plant, RK4), times :func:`lqrl.optimal` without the report and the
half-resolution check: the transition table and the iteration, in CPU seconds
(``time.process_time``) on one thread, after a small warm-up solve (so numba's
compilation, cached per machine, is not counted; its first-time cost is printed
apart). Also gives the table's memory and the process's peak resident memory.
``--ablation`` also times plain value iteration (no evaluation sweeps) on the
same tables. The goal: ≤ 30 s per solve on one core. Prints the figures and
writes them to ``benchmarks/optimal.json``.

Usage::

    python benchmarks/optimal.py [--grid 301] [--levels 41] [--ablation]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
from pathlib import Path
from typing import Any

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import lqrl  # noqa: E402

HERE = Path(__file__).resolve().parent
PROBLEMS = ("dc_motor", "pendulum_swingup")
GOAL_S = 30.0


def solve(name: str, grid: int, levels: int, sweeps: int) -> dict[str, Any]:
    start, wall = time.process_time(), time.perf_counter()
    res = lqrl.optimal(name, grid=grid, levels=levels, tol=1e-6, check=False, report=False,
                       progress=False, evaluation_sweeps=sweeps)
    return {"cpu_s": time.process_time() - start, "wall_s": time.perf_counter() - wall,
            "transition_cpu_s": res.transition_seconds, "iteration_cpu_s": res.solve_seconds,
            "backups": res.iterations, "evaluation_sweeps": res.evaluation_sweeps,
            "residual": res.residual, "table_mib": res.table_bytes / 2**20,
            "source": res.source}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grid", type=int, default=301)
    parser.add_argument("--levels", type=int, default=41)
    parser.add_argument("--ablation", action="store_true",
                        help="also plain value iteration (no evaluation sweeps)")
    args = parser.parse_args()
    start = time.process_time()
    lqrl.optimal("dc_motor", grid=5, levels=3, check=False, report=False, progress=False)
    warmup = time.process_time() - start
    cases: dict[str, Any] = {}
    for name in PROBLEMS:
        cases[name] = solve(name, args.grid, args.levels, 500)
        c = cases[name]
        print(f"{name}: {args.grid}² x {args.levels} levels on {c['source']}: CPU "
              f"{c['cpu_s']:.1f} s (table {c['transition_cpu_s']:.1f} s, iteration "
              f"{c['iteration_cpu_s']:.1f} s; {c['backups']} backups + "
              f"{c['evaluation_sweeps']} evaluation sweeps), residual {c['residual']:.1e}, "
              f"table {c['table_mib']:.0f} MiB -> {'met' if c['cpu_s'] <= GOAL_S else 'MISSED'}"
              f" (goal {GOAL_S:.0f} s)")
        if args.ablation:
            plain = solve(name, args.grid, args.levels, 0)
            cases[f"{name}/plain_value_iteration"] = plain
            print(f"  plain value iteration: CPU {plain['cpu_s']:.1f} s, "
                  f"{plain['backups']} backups")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory {peak:.0f} MiB; warm-up (numba load/compile) {warmup:.1f} s")
    out = {"grid": args.grid, "levels": args.levels, "tol": 1e-6, "goal_cpu_s": GOAL_S,
           "clock": "time.process_time, one thread, on a shared 2-core machine",
           "machine": platform.processor() or platform.machine(),
           "warmup_cpu_s": warmup, "peak_rss_mib": peak, "cases": cases}
    (HERE / "optimal.json").write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {HERE / 'optimal.json'}")


if __name__ == "__main__":
    main()
