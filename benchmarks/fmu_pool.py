"""A learning curve on a slow FMU plant with 1 and with N processes.

The plant is the DC motor FMU (model exchange integrated by CVode by default,
``--interface cs`` for co-simulation) built with an ``observe=`` function of
the engineer's own (:func:`observed_state`, a module-level function so that it
pickles): the compiled scorer and the compiled learning loop refuse Python
callables, so every snapshot is scored through ``Plant.step`` in Python
whatever fast paths the FMU has -- the plant :mod:`lqrl.evaluation.pool` is
for. One monotone run of ``--duration`` simulated seconds (seed 0, snapshots
every 5 s: 21 at the default 100 s) is learned on it, then every snapshot is
scored with :func:`lqrl.learning_curve` (``plant=``, 45 initial states each,
seconds of CPU per snapshot) serially and with ``workers=N`` (this process
and N - 1 started ones, each building its FMU instance from
:meth:`FMUPlant.factory`), alternately ``--repeats`` times in this one
invocation. As ``lqrl train --workers N`` does, the server the workers are
forked from is booted (:func:`lqrl.evaluation.pool.prepare_workers`) before
the learning run, which it overlaps; its CPU time is reported on its own
(``server_cpu_s``, with psutil installed).

Prints, for each call, wall and CPU seconds (this process, and the processes
working for it: its finished children, ``resource.getrusage``, and the pool's
workers, :func:`lqrl.evaluation.pool.worker_cpu_seconds`) and the 1-minute
load average before and after; then the speed-ups and whether the scores are
identical. Two
speed-ups: the wall-clock one (means something only on an otherwise idle
machine: compare the load averages with the core count) and the CPU-bound
one, the serial CPU time over the larger of this process's and its
children's CPU time in the pooled call (the wall-clock speed-up the pool
would reach with a core of its own per process, since no process waits for
another but at the very end), which holds on a loaded machine too. Writes
``benchmarks/fmu_pool.json`` (``fmu_pool_cs.json`` for co-simulation), which
names the FMU by its file name and SHA-256 (not its path).

Usage::

    python benchmarks/fmu_pool.py [--fmu dc_motor.fmu] [--interface me] [--duration 100]
                                  [--workers 2] [--repeats 2]

Without ``--fmu`` the FMU is built from ``models/dc_motor`` into a temporary
folder (CMake and a C compiler needed).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

import lqrl  # noqa: E402
from lqrl.evaluation.pool import prepare_workers, worker_cpu_seconds  # noqa: E402
from lqrl.plants.fmu import FMUPlant  # noqa: E402
from lqrl.plants.fmu_build import build_fmu  # noqa: E402

HERE = Path(__file__).resolve().parent


#: Calls of :func:`observed_state` in this process (one per reset and per step).
OBSERVED = [0]


def observed_state(outputs: np.ndarray) -> np.ndarray:
    """The plant state from the FMU's outputs (angle, speed): here the values
    themselves, as an engineer's unit conversion or reordering would be."""
    OBSERVED[0] += 1
    return np.asarray(outputs, dtype=float)


