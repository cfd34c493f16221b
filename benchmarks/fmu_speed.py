"""A 600-s monotone learning run on the FMU plants against the linear plant, whole process.

Each case is one child process (``python benchmarks/fmu_speed.py --child CASE``)
that imports lqrl, opens its plant, learns ``lqrl.MonotoneOnlineLSPI(problem,
plant=plant).learn(duration, seed=0)`` on the DC motor problem and prints the
final score (on the model). The parent runs the cases in turn, ``--repeat``
rounds (linear first in each round), and times every child as a whole: CPU
seconds from ``resource.getrusage(RUSAGE_CHILDREN)`` and wall seconds; the
ratio of each case to the linear run *of the same round*, and the median
over rounds, is the figure (the machine's speed drifts less within a round).
Prints the figures and writes ``benchmarks/fmu_speed.json``.

Cases: ``linear`` (``problem.plant()``, compiled loop), ``cs2`` (FMI 2.0
co-simulation, compiled FMU steps), ``cs2-python`` (the same with
``LSPIConfig(compiled=False)``), ``cs3`` (FMI 3.0 co-simulation), ``me``
(FMI 2.0 model exchange, CVode with compiled callbacks, compiled), ``me-dopri5``
(model exchange with ``integrator="dopri5"``, compiled).

Usage::

    python benchmarks/fmu_speed.py [--cases linear,cs2,cs3,me] [--repeat 3]
                                   [--duration 600] [--fmus DIR]

``--fmus DIR`` uses ``DIR/dc_motor.fmu`` and ``DIR/dc_motor3.fmu``; without
it both are built into a temporary folder (CMake and a C compiler needed).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
              "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

HERE = Path(__file__).resolve().parent
CASES = ("linear", "cs2", "cs2-python", "cs3", "me", "me-dopri5")


def child(case: str, fmus: Path, duration: float) -> None:
    """Learn one run on ``case``'s plant and print its final score."""
    import lqrl
    from lqrl.learning.config import LSPIConfig
    from lqrl.plants.fmu import FMUPlant

    problem = lqrl.dc_motor_problem()
    config = LSPIConfig(compiled=case != "cs2-python")
    if case == "linear":
        plant = problem.plant()
    elif case == "cs3":
        plant = FMUPlant.for_problem(fmus / "dc_motor3.fmu", problem, hidden_states=())
    else:
        plant = FMUPlant.for_problem(fmus / "dc_motor.fmu", problem,
                                     interface="me" if case.startswith("me") else "cs",
                                     integrator="dopri5" if case == "me-dopri5" else "cvode")
    with plant:
        result = lqrl.MonotoneOnlineLSPI(problem, plant=plant, config=config).learn(
            duration, seed=0)
    print(json.dumps({"final_score": float(lqrl.learning_curve(problem, result)[1][-1])}))


def run_child(case: str, fmus: Path, duration: float) -> dict[str, float]:
    """Run ``case`` in a child process: its CPU and wall seconds and its final score."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    out = subprocess.run([sys.executable, __file__, "--child", case, "--fmus", str(fmus),
                          "--duration", str(duration)], check=True, capture_output=True,
                         text=True)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    score = json.loads(out.stdout.strip().splitlines()[-1])["final_score"]
    return {"cpu_s": cpu, "wall_s": wall, "final_score": score}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--child")
    parser.add_argument("--cases", default="linear,cs2,cs3,me,me-dopri5")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--fmus", type=Path)
    parser.add_argument("--out", type=Path, default=HERE / "fmu_speed.json")
    args = parser.parse_args()
    if args.child:
        child(args.child, args.fmus, args.duration)
        return
    cases = [c for c in args.cases.split(",") if c]
    if "linear" not in cases:
        cases.insert(0, "linear")
    cases.remove("linear")
    cases.insert(0, "linear")
    with tempfile.TemporaryDirectory() as tmp:
        fmus = args.fmus
        if fmus is None:
            from lqrl.plants.fmu_build import build_fmu

            fmus = Path(tmp)
            build_fmu(fmus / "dc_motor.fmu")
            build_fmu(fmus / "dc_motor3.fmu", source=HERE.parent / "tests/fmus/dc_motor_fmi3")
        for case in cases:                       # warm-up: numba's cache, the files
            run_child(case, fmus, 5.0)
        rounds = []
        for r in range(args.repeat):
            row = {case: run_child(case, fmus, args.duration) for case in cases}
            rounds.append(row)
            print(f"round {r + 1}: " + ", ".join(
                f"{c} {v['cpu_s']:.2f} s CPU / {v['wall_s']:.2f} s wall" for c, v in row.items()),
                flush=True)
    report: dict[str, object] = {
        "duration_s": args.duration, "repeat": args.repeat, "rounds": rounds,
        "clock": "whole child process: CPU from getrusage(RUSAGE_CHILDREN), wall perf_counter",
        "load_average_1min": os.getloadavg()[0], "cases": {}}
    for case in cases:
        cpu = [row[case]["cpu_s"] / row["linear"]["cpu_s"] for row in rounds]
        wall = [row[case]["wall_s"] / row["linear"]["wall_s"] for row in rounds]
        scores = {row[case]["final_score"] for row in rounds}
        report["cases"][case] = {  # type: ignore[index]
            "cpu_s_median": statistics.median(row[case]["cpu_s"] for row in rounds),
            "wall_s_median": statistics.median(row[case]["wall_s"] for row in rounds),
            "cpu_ratio_median": statistics.median(cpu), "wall_ratio_median": statistics.median(
                wall), "final_scores": sorted(scores),
            "same_score_as_linear": scores == {rounds[0]["linear"]["final_score"]}}
        print(f"{case:11s} CPU × linear {statistics.median(cpu):.2f} (wall "
              f"{statistics.median(wall):.2f}), final score {sorted(scores)}")
    args.out.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
