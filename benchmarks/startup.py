"""How fast lqrl starts: ``import lqrl``, ``lqrl --help`` and ``lqrl train --help``,
each as a whole process against ``python -c "import numpy"`` on the same machine.

Each command and the baseline run in turn (A B A B ...), ``--runs`` times after
one warm-up pair; for each run the wall time (``time.perf_counter`` around the
process) and the CPU time (user + system, from ``resource.getrusage`` of the
finished child) are recorded. Printed and written to ``benchmarks/startup.json``:
per command the medians, the median difference to the baseline (the goal:
``import lqrl`` within 0.5 s of it, both ``--help`` within 0.3 s), and which
heavy packages the command imported (none of python-control, CasADi,
matplotlib, numba, scipy.signal, fmpy is expected).

Usage::

    python benchmarks/startup.py [--runs 9] [--out benchmarks/startup.json]

Run it with the checkout first on ``PYTHONPATH`` (its ``lqrl``, not an installed
one). On a shared, loaded machine the wall times are inflated; the CPU times
and the pairwise differences hold better.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BASELINE = ["-c", "import numpy"]
COMMANDS = {
    "import lqrl": ["-c", "import lqrl"],
    "lqrl --help": ["-m", "lqrl", "--help"],
    "lqrl train --help": ["-m", "lqrl", "train", "--help"],
}
GOALS = {"import lqrl": 0.5, "lqrl --help": 0.3, "lqrl train --help": 0.3}
HEAVY = ("control", "casadi", "matplotlib", "numba", "scipy.signal", "fmpy")


def _run(args: list[str]) -> tuple[float, float]:
    """(wall, cpu) seconds of one child process ``python ARGS``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _heavy_imports(args: list[str]) -> list[str]:
    """The heavy packages that ``python ARGS`` has imported when it exits."""
    probe = ("import atexit, sys, json\n"
             f"atexit.register(lambda: sys.__stderr__.write('HEAVY=' + json.dumps("
             f"[m for m in {list(HEAVY)!r} if m in sys.modules]) + '\\n'))\n"
             "sys.argv = sys.argv[1:]\n")
    if args[0] == "-c":
        code = probe + args[1]
    else:                                    # -m MODULE ARGS
        code = probe + (f"import runpy\nsys.argv = [{args[1]!r}, *{args[2:]!r}]\n"
                        f"try:\n    runpy.run_module({args[1]!r}, run_name='__main__')\n"
                        "except SystemExit:\n    pass\n")
    out = subprocess.run([sys.executable, "-c", code, "x"], capture_output=True, text=True)
    for line in out.stderr.splitlines():
        if line.startswith("HEAVY="):
            return json.loads(line[len("HEAVY="):])
    return ["<unknown: the probe did not report>"]


def main() -> None:
    """Measure, print and write the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9)
    parser.add_argument("--out", default=str(HERE / "startup.json"))
    args = parser.parse_args()
    report: dict = {"runs": args.runs, "python": platform.python_version(),
                    "machine": platform.machine(), "cpus": os.cpu_count(),
                    "loadavg_1min": os.getloadavg()[0], "commands": {}}
    for name, cmd in COMMANDS.items():
        _run(cmd), _run(BASELINE)                                  # warm-up pair
        pairs = [(_run(cmd), _run(BASELINE)) for _ in range(args.runs)]
        walls = [a[0] for a, _ in pairs]
        cpus = [a[1] for a, _ in pairs]
        base_walls = [b[0] for _, b in pairs]
        base_cpus = [b[1] for _, b in pairs]
        entry = {
            "wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus),
            "numpy_wall_s": statistics.median(base_walls),
            "numpy_cpu_s": statistics.median(base_cpus),
            "wall_minus_numpy_s": statistics.median(a[0] - b[0] for a, b in pairs),
            "cpu_minus_numpy_s": statistics.median(a[1] - b[1] for a, b in pairs),
            "goal_within_s": GOALS[name],
            "heavy_imports": _heavy_imports(cmd),
        }
        entry["goal_met_cpu"] = entry["cpu_minus_numpy_s"] <= GOALS[name]
        entry["goal_met_wall"] = entry["wall_minus_numpy_s"] <= GOALS[name]
        report["commands"][name] = entry
        print(f"{name:20s} wall {entry['wall_s']:.3f} s (numpy {entry['numpy_wall_s']:.3f}, "
              f"diff {entry['wall_minus_numpy_s']:+.3f}), cpu {entry['cpu_s']:.3f} s (numpy "
              f"{entry['numpy_cpu_s']:.3f}, diff {entry['cpu_minus_numpy_s']:+.3f}); goal "
              f"within {GOALS[name]} s; heavy imports {entry['heavy_imports'] or 'none'}")
    report["loadavg_1min_after"] = os.getloadavg()[0]
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