def cpu() -> tuple[float, float]:
    """CPU seconds of this process, and of the processes working for it: its reaped
    children and the pool's workers (forked from a server, not its children)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime + worker_cpu_seconds()


def server_cpu() -> float | None:
    """CPU seconds of this process's live children (the server the workers are forked
    from: its start and imports), or None without psutil."""
    try:
        import psutil
    except ImportError:
        return None
    total = 0.0
    for child in psutil.Process().children():
        with contextlib.suppress(psutil.Error):
            times = child.cpu_times()
            total += times.user + times.system
    return total


def measure(problem: lqrl.Problem, result: lqrl.LearningResult, plant: FMUPlant,
            workers: int) -> tuple[dict[str, float | list[float]], np.ndarray]:
    """One learning-curve call on ``workers`` processes: its figures and scores."""
    load0 = os.getloadavg()[0]
    (s0, k0), w0, n0 = cpu(), time.perf_counter(), OBSERVED[0]
    _, scores = lqrl.learning_curve(problem, result, plant=plant, workers=workers)
    wall = time.perf_counter() - w0
    s1, k1 = cpu()
    figures: dict[str, float | list[float]] = {
        "wall_s": wall, "cpu_s": s1 - s0 + k1 - k0, "cpu_this_process_s": s1 - s0,
        "cpu_children_s": k1 - k0, "plant_calls_this_process": OBSERVED[0] - n0,
        "load_average_1min": [load0, os.getloadavg()[0]]}
    print(f"workers={workers}: wall {wall:.2f} s, CPU {s1 - s0 + k1 - k0:.2f} s (this "
          f"process {s1 - s0:.2f} s, started ones {k1 - k0:.2f} s), load average "
          f"{load0:.1f} before, {os.getloadavg()[0]:.1f} after ({os.cpu_count()} cores)",
          flush=True)
    return figures, scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path)
    parser.add_argument("--interface", choices=("me", "cs"), default="me")
    parser.add_argument("--duration", type=float, default=100.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None,
                        help="default benchmarks/fmu_pool.json (fmu_pool_cs.json with "
                             "--interface cs)")
    args = parser.parse_args()
    if args.out is None:
        args.out = HERE / ("fmu_pool.json" if args.interface == "me" else "fmu_pool_cs.json")
    problem = lqrl.dc_motor_problem()
    runs: dict[int, list[dict[str, float | list[float]]]] = {1: [], args.workers: []}
    curves: list[np.ndarray] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = args.fmu or build_fmu(Path(tmp) / "dc_motor.fmu")
        fmu = {"name": Path(path).name,
               "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
               "source": "--fmu" if args.fmu else "models/dc_motor (built by lqrl fmu build)"}
        with FMUPlant.for_problem(path, problem, interface=args.interface,
                                  observe=observed_state) as plant:
            prepare_workers()                   # boots while the run learns, as lqrl train's
            result = lqrl.MonotoneOnlineLSPI(problem, plant=plant).learn(args.duration, seed=0)
            server = server_cpu()
            for _ in range(args.repeats):
                for workers in (1, args.workers):
                    figures, scores = measure(problem, result, plant, workers)
                    runs[workers].append(figures)
                    curves.append(scores)
    same = all(np.array_equal(curves[0], c) for c in curves[1:])
    serial, pooled = runs[1], runs[args.workers]
    for a, b in zip(serial, pooled):       # CPU per plant call (reset or step), in µs
        calls, here = a["plant_calls_this_process"], b["plant_calls_this_process"]
        b["share_this_process"] = here / calls
        b["us_per_call"] = {"serial": 1e6 * a["cpu_s"] / calls,
                            "this_process": 1e6 * b["cpu_this_process_s"] / max(here, 1),
                            "workers": 1e6 * b["cpu_children_s"] / max(calls - here, 1)}
        print(f"pooled call: this process made {here / calls:.1%} of the plant calls; CPU "
              f"per call {b['us_per_call']['serial']:.1f} us serial, "
              f"{b['us_per_call']['this_process']:.1f} us here, "
              f"{b['us_per_call']['workers']:.1f} us in the workers")
    wall = [a["wall_s"] / b["wall_s"] for a, b in zip(serial, pooled)]
    bound = [a["cpu_s"] / max(b["cpu_this_process_s"], b["cpu_children_s"])
             for a, b in zip(serial, pooled)]
    print(f"snapshots {len(result.times)}, states 45; with {args.workers} processes: "
          f"speed-up {statistics.median(wall):.2f}x wall (each repeat: "
          f"{', '.join(f'{v:.2f}' for v in wall)}), CPU-bound "
          f"{statistics.median(bound):.2f}x ({', '.join(f'{v:.2f}' for v in bound)}); "
          f"identical scores: {same}; load average {os.getloadavg()[0]:.1f}")
    interface = {"me": "me (CVode)", "cs": "cs"}[args.interface]
    report = {"fmu": fmu, "interface": interface,
              "plant": "FMUPlant with a Python observe= function (scored through "
                       "Plant.step in Python: the compiled paths refuse Python callables)",
              "cores": os.cpu_count(), "duration_s": args.duration,
              "snapshots": len(result.times), "states": 45, "workers": args.workers,
              "runs": {str(k): v for k, v in runs.items()},
              "speedup_wall": wall, "speedup_wall_median": statistics.median(wall),
              "speedup_cpu_bound": bound, "speedup_cpu_bound_median": statistics.median(bound),
              "identical_scores": same, "server_cpu_s": server, "final_score": float(curves[0][-1]),
              "load_average_1min": os.getloadavg()[0],
              "clock": "wall: time.perf_counter; CPU: getrusage self + children; CPU-bound "
                       "speed-up: serial CPU / max(this process, children) CPU of the pooled "
                       "call"}
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
