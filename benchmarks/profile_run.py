"""Profile one learning run on one core and summarise where its time goes.

Usage::

    python benchmarks/profile_run.py {monotone,online} [--duration 600] [--seed 0]
                                     [--top 20] [--pstats FILE]

The run is profiled with :mod:`cProfile` (standard library). The report lists
the functions with the most self time and cumulative time, and the self time
summed per source file ("where the time is spent": lqrl modules, numpy,
CasADi, the Python loop). cProfile adds a cost to every Python function call,
so the profiled wall time is longer than the benchmark's; the proportions are
what it is for. Threads are pinned to 1 as in ``benchmarks/run.py``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import time
from collections import defaultdict

from measure import pin_threads


def _area(filename: str, function: str) -> str:
    """A short name for the source file (or C extension) of a profile entry."""
    if filename == "~":
        for package in ("casadi", "numpy", "scipy"):
            if package in function:
                return f"{package} (compiled code)"
        return "other built-ins"
    norm = filename.replace(os.sep, "/")
    if "/lqrl/" in norm:
        return "lqrl/" + norm.rsplit("/lqrl/", 1)[1]
    for package in ("numpy", "scipy", "casadi", "control"):
        if f"/{package}/" in norm:
            return package
    return os.path.basename(norm)


def profile(algorithm: str, duration: float, seed: int,
            timer: str = "cpu") -> tuple[pstats.Stats, float]:
    """Profile ``learn(duration, seed)``; returns the statistics and the profiled wall time.

    ``timer`` is ``"cpu"`` (:func:`time.process_time`: the figures do not grow
    when other processes compete for the core) or ``"wall"``.
    """
    from lqrl import MonotoneOnlineLSPI, OnlineLSPI, dc_motor_problem

    problem = dc_motor_problem()
    learner = (MonotoneOnlineLSPI if algorithm == "monotone" else OnlineLSPI)(problem)
    prof = cProfile.Profile(time.process_time) if timer == "cpu" else cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    learner.learn(duration, seed=seed)
    prof.disable()
    return pstats.Stats(prof), time.perf_counter() - t0


def by_file(stats: pstats.Stats) -> list[tuple[str, float]]:
    """Self time summed per source file, largest first."""
    totals: dict[str, float] = defaultdict(float)
    entries = stats.stats.items()  # type: ignore[attr-defined]
    for (filename, _, function), (_, _, tottime, _, _) in entries:
        totals[_area(filename, function)] += tottime
    return sorted(totals.items(), key=lambda kv: -kv[1])


def report(stats: pstats.Stats, wall: float, top: int) -> str:
    """Text report: per-file self time, then the top functions by self and cumulative time."""
    total = sum(v[2] for v in stats.stats.values())  # type: ignore[attr-defined]
    files = by_file(stats)
    lines = [f"profiled wall time {wall:.2f} s, total profiled time {total:.2f} s", "",
             "self time per source file:"]
    for name, t in files[:top]:
        lines.append(f"  {t:8.3f} s  {100 * t / total:5.1f} %  {name}")
    stats.strip_dirs()
    for key in ("tottime", "cumulative"):
        buf = io.StringIO()
        stats.stream = buf  # type: ignore[attr-defined]
        stats.sort_stats(key).print_stats(top)
        body = buf.getvalue().strip().splitlines()
        start = next((i for i, ln in enumerate(body) if ln.lstrip().startswith("ncalls")), 0)
        lines += ["", f"top {top} by {key}:", *body[start:]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    pin_threads()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("algorithm", choices=("monotone", "online"))
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--top", type=int, default=20)
    p.add_argument("--timer", choices=("cpu", "wall"), default="cpu",
                   help="clock of the profile (default cpu: process time)")
    p.add_argument("--pstats", default=None, help="also save the raw profile to this file")
    args = p.parse_args(argv)
    stats, wall = profile(args.algorithm, args.duration, args.seed, args.timer)
    if args.pstats:
        stats.dump_stats(args.pstats)
    print(f"{args.algorithm}, {args.duration:g} s simulated, seed {args.seed}, "
          f"{args.timer} clock")
    print(report(stats, wall, args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
