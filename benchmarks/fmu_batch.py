"""The optimal-control reference on FMU plants, and a value-iteration-sized batch step.

**optimal** (the goal: the whole ``lqrl optimal`` at 201², 21 input levels in
≤ 10 min on 2 cores): runs ``python -m lqrl optimal --grid 201 --levels 21``
(its half-resolution check included) as a subprocess on the problem's linear
model and on each DC motor FMU kind of ``--kinds``: ``cs2`` (FMI 2.0
co-simulation, the default plant spec with the hidden armature current: FMU
state restored per level), ``cs3`` (FMI 3.0 co-simulation, no FMU-state
functions: re-initialised per pair), ``me-dopri5`` (model exchange integrated
by ``dopri5``: continuous states restored per level) and ``me-cvode`` (model
exchange by CVode: reset and step per pair in Python, on ``--workers``
processes, 2 by default). Prints each run's wall
and CPU seconds (the child's ``getrusage``), the transition and iteration CPU
seconds it reports, and the largest difference of its value from the
model's; the 1-minute load average before and after.

**batch**: steps the DC motor FMU (co-simulation, the two-state model, no hidden
states: a :class:`lqrl.plants.fmu.BatchFMUPlant`) from every point of a
``--grid``² grid over the state box under each of ``--levels`` inputs evenly
spaced over the input box (201² × 21 = 848,421 transitions by default) with
one ``plant.batch_step(x, u)`` call, as a value-iteration solver does per
sweep. Prints CPU (``time.process_time``) and wall seconds, transitions per
CPU second, and the largest difference from the problem's exact ZOH model;
writes both into ``benchmarks/fmu_batch.json``.

Usage::

    python benchmarks/fmu_batch.py [--fmu dc_motor.fmu] [--fmu3 dc_motor3.fmu]
        [--grid 201] [--levels 21] [--kinds cs2,cs3,me-dopri5,me-cvode] [--workers 2]

Without ``--fmu``/``--fmu3`` the FMUs are built (``lqrl fmu build``) into a
temporary folder (CMake and a C compiler needed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

import lqrl  # noqa: E402
from lqrl.plants.fmu import FMUPlant  # noqa: E402
from lqrl.plants.fmu_build import build_fmu  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: The goal for one whole ``lqrl optimal`` (s, wall, 2 cores).
GOAL_S = 600.0
#: Each FMU kind: (the FMU, its plant-spec options).
KINDS = {"cs2": ("fmu", ""), "cs3": ("fmu3", "hidden="),
         "me-dopri5": ("fmu", "interface=me&integrator=dopri5"),
         "me-cvode": ("fmu", "interface=me")}


def children_cpu() -> float:
    """CPU seconds of the reaped child processes."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_optimal(plant: str, grid: int, levels: int, workers: int,
                folder: Path) -> dict[str, Any]:
    """One whole ``lqrl optimal`` in a subprocess: its figures and its value."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    load0, c0, w0 = os.getloadavg()[0], children_cpu(), time.perf_counter()
    subprocess.run([sys.executable, "-m", "lqrl", "optimal", "--plant", plant, "--grid",
                    str(grid), "--levels", str(levels), "--workers", str(workers), "--out",
                    str(folder)],
                   check=True, env=env, stdout=subprocess.DEVNULL)
    wall, cpu = time.perf_counter() - w0, children_cpu() - c0
    report = json.loads((folder / "report.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "transition_cpu_s": report["transition_cpu_s"],
            "iteration_cpu_s": report["solve_cpu_s"], "source": report["source"],
            "residual": report["residual"], "dp_score": report["report"]["dp"],
            "load_average_1min": [load0, os.getloadavg()[0]],
            "value": np.load(folder / "value.npz")["value"]}


def optimal_rows(paths: dict[str, Path], kinds: list[str], grid: int, levels: int,
                 workers: int, tmp: Path) -> dict[str, Any]:
    """The ``optimal`` section: the model's run and one per FMU kind."""
    model = run_optimal("linear", grid, levels, workers, tmp / "linear")
    value = model.pop("value")
    print(f"optimal on the linear model: wall {model['wall_s']:.1f} s, CPU "
          f"{model['cpu_s']:.1f} s")
    rows: dict[str, Any] = {"linear": model}
    for kind in kinds:
        which, options = KINDS[kind]
        spec = f"fmu:{paths[which]}" + (f"?{options}" if options else "")
        row = run_optimal(spec, grid, levels, workers, tmp / kind)
        row["max_abs_value_difference_from_model"] = float(np.max(np.abs(
            row.pop("value") - value)))
        row["fmu"] = {"name": paths[which].name, "sha256": hashlib.sha256(
            paths[which].read_bytes()).hexdigest()}
        row["options"] = options
        row["goal_met"] = row["wall_s"] <= GOAL_S
        rows[kind] = row
        print(f"optimal on {kind} ({row['source']}): wall {row['wall_s']:.1f} s "
              f"(goal {GOAL_S:.0f} s: {'met' if row['goal_met'] else 'missed'}), CPU "
              f"{row['cpu_s']:.1f} s (transitions {row['transition_cpu_s']:.1f} s, "
              f"iteration {row['iteration_cpu_s']:.1f} s); value within "
              f"{row['max_abs_value_difference_from_model']:.2e} of the model's; load "
              f"average {row['load_average_1min'][0]:.1f} -> "
              f"{row['load_average_1min'][1]:.1f}")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", type=Path)
    parser.add_argument("--fmu3", type=Path)
    parser.add_argument("--grid", type=int, default=201)
    parser.add_argument("--levels", type=int, default=21)
    parser.add_argument("--kinds", default=",".join(KINDS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=HERE / "fmu_batch.json")
    args = parser.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        parser.error(f"--kinds: expected names from {', '.join(KINDS)}, got {unknown}")
    problem = lqrl.dc_motor_problem()
    axes = [np.linspace(lo, hi, args.grid) for lo, hi in zip(problem.state_low,
                                                             problem.state_high)]
    states = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    levels = np.linspace(problem.input_low[0], problem.input_high[0], args.levels)
    x = np.repeat(states, args.levels, axis=0)
    u = np.tile(levels, len(states))[:, None]
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"fmu": args.fmu or build_fmu(Path(tmp) / "dc_motor.fmu"),
                 "fmu3": args.fmu3 or build_fmu(Path(tmp) / "dc_motor3.fmu",
                                                source=ROOT / "tests" / "fmus" /
                                                "dc_motor_fmi3")}
        optimal = optimal_rows(paths, kinds, args.grid, args.levels, args.workers,
                               Path(tmp))
        with FMUPlant.for_problem(paths["fmu"], problem, hidden_states=()) as plant:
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
    report = {"grid": args.grid, "levels": args.levels, "cores": os.cpu_count(),
              "optimal": {"goal_wall_s": GOAL_S, "workers": args.workers, "runs": optimal,
                          "clock": "wall: time.perf_counter around the subprocess; CPU: "
                          "getrusage of the child; transition and iteration CPU: "
                          "report.json"},
              "batch": {"transitions": len(x), "cpu_s": cpu, "wall_s": wall,
                        "per_cpu_second": len(x) / cpu,
                        "max_abs_difference_from_exact_model": error,
                        "load_average_1min": os.getloadavg()[0],
                        "clock": "time.process_time and time.perf_counter around one "
                        "batch_step"}}
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
