"""A learning curve on a slow FMU plant with 1 and with N worker processes.

Learns one monotone run on the DC motor FMU's model-exchange interface
integrated by CVode (a plant the scorer steps in Python; co-simulation FMUs
are scored in compiled code instead) for ``--duration`` simulated seconds,
seed 0 (snapshots every 5 s: 21 at the default 100 s, a few minutes on an
idle 2-core machine; 121 at 600 s), then scores every snapshot on it with
:func:`lqrl.learning_curve` (``plant=``, 45 initial states each) serially and
with ``workers=N`` (each worker builds its own FMU instance from
:meth:`FMUPlant.factory`). Prints, for each, wall and CPU seconds (this
process plus its finished children, ``resource.getrusage``) and the 1-minute
load average before and after, then the speed-up and whether the scores are
identical; writes ``benchmarks/fmu_pool.json``, which names the FMU by its
file name and SHA-256 (not its path). The speed-up means something only on
an otherwise idle machine: compare the load averages with the core count.

Usage::

    python benchmarks/fmu_pool.py [--fmu dc_motor.fmu] [--duration 100] [--workers 2]

Without ``--fmu`` the FMU is built from ``models/dc_motor`` into a temporary
folder (CMake and a C compiler needed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import tempfile
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

import lqrl  # noqa: E402
from lqrl.plants.fmu import FMUPlant  # noqa: E402
from lqrl.plants.fmu_build import build_fmu  # noqa: E402

HERE = Path(__file__).resolve().parent


def cpu() -> float:
    """CPU seconds of this process and its reaped children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path)
    parser.add_argument("--duration", type=float, default=100.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=HERE / "fmu_pool.json")
    args = parser.parse_args()
    problem = lqrl.dc_motor_problem()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.fmu or build_fmu(Path(tmp) / "dc_motor.fmu")
        fmu = {"name": Path(path).name,
               "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
               "source": "--fmu" if args.fmu else "models/dc_motor (built by lqrl fmu build)"}
        with FMUPlant.for_problem(path, problem, interface="me") as plant:
            result = lqrl.MonotoneOnlineLSPI(problem, plant=plant).learn(args.duration, seed=0)
            figures = {}
            curves = {}
            for workers in (1, args.workers):
                load0 = os.getloadavg()[0]
                c0, w0 = cpu(), time.perf_counter()
                _, curves[workers] = lqrl.learning_curve(problem, result, plant=plant,
                                                         workers=workers)
                figures[workers] = {"wall_s": time.perf_counter() - w0, "cpu_s": cpu() - c0,
                                    "load_average_1min": [load0, os.getloadavg()[0]]}
                print(f"workers={workers}: wall {figures[workers]['wall_s']:.2f} s, "
                      f"CPU {figures[workers]['cpu_s']:.2f} s, load average {load0:.1f} "
                      f"before, {os.getloadavg()[0]:.1f} after ({os.cpu_count()} cores)")
    same = bool(np.array_equal(curves[1], curves[args.workers]))
    speedup = figures[1]["wall_s"] / figures[args.workers]["wall_s"]
    print(f"snapshots {len(result.times)}, states 45; speed-up with {args.workers} workers: "
          f"{speedup:.2f}x (wall); identical scores: {same}; load average "
          f"{os.getloadavg()[0]:.1f}")
    report = {"fmu": fmu, "interface": "me (CVode)", "cores": os.cpu_count(),
              "duration_s": args.duration,
              "snapshots": len(result.times), "states": 45,
              "runs": {str(k): v for k, v in figures.items()}, "speedup_wall": speedup,
              "identical_scores": same, "final_score": float(curves[1][-1]),
              "load_average_1min": os.getloadavg()[0],
              "clock": "wall: time.perf_counter; CPU: getrusage self + children"}
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
