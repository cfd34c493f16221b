"""A value-iteration-sized batch of transitions on an FMU plant's batch step.

Steps the DC motor FMU (co-simulation, the two-state model, no hidden
states: a :class:`lqrl.plants.fmu.BatchFMUPlant`) from every point of a
``--grid``² grid over the state box under each of ``--levels`` inputs evenly
spaced over the input box (201² × 21 = 848,421 transitions by default) with
one ``plant.batch_step(x, u)`` call, as a value-iteration solver does per
sweep. Prints CPU (``time.process_time``) and wall seconds, transitions per
CPU second, and the largest difference from the problem's exact ZOH model;
writes ``benchmarks/fmu_batch.json``.

Usage::

    python benchmarks/fmu_batch.py [--fmu dc_motor.fmu] [--grid 201] [--levels 21]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import lqrl
from lqrl.plants.fmu import FMUPlant
from lqrl.plants.fmu_build import build_fmu

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path)
    parser.add_argument("--grid", type=int, default=201)
    parser.add_argument("--levels", type=int, default=21)
    parser.add_argument("--out", type=Path, default=HERE / "fmu_batch.json")
    args = parser.parse_args()
    problem = lqrl.dc_motor_problem()
    axes = [np.linspace(lo, hi, args.grid) for lo, hi in zip(problem.state_low,
                                                             problem.state_high)]
    states = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    levels = np.linspace(problem.input_low[0], problem.input_high[0], args.levels)
    x = np.repeat(states, args.levels, axis=0)
    u = np.tile(levels, len(states))[:, None]
    with tempfile.TemporaryDirectory() as tmp:
        path = args.fmu or build_fmu(Path(tmp) / "dc_motor.fmu")
        with FMUPlant.for_problem(path, problem, hidden_states=()) as plant:
            plant.batch_step(x[:10], u[:10])          # compile, open the second instance
            c0, w0 = time.process_time(), time.perf_counter()
            nxt = plant.batch_step(x, u)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    exact = np.clip(x @ problem.A.T + u @ problem.B.T, problem.state_low, problem.state_high)
    error = float(np.max(np.abs(nxt - exact)))
    print(f"{len(x):,} transitions ({args.grid}² states × {args.levels} inputs): "
          f"{cpu:.2f} s CPU, {wall:.2f} s wall, {len(x) / cpu:,.0f} per CPU second; "
          f"largest difference from the exact model {error:.2e}; load average "
          f"{os.getloadavg()[0]:.1f}")
    report = {"transitions": len(x), "grid": args.grid, "levels": args.levels,
              "cpu_s": cpu, "wall_s": wall, "per_cpu_second": len(x) / cpu,
              "max_abs_difference_from_exact_model": error,
              "load_average_1min": os.getloadavg()[0],
              "clock": "time.process_time and time.perf_counter around one batch_step"}
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
