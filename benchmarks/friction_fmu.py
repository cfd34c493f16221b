"""Model score and plant score on a DC-motor FMU with Coulomb friction.

Builds the foreign-style DC-motor FMU of ``tests/fmus/dc_motor_pythonfmu.py``
(pythonfmu; initial states through the parameters ``theta0``/``omega0``) with
a friction torque ``tau_c``, learns on it with Algorithm 2 (δ_mon from the LQR
of the nominal model) and scores the learned policy, the saturated LQR of the
model and u ≡ 0 both on the linear model and on the FMU. Prints a table and
writes ``benchmarks/friction_fmu.json``::

    python benchmarks/friction_fmu.py [--duration 600] [--tau-c 0.005] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import lqrl
from lqrl.plants.spec import make_plant
from lqrl.training import TrainConfig, run_experiment

HERE = Path(__file__).resolve().parent
SOURCE = HERE.parent / "tests" / "fmus" / "dc_motor_pythonfmu.py"


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--tau-c", type=float, default=0.005)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(HERE / "friction_fmu.json"))
    args = p.parse_args(argv)
    from pythonfmu.builder import FmuBuilder

    folder = Path(tempfile.mkdtemp(prefix="lqrl-friction-"))
    fmu = Path(FmuBuilder.build_FMU(SOURCE, dest=folder))
    spec = (f"fmu:{fmu}?inputs=voltage&states=theta,omega&hidden=&start=theta0,omega0"
            f"&tau_c={args.tau_c}")
    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    plant = make_plant(spec, problem)
    try:
        t0 = time.perf_counter()
        result = run_experiment(TrainConfig(duration=args.duration, seed=args.seed,
                                            plant=spec), problem, plant)
        wall = time.perf_counter() - t0
        policies = {
            "learned (monotone)": result.learning.policy(),
            "saturated LQR of the model": lambda x: design.policy(x, problem),
            "u = 0": lambda x: np.zeros((len(x), problem.ninputs)),
        }
        rows = {name: {"model": lqrl.score(problem, pol),
                       "plant": lqrl.score(problem, pol, plant=plant)}
                for name, pol in policies.items()}
    finally:
        plant.close()
    out = {"tau_c": args.tau_c, "duration_s": args.duration, "seed": args.seed,
           "wall_time_s": wall, "scores": rows}
    print(f"tau_c = {args.tau_c} N m, {args.duration:g}-s monotone run (seed {args.seed}), "
          f"wall {wall:.1f} s incl. scoring")
    print(f"{'policy':<30} {'on the model':>14} {'on the FMU':>12}")
    for name, r in rows.items():
        print(f"{name:<30} {r['model']:>14.2f} {r['plant']:>12.2f}")
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
