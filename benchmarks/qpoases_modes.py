"""qpOASES' dense and sparse modes inside real runs, with full and regional monotonicity.

Usage::

    python benchmarks/qpoases_modes.py [--seeds 5] [--duration 600] [--out FILE.json]

The plugin replay of ``run.py`` times one run's QP sequence; this script
times the QPs where the choice of qpOASES options matters, inside runs
(with the active-set shortcut in front, as lqrl runs them): 600-s DC motor
runs with monotonicity everywhere and in a region of 0.4 × the state box
(``region_margin=0``), seeds 0..N-1, one warm process. Per mode and
setting it reports the median over the runs of the per-run p99 and max QP
time and of the run's wall time. Threads are pinned to 1 as in ``run.py``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from typing import Any

from measure import pin_threads, warm_up, write_json

#: qpOASES options compared (lqrl's default is "dense").
MODES: dict[str, dict[str, Any]] = {
    "dense": {"printLevel": "none", "numRefinementSteps": 0, "enableNZCTests": False},
    "sparse": {"printLevel": "none", "numRefinementSteps": 0, "enableNZCTests": False,
               "sparse": True},
    "dense, NZC tests": {"printLevel": "none", "numRefinementSteps": 0},
}


def measure(seeds: int, duration: float) -> dict[str, Any]:
    """Per setting and mode: median per-run p99/max QP times and wall time."""
    from lqrl import MonotoneOnlineLSPI, dc_motor_problem

    problem = dc_motor_problem()
    warm_up(MonotoneOnlineLSPI, problem)
    settings = {"everywhere": {},
                "region 0.4x box": {"region": (0.4 * problem.state_low,
                                               0.4 * problem.state_high),
                                    "region_margin": 0.0}}
    out: dict[str, Any] = {}
    for setting, kwargs in settings.items():
        for mode, options in MODES.items():
            runs = [MonotoneOnlineLSPI(problem, solver_options=options, **kwargs).learn(
                duration, seed=s) for s in range(seeds)]
            out[f"{setting} / {mode}"] = {
                "p99_ms": statistics.median(r.qp["p99_ms"] for r in runs),
                "max_ms": statistics.median(r.qp["max_ms"] for r in runs),
                "wall_s": statistics.median(r.wall_time_s for r in runs),
                "failures": sum(r.qp["failures"] for r in runs),
                "per_run_p99_ms": [r.qp["p99_ms"] for r in runs],
            }
            row = out[f"{setting} / {mode}"]
            print(f"{setting:16s} {mode:17s} p99 {row['p99_ms']:6.2f} ms  max "
                  f"{row['max_ms']:6.2f} ms  wall {row['wall_s']:.2f} s  "
                  f"failures {row['failures']}", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--out", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if not pin_threads():
        print("warning: numpy was imported before the threads were pinned", file=sys.stderr)
    data = {"seeds": args.seeds, "duration_s": args.duration,
            "modes": {k: {kk: vv for kk, vv in v.items() if kk != "printLevel"}
                      for k, v in MODES.items()},
            "results": measure(args.seeds, args.duration)}
    if args.out:
        write_json(args.out, data)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
